"""Top-level inputs as functions of time or tables, for a simulation in cedecouple.

A model's inputs (:meth:`cedecouple.System.input`) are parameters marked as inputs: they
stay symbolic in every generated function. :func:`bind_inputs` returns a copy of the model
in which each given input is replaced by an expression of time: a Python function
evaluated once on the CasADi time symbol (like ``Position``'s ``function``), or a table
of times [s] and values, interpolated linearly and held constant outside its range (a
CasADi interpolant: no Python in the right-hand side). Inputs not given keep their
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
from ..core.quantities import to_si
from ..errors import ParameterError, suggest

__all__ = ["bind_inputs", "signal_expression"]

_LAYOUT = ("t", "X", "Z", "P", "E")


def signal_expression(name: str, spec, t: ca.SX) -> ca.SX:
    """The expression of time ``t`` for input ``name``: ``spec`` is a function of the
    CasADi time symbol, a number (constant), or a table ``(times, values)`` (also an
    ``(n, 2)`` array) with strictly increasing times [s]."""
    if callable(spec):
        return of_time(f"input '{name}'", spec, t, ParameterError)
    if isinstance(spec, (bool, np.bool_)):
        raise ParameterError(f"input '{name}': a boolean ({spec}) is not a signal value")
    if np.isscalar(spec):
        value = _number(name, spec)
        if not np.isfinite(value):
            raise ParameterError(f"input '{name}': the value {value} is not finite")
        return ca.SX(value)
    try:
        arr = np.asarray(spec[0] if isinstance(spec, tuple) else spec, dtype=float)
        if isinstance(spec, tuple) and len(spec) == 2:
            times, values = np.asarray(spec[0], dtype=float).ravel(), np.asarray(spec[1], dtype=float).ravel()
        elif arr.ndim == 2 and arr.shape[1] == 2:
            times, values = arr[:, 0], arr[:, 1]
        else:
            raise ValueError
    except (TypeError, ValueError, IndexError):
        raise ParameterError(f"input '{name}': expected a function of time, a number, or a "
                             "table (times, values) of numbers") from None
    if times.size < 2 or times.size != values.size or np.any(np.diff(times) <= 0) \
            or not np.all(np.isfinite(values)):
        raise ParameterError(f"input '{name}': the table needs at least two strictly increasing "
                             "times and as many finite values")
    table = ca.interpolant(f"input_{name}", "linear", [times], values)
    return table(ca.fmin(ca.fmax(t, times[0]), times[-1]))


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
    new_t = ca.vertcat(*[signal_expression(n, s, model.t) for n, s in signals.items()])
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


def _number(name: str, value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"input '{name}': expected a number, got {value!r:.40}") from None


def _in_si(model, name: str, spec):
    """``spec`` with its quantity texts as SI numbers: a constant, or the entries of a
    table ``(times, values)`` (times in s, values in the input's unit)."""
    if isinstance(spec, str):
        return model.parameter_value(name, spec)
    if not (isinstance(spec, tuple) and len(spec) == 2) or not any(
            isinstance(v, str) for part in spec for v in (part if isinstance(part, (list, tuple)) else ())):
        return spec
    times, values = ([v for v in part] if isinstance(part, (list, tuple)) else part for part in spec)
    times = [to_si(v, "s", what=f"input '{name}': time") if isinstance(v, str) else v for v in times]
    values = [model.parameter_value(name, v) if isinstance(v, str) else v for v in values]
    return times, values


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
    bound.f_x0, bound.f_z0, bound.f_start = bound.start_solver.functions()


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
