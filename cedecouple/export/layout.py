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

from ..compiler.initialization import RETRY_OFFSETS
from ..compiler.parameter_use import runtime_parameters
from ..core.unitformat import unit_text
from ..core.units import parse_unit, unit_dimension
from ..core.component import Transition
from ..errors import ExportError

__all__ = ["ScalarVariable", "FmuLayout", "layout_of", "functions_of", "unit_definitions",
           "generated_start", "runtime_parameters", "KIND_CODES", "P_KIND_CODES"]

#: CrossingKind value -> the code in fmu.c's COND_KIND: the kinds the FMU's C code handles
KIND_CODES = {"event": 0, "invariant": 1, "switch": 2, "transition": 3}
#: what an entry of the parameter vector is -> the code in fmu.c's P_KIND (which FMI modes
#: may set it: fmi2_parameters.c)
P_KIND_CODES = {"input": 0, "tunable": 1, "fixed": 2}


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
    init_unknowns: list[str] = field(default_factory=list)  # the initialization system's
    p_names: list[str] = field(default_factory=list)  # each entry of p: its name,
    p_kind: list[int] = field(default_factory=list)  # and its P_KIND_CODES code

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


def _bound_variability(model, runtime: np.ndarray) -> list[str]:
    """``tunable`` for each bound parameter that depends on a run-time parameter, else
    ``fixed``."""
    if not model.dep_params:
        return []
    sp = ca.jacobian_sparsity(model.f_dep(model.P), model.P)
    rows = [set() for _ in range(sp.size1())]
    for r, col in zip(*sp.get_triplet()):
        rows[r].add(col)
    return ["tunable" if any(runtime[k] for k in cols) else "fixed" for cols in rows]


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
    unknown = [c for c in lay.crossings if getattr(c.kind, "value", c.kind) not in KIND_CODES]
    if unknown:
        raise ExportError(f"model '{model.name}': the FMU export does not know the crossing kind "
                          f"'{getattr(unknown[0].kind, 'value', unknown[0].kind)}' (of {unknown[0].owner}); "
                          f"it knows {', '.join(KIND_CODES)}")
    if [c.index for c in lay.crossings] != list(range(len(lay.crossings))):
        raise ExportError(f"model '{model.name}': the crossings are not numbered as the rows "
                          "of the conditions vector")
    lay.p_start, lay.p_names = p, list(model.parameter_names)
    init = getattr(model, "initialization", None)
    lay.init_unknowns = list(init.unknown_names) if init is not None else []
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


def _add_parameters(lay: FmuLayout, model, inputs: set) -> np.ndarray:
    """The parameters and inputs (block P), ``fixed`` where they act only at the start;
    returns :func:`runtime_parameters`. An input bound to a signal
    (:meth:`~cedecouple.Model.with_inputs`) keeps its slot but is no variable: its signal
    is compiled into the equations, so nothing reads the slot, and a parameter of that
    name would do nothing when set."""
    runtime, units, at = runtime_parameters(model), model.units, lay.offsets["P"]
    bound = set(getattr(model, "bound_inputs", {}))
    for k, n in enumerate(model.parameter_names):
        decl = model.free_params[n].decl
        if n in bound:
            lay.p_kind.append(P_KIND_CODES["fixed"])
            continue
        if n in inputs:
            lay.p_kind.append(P_KIND_CODES["input"])
            lay.variables.append(ScalarVariable(n, at + k, "input", "continuous", None,
                                                float(lay.p_start[k]), _unit(units, n), decl.doc))
            continue
        variability = "tunable" if runtime[k] else "fixed"
        lay.p_kind.append(P_KIND_CODES[variability])
        lay.variables.append(ScalarVariable(
            n, at + k, "parameter", variability, "exact", float(lay.p_start[k]), _unit(units, n),
            decl.doc, min=0.0 if (decl.positive or decl.nonnegative) else decl.min, max=decl.max))
    return runtime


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
    runtime = _add_parameters(lay, model, inputs)
    for k, n in enumerate(model.event_names):
        add(ScalarVariable(n, off["E"] + k, "output" if n in metric_names else "local", "discrete",
                           "calculated", unit="s",
                           description="time at which the event fired [s] (1e30 before)"))
    for k, n in enumerate(lay.value_names):
        add(ScalarVariable(n, off["V"] + k, "output" if n in out else "local", "continuous",
                           "calculated", unit=_unit(units, n), description=_doc(model, n)))
    for k, (n, variability) in enumerate(zip(lay.bound_names, _bound_variability(model, runtime))):
        fp = model.dep_params[n]
        add(ScalarVariable(n, off["B"] + k, "calculatedParameter", variability, "calculated",
                           unit=_unit(units, n), description=fp.decl.doc or f"= {fp.expr}"))
    seen: dict[str, ScalarVariable] = {}
    for v in lay.variables:
        if v.name in seen:
            raise ExportError(f"model '{model.name}': the name '{v.name}' is used twice "
                              f"({seen[v.name].causality} and {v.causality}); FMI names are unique")
        seen[v.name] = v


#: the generated C code's Newton iteration on the initialization system (fmi2_initial.c),
#: CasADi's Newton rootfinder's: at most this many steps, stopping at a w with
#: |F(w)|_inf <= INIT_TOL, or after a step below INIT_STEP_TOL relative to every unknown
INIT_MAX_STEPS, INIT_TOL, INIT_STEP_TOL = 100, 1e-12, 1e-15
#: ... from the guess, then from it moved by each offset (relative, at least absolute),
#: Model.simulate's retries (compiler.initialization.RETRY_OFFSETS)
INIT_OFFSETS = (0.0, *RETRY_OFFSETS)


def _start_functions(model) -> list[ca.Function]:
    """The generated start: ``cdc_init_guess`` (p -> w, the declared starts of the
    initialization unknowns), ``cdc_init_step`` ((w, p) -> (w - J^-1 F, |F(w)|_inf)), and
    ``cdc_x0``, ``cdc_z0`` ((w, p) -> x0, z0). Without an initialization system w is empty
    and x0, z0 are the start values."""
    P = model.P
    init = getattr(model, "initialization", None)
    if init is None:
        W = ca.SX.sym("w", 0)
        guess, step, norm = ca.SX(0, 1), ca.SX(0, 1), ca.SX(0.0)
        x0, z0 = model.f_x0(P), model.f_z0(P)
    else:
        W, F = init.unknowns, init.residual
        guess, x0, z0 = init.guess, init.start, init.algebraic
        step = W - ca.solve(ca.jacobian(F, W), F)
        norm = ca.norm_inf(F)
    wp, names = [W, P], ["w", "p"]
    return [ca.Function("cdc_init_guess", [P], [guess], ["p"], ["w"]),
            ca.Function("cdc_init_step", wp, [step, norm], names, ["w_next", "residual"]),
            ca.Function("cdc_x0", wp, [ca.SX(x0)], names, ["x0"]),
            ca.Function("cdc_z0", wp, [ca.SX(z0)], names, ["z0"])]


def generated_start(start: list[ca.Function], p) -> tuple[np.ndarray, np.ndarray] | None:
    """The start state (x0, z0) that the generated C code computes from the parameter
    vector ``p`` (the same Newton iterations, in Python: from the guess, then from it
    moved by each of INIT_OFFSETS), or None where none converges."""
    guess, step, x0_fn, z0_fn = start
    g = np.asarray(guess(p), dtype=float).ravel()
    for offset in INIT_OFFSETS if g.size else (0.0,):
        w = _newton_from(step, g + offset * np.maximum(1.0, np.abs(g)), p)
        if w is not None:
            return np.asarray(x0_fn(w, p)).ravel(), np.asarray(z0_fn(w, p)).ravel()
    return None


def _newton_from(step: ca.Function, w: np.ndarray, p) -> np.ndarray | None:
    """fmi2_initial.c's newton_from: the converged unknowns from ``w``, or None."""
    if not w.size:
        return w
    for _ in range(INIT_MAX_STEPS):
        w_next, residual = step(w, p)
        w_next, residual = np.asarray(w_next, dtype=float).ravel(), float(residual)
        if not np.isfinite(residual):
            return None
        if residual <= INIT_TOL:  # w solves F (its Jacobian may be singular: a stuck slider)
            return w
        small = bool(np.all(np.abs(w_next - w) <= INIT_STEP_TOL * np.abs(w_next)))
        w = w_next
        if small:
            return w
    return None


def _checked_start(model, lay: FmuLayout) -> list[ca.Function]:
    """:func:`_start_functions`, checked against the model's own start at the FMU's start
    values."""
    start = _start_functions(model)
    got = generated_start(start, lay.p_start)
    want = model.start_state(model.start_vector(lay.p_start), lay.p_start)[0]
    if got is None or not np.allclose(got[0], want, rtol=1e-10, atol=1e-14):
        unknowns = ", ".join(model.initialization.unknown_names)
        raise ExportError(f"model '{model.name}': its initialization system ({unknowns}) "
                          f"does not converge in the generated code's {INIT_MAX_STEPS} Newton "
                          "steps from the start values or nearby; the FMU cannot start it: "
                          "give a first iterate from which Newton converges (initial: guess)")
    return start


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
    return [
        ca.Function("cdc_ode", args, [model.f_ode(*args)], names, ["xdot"]),
        ca.Function("cdc_values", args, [values], names, ["v"]),
        ca.Function("cdc_conditions", args, [model.f_cond(*args)], names, ["g"]),
        ca.Function("cdc_time_events", pe, [model.f_time_events(*pe)], ["p", "e"], ["te"]),
        ca.Function("cdc_bound", pe, [model.f_dep(P)], ["p", "e"], ["pb"]),
        ca.Function("cdc_algebraic", args, [alg, ca.densify(ca.jacobian(alg, Z))], names, ["res", "jac"]),
    ] + _checked_start(model, lay) + [ca.Function(f"cdc_action_{k}", args, f.call(args), names, ["x_after", "e_after"])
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
