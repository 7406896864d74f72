"""A window edge at a fixed time that the run reaches from a crossing's knot (no output
sample between the crossing and the edge): the point is at the fixed time, so its
gradient must not move with the crossing. Both methods used to bridge a fixed duration
from the knot, so the edge moved with the crossing's time: d/d threshold of a sensor that
feels nothing was y'(t1) dt*/d threshold instead of 0 (the integral of the position over
[0, 0.45] s, with the sensor at 0.41 s and samples every 0.1 s), and the other entries
were off by the same term. Closed forms of a body in free flight, s = s0 + v0 t. And an
edge on such a knot itself (a window that starts at a time event): the same, against
central differences."""

import math
from pathlib import Path

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.io.yamlio import simulation_options
from cedecouple.library import Mass, PositionSensor, ThresholdSensor

S0, V0, THRESHOLD = 0.05, 1.0, 0.46  # m, m/s, m: the sensor fires at t* = 0.41 s
T1 = 0.45  # s: a window edge 40 ms after the crossing, before the next sample (0.5 s)
WRT = ["body.s0", "body.v0", "sensor.threshold"]


@pytest.fixture(scope="module")
def flight():
    s = cd.System("flight")
    s.add("body", Mass(m=1.0, s0=S0, v0=V0))
    s.add("probe", PositionSensor())
    s.add("sensor", ThresholdSensor(threshold=THRESHOLD, direction="rising"))
    s.connect("body.flange_a", "probe.flange")
    s.connect("probe.s", "sensor.u")
    return s.compile()


def closed_forms():
    """(value, {parameter: gradient}) of each metric, s(t) = s0 + v0 t."""
    def ks(t0, t1, rho):  # (1/rho) log((1/T) int exp(rho s) dt) of the ramp
        a, b = rho * (S0 + V0 * t0), rho * (S0 + V0 * t1)
        return (b + math.log(-math.expm1(a - b) / (b - a))) / rho
    return {
        "integral_to_edge": ({"integral": "body.s", "window": [0.0, T1]},
                             S0 * T1 + V0 * T1 ** 2 / 2, {"body.s0": T1, "body.v0": T1 ** 2 / 2}),
        "integral_from_edge": ({"integral": "body.s", "window": [T1, 0.9]},
                               S0 * (0.9 - T1) + V0 * (0.9 ** 2 - T1 ** 2) / 2,
                               {"body.s0": 0.9 - T1, "body.v0": (0.9 ** 2 - T1 ** 2) / 2}),
        "max_at_edge": ({"max": "body.s", "window": [0.2, T1]}, S0 + V0 * T1,
                        {"body.s0": 1.0, "body.v0": T1}),
        "min_at_edge": ({"min": "body.s", "window": [T1, 0.9]}, S0 + V0 * T1,
                        {"body.s0": 1.0, "body.v0": T1}),
        "ks_to_edge": ({"ks_max": "body.s", "sharpness": 20.0, "window": [0.2, T1]},
                       ks(0.2, T1, 20.0), None),
    }


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_fixed_window_edges_past_a_crossing(flight, method):
    forms = closed_forms()
    specs = {name: spec for name, (spec, _, _) in forms.items()}
    S = flight.sensitivities(metrics=specs, wrt=WRT, method=method, t_end=1.0, dt=0.1,
                             rtol=1e-10, atol=1e-12)
    assert S.result.events["sensor.fired"] == pytest.approx(0.41, abs=1e-10)
    for name, (_, value, grads) in forms.items():
        assert S.values[name] == pytest.approx(value, rel=1e-8), name
        if grads is None:  # the ks aggregate: its closed form's central differences
            h = 1e-6
            ks = lambda s0, v0: (  # noqa: E731
                lambda a, b: (b + math.log(-math.expm1(a - b) / (b - a))) / 20.0)(
                20.0 * (s0 + v0 * 0.2), 20.0 * (s0 + v0 * T1))
            grads = {"body.s0": (ks(S0 + h, V0) - ks(S0 - h, V0)) / (2 * h),
                     "body.v0": (ks(S0, V0 + h) - ks(S0, V0 - h)) / (2 * h)}
        for p in WRT:
            expected = grads.get(p, 0.0)
            assert S.gradient[name][p] == pytest.approx(expected, abs=1e-7), (name, p)


MODEL = Path(__file__).resolve().parents[1] / "models" / "examples" / "stick_slip.yaml"

METRICS = {
    "travel": {"integral": "body.v", "window": [0.2, 1.6]},   # the body's travel, 0.2 to 1.6 s
    "slider_area": {"integral": "slider.s", "window": [0.2, 1.6]},
    "top_speed": {"ks_max": "body.v", "window": [0.2, 1.6], "sharpness": 50},
    "slider_at_brake": {"final": "slider.s", "window": [0.0, 0.2]},
    "body_at_brake": {"max": "body.s", "window": [0.0, 0.2]},  # at the edge: s(0.2), about 0
}


@pytest.fixture(scope="module")
def stick_slip():
    system = cd.load(MODEL)
    settings = simulation_options(system)
    settings.pop("metrics", None)
    return system.compile(), settings


def central_differences(model, settings, h=1e-4):
    tight = dict(settings, rtol=1e-11, atol=1e-13)
    up = model.simulate(params={"brake_time": 0.2 + h}, metrics=METRICS, **tight).metrics
    down = model.simulate(params={"brake_time": 0.2 - h}, metrics=METRICS, **tight).metrics
    return {k: (up[k] - down[k]) / (2 * h) for k in METRICS}


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_a_window_edge_on_a_time_event_does_not_move_with_it(stick_slip, method):
    """An edge on the knot itself (tau = 0): the stick-slip example brakes at brake_time
    = 0.2 s (a time event), windows start or end there. Before, the edge moved with the
    brake: d travel / d brake_time 0.5 instead of 2 (braking h later keeps the body at
    1 m/s h longer), the stuck slider's area 0.122 (minus its position at the brake)
    instead of about 0, the ks 2.5 instead of 9.9, the slider's position at the brake
    0.079 instead of about 0; central differences of rtol-1e-11 runs say so."""
    model, settings = stick_slip
    gradient = model.sensitivities(wrt=["brake_time"], metrics=METRICS, method=method, **settings).gradient
    fd = central_differences(model, settings)
    assert gradient["travel"]["brake_time"] == pytest.approx(fd["travel"], rel=1e-3)
    assert gradient["travel"]["brake_time"] == pytest.approx(2.0, rel=1e-3)
    assert gradient["top_speed"]["brake_time"] == pytest.approx(fd["top_speed"], rel=2e-2)
    for name in ("slider_area", "slider_at_brake"):  # the slider is stuck: about 0
        assert abs(gradient[name]["brake_time"]) < 1e-6 and abs(fd[name]) < 1e-6
    # braking h sooner takes 5 h^2 off the body's position at 0.2 s: both one-sided
    # derivatives 0 (the central difference 2.5 h), not v(0.2 s) = 1 m/s
    assert abs(gradient["body_at_brake"]["brake_time"]) < 1e-6 and abs(fd["body_at_brake"]) < 3e-4
