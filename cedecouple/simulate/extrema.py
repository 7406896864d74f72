"""The extremum of a variable over the continuous trajectory of a run, located.

This module holds the search (:class:`ExtremumSearch`, :func:`located_extremum`) and the
test for a kink at a located extremum (:func:`kink_rates`). The candidates are the run's
knots (output samples, both sides of every event and switch, the ends of segments)
inside the window, the window's edges, and the interior points where dy/dt changes sign.
An interior extremum is looked for only where it can beat the best candidate so far:
over a smooth interval from knot a to knot b, y stays below (y_a + y_b + V) / 2, with V
the total variation of y over the interval (the integral of |dy/dt|, a quadrature of the
run, :mod:`cedecouple.simulate.watch`). Such an interval is probed on
:data:`PROBE_POINTS` points of one bridge integration (nested where needed), and the
sign change of dy/dt is located by Brent's method on the bridge from knot a, to 1e-13 s.
Each located point is given as (knot, tau): a duration tau [s] from a knot, so the
differentiable replay reaches the same point (``Graph.value_at``); its parameter
derivative there is the envelope theorem's (dy/dt = 0 at an interior extremum). The
states and values at such points (and ``point_integral``, importable from here too) are
in :mod:`cedecouple.simulate.trajectory_points`; the excursions above a level, searched
the same way, in :mod:`cedecouple.simulate.excursions`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .plan import time_event_ends
from .trajectory_points import kept_on_knots, point_integral, point_state, value_and_rate, watched
from .watch import Watch

__all__ = ["Extremum", "located_extremum", "point_integral", "PROBE_POINTS", "PROBE_DEPTH",
           "ExtremumSearch", "variation_bound", "kink_rates"]

PROBE_POINTS = 16
PROBE_DEPTH = 5
#: a "root" of dy/dt this close [s, relative to the time where above 1 s] to its
#: interval's end is the rate's jump at that knot (the right-hand side of a time event
#: evaluated just before it: a brake whose Step is on at t = start_time), not an interior
#: extremum: the knot, a candidate already, is the peak, and its gradient moves with it
SNAP = 1e-12


@dataclass(frozen=True)
class Extremum:
    """The extremum's value, its time [s], and where the replay finds it: ``tau`` [s]
    from knot ``knot`` (0: the knot itself)."""

    value: float
    time: float
    knot: int
    tau: float


def _knot_values(sim, kn, f, p, name: str) -> np.ndarray:
    """[y; dy/dt] at every knot (2 x n), by one mapped call of ``f``; kept on the knots
    (the searches of one run over the same variable share it)."""
    cache = kn.__dict__.setdefault("value_rate", {})
    YR = cache.get(name)
    if YR is None:
        n = len(kn)
        P = np.repeat(p[:, None], n, 1)
        YR = cache[name] = sim.call_numeric(sim.mapped(f, n), kn.t[None, :], kn.X.T, kn.Z.T, P, kn.E.T)
    return YR


def _first_best(values: np.ndarray, best: float) -> int | None:
    """The position of the first of the largest ``values`` above ``best`` (NaN never
    counts), as offering them one by one keeps it; None if none is above."""
    above = values > best
    if not above.any():
        return None
    return int(np.flatnonzero(above & (values == np.max(values[above])))[0])


def variation_bound(va, vb, ra, rb, tv) -> np.ndarray:
    """Upper bounds of s y over intervals from its values va, vb, rates ra, rb at the ends
    and its variation tv: (va + vb + tv) / 2, widened by a quarter of tv because the
    quadrature at output points is interpolated (measured within ~10 % of the variation
    next to a kink of |dy/dt|); where an interior point lies above both ends
    (:func:`_rises_inside`), max(va, vb) + tv. The variation is taken at least
    |vb - va|: the quadrature is outside the error test, and where y has a kink at a steep
    slope (a force through the 0 of ``max(F, 0)`` at an impact) it fell far short of the
    change, even below zero (-0.32 N for a 2.67 N drop), and the bound below the peak."""
    with np.errstate(invalid="ignore"):  # inf - inf of an output that overflows: NaN, no bound
        tv = np.maximum(tv, np.abs(vb - va))
        bound = 0.5 * (va + vb + tv) + 0.25 * tv
    fall = _rises_inside(va, vb, ra, rb)
    bound[fall] = np.maximum(bound[fall], np.maximum(va, vb)[fall] + tv[fall])
    return bound


def _rises_inside(va, vb, ra, rb) -> np.ndarray:
    """Whether s y is certainly above both ends somewhere inside each interval (from its
    values va, vb and rates ra, rb at the ends): it rises from the start (ra > 0) and
    falls into the end (rb < 0), or rises from the start to end lower, or ends falling
    from above a lower start; arrays of the same shape."""
    return ((ra > 0) & ((rb < 0) | (vb < va))) | ((rb < 0) & (va < vb))


def _time_event_ends(result) -> list[tuple[int, float]]:
    """(knot, gap [s]) of each knot that ends a segment up to a time event, its state
    taken the gap before the event (kept on the knots)."""
    def find():
        gaps = [(b, seg.end_gap()) for b, seg in time_event_ends(result.plan.steps, result.knots.refs)]
        return [(b, gap) for b, gap in gaps if gap]
    return kept_on_knots(result.knots, ("time_event_ends",), find)


class ExtremumSearch:
    """One extremum search (``sense`` +1: max, -1: min) over the window [t0, t1]."""

    def __init__(self, result, name: str, sense: float, t0: float, t1: float):
        self.result, self.sim, self.kn, self.name, self.s = result, result.simulator, result.knots, name, float(sense)
        self.p, self.settings, self.t0, self.t1 = result.plan.p, result.plan.settings, t0, t1
        self.f = value_and_rate(self.sim, name)
        watch = result.watch
        self.row = (watch.variation_row(name, len(self.sim.model.crossings))
                    if name in watch.located else None)
        # a probe integrates the variations of every variable the run locates (no
        # indicators, no integrands: those take an integration of their own): free
        # quadratures leave the steps and each other's numbers as they are, so the
        # searches of one run share their bridges (:meth:`_shared`)
        located = watch.located if name in watch.located else (name,)
        self.probe_watch = Watch(False, located, ())
        self.probe_row = located.index(name)
        YR = _knot_values(self.sim, self.kn, self.f, self.p, name)
        self.V, self.R = self.s * YR[0], self.s * YR[1]
        # best: the largest value seen, which prunes the search; chosen: the largest of
        # the knots, the window's edges and the located roots; probed: the probes' points
        # (values of their own integrations), candidates only where no root explains them
        self.best = self.chosen = Extremum(-np.inf, np.nan, 0, 0.0)
        self.probed: list[tuple[float, int, float]] = []
        self.explained: list[tuple[int, float, float]] = []
        self.roots: set[tuple[int, float]] = set()  # (knot, tau) of the located roots

    def offer(self, v: float, knot: int, tau: float, probe: bool = False) -> None:
        t = float(self.kn.t[knot] + tau)
        if not self.t0 - 1e-13 <= t <= self.t1 + 1e-13:
            return
        if probe:
            self.probed.append((v, knot, tau))
        elif v > self.chosen.value:
            self.chosen = Extremum(v, t, knot, tau)
        if v > self.best.value:
            self.best = Extremum(v, t, knot, tau)

    def outcome(self) -> Extremum:
        """The extremum: the largest of the knots, edges and located roots, or a probe's
        point above them that no located root explains. A root located on a knot's
        interval explains the probe points within one top-level probe spacing of its
        bracket: they are the same peak seen on another integration (at rtol 1e-8 a
        probe's point next to a pull peak of the bi-stable model came out 1.6e-6 N above
        the root's value, won, and its envelope gradient missed dy/dt dt*/dp: 2.4e-3 of
        the largest gradient)."""
        best = self.chosen
        for v, k, tau in self.probed:
            if v > best.value and not any(k == j and lo <= tau <= hi for j, lo, hi in self.explained):
                best = Extremum(v, float(self.kn.t[k] + tau), k, tau)
        return best

    def offer_knots(self, idx: np.ndarray) -> None:
        """:meth:`offer` the knots ``idx`` (inside the window, in order) at once: the
        first of the largest wins, NaN never."""
        k = _first_best(self.V[idx], self.best.value)
        if k is not None:
            i = int(idx[k])
            self.best = Extremum(self.V[i], float(self.kn.t[i] + 0.0), i, 0.0)
            if self.best.value > self.chosen.value:
                self.chosen = self.best

    def offer_left_limits(self) -> None:
        """:meth:`offer` the left limit at each knot that ends a segment up to a time
        event: the knot's state is the one just before it (``TimeRef.approach``), its value
        there (tau = minus the gap) the law's before the event; the knot's own value is the
        right limit (a drive's reaction force just before its stop, the body's minimum,
        was found 6.6e-12 s before it as an interior root, whose gradient missed the stop
        time's shift)."""
        for b, gap in _time_event_ends(self.result):
            if self.t0 < self.kn.t[b] and self.kn.t[b] - gap <= self.t1 + 1e-13:
                self.offer(self.at(b, -gap)[0], b, -gap)

    def tol(self) -> float:
        return 1e-9 * max(abs(self.best.value), 1e-12)

    def at(self, knot: int, tau: float):
        """(s y, s dy/dt) at tau [s] from a knot (a bridge when tau > 0, kept with the run)."""
        kn = self.kn
        x, z = point_state(self.result, knot, tau)
        yr = self.sim.call_numeric(self.f, kn.t[knot] + tau, x, z, self.p, kn.E[knot]).ravel()
        return self.s * yr[0], self.s * yr[1]

    def _shared(self, key, integrate):
        """``integrate()``, made once per key for every search of the run (its knots)."""
        return kept_on_knots(self.kn, key, integrate)

    def run(self) -> Extremum:
        kn, t0, t1 = self.kn, self.t0, self.t1
        self.offer_left_limits()  # first: a tie with the knot's right limit keeps it
        self.offer_knots(np.flatnonzero((kn.t >= t0 - 1e-13) & (kn.t <= t1 + 1e-13)))
        for edge in (t0, t1):  # window edges between knots
            k = kn.index_after(edge)
            if edge - kn.t[k] > 1e-13:
                self.offer(self.at(k, edge - kn.t[k])[0], k, edge - kn.t[k])
        if self.row is None:
            return self.outcome()
        i = np.arange(1, len(kn))
        ok = kn.joins_arr[1:] & (kn.t[1:] > t0) & (kn.t[:-1] < t1)
        i = i[ok]
        tv = kn.Q[i, self.row] - kn.Q[i - 1, self.row]
        bound = variation_bound(self.V[i - 1], self.V[i], self.R[i - 1], self.R[i], tv)
        for k in np.argsort(-bound):
            if bound[k] <= self.best.value + self.tol():
                break
            a = int(i[k] - 1)
            self.probe(a, 0.0, float(kn.t[a + 1] - kn.t[a]), None, 0)
        self.polish()
        return self.outcome()

    def polish(self) -> None:
        """Locate the root next to a winning knot or probe point where y still moves
        (dy/dt through zero within a widening bracket on the smooth interval it lies on).
        The pruning stops at a point within :meth:`tol` of the peak, right for the value,
        but the envelope gradient there misses the peak's shift: on an output grid of 10 us
        a probe point 2.6e-7 s from the hydraulic model's gas pressure peak won, and d
        peak_gas_pressure / d orifice_radius was 3e-6 off (central differences)."""
        found, kn = self.outcome(), self.kn
        a, tau = found.knot, found.tau
        if not np.isfinite(found.value) or (a, tau) in self.roots:  # a located root: the peak
            return
        rate = self.R[a] if tau == 0.0 else self.at(a, tau)[1]
        if rate < 0 and tau == 0.0 and a > 0:  # the peak lies in the interval before the knot
            a -= 1
            tau = float(kn.t[a + 1] - kn.t[a])
        if rate == 0 or a >= len(kn) - 1 or not kn.joins_arr[a + 1]:
            return
        h = float(kn.t[a + 1] - kn.t[a])
        for d in (h / PROBE_POINTS ** 3, h / PROBE_POINTS, h):
            lo, hi = (tau, min(tau + d, h)) if rate > 0 else (max(tau - d, 0.0), tau)
            if self.at(a, lo)[1] > 0 > self.at(a, hi)[1]:
                self.root(a, lo, hi)
                return

    def sample(self, a: int, s0: float, s1: float, x0, z0):
        """PROBE_POINTS points evenly in (s0, s1] [s from knot a], by one bridge from
        (x0, z0) at s0: their offsets, states, algebraic states, the variation of y from
        s0 (one row), s y, s dy/dt."""
        kn, n = self.kn, PROBE_POINTS
        ta = float(kn.t[a])
        pe = np.concatenate([self.p, kn.E[a]])

        def integrate():
            xs, zs, qs = (np.asarray(u, dtype=float) for u in self.sim.bridge(
                x0, z0, pe, ta + s0, s1 - s0, self.settings, None, self.probe_watch, n_points=n))
            return xs.reshape(len(x0), n), zs.reshape(len(z0), n), qs.reshape(-1, n)
        key = ("probe", a, s0, s1, np.asarray(x0).tobytes(), np.asarray(z0).tobytes(), self.probe_watch)
        xs, zs, qs = self._shared(key, integrate)
        qs = qs[self.probe_row:self.probe_row + 1]
        taus = s0 + (s1 - s0) * np.arange(1, n + 1) / n
        P, E = np.repeat(self.p[:, None], n, 1), np.repeat(kn.E[a][:, None], n, 1)
        YR = self.sim.call_numeric(self.sim.mapped(self.f, n), (ta + taus)[None, :], xs, zs, P, E)
        return taus, xs, zs, qs, self.s * YR[0], self.s * YR[1]

    def probe(self, a: int, s0: float, s1: float, start, depth: int) -> None:
        """Look inside (s0, s1] [s from knot a]; ``start``: (x, z, s y, s dy/dt) at s0
        (None: the knot)."""
        n, ta = PROBE_POINTS, float(self.kn.t[a])
        x0, z0 = (self.kn.X[a], self.kn.Z[a]) if start is None else start[:2]
        v0, r0 = self.at(a, 0.0) if start is None else start[2:]
        taus, xs, zs, qs, V, R = self.sample(a, s0, s1, x0, z0)
        # not the last point: it is s1, the interval's end (the next knot, or a point of
        # the enclosing probe) and a candidate already, whose value and parameter
        # derivative are that point's own; the probe's bridge reaches it with a different
        # integration error, and where y still moves there (a knot just before a
        # crossing) its envelope gradient would miss the motion of the crossing time
        for m in range(n - 1):
            self.offer(V[m], a, float(taus[m]), probe=True)
        Vp, Rp = np.concatenate([[v0], V[:-1]]), np.concatenate([[r0], R[:-1]])
        tv = qs[0] - np.concatenate([[0.0], qs[0, :-1]])
        bound = variation_bound(Vp, V, Rp, R, tv)
        inside = _rises_inside(Vp, V, Rp, R)  # a peak inside, whatever the variation says
        lo = np.concatenate([[s0], taus[:-1]])
        for m in np.argsort(-bound):
            if bound[m] <= self.best.value + self.tol():
                break
            if ta + taus[m] < self.t0 or ta + lo[m] > self.t1:
                continue
            if Rp[m] > 0 > R[m]:
                self.root(a, float(lo[m]), float(taus[m]))
            elif depth < PROBE_DEPTH and (tv[m] > abs(V[m] - Vp[m]) * (1 + 1e-9) or inside[m]):
                st = None if m == 0 and start is None else (
                    (x0, z0, v0, r0) if m == 0 else (xs[:, m - 1], zs[:, m - 1], Vp[m], Rp[m]))
                self.probe(a, float(lo[m]), float(taus[m]), st, depth + 1)

    def root(self, a: int, lo: float, hi: float) -> None:
        """The interior extremum where s dy/dt falls through zero in (lo, hi] [s from knot
        a], each evaluation a bridge from the knot (as the replay computes it), kept with
        the run (:meth:`_shared`): Brent's first two are those of the check."""
        rate = lambda T: self.at(a, T)[1]
        if not rate(lo) > 0 > rate(hi):  # the probe's own integration saw it differently
            return
        tau = brentq(rate, lo, hi, xtol=1e-13, rtol=1e-15)
        h = float(self.kn.t[a + 1] - self.kn.t[a])
        self.explained.append((a, lo - h / PROBE_POINTS, hi + h / PROBE_POINTS))
        if min(tau, h - tau) <= SNAP * max(1.0, abs(float(self.kn.t[a]))):
            return  # the rate's jump at a knot (a time event's), not a root: that knot is the peak
        self.roots.add((a, float(tau)))
        self.offer(self.at(a, tau)[0], a, float(tau))


#: a located extremum is at a kink where s dy/dt, taken at 1 and 2 steps on each side,
#: does not shrink towards it: the mean of the two ratios is 1/2 at a smooth extremum
#: (dy/dt linear through zero), 1 at a kink. The steps: KINK_STEPS fractions of the
#: top-level probe spacing, each tried only where the larger one saw a kink (a peak 4 ns
#: past a stiff touch is smooth only within those 4 ns)
KINK_STEPS, KINK_RATIO = (1e-4, 1e-5, 1e-6, 1e-7), 0.75


def kink_rates(result, name: str, sense: float, found: Extremum) -> tuple | None:
    """``(eps, (y, dy/dt) at tau - eps, (y, dy/dt) at tau + eps)`` [s; unit of ``name``,
    per s] from the knot of the located interior extremum ``found`` of ``name`` where it
    is a kink of it (its rate jumps through zero there: the clamp of ``max(0, k d + c d')``
    as bodies separate, which no switch marks), eps the smallest of :data:`KINK_STEPS`;
    else None. The envelope theorem does not hold there (dy/dt is not 0), and the
    gradient takes the kink time's motion from the one-sided values. Four bridges from the
    knot (the run's own) per step tried."""
    kn, k = result.knots, found.knot
    if not found.tau > 0 or k + 1 >= len(kn.t):
        return None
    f = value_and_rate(result.simulator, name)

    def at(tau):
        x, z = point_state(result, k, tau)
        yr = result.simulator.call_numeric(f, kn.t[k] + tau, x, z, result.plan.p, kn.E[k])
        return tuple(float(v) for v in np.asarray(yr).ravel()[:2])

    for step in KINK_STEPS:
        eps = step * float(kn.t[k + 1] - kn.t[k]) / PROBE_POINTS
        if found.tau <= 2 * eps:
            return None
        l2, l1, r1, r2 = (at(found.tau + m * eps) for m in (-2, -1, 1, 2))
        rl2, rl1, rr1, rr2 = (sense * v[1] for v in (l2, l1, r1, r2))
        if not (rl1 > 0 > rr1 and rl2 > 0 > rr2) or 0.5 * (rl1 / rl2 + rr1 / rr2) <= KINK_RATIO:
            return None
    return eps, l1, r1


def located_extremum(result, name: str, sense: float = 1.0, window=None) -> Extremum:
    """The largest (``sense`` +1) or smallest (-1) value of ``name`` over the run's
    continuous trajectory within ``window`` = (t0, t1) [s] (default: the whole run);
    the value is returned with its sign (``sense * value`` is the maximised one)."""
    result = watched(result, located=(name,))
    kn = result.knots
    t0, t1 = (float(kn.t[0]), float(kn.t[-1])) if window is None else map(float, window)
    best = ExtremumSearch(result, name, sense, t0, t1).run()
    return Extremum(float(sense * best.value), best.time, best.knot, best.tau)
