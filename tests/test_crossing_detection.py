"""Crossings that the output points do not show: a condition that comes back to the
side it started on (or starts on zero) between two points, against closed forms; and
the crossing taken where the bridge does not confirm the one the detection saw."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import cedecouple as cd
from cedecouple.compiler.conditions import Crossing, CrossingKind
from cedecouple.core.component import Component, Event, State
from cedecouple.simulate.crossings import locate_crossing, suspicious


class Probe(Component):
    """y(t) = 1 - 2 sin(pi t) (``dip``, an upward event: negative on (1/6, 5/6), so
    it crosses upward at 5/6) and w(t) = sin(2 pi t) (``fall``, a downward event that
    starts on zero and crosses downward at 1/2), as states of known derivatives."""

    y = State(start=1.0)
    w = State(start=0.0)
    dip = Event(direction=+1)
    fall = Event(direction=-1)

    def equations(self, x):
        return {"der(y) = -2 pi cos(pi t)": x.der(x.y) + 2 * ca.pi * ca.cos(ca.pi * x.time),
                "der(w) = 2 pi cos(2 pi t)": x.der(x.w) - 2 * ca.pi * ca.cos(2 * ca.pi * x.time)}

    def conditions(self, x):
        return {"dip": x.y, "fall": x.w}


@pytest.mark.parametrize("t_eval", [[0.0, 1.0], [0.0, 0.45, 1.0], np.linspace(0, 1, 101)])
def test_crossings_between_two_points_that_end_on_their_start_side(t_eval):
    """The upward crossing of a condition that starts and ends >= 0 (at 5/6 s) and the
    downward one of a condition that starts on zero and ends < 0 (at 1/2 s) are located
    on any output grid, one interval wide or fine."""
    s = cd.System("probe")
    s.add("probe", Probe())
    r = s.compile().simulate(t_eval=t_eval, rtol=1e-10, atol=1e-12)
    assert r.events["probe.dip"] == pytest.approx(5 / 6, abs=1e-8)
    assert r.events["probe.fall"] == pytest.approx(0.5, abs=1e-8)


def test_suspicious_intervals_by_direction():
    up = Crossing(0, "up", "o", CrossingKind.EVENT, +1, event_slot=0)
    down = Crossing(1, "down", "o", CrossingKind.EVENT, -1, event_slot=1)
    # one column per case: (g at the start, g at the end, integral of max(0, g), of max(0, -g))
    g0 = np.array([[1.0, -1.0, 0.0, 1.0, -1.0]] * 2)
    g1 = np.array([[1.0, -1.0, -1.0, -1.0, 1.0]] * 2)
    pos = np.array([[0.5, 0.5, 0.5, 0.5, 0.5]] * 2)
    neg = np.array([[0.5, 0.5, 0.5, 0.5, 0.5]] * 2)
    # upward: a dip between two ends >= 0, a rise between two ends < 0; not the others
    assert list(suspicious([up], g0, g1, pos, neg)) == [True, True, False, False, False]
    # downward: a rise between two ends <= 0 (also from zero), a dip between two ends > 0
    assert list(suspicious([down], g0, g1, pos, neg)) == [True, True, True, False, False]
    assert not suspicious([up, down], g0, g1, 0 * pos, 0 * neg).any()


def test_where_the_bridge_does_not_confirm_the_crossing_seen_it_is_taken_at_the_end():
    """The detection saw crossing 1 at the end of the bracket; the bridge (another
    integration) ends a rounding short of it. The crossing taken is crossing 1 at the
    end, not crossing 0 (a sensor that never crossed)."""
    sensor = Crossing(0, "sensor.fired", "sensor", CrossingKind.EVENT, +1, event_slot=0)
    stick = Crossing(1, "guide.start_backward", "guide", CrossingKind.TRANSITION, +1, guard=((1, 0.0),))
    x0 = np.zeros(1)
    stats = {"root_findings": 0}
    located = locate_crossing([sensor, stick], 0.0, 1e-3, x0, np.zeros(0),
                              bridge=lambda T: (x0, np.zeros(0)),
                              conditions=lambda t, x, z: np.array([-1.5e-3, -4e-19]),
                              rates=lambda t, x, z: np.zeros(2), stats=stats, seen=(stick,))
    assert located.crossing is stick and located.duration == 1e-3


def test_suspicious_is_the_four_sides_of_each_interval():
    """suspicious takes both ends on one side as their minimum or maximum: the same answers
    as the four sides tested end by end, on values with zeros and NaN, for every mix of
    directions, floors of a number or one per condition and interval, an inactive row;
    and so does the scalar test of one interval."""
    from cedecouple.simulate.crossings import _suspicious_interval
    rng = np.random.default_rng(3)
    kinds = [Crossing(i, f"c{i}", "o", CrossingKind.SWITCH, d) for i, d in enumerate((1, -1, 0, 1))]
    for trial in range(200):
        G0, G = (np.round(rng.normal(size=(4, 12)), 0) for _ in range(2))  # many zeros
        G0[rng.random(G0.shape) < 0.05] = np.nan
        G[rng.random(G.shape) < 0.05] = np.nan
        up, down = (np.abs(np.round(rng.normal(size=(4, 12)), 1)) for _ in range(2))
        floor = rng.choice([0.0, 0.5]) if trial % 2 else np.abs(rng.normal(size=(4, 12)))
        active = [c for c in kinds if rng.random() < 0.8]
        expected = np.zeros(12, dtype=bool)
        for c in active:
            f = floor if np.isscalar(floor) else floor[c.index]
            a, b, over, under = G0[c.index], G[c.index], up[c.index] > f, down[c.index] > f
            if c.direction >= 0:
                expected |= ((a < 0) & (b < 0) & over) | ((a >= 0) & (b >= 0) & under)
            if c.direction <= 0:
                expected |= ((a > 0) & (b > 0) & under) | ((a <= 0) & (b <= 0) & over)
        assert list(suspicious(active, G0, G, up, down, floor)) == list(expected)
        # one interval in scalar arithmetic (hidden_crossings' test of a candidate)
        F = np.broadcast_to(floor, G.shape)
        assert [_suspicious_interval(active, *(v[:, k].tolist() for v in (G0, G, up, down, F)))
                for k in range(12)] == list(expected)
