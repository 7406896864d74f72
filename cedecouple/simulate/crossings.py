"""Detecting and locating crossings: state events, invariants and switches.

A crossing is seen as a sign change of a condition between two detection points
(:func:`first_crossing`) and located on the time-scaled bridge integrator from the point
before it (:func:`locate_crossing`): Newton steps with the exact slope
dg/dT = dg/dx f + dg/dt (:mod:`cedecouple.simulate.newton`), kept inside the bracket, to
1e-13 s, ending just past the root so that the equations after the crossing hold at the
restart state.

The functions take everything they use as arguments: the model's
:class:`~cedecouple.compiler.conditions.Crossing` records, and the numeric bridge, the
conditions and their rates as callables (the simulator binds them to one run).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from typing import Callable

import numpy as np

from ..compiler.conditions import Crossing
from .indicators import condition_tolerance
from .newton import hermite_start, newton_start, past_root, safeguarded_newton
from .plan import TIME_MATCH

__all__ = ["Located", "located_conditions", "active_crossings", "before_each", "first_crossing", "crossed_between",
           "locate_crossing", "suspicious", "condition_tolerances", "noise_floor", "hidden_crossings", "find_excursion",
           "first_in_bracket", "earlier_crossing_possible", "PROBE_POINTS", "NOISE_FACTOR",
           "EARLIER_ROOT_GAP", "NEAR_SIDE", "PAST_END", "room_past", "hermite_start", "newton_start"]

#: an interval's one-sided integral of a condition up to this many times the condition's
#: tolerance times the interval's length is noise (:func:`noise_floor`): the mean of that
#: side over the interval is then below what the integration tells from zero
NOISE_FACTOR = 1.0
#: points per probe of an interval that hides an excursion (:func:`find_excursion`)
PROBE_POINTS = 16
#: probes nested at most this deep (an excursion narrower than 16^-6 of an interval is
#: taken for a graze)
PROBE_DEPTH = 6

#: a located root is checked for an earlier crossing up to this long [s] before it
#: (:func:`first_in_bracket`)
EARLIER_ROOT_GAP = 1e-9

#: a bridge of the root finding at most this long [s] short of the located root, on the
#: condition's start side, is the knot before the crossing (:mod:`cedecouple.simulate.sides`)
NEAR_SIDE = 1e-9

#: a restart may lie at most this far [s] past a bracket's end that is a root
#: (:func:`room_past`): within :data:`~cedecouple.simulate.plan.TIME_MATCH` of that
#: point, whose sample it then is (a point stepped over would never be computed)
PAST_END = 0.9 * TIME_MATCH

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
    #: False where the bridge does not show the crossing the detection saw, which is then
    #: taken at the bracket's end (see :func:`locate_crossing`)
    confirmed: bool = True
    #: the quadratures from the search start to ``time`` of a bridge that carries them
    #: (the condition indicators first, see :func:`earlier_crossing_possible`), else None
    q: np.ndarray | None = None
    #: (duration [s], x, z) of a bridge on the side the condition came from, within
    #: :data:`NEAR_SIDE` of the root (the knot before the crossing), else None
    near: tuple | None = None
    #: every condition at the search start and at ``time`` (with the search's discrete
    #: variables) as the search evaluated them, else None: not evaluated again
    g_start: np.ndarray | None = None
    g: np.ndarray | None = None


def located_conditions(sim, located: Located, t_a: float, x_a, z_a, p, e) -> tuple[np.ndarray, np.ndarray]:
    """Every condition at the search start (x_a, z_a at t_a [s]) of ``located`` and at its
    point, with parameters p and discrete variables e: the search's own where it kept them."""
    g0 = located.g_start if located.g_start is not None else sim.conditions(t_a, x_a, z_a, p, e)
    g = located.g if located.g is not None else sim.conditions(located.time, located.x, located.z, p, e)
    return g0, g


def room_past(t_hi: float, stop: float) -> float:
    """How far [s] past a bracket's end t_hi [s] the restart of a crossing may lie:
    :data:`PAST_END`, 0 within twice that of the segment's end ``stop`` [s] (a time
    event, or the run's end, is not stepped over)."""
    return PAST_END if stop - t_hi > 2.0 * PAST_END else 0.0


def active_crossings(crossings: list[Crossing], e: np.ndarray) -> list[Crossing]:
    """The crossings still watched with discrete variables ``e``: the events not yet
    fired, the transitions whose guard holds, every invariant and switch."""
    return [c for c in crossings if c.watched(e)]


def before_each(g_start: np.ndarray, G: np.ndarray) -> np.ndarray:
    """The columns before each of ``G``'s (one per point): ``g_start`` (a vector, at the
    start), then G's own but the last."""
    return np.concatenate([np.asarray(g_start).reshape(-1, 1), G[:, :-1]], axis=1)


def first_crossing(active: list[Crossing], G0: np.ndarray, G: np.ndarray) -> int | None:
    """Index of the first column of ``G`` (conditions at a segment's points, one column
    each) at which one of ``active`` has crossed from ``G0`` (the conditions before each
    point, :func:`before_each`); None if none has."""
    first = None
    for c in active:
        hit = c.crossed(G0[c.index], G[c.index])
        if hit.any():
            k = int(hit.argmax())
            first = k if first is None else min(first, k)
    return first


def crossed_between(active: list[Crossing], g0: np.ndarray, g1: np.ndarray) -> tuple[Crossing, ...]:
    """The ``active`` crossings whose condition crossed from ``g0`` to ``g1`` (one value
    per crossing each): what a detection saw at the end of a bracket."""
    return tuple(c for c in active if c.crossed(g0[c.index], g1[c.index]))


def locate_crossing(active: list[Crossing], ta: float, h: float, xa, za, bridge: Bridge,
                    conditions: Conditions, rates: Conditions, stats: dict,
                    seen: tuple[Crossing, ...] = (), watch=None, end=None, beyond: float = 0.0) -> Located:
    """The earliest of the ``active`` crossings in (ta, ta + h] [s], from the state
    ``xa``, ``za`` at ``ta``. ``bridge(T)``: the states after a duration T;
    ``conditions(t, x, z)`` and ``rates(t, x, z)``: every condition and its time
    derivative. Counts each root finding in ``stats["root_findings"]``. ``seen``: the
    crossings the detection saw at ta + h; where the bridge sees none of the crossings
    there (the condition within the integration error of zero at the bracket's end),
    the first of them is taken at ta + h (never another one: the sensor of a model
    once fired for a friction mode's rounding-level crossing). ``watch``: quadratures
    that ``bridge(T, watch)`` integrates too (outside the error test: the states are
    bitwise those without), on Newton's last iterates only (a quadrature costs one call
    per step; :class:`Located`'s ``q``, None where the point located has none).

    ``end``: the states (x, z) at ta + h of the detection's own integration, or None.
    With them, the crossings searched for are those these states show, Newton starts
    from their conditions and rates (:func:`hermite_start`) and the bridge over the
    whole bracket (the longest of a root finding, far past the root in a stiff contact)
    is integrated only where the iteration needs the bridge's own sign at the end;
    without them it is integrated first. :class:`Located`'s ``near``: the iterate on
    the start side closest to the root, within :data:`NEAR_SIDE` of it, or None.

    ``beyond`` [s]: how far past ta + h the restart state may lie (0 where ta + h is a
    time event or the run's end, :func:`room_past`). A root on the bracket's end (on a
    detection point) leaves the bridge there on the surface or, by rounding, still on
    the start side while the detection's states are across: the restart is stepped
    past it (:func:`_past_end`); it was left short of the root, and the crossing was
    located a second time ~2e-13 s later."""
    bracket = _Bracket(ta, h, xa, za, bridge, conditions, rates, watch, end, beyond)
    best = None  # (T, crossing) of the earliest root so far
    for c in active:
        if not c.crossed(bracket.g0[c.index], bracket.g1[c.index]):
            continue
        stats["root_findings"] += 1
        T = _root(c, bracket)
        if T is not None and (best is None or T < best[0]):
            best = (T, c)
    return _located(bracket, best, seen or active)


class _Bracket:
    """The bracket (ta, ta + h] [s] of a root finding on the bridge from (xa, za) at ta
    (see :func:`locate_crossing` for the arguments): the bridge, integrated once per
    duration T [s] (``memo``: T -> x, z, conditions, quadratures), the conditions g0
    and g1 at both ends (at the end, of the detection's states ``end`` where given) and
    the rates there (computed where first asked for)."""

    def __init__(self, ta, h, xa, za, bridge, conditions, rates, watch, end, beyond=0.0):
        self.ta, self.h, self.watch, self.beyond = ta, h, watch, beyond
        self.bridge, self.conditions, self.rates = bridge, conditions, rates
        self.detected_end = end is not None  # g1 from the detection's states: the bridge at h only where needed
        self.memo: dict = {}
        self.g0 = conditions(ta, xa, za)
        x0, z0 = np.asarray(xa, dtype=float).ravel(), np.asarray(za, dtype=float).ravel()
        self.memo[0.0] = (x0, z0, self.g0, None)
        if end is None:
            (self.xh, self.zh), self.g1 = self.state(h), self.g(h)
        else:
            self.xh, self.zh = (np.asarray(v, dtype=float).ravel() for v in end)
            self.g1 = conditions(ta + h, self.xh, self.zh)
        self._end_rates = None

    def evaluated(self, T, quadratures=False):
        """(x, z, conditions, quadratures or None) after the bridge over T [s], the
        quadratures (``watch``) integrated too where asked for and not yet bridged."""
        hit = self.memo.get(T)
        if hit is None:
            out = self.bridge(T, self.watch) if quadratures and self.watch is not None else self.bridge(T)
            xT, zT = np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel()
            qT = np.asarray(out[2], dtype=float).ravel() if len(out) > 2 else None
            hit = self.memo[T] = (xT, zT, self.conditions(self.ta + T, xT, zT), qT)
        return hit

    def state(self, T):
        """(x, z) after the bridge over T [s]."""
        return self.evaluated(T)[:2]

    def g(self, T):
        """Every condition after the bridge over T [s]."""
        return self.evaluated(T)[2]

    def g_near(self, T):
        """Every condition after the bridge over T [s], an iterate near the root: the
        quadratures too."""
        return self.evaluated(T, True)[2]

    def end_rates(self):
        """Every condition's rate [unit of g per s] at the bracket's start and end."""
        if self._end_rates is None:
            x0, z0 = self.memo[0.0][:2]
            self._end_rates = self.rates(self.ta, x0, z0), self.rates(self.ta + self.h, self.xh, self.zh)
        return self._end_rates


def _root(c: Crossing, bracket: _Bracket) -> float | None:
    """Duration T [s] just past crossing c's root in the bracket (Newton's, from the
    start :func:`newton_start`), or None where the bridge does not cross at the end (as
    for g1 on its side: the detection's end states saw it within the integration error)
    nor within ``bracket.beyond`` past it (:func:`_past_end`)."""
    i, h, g0, g1 = c.index, bracket.h, bracket.g0, bracket.g1
    if g1[i] == 0 and not bracket.detected_end:
        return _past_end(c, bracket, h, h)
    r0, r1 = bracket.end_rates()
    confirm = partial(_crossed_at, c, g0[i], lambda: bracket.g(h)) if bracket.detected_end else None
    start = newton_start(g0[i], g1[i], r0[i], r1[i], h)
    T = safeguarded_newton(i, bracket.g, bracket.state, g0[i], g1[i], h, bracket.ta, bracket.rates,
                           g_near=bracket.g_near, confirm=confirm, start=start, ra=r0[i])
    if T is None:  # the bridge is not across at h: its root may lie just past it
        return _past_end(c, bracket, h, None)
    T = past_root(c, bracket.g_near, g0[i], T, h, bracket.ta)  # the indicators where it steps on
    return _past_end(c, bracket, T, T)


def _past_end(c: Crossing, bracket: _Bracket, T: float, otherwise):
    """T [s], or where T is the bracket's end h and the bridge is not strictly past
    crossing c's root there (a root on the end: on the surface, or by rounding on the
    start side while the detection's states are across), the first point up to
    ``bracket.beyond`` past h that is (:func:`past_root`); ``otherwise`` where there is
    none."""
    i, h = c.index, bracket.h
    g0 = bracket.g0[i]
    if T < h or c.strictly_past(g0, bracket.g(h)[i]):
        return T
    if bracket.beyond <= 0.0:
        return otherwise
    T_past = past_root(c, bracket.g_near, g0, h, h + bracket.beyond, bracket.ta)
    return T_past if c.strictly_past(g0, bracket.g(T_past)[i]) else otherwise


def _located(bracket: _Bracket, best: tuple | None, fallback) -> Located:
    """The :class:`Located` of ``best`` ((T, crossing) of the earliest root), or where
    there is none (the grid saw a crossing that the bridge does not) the first of
    ``fallback`` at the bracket's end, unconfirmed."""
    confirmed = best is not None
    T, c = best if confirmed else (bracket.h, fallback[0])
    xT, zT, gT, qT = bracket.evaluated(T)
    near = _near_side(bracket.memo, c, bracket.g0[c.index], T, bracket.ta) if confirmed else None
    return Located(c, T, bracket.ta + T, xT, zT, confirmed, qT, near, bracket.g0, gT)


def _crossed_at(c: Crossing, g_start: float, values) -> float | None:
    """Crossing c's condition in ``values()`` where it crossed from ``g_start``, else None."""
    v = values()[c.index]
    return v if c.crossed(g_start, v) else None


def _near_side(memo: dict, c: Crossing, g_start: float, T: float, ta: float):
    """(duration, x, z) of the bridged duration in ``memo`` closest below T [s] on crossing
    c's start side, at least 2e-13 s (relative to the time ta + T: twice the times that
    are one, :data:`~cedecouple.simulate.plan.TIME_MATCH`) and at most :data:`NEAR_SIDE`
    short of T; None where there is none."""
    gap = 2e-13 * max(1.0, abs(ta + T))
    fit = [t for t, v in memo.items()
           if 0.0 < t and gap <= T - t <= NEAR_SIDE and not c.crossed(g_start, v[2][c.index])]
    if not fit:
        return None
    t = max(fit)
    return t, memo[t][0], memo[t][1]


def suspicious(active: list[Crossing], G0: np.ndarray, G: np.ndarray, up: np.ndarray,
               down: np.ndarray, floor=0.0) -> np.ndarray:
    """Which intervals (columns: from G0 to G) hide a crossing of an ``active``
    condition: both ends on one side of the crossing, and an integral of the condition's
    other side over the interval above ``floor`` (``up``: of max(0, g), ``down``: of
    max(0, -g); see :mod:`cedecouple.simulate.watch`; ``floor``: a number or one per
    condition and interval, :func:`noise_floor`). The sides are those of
    :meth:`Crossing.crossed`: an upward crossing goes from < 0 to >= 0, so two ends
    >= 0 with a negative stretch between them hide one (g dipped and came back), as do
    two ends < 0 with a positive stretch; downward likewise from > 0 to <= 0 (a
    condition that starts on zero, rises and ends <= 0 has crossed downward)."""
    hit = np.zeros(G.shape[1], dtype=bool)
    scalar = np.isscalar(floor)
    for c in active:
        i = c.index
        f = floor if scalar else floor[i]
        # both ends below zero: the larger one below zero, and so on
        lo, hi, over, under = np.minimum(G0[i], G[i]), np.maximum(G0[i], G[i]), up[i] > f, down[i] > f
        if c.direction >= 0:
            hit |= ((hi < 0) & over) | ((lo >= 0) & under)
        if c.direction <= 0:
            hit |= ((lo > 0) & under) | ((hi <= 0) & over)
    return hit


def _suspicious_interval(active: list[Crossing], g0: list, g1: list, up: list, down: list, floor: list) -> bool:
    """:func:`suspicious` of one interval, in scalar arithmetic (one value per condition
    each: the conditions at its ends, its one-sided integrals, their floors)."""
    for c in active:
        i = c.index
        a, b, over, under = g0[i], g1[i], up[i] > floor[i], down[i] > floor[i]
        if c.direction >= 0 and ((a < 0 and b < 0 and over) or (a >= 0 and b >= 0 and under)):
            return True
        if c.direction <= 0 and ((a > 0 and b > 0 and under) or (a <= 0 and b <= 0 and over)):
            return True
    return False


def condition_tolerances(sim, p, e, settings) -> Conditions:
    """(t, x, z) -> every condition's tolerance there, with parameters p, event times e
    and the run's ``settings`` (:func:`~cedecouple.simulate.indicators.condition_tolerance`)."""
    return lambda t, x, z: condition_tolerance(sim, t, x, z, p, e, settings.rtol, settings.atol)


def noise_floor(tolerance: Conditions, t0, x0, z0, t1, x1, z1) -> np.ndarray:
    """The integral of one side of every condition [unit of g times s] that an interval
    from (t0, x0, z0) to (t1, x1, z1) shows as noise: :data:`NOISE_FACTOR` times the
    condition's tolerance (``tolerance(t, x, z)``, the larger of the two ends'; the
    states' tolerances carried into g, :func:`~cedecouple.simulate.indicators.condition_tolerance`)
    times the interval's length. A condition within that of zero is within the
    integration error of zero; see :func:`hidden_crossings`."""
    eps = np.maximum(tolerance(t0, x0, z0), tolerance(t1, x1, z1))
    return NOISE_FACTOR * eps * (t1 - t0)


def hidden_crossings(active: list[Crossing], G0, G, up, down, floor_at: Callable[[int], np.ndarray],
                     stats: dict | None = None, first: int = 0, last: int | None = None) -> list[int]:
    """The intervals (columns: conditions from G0 to G, one-sided integrals ``up``,
    ``down``; from column ``first`` to column ``last``) that hide a crossing
    (:func:`suspicious`) with an integral above the :func:`noise_floor` of interval k,
    ``floor_at(k)`` (evaluated at the candidates only): their indices. Counts the
    intervals taken for noise in ``stats["excursions_ignored"]``.

    Between two points whose conditions lie on one side, the integral of the other side
    should be zero; the integrator leaves noise on it where a condition sat past zero
    earlier in the same integration (the quadrature's multistep history rings on for a
    few steps: ~1e-13 m s over 1 ms after a forward-stop contact on the hydraulic model,
    ~1e-11 with :mod:`~cedecouple.simulate.indicators` states, while the condition is
    -7e-5 m at both ends). What is missed: an excursion whose integral is below the
    floor, e.g. past zero by d during w with (2/3) d w (a parabolic graze) below the
    condition's tolerance times the interval: with a tolerance of 1e-9 m on a 2 ms
    interval, 2e-12 m s, a graze of 1e-7 m for 30 us."""
    candidates = suspicious(active, G0, G, up, down)
    candidates[:first] = False
    if last is not None:
        candidates[last + 1:] = False
    kept = []
    for k in map(int, np.flatnonzero(candidates)):
        if _suspicious_interval(active, G0[:, k].tolist(), G[:, k].tolist(), up[:, k].tolist(),
                                down[:, k].tolist(), floor_at(k).tolist()):
            kept.append(k)
        elif stats is not None:
            stats["excursions_ignored"] = stats.get("excursions_ignored", 0) + 1
    return kept


def find_excursion(sim, active, t_a: float, T: float, x_a, z_a, pe, settings, watch, stats,
                   depth: int = 0, counter: str = "excursion_probes"):
    """The first sign change of an ``active`` condition in (t_a, t_a + T], looked for on
    :data:`PROBE_POINTS` points of one bridge integration from (x_a, z_a), then inside
    the first probe interval that still hides an excursion, up to :data:`PROBE_DEPTH`
    deep (an interval before the points' first crossing too): (t_lo, x_lo, z_lo, q_lo,
    t_hi, seen) with the quadratures q_lo from t_a and the crossings seen at t_hi, or None.
    Each probe integration counts one in ``stats[counter]``."""
    m = sim.model
    n = PROBE_POINTS
    stats[counter] = stats.get(counter, 0) + 1
    xs, zs, qs = (np.asarray(v, dtype=float) for v in
                  sim.bridge(x_a, z_a, pe, t_a, T, settings, stats, watch, n_points=n))
    xs, zs, qs = xs.reshape(m.n_states, n), zs.reshape(-1, n), qs.reshape(-1, n)
    ts = t_a + T * np.arange(1, n + 1) / n
    n_p = len(m.parameter_names)
    p, e = pe[:n_p], pe[n_p:]
    G = sim.call_numeric(sim.mapped(m.f_cond, n), ts[None, :], xs, zs, np.repeat(p[:, None], n, 1),
                         np.repeat(e[:, None], n, 1))
    g_a = sim.conditions(t_a, x_a, z_a, p, e)
    G0 = before_each(g_a, G)
    j = first_crossing(active, G0, G)
    # an excursion hidden in an interval before the points' own first crossing comes first
    if (j is None or j > 0) and depth < PROBE_DEPTH and T / n >= 1e-12:
        q_prev = before_each(np.zeros(qs.shape[0]), qs)
        rows = watch.indicator_rows(len(m.crossings))
        dq = qs - q_prev
        X0, Z0 = before_each(x_a, xs), before_each(z_a, zs)
        t0s = np.concatenate([[t_a], ts[:-1]])
        tolerance = condition_tolerances(sim, p, e, settings)
        floor_at = lambda k: noise_floor(tolerance, t0s[k], X0[:, k], Z0[:, k], ts[k], xs[:, k], zs[:, k])
        for k in hidden_crossings(active, G0, G, dq[rows[0]], dq[rows[1]], floor_at, stats,
                                  last=None if j is None else j - 1):
            xk, zk, tk = X0[:, k], Z0[:, k], t0s[k]
            found = find_excursion(sim, active, float(tk), T / n, xk, zk, pe, settings, watch, stats, depth + 1,
                                   counter)
            if found is not None:
                t_lo, x_lo, z_lo, q_lo, t_hi, seen = found
                return t_lo, x_lo, z_lo, q_prev[:, k] + q_lo, t_hi, seen
    if j is not None:
        seen = crossed_between(active, g_a if j == 0 else G[:, j - 1], G[:, j])
        if j == 0:
            return (t_a, np.asarray(x_a, dtype=float), np.asarray(z_a, dtype=float),
                    np.zeros(qs.shape[0]), ts[0], seen)
        return ts[j - 1], xs[:, j - 1], zs[:, j - 1], qs[:, j - 1], ts[j], seen
    return None


def first_in_bracket(sim, active, located: Located, t_a: float, t_hi: float, x_a, z_a, pe, settings, watch,
                     stats, locate) -> Located:
    """The first crossing in (t_a, t_hi] [s]: ``located`` (by Newton from (x_a, z_a) at
    t_a), or one that :func:`find_excursion` finds before it on the bridge, relocated by
    ``locate(t_end, seen)`` in (t_a, t_end]. Newton lands on any root of a bracket with
    several sign changes (a contact that begins, ends and begins again inside one output
    interval: the first touch, with the peak force just after it, was skipped), so the
    span before the root, up to :data:`EARLIER_ROOT_GAP`, is probed too (one bridge of
    :data:`PROBE_POINTS` points per crossing, counted in ``stats["first_checks"]``); where
    the bridge did not confirm the detection, the whole bracket is (an excursion probe).
    Where Newton's last bridge carried the condition indicators (``located.q``) and they
    show no condition on its other side before the root (:func:`earlier_crossing_possible`),
    the probe is left out (on the paper runs: every one, ~2.5 % of a hydraulic run)."""
    end = located.time - EARLIER_ROOT_GAP if located.confirmed else t_hi
    if end - t_a <= EARLIER_ROOT_GAP:
        return located
    if located.confirmed and located.q is not None and not earlier_crossing_possible(
            sim, active, located, t_a, x_a, z_a, pe, settings, watch):
        return located
    found = find_excursion(sim, active, t_a, end - t_a, x_a, z_a, pe, settings, watch, stats,
                           counter="first_checks" if located.confirmed else "excursion_probes")
    if found is None or found[4] >= min(end, t_hi - 1e-13):
        return located
    return locate(found[4], found[5])


def earlier_crossing_possible(sim, active, located: Located, t_a: float, x_a, z_a, pe, settings,
                              watch) -> bool:
    """Whether a crossing may come before ``located`` (from (x_a, z_a) at t_a [s]), told
    from the condition indicators of Newton's last bridge (``located.q``, integrals from
    t_a to the root, no integration of its own): an ``active`` condition other than the
    located one already crossed at the root, one that starts on zero, or one whose
    integral of the side opposite to its start is above the :func:`noise_floor` of the
    span (it was on its other side before the root: for the located one, a touch before
    the one Newton found)."""
    m = sim.model
    n_p = len(m.parameter_names)
    p, e = pe[:n_p], pe[n_p:]
    up_rows, down_rows = watch.indicator_rows(len(m.crossings))
    up, down = located.q[up_rows], located.q[down_rows]
    g0, gr = located_conditions(sim, located, t_a, x_a, z_a, p, e)
    floor = None
    for c in active:
        i = c.index
        if g0[i] == 0 or (c is not located.crossing and c.crossed(g0[i], gr[i])):
            return True
        other = up[i] if g0[i] < 0 else down[i]
        if other > 0:
            if floor is None:
                floor = noise_floor(condition_tolerances(sim, p, e, settings), t_a, x_a, z_a,
                                    located.time, located.x, located.z)
            if other > floor[i]:
                return True
    return False
