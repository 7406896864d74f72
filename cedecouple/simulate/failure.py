"""The error of an integration that failed: how far it got, and why it likely failed."""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from ..compiler.conditions import CrossingKind
from ..errors import SimulationError
from ..interrupts import interrupted
from .chatter import chatter_cause
from .indicators import condition_tolerance
from .stopping import quiet_stderr

__all__ = ["integration_failure", "bridge_failures"]


def integration_failure(sim, t0, seg, x, z, p, e, settings, err) -> SimulationError:
    """The error for an integration of ``sim`` that failed on the points ``seg`` [s]
    after t0 [s] from (x, z): finds the last point reached by bisection (a few
    integrator calls however long ``seg``) to report the time reached (or a violated
    invariant); ``err``: the integrator's exception."""
    m = sim.model
    with quiet_stderr():  # what CasADi prints of the bisection's failing calls
        reached, xr, zr = _last_reached(sim, t0, seg, x, z, p, e, settings)
    invariants = [c for c in m.crossings if c.kind is CrossingKind.INVARIANT]
    if invariants:  # at the last good state
        g = np.asarray(m.f_cond(reached, xr, zr, p, e)).ravel()
        for c in invariants:
            if g[c.index] <= 0:
                return SimulationError(f"{c.owner}: {c.message} at t = {reached:.6g} s")
    msg = str(err).strip().splitlines()[-1][:300]
    where = (f"after t = {reached:.6g} s (segment {t0:.6g} to {seg[-1]:.6g} s)" if reached < seg[-1] else
             f"in the segment {t0:.6g} to {seg[-1]:.6g} s (integrated again on their own to its "
             "end, the states get there: the failure lies in what the run integrates beside "
             "them, or in its output grid)")
    cause = (_integrand_cause(m, [(t0, x, z), (reached, xr, zr)], p, e) if "QRHS" in msg
             else _chatter(sim, seg, reached, xr, zr, p, e, settings, msg) or _likely_cause(msg, settings))
    return SimulationError(f"'{m.name}': integration failed {where}. {cause} Integrator said: {msg}")


def _bridge_failure(name: str, t_a: float, t_b: float, settings, err) -> SimulationError:
    """The error for a failed integration that locates a crossing (the bridge from t_a
    [s], where the run's own integration reached t_b [s] past it): CasADi's RuntimeError
    reached the caller as it was."""
    msg = str(err).strip().splitlines()[-1][:300]
    return SimulationError(f"'{name}': locating a crossing (an event or switch) between t = {t_a:.6g} "
                           f"and {t_b:.6g} s failed: the integration from {t_a:.6g} s that finds it "
                           f"stopped, where the run's own integration got past it. {_likely_cause(msg, settings)} "
                           f"Integrator said: {msg}")


@contextmanager
def bridge_failures(name: str, t_a: float, t_b: float, settings):
    """Inside: CasADi's RuntimeError from a bridge that locates a crossing between t_a and
    t_b [s] is raised as :func:`_bridge_failure` (a SimulationError passes; Ctrl-C inside
    CasADi ends in KeyboardInterrupt, not in a diagnosis)."""
    try:
        yield
    except SimulationError:
        raise
    except RuntimeError as err:
        if interrupted():
            raise KeyboardInterrupt from None
        raise _bridge_failure(name, t_a, t_b, settings, err) from None


def _integrand_cause(m, points, p, e) -> str:
    """The likely cause of a failed quadrature (CVODES's ``CV_*QRHSFUNC*``, IDAS's
    ``IDA_QRHS_FAIL``: its integrand not a number): the outputs that are inf or NaN at one
    of ``points``, (time [s], states, algebraic states), the first named with its value."""
    bad = {}
    for t, x, z in points:
        if not m.out_names:
            break
        try:
            y = np.asarray(m.f_out(t, x, z, p, e), dtype=float).ravel()
        except (RuntimeError, ValueError, TypeError):  # a diagnosis: never the error itself
            break
        for name, value in zip(m.out_names, y):
            if not np.isfinite(value):
                bad.setdefault(name, (value, t))
    what = ("what a metric integrates (an integral, or the search for a max, min or ks_max of "
            "an output) is not a finite number")
    if not bad:
        return f"Likely cause: {what}; look for an output that overflows or divides by zero."
    (name, (value, t)), others = next(iter(bad.items())), list(bad)[1:]
    more = f" (so are {', '.join(repr(o) for o in others[:5])})" if others else ""
    users = [k for k, metric in getattr(m, "metrics", {}).items() if getattr(metric, "of", None) == name]
    of = f" (of the metric{'s' * (len(users) > 1)} {', '.join(repr(u) for u in users[:5])})" if users else ""
    return (f"Likely cause: {what}: output '{name}'{of} is {value} at t = {t:.6g} s{more}; an "
            "overflow, a division by zero, a root or log of a negative number?")


def _chatter(sim, seg, t, x, z, p, e, settings, msg) -> str | None:
    """The cause of a spent step budget where a switch chatters at the last state reached
    (:mod:`cedecouple.simulate.chatter`), within reach in an output interval; else None."""
    if "TOO_MUCH_WORK" not in msg or len(seg) < 1:
        return None
    horizon = float(np.max(np.diff(np.concatenate([[t], seg])))) if len(seg) > 1 else float(seg[-1] - t)
    try:
        tol = condition_tolerance(sim, t, x, z, p, e, settings.rtol, settings.atol)
        return chatter_cause(sim, t, x, z, p, e, tol, horizon)
    except (RuntimeError, ValueError, TypeError):  # a diagnosis: never the error itself
        return None


def _likely_cause(msg: str, settings) -> str:
    """The likely cause of the integrator's failure ``msg``: its step budget spent (the
    settings' max_num_steps, and max_step [s]), or a stiff or discontinuous force."""
    stiff = ("a very stiff or discontinuous force (contact stiffness, end-stop) or a quantity "
             "leaving its valid range")
    if "TOO_MUCH_WORK" not in msg:  # CV_TOO_MUCH_WORK, IDA_TOO_MUCH_WORK
        return f"Likely cause: {stiff}; try a smaller max_step or different tolerances."
    limit = f" of at most max_step = {settings.max_step:g} s" if settings.max_step else ""
    return (f"Likely cause: the integrator took max_num_steps = {settings.max_num_steps} steps"
            f"{limit} without reaching the next output point; raise max_num_steps"
            f"{' or max_step' if limit else ''}, take more output points (a smaller dt), or look "
            f"for {stiff}.")


def _last_reached(sim, t0, seg, x, z, p, e, settings):
    """(time [s], states, algebraic states) at the last point of ``seg`` that an
    integration from t0 reaches, by bisection."""
    reached, xr, zr = t0, x, z
    lo, hi = 0, len(seg)  # seg[:lo] reached; seg[hi - 1] and beyond not known to be
    while lo < hi:
        mid = (lo + hi + 1) // 2
        try:
            F = sim.create_integrator(reached, [seg[mid - 1]], settings)
            r = F(x0=xr, z0=zr, p=np.concatenate([p, e]))
        except RuntimeError:
            hi = mid - 1
            continue
        reached, xr = float(seg[mid - 1]), np.asarray(r["xf"]).ravel()
        zr = np.asarray(r["zf"]).ravel()
        lo = mid
    return reached, xr, zr
