"""The two sides of a located crossing: the knot just before the root and the
quadratures up to its far side.

A crossing step is integrated (the bridge from its search start) to just past the root,
the restart state; the knot on the side it came from is the same bridge stopped short
of the root, where the condition is still on its start side, within ~1e-9 s of the
root: one of the root finding's own bridges where there is one
(:attr:`~cedecouple.simulate.crossings.Located.near`), else found by :func:`before_duration`. The replay (:mod:`cedecouple.analysis.sensitivity`) and the
tangents integrate it again over the same shortfall.
"""

from __future__ import annotations

import numpy as np

from .crossings import Bridge, Conditions
from .plan import CrossingStep

__all__ = ["before_duration", "record_sides"]


def before_duration(step, T: float, bridge: Bridge, conditions: Conditions, t_a: float,
                    g_start=None) -> float:
    """A duration just short of the located root of ``step`` (a CrossingStep) from its
    search start, where its condition is still on the side it came from (within ~1e-9 s
    of the root); ``g_start``: every condition at that start, where known."""
    c = step.crossing
    if g_start is None:
        g_start = conditions(t_a, np.asarray(step.x0), np.asarray(step.z0))
    g0 = g_start[c.index]
    delta = 4e-13 * max(1.0, abs(t_a + T))
    while delta < min(T, 1e-9):
        xb, zb = bridge(T - delta)
        gb = conditions(t_a + T - delta, np.asarray(xb).ravel(), np.asarray(zb).ravel())[c.index]
        if not c.crossed(g0, gb):
            return T - delta
        delta *= 4.0
    return max(0.0, T - min(T, 1e-9))


def record_sides(run, step: CrossingStep, s: int, near: tuple | None = None, g_start=None) -> tuple:
    """The knot of :class:`~cedecouple.simulate.run.Run` ``run`` just before the crossing
    that is plan step ``s`` (the same bridge, stopped short of the root), recorded in
    ``run.knots`` and ``run.before``, and the quadratures up to its far side (``run.q``).
    ``near``: (duration, x, z) of a bridge that the root finding integrated on the start
    side within ~1e-9 s of the root (:attr:`~cedecouple.simulate.crossings.Located.near`),
    taken for that knot instead of one more bridge; None: searched by :func:`before_duration`
    (``g_start``: the conditions at the step's start, where known).
    Returns that knot's (t [s], x, z)."""
    sim, settings = run.sim, run.settings
    pe = run.pe()
    t_a, T = float(step.start.t), float(step.duration)
    tried: dict = {}  # duration -> the bridge's states (the last one tried is kept)

    def bridge(tb):
        tried[tb] = sim.bridge(step.x0, step.z0, pe, t_a, tb, settings)
        return tried[tb]
    if near is not None:
        T_before, tried[near[0]] = near[0], near[1:]
    else:
        T_before = before_duration(step, T, bridge, lambda t, x, z: sim.conditions(t, x, z, run.p, run.e), t_a,
                                   g_start)
    # the indicators' integrals at the knots are not read (only their increments over
    # a segment's points): without variations or integrands, no quadrature is needed
    watch = run.watch if (run.watch.located or run.watch.integrands) else None
    q_start = run.q
    if watch is None and T_before in tried:  # the same integration, already made
        out = tried[T_before]
    else:
        out = sim.bridge(step.x0, step.z0, pe, t_a, T_before, settings, run.stats, watch)
    run.before[s] = T_before
    # the knot's time as the replay computes it (the crossing's time less the shortfall)
    t_before = (t_a + T) - (T - T_before)
    run.knots.add(t_before, out[0], out[1], run.e,
                  q_start + (np.asarray(out[2]).ravel() if watch else 0.0), ("before", s), True, True)
    if watch is not None:
        qa = sim.bridge(step.x0, step.z0, pe, t_a, T, settings, run.stats, watch)[2]
        run.q = q_start + np.asarray(qa).ravel()
    return t_before, out[0], out[1]
