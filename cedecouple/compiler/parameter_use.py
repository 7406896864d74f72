"""Which entries of a compiled model's parameter vector p the model depends on.

A parameter the model does not depend on changes nothing when it is set, swept or
optimised: a parameter that a component's option leaves out (the gas chamber's ``p_amb``
under the gauge law), one that no equation reads. A start value that the initial
equations release (``initial: steady``) is still the Newton iteration's guess, and used. :func:`unused_parameters` names them, so that a study can say so instead of
returning identical points.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["runtime_parameters", "start_parameters", "unused_parameters"]


def _depends(exprs, P) -> np.ndarray:
    """For each entry of P, whether any of ``exprs`` (SX or MX) depends on it."""
    exprs = [ca.vec(e) for e in exprs if e.numel()]
    if not exprs or P.numel() == 0:
        return np.zeros(P.numel(), dtype=bool)
    return np.array(ca.which_depends(ca.vertcat(*exprs), P, 1, False), dtype=bool)


def runtime_parameters(model) -> np.ndarray:
    """For each entry of the parameter vector p, whether the model depends on it after
    the start: its derivatives, variables, outputs, conditions, time events, algebraic
    residual or transitions' actions. The others act only on the start state (a mass's
    start position ``s0``) or on nothing; an FMU declares them ``fixed``."""
    args = [model.t, model.X, model.Z, model.P, model.E]
    exprs = [model.f_ode(*args), model.f_vars(*args), model.f_cond(*args),
             model.f_time_events(model.P, model.E), model.f_alg(*args)]
    if model.out_names:
        exprs.append(model.f_out(*args))
    for f in getattr(model, "f_actions", []):
        exprs += list(f.call(args))
    return _depends([ca.SX(e) for e in exprs], model.P)


def start_parameters(model) -> np.ndarray:
    """For each entry of p, whether the start state (x0, z0, solved by the initial
    equations where the model has them), its Newton guess (start values the initial
    equations release) or the start checks depend on it."""
    P = ca.MX.sym("p", model.P.numel())  # the start solver's rootfinder takes MX only
    solver = getattr(model, "start_solver", None)
    if solver is None:
        x0, z0 = model.f_x0(P), model.f_z0(P)
        return _depends([x0, z0, model.f_start_mismatch(P, x0, z0)], P)
    # one Newton solve, not f_x0's retries: their convergence test reads every parameter's
    # rounding; the rootfinder's solution does not depend on its guess, which counts apart
    x0, z0 = solver.start(solver.solver(solver.guess(P), P), P)
    return _depends([x0, z0, model.f_start_mismatch(P, x0, z0), solver.guess(P)], P)


def unused_parameters(model) -> tuple[str, ...]:
    """The names of the free parameters that nothing of ``model`` depends on."""
    used = runtime_parameters(model) | start_parameters(model)
    return tuple(n for n, u in zip(model.parameter_names, used) if not u)
