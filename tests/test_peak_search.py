"""The vectorised excursion search of the epigraph form (``{max: F, peak: K, level: L}``)
against plain one-point-at-a-time reference implementations written here: the runs of
points above a level, the variation-bound decision per interval, the first best knot,
and the whole search on runs (excursions touching the window's edges, starting at a
switch instant, values exactly at the level, a one-point window). Everything must agree
exactly, not to a tolerance: the vectorised code replaced these loops."""

import math

import numpy as np
import pytest

from cedecouple.simulate import excursions as levels, extrema
from cedecouple.simulate.excursions import excursions, level_runs
from cedecouple.simulate.extrema import PROBE_DEPTH, PROBE_POINTS, ExtremumSearch, located_extremum
from cedecouple.simulate.trajectory_points import watched
from conftest import damped_oscillator, damped_touch_system

TIGHT = dict(rtol=1e-10, atol=1e-12)


# ------------------------------------------------------------------ plain references

def reference_level_runs(times, values, threshold, t0, t1):
    """Point by point, in time order (equal times in their given order)."""
    points = sorted(zip(times, range(len(times)), values))
    runs, start, previous = [], None, None
    for t, _, v in points:
        if v > threshold and start is None:
            start = t0 if previous is None else previous
        elif not v > threshold and start is not None:
            runs.append((start, t))
            start = None
        previous = t
    if start is not None:
        runs.append((start, t1))
    return runs


def reference_bound(va, vb, ra, rb, tv):
    change = abs(vb - va)
    tv = math.nan if math.isnan(tv) or math.isnan(change) else max(tv, change)  # at least the change
    bound = 0.5 * (va + vb + tv) + 0.25 * tv
    if (ra > 0 and (rb < 0 or vb < va)) or (rb < 0 and va < vb):  # above both ends inside
        other = max(va, vb) + tv if not (math.isnan(va) or math.isnan(vb)) else math.nan
        bound = math.nan if math.isnan(bound) or math.isnan(other) else max(bound, other)
    return bound


def reference_decided(thr, v0, v1, r0, r1, tv):
    if v0 > thr and v1 > thr:
        return 0.5 * (v0 + v1 - tv) - 0.25 * tv > thr
    if not (v0 > thr or v1 > thr):
        return reference_bound(v0, v1, r0, r1, tv) <= thr
    return tv <= abs(v1 - v0) * (1 + 1e-9)


def reference_first_best(values, best):
    chosen = None
    for k, v in enumerate(values):
        if v > best:
            chosen, best = k, v
    return chosen


class ReferenceLevels(ExtremumSearch):
    """The excursion search one interval at a time: every smooth interval between two
    knots is refined (16 points of one bridge, nested to PROBE_DEPTH) until the
    variation bound decides it; then the runs of the points seen."""

    def __init__(self, result, name, sense, t0, t1, threshold):
        super().__init__(result, name, sense, t0, t1)
        self.thr, self.points = float(threshold), []

    def runs(self):
        kn, t0, t1 = self.kn, self.t0, self.t1
        for i in range(len(kn)):
            if t0 - 1e-13 <= kn.t[i] <= t1 + 1e-13:
                self.points.append((float(kn.t[i]), float(self.V[i])))
        for i in range(1, len(kn)):
            if kn.joins_arr[i] and kn.t[i] > t0 and kn.t[i - 1] < t1:
                tv = float(kn.Q[i, self.row] - kn.Q[i - 1, self.row])
                self.refine(i - 1, 0.0, float(kn.t[i] - kn.t[i - 1]), None,
                            (self.V[i - 1], self.R[i - 1], self.V[i], self.R[i], tv), 0)
        inside = [(t, v) for t, v in self.points if t0 - 1e-13 <= t <= t1 + 1e-13]
        for edge in (t0, t1):
            k = kn.index_after(edge)
            if edge - kn.t[k] > 1e-13:
                inside.append((edge, self.at(k, edge - kn.t[k])[0]))
        return reference_level_runs([t for t, _ in inside], [v for _, v in inside], self.thr, t0, t1)

    def refine(self, a, s0, s1, start, ends, depth):
        v0, r0, v1, r1, tv = ends
        if depth > PROBE_DEPTH or reference_decided(self.thr, v0, v1, r0, r1, tv):
            return
        ta = float(self.kn.t[a])
        x0, z0 = (self.kn.X[a], self.kn.Z[a]) if start is None else start
        taus, xs, zs, qs, V, R = self.sample(a, s0, s1, x0, z0)
        for m in range(PROBE_POINTS - 1):
            self.points.append((ta + float(taus[m]), float(V[m])))
        for m in range(PROBE_POINTS):
            lo = s0 if m == 0 else float(taus[m - 1])
            prev = (v0, r0, 0.0) if m == 0 else (V[m - 1], R[m - 1], qs[0, m - 1])
            st = start if m == 0 else (xs[:, m - 1], zs[:, m - 1])
            self.refine(a, lo, float(taus[m]), st,
                        (prev[0], prev[1], V[m], R[m], float(qs[0, m] - prev[2])), depth + 1)


def reference_excursions(result, name, sense, level, window=None):
    result = watched(result, located=(name,))
    kn = result.knots
    t0, t1 = (float(kn.t[0]), float(kn.t[-1])) if window is None else map(float, window)
    return ReferenceLevels(result, name, sense, t0, t1, sense * level).runs()


# ------------------------------------------------------------------ signals

EDGE_CASES = [([], [], 0.0, 0.0, 1.0), ([0.5], [1.0], 0.0, 0.0, 1.0), ([0.5], [0.0], 0.0, 0.0, 1.0),
              ([0.0, 1.0], [1.0, 1.0], 0.0, 0.0, 1.0),  # above from edge to edge
              ([0.0, 0.5, 1.0], [0.0, 0.0, 0.0], 0.0, 0.0, 1.0),  # exactly at the level throughout
              ([0.0, 0.5, 0.5, 1.0], [0.0, 0.0, 2.0, 0.0], 1.0, 0.0, 1.0),  # a jump up at 0.5
              ([0.0, 0.5, 0.5, 1.0], [2.0, 2.0, 0.0, 2.0], 1.0, 0.0, 1.0),  # a jump down at 0.5
              ([0.3, 0.1, 0.2], [1.0, -1.0, 1.0], 0.0, 0.0, 0.4),  # unsorted times
              ([0.0, 0.5, 1.0], [1.0, math.nan, 1.0], 0.0, 0.0, 1.0)]  # NaN is not above


@pytest.mark.parametrize("times, values, threshold, t0, t1", EDGE_CASES)
def test_level_runs_of_edge_cases_equal_a_point_by_point_reference(times, values, threshold, t0, t1):
    assert level_runs(times, values, threshold, t0, t1) == reference_level_runs(times, values, threshold, t0, t1)


def test_level_runs_of_random_signals_equal_a_point_by_point_reference():
    rng = np.random.default_rng(7)
    for _ in range(500):
        n = int(rng.integers(1, 40))
        t = np.round(rng.uniform(0.0, 1.0, n), 1)  # many equal times
        v = rng.choice([-1.0, 0.0, 0.5, 1.0, 2.0], n) if rng.random() < 0.5 else rng.standard_normal(n)
        threshold = float(rng.choice([0.0, 0.5, 1.0]))
        assert level_runs(t, v, threshold, 0.0, 1.0) == reference_level_runs(
            list(t), list(v), threshold, 0.0, 1.0), (t, v, threshold)


def test_the_interval_decision_equals_a_one_interval_reference():
    rng = np.random.default_rng(3)
    n = 4000
    pick = lambda: rng.choice([-1.0, 0.0, 1.0, 2.0, math.nan], n) if rng.random() < 0.3 else rng.normal(0, 1, n)
    for _ in range(5):
        v0, v1, r0, r1 = pick(), pick(), pick(), pick()
        tv = np.where(rng.random(n) < 0.3, np.abs(v1 - v0), np.abs(rng.normal(0, 1, n)))
        for thr in (0.0, 1.0):
            got = levels._decided(thr, v0, v1, r0, r1, tv)
            want = [reference_decided(thr, *args) for args in zip(v0, v1, r0, r1, tv)]
            assert got.tolist() == want


def test_the_first_best_equals_offering_one_by_one():
    rng = np.random.default_rng(5)
    for _ in range(300):
        n = int(rng.integers(0, 30))
        values = rng.choice([-np.inf, -1.0, -0.0, 0.0, 1.0, math.nan, np.inf], n)
        best = float(rng.choice([-np.inf, 0.0, 1.0]))
        assert extrema._first_best(values, best) == reference_first_best(values, best)


# ------------------------------------------------------------------ whole searches

@pytest.fixture(scope="module")
def oscillator():
    """A damped oscillator from 0.1 m (zeta omega = 1/s, period 0.315 s)."""
    return damped_oscillator().compile()


@pytest.fixture(scope="module")
def stop():
    """A body slowed by a damper onto a Kelvin-Voigt stop: the stop force jumps from 0 to
    c v at the switch (first touch, t ~ 0.11 s) and is exactly 0 before."""
    return damped_touch_system().compile()


def test_the_search_equals_the_reference_on_a_ringing_signal(oscillator):
    r = oscillator.simulate(t_end=1.0, n_out=7, **TIGHT)
    s = np.asarray(r["mass.s"])
    cases = [(1.0, 0.0, None), (-1.0, 0.0, None), (1.0, 0.02, None), (-1.0, -0.05, None),
             (1.0, 0.0, (0.05, 0.9)),  # both edges between knots, inside excursions
             (1.0, 0.0, (0.0, float(r.t[3]))),  # an edge at a knot
             (1.0, float(s[2]), None), (-1.0, float(s[3]), None),  # the level at a knot's value
             (1.0, 0.0, (0.4, 0.4)), (1.0, 0.0, (float(r.t[2]),) * 2)]  # one point
    second = located_extremum(r, "mass.s", 1.0, excursions(r, "mass.s", 1.0, 0.0)[1])
    cases.append((1.0, second.value, None))  # a peak that just touches the level: probed to full depth
    for sense, level, window in cases:
        got = excursions(r, "mass.s", sense, level, window)
        assert got == reference_excursions(r, "mass.s", sense, level, window), (sense, level, window)
    assert len(excursions(r, "mass.s", 1.0, 0.0)) == 4  # the start and three interior maxima


def test_the_search_equals_the_reference_at_a_switch(stop):
    r = stop.simulate(t_end=0.4, n_out=5, **TIGHT)
    assert r.stats["switches"] == 1
    k = next(i for i, ref in enumerate(r.knots.refs) if ref[0] == "after")
    assert r.knots.refs[k - 1][0] == "before"
    touch, past = float(r.knots.t[k - 1]), float(r.knots.t[k])  # 4e-13 s apart
    jump = float(np.asarray(r["stop.F"])[np.flatnonzero(np.asarray(r.t) == past)][0])
    assert jump > 1.0 and np.asarray(r["stop.F"])[np.flatnonzero(np.asarray(r.t) == touch)][0] == 0.0
    cases = [(1.0, 0.0, None),  # exactly 0 before the touch: at the level, not above
             (1.0, 0.5 * jump, None),  # starts at the switch instant, from the side before it
             (1.0, 0.0, (touch, 0.4)), (1.0, 0.5 * jump, (past, past)),  # windows at the switch
             (1.0, 0.0, (0.05, touch)),  # ends at the switch instant
             (-1.0, -0.5 * jump, None), (1.0, 2.0 * jump, None)]  # min below; nothing above
    for name in ("stop.F", "body.a"):
        for sense, level, window in cases:
            got = excursions(r, name, sense, level, window)
            assert got == reference_excursions(r, name, sense, level, window), (name, sense, level, window)
    runs = excursions(r, "stop.F", 1.0, 0.5 * jump)
    assert len(runs) == 1 and runs[0][0] == touch  # from the side just before the switch

