"""What an FMU exposes of a compiled model: its scalar variables and value references,
the crossings behind its event indicators, the bounds it checks and the expressions of
the generated functions.

Value references are offsets into the blocks the C code keeps (``VR_*`` there): states,
state derivatives, the parameter vector p (parameters and inputs), event times e,
computed values (variables and outputs), bound parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..core.units import parse_unit, unit_text, unit_dimension
from ..core.component import Transition
from ..errors import ExportError

__all__ = ["ScalarVariable", "FmuLayout", "layout_of", "functions_of", "unit_definitions"]


@dataclass
class ScalarVariable:
    """One FMI scalar variable (all are Real)."""

    name: str
    vr: int
    causality: str
    variability: str
    initial: str | None = None
    start: float | None = None
    unit: str = ""
    description: str = ""
    derivative: int | None = None  # 1-based index of the state this is the derivative of
    nominal: float | None = None
    min: float | None = None
    max: float | None = None


@dataclass
class FmuLayout:
    """Blocks of values (sizes and offsets), the variables, the crossings and checks."""

    model_name: str
    nx: int
    n_p: int
    ne: int
    value_names: list[str]
    bound_names: list[str]
    alg_names: list[str] = field(default_factory=list)  # algebraic states, solved in the FMU
    variables: list[ScalarVariable] = field(default_factory=list)
    crossings: list = field(default_factory=list)  # the model's Crossing records
    checks: list[tuple] = field(default_factory=list)  # (name, is_bound, index, kind, value)
    p_start: np.ndarray | None = None
    e_start: np.ndarray | None = None  # event times (1e30), then the modes' start values
    n_actions: int = 0  # transitions' actions (CompiledModel.f_actions)
    max_cascade: int = Transition.MAX_CASCADE
    x_nominal: np.ndarray | None = None

    @property
    def offsets(self) -> dict[str, int]:
        """Start of each block of value references (``VR_END`` past the last)."""
        sizes = [("STATE", self.nx), ("DER", self.nx), ("P", self.n_p), ("E", self.ne),
                 ("V", len(self.value_names)), ("B", len(self.bound_names))]
        out, at = {}, 0
        for name, n in sizes:
            out[name] = at
            at += n
        out["END"] = at
        return out


def _unit(units: dict, name: str) -> str:
    u = units.get(name) or ""
    return "" if u in ("1",) else u


def derivative_unit(unit: str) -> str:
    """The unit of a time derivative of a quantity in ``unit`` (``m`` -> ``m/s``)."""
    dims = unit_dimension(unit or "1")
    if dims is None:
        return ""
    kg, m, s = dims
    return unit_text((kg, m, s - 1))


def _metric_names(model) -> set[str]:
    names = set()
    for metric in (getattr(model, "metrics", None) or {}).values():
        names.update(n for n in (metric.of, metric.event, metric.after) if n)
    return names


def _checks(model, pnames: list[str], bnames: list[str]) -> list[tuple]:
    """Bounds of the free and bound parameters: (name, is_bound, index, kind, value), kind
    0 for v > value, 1 for v >= value, 2 for v <= value."""
    out = []
    for is_bound, names, table in ((0, pnames, model.free_params), (1, bnames, model.dep_params)):
        for k, name in enumerate(names):
            decl = table[name].decl
            if decl.positive:
                out.append((name, is_bound, k, 0, 0.0))
            if decl.nonnegative:
                out.append((name, is_bound, k, 1, 0.0))
            if decl.min is not None:
                out.append((name, is_bound, k, 1, float(decl.min)))
            if decl.max is not None:
                out.append((name, is_bound, k, 2, float(decl.max)))
    return out


def layout_of(model, params: dict | None = None) -> FmuLayout:
    """The FMU layout of ``model``; ``params`` override parameter start values."""
    p = model.parameter_vector(params)
    states, inputs = list(model.state_names), set(getattr(model, "input_names", []))
    value_names = [n for n in model.var_names if n not in set(states)] + list(model.out_names)
    lay = FmuLayout(model.name, len(states), len(p), len(model.event_names), value_names,
                    list(model.dep_params), list(model.alg_names))
    lay.crossings = list(model.crossings)
    lay.e_start = np.asarray(model.no_events(), dtype=float).ravel()
    lay.n_actions = len(getattr(model, "f_actions", []))
    if lay.e_start.size != model.E.numel():
        raise ExportError(f"model '{model.name}': its discrete vector e has {model.E.numel()} "
                          f"rows but {lay.e_start.size} start values")
    if [c.index for c in lay.crossings] != list(range(len(lay.crossings))):
        raise ExportError(f"model '{model.name}': the crossings are not numbered as the rows "
                          "of the conditions vector")
    lay.p_start = p
    x0 = np.asarray(model.f_x0(p)).ravel()
    if getattr(model, "initialization", None) is not None:  # scale of the declared starts (a
        # solved start value at rest may be 1e-26 m/s instead of 0: no scale of a velocity)
        from ..compiler.initialization import declared_start
        x0 = np.asarray(ca.Function("x0", [model.P], [declared_start(model.initialization)])(p)).ravel()
    lay.x_nominal = np.where((np.abs(x0) > 0) & (np.abs(x0) < 1), np.abs(x0), 1.0)
    lay.checks = _checks(model, list(model.parameter_names), lay.bound_names)
    _add_variables(lay, model, inputs, _metric_names(model))
    return lay


def _doc(model, name: str) -> str:
    fm = model.flat
    if name in fm.variables:
        return fm.variables[name].doc
    if name in getattr(fm, "output_docs", {}):
        return fm.output_docs[name]
    spec = fm.outputs.get(name)
    if spec and isinstance(spec[1], str):
        return f"output: {spec[1]}"
    return ""


def _add_variables(lay: FmuLayout, model, inputs: set, metric_names: set) -> None:
    units, off, out = model.units, lay.offsets, set(model.out_names) | metric_names
    add = lay.variables.append
    for i, n in enumerate(model.state_names):
        add(ScalarVariable(n, off["STATE"] + i, "output" if n in out else "local", "continuous",
                           "calculated", unit=_unit(units, n), description=_doc(model, n),
                           nominal=float(lay.x_nominal[i])))
    for i, n in enumerate(model.state_names):
        add(ScalarVariable(f"der({n})", off["DER"] + i, "local", "continuous", "calculated",
                           unit=derivative_unit(_unit(units, n)), derivative=i + 1))
    for k, n in enumerate(model.parameter_names):
        decl = model.free_params[n].decl
        if n in inputs:
            add(ScalarVariable(n, off["P"] + k, "input", "continuous", None, float(lay.p_start[k]),
                               _unit(units, n), decl.doc))
        else:
            add(ScalarVariable(n, off["P"] + k, "parameter", "tunable", "exact", float(lay.p_start[k]),
                               _unit(units, n), decl.doc,
                               min=0.0 if (decl.positive or decl.nonnegative) else decl.min,
                               max=decl.max))
    for k, n in enumerate(model.event_names):
        add(ScalarVariable(n, off["E"] + k, "output" if n in metric_names else "local", "discrete",
                           "calculated", unit="s",
                           description="time at which the event fired [s] (1e30 before)"))
    for k, n in enumerate(lay.value_names):
        add(ScalarVariable(n, off["V"] + k, "output" if n in out else "local", "continuous",
                           "calculated", unit=_unit(units, n), description=_doc(model, n)))
    for k, n in enumerate(lay.bound_names):
        fp = model.dep_params[n]
        add(ScalarVariable(n, off["B"] + k, "calculatedParameter", "tunable", "calculated",
                           unit=_unit(units, n), description=fp.decl.doc or f"= {fp.expr}"))
    seen: dict[str, ScalarVariable] = {}
    for v in lay.variables:
        if v.name in seen:
            raise ExportError(f"model '{model.name}': the name '{v.name}' is used twice "
                              f"({seen[v.name].causality} and {v.causality}); FMI names are unique")
        seen[v.name] = v


def _start_expressions(model, lay: FmuLayout) -> tuple[ca.SX, ca.SX]:
    """x0 and z0 of p as SX. With an initialization system, Newton's steps are written
    out (the rootfinder has no C code); checked against the model at the start values."""
    P = model.P
    if getattr(model, "initialization", None) is None:
        return model.f_x0(P), model.f_z0(P)
    from ..compiler.initialization import unrolled_start
    x0, z0 = unrolled_start(model.initialization, P)
    got = np.asarray(ca.Function("x0", [P], [x0])(lay.p_start)).ravel()
    want = np.asarray(model.f_x0(lay.p_start)).ravel()
    if not np.allclose(got, want, rtol=1e-10, atol=1e-14):
        raise ExportError(f"model '{model.name}': its initialization system "
                          f"({', '.join(model.initialization.unknown_names)}) does not converge "
                          "in the generated code's Newton steps; the FMU cannot start it")
    return x0, z0


def functions_of(model, lay: FmuLayout) -> list[ca.Function]:
    """The CasADi functions the C code calls, named ``cdc_*``; layouts (t, x, z, p, e),
    (p, e) or (p)."""
    t, X, Z, P, E = model.t, model.X, model.Z, model.P, model.E
    args, names = [t, X, Z, P, E], ["t", "x", "z", "p", "e"]
    var_index = {n: i for i, n in enumerate(model.var_names)}
    vs = model.f_vars(*args)
    outs = model.f_out(*args) if model.out_names else ca.SX(0, 1)
    rows = [var_index[n] for n in lay.value_names if n in var_index]
    values = ca.vertcat(vs[rows] if rows else ca.SX(0, 1), outs)
    pe = [P, E]
    alg = model.f_alg(*args)
    x0, z0 = _start_expressions(model, lay)
    return [
        ca.Function("cdc_ode", args, [model.f_ode(*args)], names, ["xdot"]),
        ca.Function("cdc_values", args, [values], names, ["v"]),
        ca.Function("cdc_conditions", args, [model.f_cond(*args)], names, ["g"]),
        ca.Function("cdc_time_events", pe, [model.f_time_events(*pe)], ["p", "e"], ["te"]),
        ca.Function("cdc_x0", [P], [x0], ["p"], ["x0"]),
        ca.Function("cdc_bound", pe, [model.f_dep(P)], ["p", "e"], ["pb"]),
        ca.Function("cdc_algebraic", args, [alg, ca.densify(ca.jacobian(alg, Z))], names, ["res", "jac"]),
        ca.Function("cdc_z0", [P], [z0], ["p"], ["z0"]),
    ] + [ca.Function(f"cdc_action_{k}", args, f.call(args), names, ["x_after", "e_after"])
         for k, f in enumerate(getattr(model, "f_actions", []))]


def unit_definitions(lay: FmuLayout) -> dict[str, tuple | None]:
    """Each unit used -> its exponents of (kg, m, s) when they are integers (FMI base
    units), else None (a Hunt-Crossley stiffness in N/m^1.5 has no FMI base unit)."""
    out = {}
    for v in lay.variables:
        if v.unit and v.unit not in out:
            try:
                dims = parse_unit(v.unit).dims
            except ValueError:
                out[v.unit] = None
                continue
            out[v.unit] = (tuple(int(d) for d in dims)
                           if all(d.denominator == 1 for d in dims) else None)
    return out
