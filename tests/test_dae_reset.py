"""A reset in a DAE: the algebraic states are solved again at the reset state, in the
run and in the differentiable replay, so the sensitivities through the reset match
central differences."""

from __future__ import annotations

import pytest

import cedecouple as cd
from cedecouple.core.component import Component, Mode, Parameter, State, Transition, Variable


class DragBall(Component):
    """A bouncing ball (restitution e) braked by a drag c w, where w is the algebraic
    state of w + w^3 = v (no closed form: the compiler keeps it algebraic)."""

    g = Parameter(9.81, unit="m/s^2")
    e = Parameter(0.8)
    h0 = Parameter(1.0, unit="m")
    c = Parameter(0.5, unit="1/s")
    h = State(start="h0", unit="m")
    v = State(start=0.0, unit="m/s")
    w = Variable(unit="m/s", doc="w + w^3 = v")
    bounces = Mode(0.0)

    def equations(self, x):
        return {"der(h) = v": x.der(x.h) - x.v, "der(v) = -g - c w": x.der(x.v) + x.g + x.c * x.w,
                "w + w^3 = v": x.w + x.w ** 3 - x.v}

    def transitions(self, x):
        return {"bounce": Transition(x.h, -1, reset={"v": -x.e * x.v},
                                     set={"bounces": x.bounces + 1})}


METRICS = {"w_max": {"max": "ball.w"}, "w_end": {"final": "ball.w"}, "h_end": {"final": "ball.h"}}


@pytest.fixture(scope="module")
def model():
    s = cd.System("dragball")
    s.add("ball", DragBall())
    m = s.compile()
    assert m.alg_names == ["ball.w"]
    return m


@pytest.mark.parametrize("method", ["replay", "tangents"])
@pytest.mark.parametrize("param", ["ball.e", "ball.h0", "ball.c"])
def test_sensitivity_through_a_reset_of_a_dae_matches_central_differences(model, param, method):
    """w jumps from -1.42 to 1.29 m/s at the bounce (0.46 s): its largest value is the one
    just after the reset, so the replay (and the tangents) must solve w again there; the
    replay kept w before the bounce and its integrator failed to start from it."""
    S = model.sensitivities(metrics=METRICS, wrt=[param], t_end=0.8, n_out=81, rtol=1e-10, atol=1e-12,
                            method=method)
    assert S.result.stats["transitions"] == 1
    assert S.values["w_max"] == pytest.approx(1.29, abs=0.01)
    d = 1e-4 * max(1.0, abs(model.defaults[param]))
    runs = [model.simulate(params={param: model.defaults[param] + h}, t_end=0.8, n_out=81,
                           rtol=1e-12, atol=1e-14, metrics=METRICS).metrics for h in (d, -d)]
    for name in METRICS:
        fd = (runs[0][name] - runs[1][name]) / (2 * d)
        assert S.gradient[name][param] == pytest.approx(fd, rel=1e-5, abs=1e-7), name
