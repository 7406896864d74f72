"""Top-level inputs as functions of time or tables, for a simulation in cedecouple.

A model's inputs (:meth:`cedecouple.System.input`) are parameters marked as inputs: they
stay symbolic in every generated function. :func:`bind_inputs` returns a copy of the model
in which each given input is replaced by an expression of time: a Python function
evaluated once on the CasADi time symbol (like ``Position``'s ``function``), a table of
times [s] and values, interpolated linearly, or of times, values and rates, the cubic
Hermite spline through the values with those slopes (:mod:`cedecouple.simulate.tables`:
CasADi interpolants, no Python in the right-hand side); tables are held constant outside
their range. :func:`rate_of` makes an input the exact time derivative of another input's
signal (a velocity that agrees with its position). Inputs not given keep their
start values. Start values and time events that depend on an input use its value at
t = 0; a transition's reset (``f_actions``), its value at the instant of the reset.
"""

from __future__ import annotations

import copy
import dataclasses
import threading

import casadi as ca
import numpy as np

from ..core.component import of_time
from ..core.dimensions import describe_dimension
from ..core.quantities import to_si
from ..core.units import parse_unit, unit_dimension
from ..errors import ParameterError, suggest
from .tables import hermite_table, linear_table

__all__ = ["RateOf", "bind_inputs", "rate_of", "signal_expression"]

_LAYOUT = ("t", "X", "Z", "P", "E")


@dataclasses.dataclass(frozen=True)
class RateOf:
    """The signal of an input that is the exact time derivative [unit/s] of another
    input's signal (see :func:`rate_of`)."""

    of: str


def rate_of(name: str) -> RateOf:
    """The signal "time derivative of input ``name``'s signal", for another input:
    ``inputs={"mount_s": (t, s, v), "mount_v": cd.rate_of("mount_s")}`` drives the
    velocity with the exact rate of the position as interpolated (the spline's
    derivative for a table with rates, the slope of a linear table, the derivative of a
    function of time), so the two never disagree. It is converted to the input's unit."""
    if not isinstance(name, str):
        raise ParameterError(f"rate_of: expected the name of an input, got {name!r:.40}")
    return RateOf(name)


def signal_expression(name: str, spec, t: ca.SX) -> ca.SX:
    """The expression of time ``t`` for input ``name``: ``spec`` is a function of the
    CasADi time symbol, a number (constant), a table ``(times, values)`` (also an
    ``(n, 2)`` array) with strictly increasing times [s], linear between its points, or
    ``(times, values, rates)`` (an ``(n, 3)`` array), the cubic Hermite spline through
    the values with those slopes [unit/s]; tables are held outside their range."""
    if callable(spec):
        return of_time(f"input '{name}'", spec, t, ParameterError)
    if isinstance(spec, (bool, np.bool_)):
        raise ParameterError(f"input '{name}': a boolean ({spec}) is not a signal value")
    if np.isscalar(spec):
        value = _number(name, spec)
        if not np.isfinite(value):
            raise ParameterError(f"input '{name}': the value {value} is not finite")
        return ca.SX(value)
    columns = _table_columns(name, spec)
    if len(columns) == 3:
        return hermite_table(name, *columns, t)
    return linear_table(name, *columns, t)


def _table_columns(name: str, spec) -> tuple[np.ndarray, ...]:
    """(times, values) or (times, values, rates) of a table, checked."""
    try:
        if isinstance(spec, tuple) and len(spec) in (2, 3):
            columns = tuple(np.asarray(part, dtype=float).ravel() for part in spec)
        else:
            arr = np.asarray(spec, dtype=float)
            if arr.ndim != 2 or arr.shape[1] not in (2, 3):
                raise ValueError
            columns = tuple(arr.T)
    except (TypeError, ValueError, IndexError):
        raise ParameterError(f"input '{name}': expected a function of time, a number, a "
                             "table (times, values) or (times, values, rates) of numbers, "
                             "or rate_of(another input)") from None
    _check_table(name, columns)
    return columns


def _check_table(name: str, columns: tuple[np.ndarray, ...]) -> None:
    """A ParameterError naming what is wrong with a table's columns (times [s], values,
    rates): unequal lengths, fewer than two points, times not increasing, a NaN or inf."""
    labels = ("times", "values", "rates")[:len(columns)]
    need = (f"input '{name}': the table needs at least two strictly increasing times and "
            f"as many finite {' and '.join(labels[1:])}")
    sizes = [c.size for c in columns]
    if len(set(sizes)) > 1:
        raise ParameterError(f"{need}; it has " + ", ".join(f"{n} {label}" for n, label
                                                            in zip(sizes, labels)))
    if sizes[0] < 2:
        raise ParameterError(f"{need}; it has {sizes[0]} point")
    for label, column in zip(labels, columns):
        bad = np.flatnonzero(~np.isfinite(column))
        if bad.size:
            raise ParameterError(f"{need}; its {label}[{bad[0]}] is {column[bad[0]]}")
    down = np.flatnonzero(np.diff(columns[0]) <= 0)
    if down.size:
        i = down[0]
        raise ParameterError(f"{need}; its times[{i + 1}] = {columns[0][i + 1]:g} s does not "
                             f"follow times[{i}] = {columns[0][i]:g} s")


def bind_inputs(model, signals: dict):
    """A copy of ``model`` whose inputs named in ``signals`` follow the given signals
    (see :func:`signal_expression`) in every function of the model (``f_actions``, the
    transitions' resets, too); its ``input_names`` lists the inputs left free."""
    inputs = list(getattr(model, "input_names", []))
    for name in signals:
        if name not in inputs:
            raise ParameterError(f"model '{model.name}' has no input '{name}'."
                                 + suggest(name, inputs)
                                 + f" Inputs: {', '.join(inputs) or 'none'}")
    if not signals:
        return model
    # a quantity text is a constant, in the input's unit ('1 mm' for an input in m), or
    # an entry of a table (its times in s)
    signals = {n: _in_si(model, n, s) for n, s in signals.items()}
    rows = [model.parameter_names.index(n) for n in signals]
    old = ca.vertcat(*[model.P[i] for i in rows])
    new_t = ca.vertcat(*_expressions(model, signals))
    new_0 = ca.substitute(new_t, model.t, ca.SX(0.0))
    layout = {"t": model.t, "x": model.X, "z": model.Z, "p": model.P, "e": model.E}
    bound = copy.copy(model)
    for attr, value in vars(model).items():
        if _sx_function(value):
            setattr(bound, attr, _rebuilt(value, layout, old, new_t, new_0))
        elif isinstance(value, list) and value and all(map(_sx_function, value)):  # f_actions
            setattr(bound, attr, [_rebuilt(f, layout, old, new_t, new_0) for f in value])
        elif isinstance(value, ca.SX) and attr not in _LAYOUT:
            setattr(bound, attr, ca.substitute(value, old, new_t))
    _bind_start(bound, old, new_0)
    bound.dae = {k: (v if k in ("x", "z", "p", "t") else ca.substitute(v, old, new_t))
                 for k, v in model.dae.items()}
    bound.input_names = [n for n in inputs if n not in signals]
    bound.bound_inputs = {**getattr(model, "bound_inputs", {}), **signals}
    for attr in ("_simulator", "_with_inputs"):
        if hasattr(bound, attr):
            setattr(bound, attr, None)
    if hasattr(bound, "_simulator_lock"):
        bound._simulator_lock = threading.Lock()
    return bound


def _expressions(model, signals: dict) -> list:
    """The expression of time of each signal; that of a :func:`rate_of` is CasADi's
    derivative in t of its input's expression (given here or bound before)."""
    known = {**getattr(model, "bound_inputs", {}), **signals}
    done: dict = {}

    def expression(name: str, path: tuple) -> ca.SX:
        if name not in done:
            spec = known[name]
            if isinstance(spec, RateOf):
                _check_rate(model, name, spec.of, known, path + (name,))
                base = expression(spec.of, path + (name,))
                done[name] = ca.jacobian(base, model.t) * _rate_factor(model, name, spec.of)
            else:
                done[name] = signal_expression(name, spec, model.t)
        return done[name]

    return [expression(n, ()) for n in signals]


def _check_rate(model, name: str, of: str, known: dict, path: tuple) -> None:
    """``rate_of(of)`` for input ``name`` (reached through ``path``) has a signal to
    differentiate: an input's, not a number's, and not its own through a cycle."""
    what = f"input '{name}': rate_of('{of}')"
    if of in path:
        cycle = " -> ".join(path[path.index(of):] + (of,))
        raise ParameterError(f"{what} makes a cycle of rates ({cycle}): one of them needs a "
                             "signal of its own")
    inputs = [*getattr(model, "input_names", []), *getattr(model, "bound_inputs", {})]
    if of not in inputs:
        raise ParameterError(f"{what}: model '{model.name}' has no input '{of}'."
                             + suggest(of, inputs) + f" Inputs: {', '.join(inputs)}")
    if of not in known:
        raise ParameterError(f"{what}: '{of}' has no signal (it keeps its start value); "
                             f"give it one in the same inputs")
    if not isinstance(known[of], RateOf) and np.isscalar(known[of]):
        raise ParameterError(f"{what}: the signal of '{of}' is the number {known[of]}, whose "
                             f"rate is 0; give '{name}' the number 0 instead")


def _rate_factor(model, name: str, of: str) -> float:
    """The factor from [unit of input ``of``]/s to the unit of input ``name`` (1 where a
    unit is not declared); a :class:`ParameterError` if their dimensions differ."""
    unit_of, unit = (model.free_params[n].decl.unit for n in (of, name))
    if unit_dimension(unit_of) is None or unit_dimension(unit) is None:
        return 1.0
    rate, target = parse_unit(_per_second(unit_of)), parse_unit(unit)
    if rate.dims != target.dims:
        raise ParameterError(f"input '{name}': rate_of('{of}') is in {describe_dimension(rate.dims)}, not "
                             f"{describe_dimension(target.dims, unit)}")
    return rate.factor / target.factor


def _number(name: str, value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"input '{name}': expected a number, got {value!r:.40}") from None


def _in_si(model, name: str, spec):
    """``spec`` with its quantity texts as SI numbers: a constant, or the entries of a
    table ``(times, values[, rates])`` (times in s, values in the input's unit, rates in
    it per second)."""
    unit = model.free_params[name].decl.unit
    if isinstance(spec, str):
        return float(to_si(spec, unit, what=f"input '{name}'"))
    if not (isinstance(spec, tuple) and len(spec) in (2, 3)) or not any(
            isinstance(v, str) for part in spec for v in (part if isinstance(part, (list, tuple)) else ())):
        return spec
    convert = (lambda v: to_si(v, "s", what=f"input '{name}': time"),
               lambda v: to_si(v, unit, what=f"input '{name}': value"),
               lambda v: to_si(v, _per_second(unit), what=f"input '{name}': rate"))
    return tuple([f(v) if isinstance(v, str) else v for v in part] if isinstance(part, (list, tuple))
                 else part for f, part in zip(convert, spec))


def _per_second(unit: str) -> str | None:
    """The unit of a rate of ``unit``: ``m/s`` for ``m``, ``(N.m)/s`` where the unit is a
    product or quotient (None without a unit)."""
    if not unit:
        return None
    return f"{unit}/s" if unit.isalpha() else f"({unit})/s"


def _sx_function(value) -> bool:
    return isinstance(value, ca.Function) and value.is_a("SXFunction")


def _bind_start(bound, old, new_0) -> None:
    """The initialization of ``bound`` (``System.initial``) with the inputs at their
    signals' values at t = 0: the compiled start solver (a rootfinder on MX, which
    :func:`_rebuilt` leaves as it is) took the inputs' parameter values, so a steady start
    rested at another mount position than the one the run then drives."""
    init = getattr(bound, "initialization", None)
    if init is None or getattr(bound, "start_solver", None) is None:
        return
    from ..compiler.initialization import StartSolver
    init = dataclasses.replace(init, **{k: ca.substitute(getattr(init, k), old, new_0)
                                        for k in ("guess", "residual", "start", "algebraic")})
    bound.initialization = init
    bound.start_solver = StartSolver(init, bound.P)
    bound.__dict__.update(bound.start_solver.functions())


def _rebuilt(f: ca.Function, layout: dict, old, new_t, new_0) -> ca.Function:
    """``f`` with the inputs substituted: by their expressions of time where ``f`` takes
    the time, by their values at t = 0 where it does not (start values, time events)."""
    args = []
    for k, name in enumerate(f.name_in()):
        sym = layout.get(name)
        if sym is None or sym.shape != f.sparsity_in(k).shape:
            sym = layout["p"] if f.sparsity_in(k).shape == layout["p"].shape else None
        if sym is None:
            return f  # not a function of the model's layout: nothing to bind
        args.append(sym)
    outs = f.call(args)
    takes_time = any(a is layout["t"] for a in args)
    outs = [ca.substitute(o, old, new_t if takes_time else new_0) for o in outs]
    return ca.Function(f.name(), args, outs, f.name_in(), f.name_out())
