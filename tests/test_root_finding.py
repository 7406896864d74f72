"""Locating a crossing in a bracket (simulate/crossings.py) against closed forms: the
Hermite start, Newton from the detection's own end state without the bridge over the
whole bracket, the bridge's own sign asked for where the detection and the bridge
disagree, the knot before the root taken from the root finding's own bridges."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cedecouple.compiler.conditions import Crossing, CrossingKind
from cedecouple.simulate.crossings import NEAR_SIDE, hermite_start, locate_crossing, newton_start

H = 1e-3  # the bracket [s]
ROOT = 0.37e-3  # x(T) = exp(lam T) reaches 2 here [s]
LAM = math.log(2.0) / ROOT  # [1/s]


def test_the_hermite_start_is_the_root_of_a_cubic():
    # g(T) = (T - 0.3)(T + 1)(T - 2) on (0, 1): the cubic interpolant is g itself
    g = lambda T: (T - 0.3) * (T + 1.0) * (T - 2.0)
    dg = lambda T: (T + 1.0) * (T - 2.0) + (T - 0.3) * (T - 2.0) + (T - 0.3) * (T + 1.0)
    assert hermite_start(g(0.0), g(1.0), dg(0.0), dg(1.0), 1.0) == pytest.approx(0.3, abs=1e-12)
    # scaled to a 1 ms bracket: the same point of it
    k = 1e-3
    assert hermite_start(g(0.0), g(1.0), dg(0.0) / k, dg(1.0) / k, k) == pytest.approx(0.3e-3, abs=1e-15)


def test_the_hermite_start_follows_a_condition_that_bends():
    # g(T) = cos T - 0.9 on (0, 1): the root acos(0.9) = 0.451; the cubic's error in g is
    # at most max|g''''| h^4 / 384 = 1/384, so its root is within (1/384) / min|g'| near
    # the root (sin > 0.38 on [0.39, 0.52]) of the true one; the secant is 0.23 off
    root = math.acos(0.9)
    g0, g1 = math.cos(0.0) - 0.9, math.cos(1.0) - 0.9
    start = hermite_start(g0, g1, -math.sin(0.0), -math.sin(1.0), 1.0)
    assert abs(start - root) <= (1.0 / 384.0) / 0.38
    assert abs(g0 / (g0 - g1) - root) > 0.2
    assert hermite_start(g0, g1, float("nan"), -math.sin(1.0), 1.0) is None


def test_a_condition_that_turns_back_past_the_root_starts_from_the_start_side():
    # a gap closing at v = 0.28 m/s until T0, then a contact that pushes it back:
    # g = v (T - T0) - k max(0, T - T0)^2 (k = 300 m/s^2): positive at the bracket's end
    # but falling there; the cubic through that end is 0.02 ms off, Newton's step from
    # the start (linear up to the root) is the root
    v, T0, k = 0.28, 0.2687e-3, 300.0
    g = lambda T: v * (T - T0) - k * max(0.0, T - T0) ** 2
    dg = lambda T: v - 2.0 * k * max(0.0, T - T0)
    assert g(H) > 0 and dg(H) < 0
    assert newton_start(g(0.0), g(H), dg(0.0), dg(H), H) == pytest.approx(T0, abs=1e-15)
    assert abs(hermite_start(g(0.0), g(H), dg(0.0), dg(H), H) - T0) > 2e-5
    # a condition still moving on at the end: the cubic's root (exact on a cubic)
    c = lambda T: (T / H - 0.3) * (T / H + 1.0) * (2.0 - T / H)
    dc = lambda T, e=1e-9: (c(T + e) - c(T - e)) / (2 * e)
    assert dc(H) * (c(H) - c(0.0)) > 0
    assert newton_start(c(0.0), c(H), dc(0.0), dc(H), H) == pytest.approx(0.3 * H, rel=1e-6)


def _exponential(calls: list):
    """The closed-form bridge of dx/dt = lam x from x = 1, the condition x - 2 and its rate."""
    def bridge(T, watch=None):
        calls.append(T)
        return np.array([math.exp(LAM * T)]), np.zeros(0)
    conditions = lambda t, x, z: np.array([x[0] - 2.0])
    rates = lambda t, x, z: np.array([LAM * x[0]])
    return bridge, conditions, rates


@pytest.mark.parametrize("with_end", [True, False])
def test_a_root_from_the_detections_end_state(with_end):
    calls: list = []
    bridge, conditions, rates = _exponential(calls)
    up = Crossing(0, "reach", "probe", CrossingKind.SWITCH, +1)
    end = (np.array([math.exp(LAM * H)]), np.zeros(0)) if with_end else None
    stats = {"root_findings": 0}
    located = locate_crossing([up], 0.0, H, np.array([1.0]), np.zeros(0), bridge, conditions, rates, stats,
                              seen=(up,), end=end)
    assert located.confirmed and located.crossing is up and stats["root_findings"] == 1
    # just past the root (restart state on the far side), within 3e-13 s
    assert 0.0 < located.duration - ROOT <= 3e-13
    assert located.x[0] > 2.0
    # with the detection's end state the bridge over the whole bracket is not integrated
    assert (H in calls) != with_end
    # Hermite's start 2e-5 s off, two Newton steps, the point 2e-13 s past the third
    # step's end (predicted below 1e-13 s: not integrated itself)
    assert len(calls) == (4 if with_end else 5)
    # the knot before: one of the bridges, on the start side, within NEAR_SIDE of the root
    if located.near is not None:
        T_near, x_near, _ = located.near
        assert T_near in calls and 2e-13 <= located.duration - T_near <= NEAR_SIDE
        assert x_near[0] < 2.0


def test_where_the_bridge_does_not_reach_the_detections_crossing_its_own_end_is_asked():
    """The detection's integration ends 1e-15 past zero, the bridge 1e-15 short of it
    (x = 1 + v T, condition x - 2, v = 1000/s): no root on the bridge; the bracket's end
    is integrated once to see that, and the crossing seen is taken there, unconfirmed."""
    calls = []
    v = 1000.0 * (1.0 - 1e-15)

    def bridge(T, watch=None):
        calls.append(T)
        return np.array([1.0 + v * T]), np.zeros(0)
    up = Crossing(0, "reach", "probe", CrossingKind.SWITCH, +1)
    located = locate_crossing([up], 0.0, H, np.array([1.0]), np.zeros(0), bridge,
                              conditions=lambda t, x, z: np.array([x[0] - 2.0]),
                              rates=lambda t, x, z: np.array([v]), stats={"root_findings": 0},
                              seen=(up,), end=(np.array([2.0 + 1e-15]), np.zeros(0)))
    assert not located.confirmed and located.crossing is up and located.duration == H
    assert H in calls and located.near is None


def test_long_steps_take_the_curvature_of_the_rates_on_their_side():
    """A gap that first opens (rate -7.2e-3 m/s), turns and closes (a parabola up to
    its root R), then meets a stiff contact past it (curvature 2e4 m/s^2 more): Newton
    from past the root would halve its distance per step (the far side bends ~1600
    times more than the slope there); a long step takes the curvature from the secant
    of the rates with the last point on the same side (exact on a parabola)."""
    c0, c1, c2, A = -1.836e-6, -7.19e-3, 14.95, 2e4
    R = (-c1 + math.sqrt(c1 * c1 - 4 * c2 * c0)) / (2 * c2)
    rR = c1 + 2 * c2 * R
    g = lambda T: c0 + c1 * T + c2 * T * T if T <= R else rR * (T - R) + 0.5 * A * (T - R) ** 2
    dg = lambda T: c1 + 2 * c2 * T if T <= R else rR + A * (T - R)
    calls = []

    def bridge(T, watch=None):  # the state is the time itself
        calls.append(T)
        return np.array([T]), np.zeros(0)
    up = Crossing(0, "touch", "probe", CrossingKind.SWITCH, +1)
    located = locate_crossing([up], 0.0, H, np.array([0.0]), np.zeros(0), bridge,
                              conditions=lambda t, x, z: np.array([g(x[0])]),
                              rates=lambda t, x, z: np.array([dg(x[0])]), stats={"root_findings": 0},
                              seen=(up,), end=(np.array([H]), np.zeros(0)))
    assert 0.0 < located.duration - R <= 3e-13 and g(located.x[0]) > 0
    # the Hermite start and one Newton step past the root, then the far side's parabola
    assert calls[0] > calls[1] > R and len(calls) == 3


def test_the_cubic_s_roots_are_numpys_bit_for_bit():
    """cubic_roots (the Hermite start's cubic) against np.roots on random cubics, with
    zero leading or trailing coefficients, double roots and complex pairs, and the first
    root in (0, 1) that hermite_start takes against the same choice on np.roots."""
    from cedecouple.simulate.newton import cubic_roots
    rng = np.random.default_rng(15)
    cases = [tuple(c) for c in rng.normal(size=(400, 4)) * 10.0 ** rng.integers(-6, 6, size=(400, 1))]
    cases += [(0.0, 1.0, -3.0, 2.0), (1.0, -3.0, 2.0, 0.0), (0.0, 0.0, 1.0, -0.5), (1.0, -2.0, 1.0, 0.0),
              (1.0, -1.5, 0.75, -0.125), (1.0, 0.0, 1.0, 1.0), (-0.0, 2.0, -1.0, 1e-300), (1e-300, 1.0, -1.0, 0.2)]
    for c in cases:
        got, expected = cubic_roots(*c), np.roots(list(c))
        assert got.dtype == expected.dtype and got.tobytes() == expected.tobytes(), c
    for ga, gb, ra, rb in rng.normal(size=(400, 4)):
        a, b = H * ra, H * rb
        r = np.roots([2.0 * ga + a - 2.0 * gb + b, -3.0 * ga - 2.0 * a + 3.0 * gb - b, a, ga])
        s = r.real[np.abs(r.imag) <= 1e-9]
        s = s[(s > 0.0) & (s < 1.0)]
        assert hermite_start(ga, gb, ra, rb, H) == (float(H * s.min()) if s.size else None)
