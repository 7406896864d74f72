"""A crossing caused by a time event's jump (a sensor on a signal that steps, a stuck
body under a stepped force) fires at the time event: its time is not the smooth root
that the sensitivities differentiate, so they refuse it by name instead of returning
d t / d threshold = 1 / rate (the truth is 0). A crossing after the jump, away from the
time event, keeps its exact gradient (closed form)."""

import casadi as ca
import pytest

import cedecouple as cd
from cedecouple import Component, Parameter
from cedecouple.core.ports import RealOutput
from cedecouple.errors import SimulationError
from cedecouple.library import Mass, ThresholdSensor

TOL = dict(rtol=1e-10, atol=1e-12)


class RampStep(Component):
    """y = a t + H for t >= t0, a t before (the jump is a time event)."""

    a = Parameter(1.0, unit="", doc="slope")
    H = Parameter(1.0, unit="", doc="height of the jump")
    t0 = Parameter(0.5, unit="s", doc="time of the jump")
    y = RealOutput("the signal")

    def time_events(self, x):
        return [x.t0]

    def equations(self, x):
        return {"y = a t + jump": x.y.u - (x.a * x.time + ca.if_else(x.time >= x.t0, x.H, 0))}


def watched(threshold: float, states: bool = True) -> cd.Model:
    s = cd.System("jump")
    s.add("src", RampStep())
    s.add("sensor", ThresholdSensor(threshold=threshold, direction="rising"))
    s.connect("src.y", "sensor.u")
    if states:
        s.add("body", Mass(v0=1.0))  # a state, so the run is integrated
    return s.compile()


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_a_sensor_fired_by_a_step_is_refused_by_name(method):
    """0.8 lies inside the jump at t0 = 0.5 (0.5 -> 1.5): the sensor fires at t0."""
    model = watched(0.8)
    r = model.simulate(t_end=1.0, n_out=11, **TOL)
    assert r.events["sensor.fired"] == pytest.approx(0.5, abs=1e-12)
    with pytest.raises(SimulationError, match=r"event 'sensor.fired' fires at t = 0.5 s, at the time event"):
        model.sensitivities(metrics={"t": {"event": "sensor.fired"}}, wrt=["sensor.threshold"],
                            t_end=1.0, n_out=11, method=method, **TOL)


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_a_crossing_after_the_jump_keeps_its_gradient(method):
    """1.8 is crossed by a t + H at t = (1.8 - H) / a = 0.8: d t / d threshold = 1 / a,
    d t / d a = -t / a, d t / d H = -1 / a, d t / d t0 = 0."""
    model = watched(1.8)
    S = model.sensitivities(metrics={"t": {"event": "sensor.fired"}},
                            wrt=["sensor.threshold", "src.a", "src.H", "src.t0"],
                            t_end=1.0, n_out=11, method=method, **TOL)
    g = S.gradient["t"]
    assert S.values["t"] == pytest.approx(0.8, abs=1e-12)
    assert g["sensor.threshold"] == pytest.approx(1.0, abs=1e-9)
    assert g["src.a"] == pytest.approx(-0.8, abs=1e-9)
    assert g["src.H"] == pytest.approx(-1.0, abs=1e-9)
    assert g["src.t0"] == pytest.approx(0.0, abs=1e-9)


def test_a_model_without_states_says_so():
    model = watched(1.8, states=False)
    with pytest.raises(SimulationError, match="has no states"):
        model.sensitivities(metrics={"t": {"event": "sensor.fired"}}, wrt=["sensor.threshold"],
                            t_end=1.0, n_out=11, **TOL)
