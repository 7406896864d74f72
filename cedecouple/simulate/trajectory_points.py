"""Points of a run's continuous trajectory between its knots, and what a metric reads there.

A point is given as (knot, tau): a duration tau [s] past a knot of ``result.knots``, as
the differentiable replay reaches it (``Graph.value_at``, ``Graph.integral_to``). The
state there is one bridge of the run's integrator from the knot, kept on the knots so
that every search, metric and tangent of the run shares it (:func:`kept_on_knots`); a
variable's value and rate there come from one CasADi function per variable, shared by
every thread (:func:`value_and_rate`); its integral from the knot's quadrature and a
bridge over tau. A run that did not integrate along the variations or integrals asked
for is run again with them (:func:`watched`). The located extrema
(:mod:`cedecouple.simulate.extrema`) and the excursions above a level
(:mod:`cedecouple.simulate.excursions`) search on these points.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .watch import Watch, function_label, rate_expression, variable_expression

__all__ = ["value_and_rate", "kept_on_knots", "point_state", "point_value", "point_integral", "watched"]


def value_and_rate(sim, name: str) -> ca.Function:
    """(t, x, z, p, e) -> [y; dy/dt], shared by every thread."""
    def build():
        m = sim.model
        y = variable_expression(m, name)
        return ca.Function(function_label("rate", name), [m.t, m.X, m.Z, m.P, m.E],
                           [ca.vertcat(y, rate_expression(m, y))])
    return sim.shared_function(("value_and_rate", name), build)


def point_state(result, knot: int, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """The run's (x, z) at tau [s] past the knot ``knot`` (an index of ``result.knots``):
    one bridge of the run's integrator from the knot, kept with the knots (the searches
    of one run share it), the state at which the search evaluates y and dy/dt."""
    kn = result.knots
    x, z = kn.X[knot], kn.Z[knot]
    if not tau > 0:
        return x, z
    pe = np.concatenate([result.plan.p, kn.E[knot]])

    def integrate():
        out = result.simulator.bridge(x, z, pe, float(kn.t[knot]), float(tau), result.plan.settings)
        return tuple(np.asarray(u).ravel() for u in out[:2])
    return kept_on_knots(kn, ("at", int(knot), float(tau)), integrate)


def kept_on_knots(knots, key, integrate):
    """``integrate()``, made once per key for a run (kept on its ``knots``): the bridges
    that every search, metric and tangent of the run share."""
    cache = knots.__dict__.setdefault("search_bridges", {})
    if key not in cache:
        cache[key] = integrate()
    return cache[key]


def point_value(result, name: str, time: float) -> tuple[float, int, float]:
    """(value of ``name`` at ``time`` [s], knot, tau): at the knot at or before the time
    (at a crossing: the one past it), or tau [s] past it at the run's state there
    (:func:`point_state`), as a located extremum is reached."""
    kn = result.knots
    k = kn.index_after(time)
    tau = float(time) - float(kn.t[k])
    tau = tau if tau > 1e-13 else 0.0
    x, z = point_state(result, k, tau)
    y = value_and_rate(result.simulator, name)(float(kn.t[k]) + tau, x, z, result.plan.p, kn.E[k])
    return float(np.asarray(y).ravel()[0]), k, tau


def watched(result, located=(), integrands=()):
    """``result`` if its run integrated what is asked along, else the same run again
    with it (:meth:`Simulator.rerun`, same steps and knots; kept on the result)."""
    w = result.watch
    if set(located) <= set(w.located) and set(integrands) <= set(w.integrands):
        return result
    again = result.simulator.rerun(result, Watch(False, tuple(located), tuple(integrands)))
    result.watch, result.knots = again.watch, again.knots
    return result


def point_integral(result, name: str, time: float) -> tuple[float, int, float]:
    """(integral of ``name`` from the start to ``time`` [s], knot, tau): from the knot at
    or before the time (at a crossing: the one past it) and a bridge over tau [s]."""
    result = watched(result, integrands=(name,))
    kn, watch = result.knots, result.watch
    row = watch.integral_row(name, len(result.simulator.model.crossings))
    k = kn.index_after(time)
    tau = max(0.0, float(time) - float(kn.t[k]))
    q = float(kn.Q[k, row])
    if tau > 1e-13:
        pe = np.concatenate([result.plan.p, kn.E[k]])
        qb = result.simulator.bridge(kn.X[k], kn.Z[k], pe, float(kn.t[k]), tau, result.plan.settings,
                                     None, watch)[2]
        q += float(np.asarray(qb).ravel()[row])
    else:
        tau = 0.0
    return q, k, tau
