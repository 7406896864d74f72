"""The excursions of a variable above a level over the continuous trajectory of a run.

For the epigraph form of a max or min metric (``{max: F, peak: K, level: L}``): the spans
where ``sense * F`` exceeds ``sense * L``, in time order. Every smooth interval between
two knots is decided at once by the variation bound of the extremum search
(:func:`cedecouple.simulate.extrema.variation_bound`): no excursion inside, no dip
inside, or a single crossing; the few undecided ones are probed on the bridges of that
search (nested to :data:`~cedecouple.simulate.extrema.PROBE_DEPTH`), and the spans run
from the last point seen on the other side of the level to the first after it, so a
located extremum over one is that peak's.
"""

from __future__ import annotations

import numpy as np

from .extrema import PROBE_DEPTH, ExtremumSearch, variation_bound
from .trajectory_points import watched

__all__ = ["excursions", "level_runs"]


def level_runs(times, values, threshold: float, t0: float, t1: float) -> list[tuple[float, float]]:
    """The spans of consecutive points with ``values > threshold`` (in time order, equal
    times in their given order), each from the last point before it (or t0) to the first
    point after it (or t1) [s]."""
    order = np.argsort(times, kind="stable")
    t, v = np.asarray(times, dtype=float)[order], np.asarray(values, dtype=float)[order]
    above = np.concatenate([[False], v > threshold, [False]])
    first = np.flatnonzero(above[1:] & ~above[:-1])  # each run's first point
    after = np.flatnonzero(above[:-1] & ~above[1:])  # the first point past it (len(t): none)
    return [(t0 if a == 0 else float(t[a - 1]), t1 if b == len(t) else float(t[b]))
            for a, b in zip(first, after)]


def _decided(threshold: float, v0, v1, r0, r1, tv) -> np.ndarray:
    """For intervals (arrays: s y and s dy/dt at both ends, the variation of y between):
    whether the variation bound decides each against the threshold: both ends above and
    the lower bound above (no dip), both at or below and the upper bound
    :func:`~cedecouple.simulate.extrema.variation_bound` at or below (no excursion), one
    on each side and monotone (one crossing)."""
    a0, a1 = v0 > threshold, v1 > threshold
    no_dip = 0.5 * (v0 + v1 - tv) - 0.25 * tv > threshold
    no_peak = variation_bound(v0, v1, r0, r1, tv) <= threshold
    monotone = tv <= np.abs(v1 - v0) * (1 + 1e-9)
    return np.where(a0 & a1, no_dip, np.where(a0 | a1, monotone, no_peak))


class _Levels(ExtremumSearch):
    """The excursions of s y above a threshold over [t0, t1]: every smooth interval
    between two knots is probed (nested, as the extremum search) until the variation
    bound decides it: no excursion inside (both ends below and the bound below the
    threshold), no dip inside (both ends above and the lower bound above it), or a single
    crossing (monotone: the variation equals the change). The intervals between knots
    are decided all at once; only the few undecided ones are probed."""

    def __init__(self, result, name, sense, t0, t1, threshold):
        super().__init__(result, name, sense, t0, t1)
        self.thr = float(threshold)
        self.times: list[np.ndarray] = []  # the points seen [s], in the order found
        self.values: list[np.ndarray] = []  # s y there

    def runs(self) -> list[tuple[float, float]]:
        kn, t0, t1 = self.kn, self.t0, self.t1
        knots = np.flatnonzero((kn.t >= t0 - 1e-13) & (kn.t <= t1 + 1e-13))
        self.times, self.values = [kn.t[knots]], [self.V[knots]]
        i = np.flatnonzero(kn.joins_arr[1:] & (kn.t[1:] > t0) & (kn.t[:-1] < t1)) + 1
        ends = (self.V[i - 1], self.R[i - 1], self.V[i], self.R[i], kn.Q[i, self.row] - kn.Q[i - 1, self.row])
        v0, r0, v1, r1, tv = ends
        for k in np.flatnonzero(~_decided(self.thr, v0, v1, r0, r1, tv)):
            a = int(i[k] - 1)
            self.refine(a, 0.0, float(kn.t[a + 1] - kn.t[a]), None, tuple(u[k] for u in ends), 0)
        t, v = np.concatenate(self.times), np.concatenate(self.values)
        keep = (t >= t0 - 1e-13) & (t <= t1 + 1e-13)
        t, v = list(t[keep]), list(v[keep])
        for edge in (t0, t1):  # the window's edges between knots
            k = kn.index_after(edge)
            if edge - kn.t[k] > 1e-13:
                t.append(edge)
                v.append(self.at(k, edge - kn.t[k])[0])
        return level_runs(t, v, self.thr, t0, t1)

    def refine(self, a: int, s0: float, s1: float, start, ends, depth: int) -> None:
        """Probe (s0, s1] [s from knot a], undecided, and its undecided parts in turn (to
        depth :data:`PROBE_DEPTH`); ``ends``: (s y, s dy/dt) at both ends and the
        variation between; ``start``: (x, z) at s0 (None: the knot)."""
        v0, r0 = ends[:2]
        ta = float(self.kn.t[a])
        x0, z0 = (self.kn.X[a], self.kn.Z[a]) if start is None else start
        taus, xs, zs, qs, V, R = self.sample(a, s0, s1, x0, z0)
        self.times.append(ta + taus[:-1])
        self.values.append(V[:-1])
        if depth >= PROBE_DEPTH:
            return
        Vp, Rp = np.concatenate([[v0], V[:-1]]), np.concatenate([[r0], R[:-1]])
        dq = qs[0] - np.concatenate([[0.0], qs[0, :-1]])
        lo = np.concatenate([[s0], taus[:-1]])
        for m in np.flatnonzero(~_decided(self.thr, Vp, V, Rp, R, dq)):
            st = start if m == 0 else (xs[:, m - 1], zs[:, m - 1])
            self.refine(a, float(lo[m]), float(taus[m]), st, (Vp[m], Rp[m], V[m], R[m], float(dq[m])),
                        depth + 1)


def excursions(result, name: str, sense: float, level: float, window=None) -> list[tuple[float, float]]:
    """The spans [s] of the continuous trajectory where ``sense * name`` exceeds
    ``sense * level`` (a max's peaks above a level, a min's below it), in time order, each
    widened to the last point seen on the other side of the level before it and the first
    after it (or the window's edges), so a located extremum over it is that peak's."""
    result = watched(result, located=(name,))
    kn = result.knots
    t0, t1 = (float(kn.t[0]), float(kn.t[-1])) if window is None else map(float, window)
    return _Levels(result, name, sense, t0, t1, sense * level).runs()
