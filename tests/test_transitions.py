"""Transitions: located mode changes and state resets (reinit), their event iteration,
and the sensitivities through them (closed forms and central differences)."""

from __future__ import annotations

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.core.component import Component, Mode, Parameter, State, Transition
from cedecouple.errors import ModelError, SimulationError


class Ball(Component):
    """A ball falling under gravity and bouncing on the floor h = 0 with restitution e."""

    g = Parameter(9.81, unit="m/s^2")
    e = Parameter(0.8)
    h0 = Parameter(1.0, unit="m")
    v0 = Parameter(0.0, unit="m/s")
    h = State(start="h0", unit="m")
    v = State(start="v0", unit="m/s")
    bounces = Mode(0.0, doc="number of bounces so far")

    def equations(self, x):
        return {"der(h) = v": x.der(x.h) - x.v, "der(v) = -g": x.der(x.v) + x.g}

    def transitions(self, x):
        return {"bounce": Transition(x.h, -1, reset={"v": -x.e * x.v},
                                     set={"bounces": x.bounces + 1})}


def ball_model():
    s = cd.System("ball")
    s.add("ball", Ball())
    return s.compile()


def ball_closed_form(t, g=9.81, e=0.8, h0=1.0):
    """Height at time t [s] from rest at h0: free fall, then arcs shrinking by e."""
    t_hit, speed = np.sqrt(2 * h0 / g), np.sqrt(2 * g * h0)
    if t < t_hit:
        return h0 - g * t ** 2 / 2, 0
    n = 0
    while True:
        speed *= e
        n += 1
        flight = 2 * speed / g
        if t < t_hit + flight:
            tau = t - t_hit
            return speed * tau - g * tau ** 2 / 2, n
        t_hit += flight


def test_bouncing_ball_matches_the_closed_form():
    m = ball_model()
    r = m.simulate(t_end=2.0, n_out=401, rtol=1e-10, atol=1e-12)
    expected = np.array([ball_closed_form(t)[0] for t in r.t])
    assert np.max(np.abs(r["ball.h"] - expected)) < 1e-7
    assert r["ball.bounces"][-1] == ball_closed_form(2.0)[1] == 3
    assert r.stats["transitions"] == 3
    assert r["ball.h"].min() > -1e-9   # the reset happens at the floor, not after


@pytest.mark.parametrize("param", ["ball.v0", "ball.e", "ball.h0"])
def test_sensitivity_through_resets_matches_central_differences(param):
    m = ball_model()
    S = m.sensitivities(metrics={"h_end": {"final": "ball.h"}}, wrt=[param], t_end=2.0, n_out=201)
    d = 1e-6
    hi = m.simulate(params={param: m.defaults[param] + d}, t_end=2.0, n_out=201, rtol=1e-11, atol=1e-13)
    lo = m.simulate(params={param: m.defaults[param] - d}, t_end=2.0, n_out=201, rtol=1e-11, atol=1e-13)
    fd = (hi["ball.h"][-1] - lo["ball.h"][-1]) / (2 * d)
    assert abs(S.gradient["h_end"][param] - fd) < 1e-5 * max(1.0, abs(fd))


def test_sensitivity_jump_at_a_reset_in_closed_form():
    """Just after the first bounce, dh/dv0 and dv/dv0 follow the jump condition: with
    t1 = (v0 + sqrt(v0^2 + 2 g h0)) / g, v(t) = e (g t1 - v0) - g (t - t1)."""
    m = ball_model()
    t = 0.6   # after the first bounce (t1 = 0.4515 s), before the second
    S = m.sensitivities(metrics={"v": {"at_time": t, "of": "ball.v"}}, wrt=["ball.v0"], t_end=0.7, n_out=141)
    g, e, h0, v0 = 9.81, 0.8, 1.0, 0.0
    root = np.sqrt(v0 ** 2 + 2 * g * h0)
    dt1 = (1 + v0 / root) / g
    dv = e * (g * dt1 - 1) + g * dt1      # d/dv0 of e (g t1 - v0) - g (t - t1)
    assert abs(S.gradient["v"]["ball.v0"] - dv) < 1e-6


class Toggle(Component):
    """A mode that two transitions flip back and forth at the same instant: chattering."""

    x0 = State(start=0.0)
    mode = Mode(0.0)

    def equations(self, x):
        return {"der(x0) = 1": x.der(x.x0) - 1}

    def transitions(self, x):
        return {"up": Transition(1.0, 1, when={"mode": 0}, set={"mode": 1}),
                "down": Transition(1.0, 1, when={"mode": 1}, set={"mode": 0})}


def test_chattering_transitions_are_an_error():
    s = cd.System("toggle")
    s.add("t", Toggle())
    with pytest.raises(SimulationError, match="chatter"):
        s.compile().simulate(t_end=1.0)


def test_a_reset_of_a_variable_that_is_not_a_state_is_refused():
    class Bad(Ball):
        def transitions(self, x):
            return {"bounce": Transition(x.h, -1, reset={"a": 0.0})}

    s = cd.System("bad")
    s.add("ball", Bad())
    with pytest.raises(ModelError, match="'a', which is not a state nor a flange velocity"):
        s.compile()
