"""Detecting and locating crossings: state events, invariants and switches.

A crossing is seen as a sign change of a condition between two detection points
(:func:`first_crossing`) and located on the time-scaled bridge integrator from the point
before it (:func:`locate_crossing`): Newton steps with the exact slope
dg/dT = dg/dx f + dg/dt, kept inside the bracket, to 1e-13 s, ending just past the root
so that the equations after the crossing hold at the restart state.

The functions take everything they use as arguments: the model's
:class:`~cedecouple.compiler.conditions.Crossing` records, and the numeric bridge, the
conditions and their rates as callables (the simulator binds them to one run).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..compiler.conditions import Crossing

__all__ = ["Located", "active_crossings", "first_crossing", "locate_crossing"]

#: T -> (x, z): the states after bridging over a duration T [s] from the search start
Bridge = Callable[[float], tuple]
#: (t, x, z) -> values (conditions, or their time derivatives), one per crossing
Conditions = Callable[[float, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True, eq=False)
class Located:
    """The earliest crossing in a bracket: which one, its duration T [s] from the search
    start, the time [s] and the states just past it."""

    crossing: Crossing
    duration: float
    time: float
    x: np.ndarray
    z: np.ndarray


def active_crossings(crossings: list[Crossing], e: np.ndarray) -> list[Crossing]:
    """The crossings still watched with discrete variables ``e``: the events not yet
    fired, the transitions whose guard holds, every invariant and switch."""
    return [c for c in crossings if c.watched(e)]


def first_crossing(active: list[Crossing], g_start: np.ndarray, G: np.ndarray) -> int | None:
    """Index of the first column of ``G`` (conditions at a segment's points, one column
    each) at which one of ``active`` has crossed, from ``g_start`` at the segment's
    start; None if none has."""
    n = G.shape[1]
    G0 = np.column_stack([g_start, G[:, :-1]])  # value before each point
    first = n
    for c in active:
        hit = np.flatnonzero(c.crossed(G0[c.index], G[c.index]))
        if hit.size:
            first = min(first, int(hit[0]))
    return None if first == n else first


def _safeguarded_newton(i, g, state, ga, gb, h, ta, rates: Conditions, tol=1e-13):
    """Root of condition i in (0, h): Newton steps with the exact slope dg/dT, kept in
    the bracket (bisection where a step would leave it). About 3 integrations per
    crossing where Brent needed 7-13."""
    lo, hi = 0.0, h
    T = h * ga / (ga - gb) if ga != gb else 0.5 * h  # secant on the grid points
    T = min(max(T, 0.01 * h), 0.99 * h)
    for _ in range(100):
        gT = g(T)[i]
        if gT == 0.0:
            return T
        if (gT > 0) == (ga > 0):
            lo = T
        else:
            hi = T
        xT, zT = state(T)
        d = rates(ta + T, xT, zT)[i]
        step = gT / d if d != 0.0 and np.isfinite(d) else np.inf
        T_new = T - step
        if not lo < T_new < hi:
            T_new = 0.5 * (lo + hi)
        if abs(T_new - T) <= tol or hi - lo <= tol:
            # converged: hand back a point just past the root (the far side is at
            # larger T), so the restart state is past the crossing
            past = min(h, max(T, T_new) + 2 * tol)
            if past >= hi or (g(past)[i] > 0) != (ga > 0):
                return min(past, hi)
            lo, T = past, past
            continue
        T = T_new
    return hi


def _past_root(c: Crossing, g, g0, T, h, ta):
    """Step T strictly past the crossing (by at most ~1e-11 s), so that the equations
    after it (a contact force, an event's effect) hold at the restart state itself."""
    bump = 1e-15 * max(1.0, abs(ta))
    while not c.strictly_past(g0, g(T)[c.index]) and bump < 1e-11 and T < h:
        T = min(h, T + bump)
        bump *= 4.0
    return T


def locate_crossing(active: list[Crossing], ta: float, h: float, xa, za, bridge: Bridge,
                    conditions: Conditions, rates: Conditions, stats: dict) -> Located:
    """The earliest of the ``active`` crossings in (ta, ta + h] [s], from the state
    ``xa``, ``za`` at ``ta``. ``bridge(T)``: the states after a duration T;
    ``conditions(t, x, z)`` and ``rates(t, x, z)``: every condition and its time
    derivative. Counts each root finding in ``stats["root_findings"]``."""
    memo: dict = {}  # duration T -> (x, z, conditions): one bridge integration per T

    def evaluated(T):
        hit = memo.get(T)
        if hit is None:
            xT, zT = bridge(T)
            xT, zT = np.asarray(xT).ravel(), np.asarray(zT).ravel()
            hit = memo[T] = (xT, zT, conditions(ta + T, xT, zT))
        return hit

    def state(T):
        return evaluated(T)[:2]

    def g(T):
        return evaluated(T)[2]

    g0 = conditions(ta, xa, za)
    memo[0.0] = (np.asarray(xa, dtype=float).ravel(), np.asarray(za, dtype=float).ravel(), g0)
    g1 = g(h)
    best = None
    for c in active:
        i = c.index
        if not c.crossed(g0[i], g1[i]):
            continue
        stats["root_findings"] += 1
        if g1[i] == 0:
            T = h
        else:
            T = _safeguarded_newton(i, g, state, g0[i], g1[i], h, ta, rates)
            T = _past_root(c, g, g0[i], T, h, ta)
        if best is None or T < best[0]:
            best = (T, c)
    if best is None:  # the grid saw a crossing that the bridge does not: take the end point
        best = (h, active[0])
    T, c = best
    xT, zT = state(T)
    return Located(c, T, ta + T, xT, zT)
