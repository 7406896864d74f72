"""Crossings fired at one instant: by a time event's jump, or with another crossing.

A condition that changes sign across the jump of a time event (a Step into a sensor, a
stepped force on a stuck body) is crossed at the time event itself: the root finding
converges on the jump, and its time is the time event's, t* = t_e(p, e), not a smooth
root of the condition. The run marks such a
:class:`~cedecouple.simulate.plan.CrossingStep` with the time event's index
(``time_event``); both sensitivity methods then take dt*/dp = dt_e/dp for it
(:mod:`cedecouple.analysis.tangents`, :mod:`cedecouple.analysis.sensitivity`).

A crossing located at a time event whose condition does not jump across zero there
(a continuous condition that reaches zero at the instant its rate changes, a kink; or a
threshold at an edge of the jump) is left unmarked: its time has two different one-sided
derivatives, and the sensitivities refuse it (:func:`time_event_near` finds it).

Several crossings can cross at one instant (or within the ~1e-13 s the run restarts past
a root): two bodies on two walls, a sensor on a stop's gap, a condition that jumps with
the force a contact switches on, a reset driven by a sensor's output. The run restarts
past the first, where the others are already across: :func:`also_fired` fires each of
them there too, one step of duration 0 at a time in the model's order, marked
``cofired`` "jump" (its condition jumped across zero at the instant) or "root" (a
smooth root at the same instant); :func:`smooth_first` puts a smooth root before the
conditions that jumped with it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .crossings import NEAR_SIDE, Located, located_conditions
from .indicators import condition_tolerance

__all__ = ["COINCIDENCE", "JUMP_MARGIN", "time_event_near", "coinciding", "jumps_across",
           "also_fired", "step_marks", "smooth_first"]

#: a crossing located within this of a time event (relative, times max(1, |t|)) is at it
COINCIDENCE = 1e-10
#: a jump must clear a continuous condition's possible change across the bracket this
#: many times over, on both sides of zero (:func:`jumps_across`)
JUMP_MARGIN = 10.0


def time_event_near(te, t: float) -> int | None:
    """The index of the time event among ``te`` [s] nearest ``t`` [s], if it lies within
    :data:`COINCIDENCE` of it; else None."""
    te = np.asarray(te, dtype=float).ravel()
    if te.size == 0:
        return None
    k = int(np.abs(te - t).argmin())
    return k if abs(te[k] - t) <= COINCIDENCE * max(1.0, abs(t)) else None


def coinciding(te, k: int) -> np.ndarray:
    """The indices of the time events among ``te`` [s] within :data:`COINCIDENCE` of
    time event ``k`` (``k`` among them)."""
    te = np.asarray(te, dtype=float).ravel()
    return np.flatnonzero(np.abs(te - te[k]) <= COINCIDENCE * max(1.0, abs(te[k])))


def jumps_across(g: tuple, rates: tuple, tol: float, width: float) -> bool:
    """Whether a condition with the values ``g`` = (before, after) [unit of g] on the two
    sides of a bracket ``width`` [s] wide jumped across zero in it: both values are
    farther from zero than a continuous condition could move there (its ``rates``
    [unit of g / s] at the two sides times the width, plus its tolerance ``tol``), by
    :data:`JUMP_MARGIN`. A smooth root's values are within that of zero."""
    smooth = JUMP_MARGIN * ((abs(rates[0]) + abs(rates[1])) * width + tol)
    return bool(np.sign(g[0]) != np.sign(g[1]) and min(abs(g[0]), abs(g[1])) > smooth)


def _sides(before: tuple, e_before, t: float, x, z, e) -> tuple:
    """((t, x, z, e) of the knot ``before`` = (t, x, z) with ``e_before``, (t, x, z, e))."""
    vec = lambda v: np.asarray(v, dtype=float).ravel()  # noqa: E731
    return ((float(before[0]), vec(before[1]), vec(before[2]), vec(e_before)),
            (float(t), vec(x), vec(z), vec(e)))


def _jumped(run, i: int, sides: tuple) -> bool:
    """Whether condition i jumped across zero between the two ``sides`` (t, x, z, e) of
    :class:`~cedecouple.simulate.run.Run` ``run`` (:func:`jumps_across`)."""
    sim, p = run.sim, run.p
    g = tuple(float(sim.conditions(t, x, z, p, e)[i]) for t, x, z, e in sides)
    rates = tuple(float(sim.condition_rates(t, x, z, p, e)[i]) for t, x, z, e in sides)
    tol = max(float(condition_tolerance(sim, t, x, z, p, e, run.settings.rtol, run.settings.atol)[i])
              for t, x, z, e in sides)
    return jumps_across(g, rates, tol, sides[1][0] - sides[0][0])


def _time_event_at(run, step, located) -> int | None:
    """The index of the time event (of the discrete variables the crossing ``step`` of
    :class:`~cedecouple.simulate.run.Run` ``run`` was searched with) at which
    ``located`` lies, or None."""
    m = run.model
    if m.f_time_events.numel_out(0) == 0:
        return None
    return time_event_near(run.time_events(step.e0), located.time)


def step_marks(run, step, located, before: tuple, e_before, cofired: bool) -> dict:
    """The marks of the crossing ``step`` of :class:`~cedecouple.simulate.run.Run`
    ``run`` (``located`` its :class:`~cedecouple.simulate.crossings.Located`) that differ
    from a smooth root's, judged by whether its condition jumped across zero between the
    knot ``before`` = (t, x, z) (with the discrete variables ``e_before``) and the state
    just past it: ``time_event``, the index of the time event it lies at, where it
    jumped there; and for a step fired with the one before it (``cofired``) "jump" or
    "root" (a smooth root at the same instant)."""
    k = _time_event_at(run, step, located)
    if k is None and not cofired:
        return {}
    sides = _sides(before, e_before, located.time, located.x, located.z, step.e0)
    jumped = _jumped(run, step.crossing.index, sides)
    marks = {"time_event": k} if k is not None and jumped else {}
    if cofired:
        marks["cofired"] = "jump" if jumped else "root"
    return marks


def also_fired(run, before: tuple, e_before, done: set):
    """The next crossing (in the model's order) crossed at the instant of the crossing
    just applied, or None: watched before it (with ``e_before``) and still now, not
    among ``done`` (the indices applied at this instant), its condition crossed from the
    knot ``before`` = (t, x, z) before the first crossing of the instant to the run's
    state now (``run.g_now()``). Without this it would be lost: the run restarts past the
    instant, where its condition is already on its far side. Two condition evaluations
    [~us], one where the run knows its conditions now."""
    sim, p = run.sim, run.p
    g0 = sim.conditions(float(before[0]), np.asarray(before[1], dtype=float).ravel(),
                        np.asarray(before[2], dtype=float).ravel(), p, e_before)
    g1 = run.g_now()
    return next((c for c in run.model.crossings if c.index not in done and c.watched(e_before)
                 and c.watched(run.e) and c.crossed(g0[c.index], g1[c.index])), None)


def smooth_first(run, located: Located, xa, za) -> Located:
    """``located`` (the earliest root found from (xa, za) at ``run.now``), or where its
    condition jumped across zero at the root (a sensor on the force a contact switches
    on) and another condition crossed with it has a smooth root there, that one at the
    same place: the instant is the smooth root's, and the jumped one fires with it
    (:func:`also_fired`). No condition evaluation where the search kept its own
    (:func:`~cedecouple.simulate.crossings.located_conditions`) and nothing else crossed."""
    sim, p, e, i = run.sim, run.p, run.e, located.crossing.index
    g_a, g_r = located_conditions(sim, located, run.now.t, xa, za, p, e)
    others = [c for c in run.active() if c.index != i and c.crossed(g_a[c.index], g_r[c.index])]
    if not others:
        return located
    rates = sim.condition_rates(located.time, located.x, located.z, p, e)
    tol = condition_tolerance(sim, located.time, located.x, located.z, p, e, run.settings.rtol,
                              run.settings.atol)
    far = lambda k: abs(g_r[k]) > JUMP_MARGIN * (abs(rates[k]) * NEAR_SIDE + tol[k])  # noqa: E731
    smooth = next((c for c in others if not far(c.index)), None)
    if smooth is None or not far(i):
        return located
    return replace(located, crossing=smooth, near=None)
