"""``final``, ``initial`` and ``at_time`` are values of the continuous trajectory at one
time (the span's end, its start, the given time), not of the output samples: the same on
every output grid, with the gradient of the variable at that time. They used to be the
last / first output sample in the span and the linear interpolation between samples
(``initial`` after a sensor event read the first sample after it, up to an output
interval later). Closed forms of a body under a constant force, s = s0 + v0 t + a t^2 / 2,
with a sensor at s = threshold that feels nothing."""

import math

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.analysis.metrics import evaluate_metric, parse_metric
from cedecouple.library import ConstantForce, Mass, PositionSensor, ThresholdSensor

S0, V0, A, THRESHOLD = 0.05, 1.0, 2.0, 0.5  # m, m/s, m/s^2 (1 kg, 2 N), m
T_FIRE = (-V0 + math.sqrt(V0 ** 2 + 2 * A * (THRESHOLD - S0))) / A  # 0.3708 s
WRT = ["body.s0", "body.v0", "push.F", "sensor.threshold"]


@pytest.fixture(scope="module")
def pushed():
    s = cd.System("pushed")
    s.add("body", Mass(m=1.0, s0=S0, v0=V0))
    s.add("push", ConstantForce(F=A))
    s.add("probe", PositionSensor())
    s.add("sensor", ThresholdSensor(threshold=THRESHOLD, direction="rising"))
    s.connect("push.flange", "body.flange_a")
    s.connect("body.flange_a", "probe.flange")
    s.connect("probe.s", "sensor.u")
    return s.compile()


def position(t):
    """(s, {parameter: ds/dparameter}) at a fixed time t [s]."""
    return S0 + V0 * t + A * t ** 2 / 2, {"body.s0": 1.0, "body.v0": t, "push.F": t ** 2 / 2}


def closed_forms():
    """(spec, value, gradient) of each metric."""
    v_fire = V0 + A * T_FIRE  # the speed at the sensor: d t*/dp = -(ds/dp at t*) / v
    dt_fire = {p: -g / v_fire for p, g in position(T_FIRE)[1].items()}
    dt_fire["sensor.threshold"] = 1 / v_fire
    speed_after = {"body.v0": 1 + A * dt_fire["body.v0"], "body.s0": A * dt_fire["body.s0"],
                   "push.F": T_FIRE + A * dt_fire["push.F"], "sensor.threshold": A * dt_fire["sensor.threshold"]}
    return {
        "at_time": ({"at_time": 0.4321, "of": "body.s"}, *position(0.4321)),
        "final_in_window": ({"final": "body.s", "window": [0.0, 0.4321]}, *position(0.4321)),
        "final": ({"final": "body.s"}, *position(1.0)),
        "initial_in_window": ({"initial": "body.s", "window": [0.1234, 0.9]}, *position(0.1234)),
        "initial_after_event": ({"initial": "body.v", "after": "sensor.fired"}, v_fire, speed_after),
        "initial_after_event_s": ({"initial": "body.s", "after": "sensor.fired"}, THRESHOLD,
                                  {"sensor.threshold": 1.0}),
    }


@pytest.mark.parametrize("dt", [1e-3, 0.1, 0.25])
def test_values_do_not_depend_on_the_output_grid(pushed, dt):
    forms = closed_forms()
    r = pushed.simulate(t_end=1.0, dt=dt, rtol=1e-10, atol=1e-12,
                        metrics={name: spec for name, (spec, _, _) in forms.items()})
    for name, (_, value, _) in forms.items():
        assert r.metrics[name] == pytest.approx(value, rel=1e-9, abs=1e-12), name


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_gradients_are_those_at_the_time(pushed, method):
    forms = closed_forms()
    S = pushed.sensitivities(metrics={name: spec for name, (spec, _, _) in forms.items()}, wrt=WRT,
                             method=method, t_end=1.0, dt=0.1, rtol=1e-10, atol=1e-12)
    for name, (_, value, grads) in forms.items():
        assert S.values[name] == pytest.approx(value, rel=1e-9), name
        for p in WRT:
            assert S.gradient[name][p] == pytest.approx(grads.get(p, 0.0), abs=1e-7), (name, p)


def test_a_result_without_knots_keeps_the_samples(pushed, tmp_path):
    """A Result read from a file has no knots: the samples' reductions, as before."""
    r = pushed.simulate(t_end=1.0, dt=0.1, rtol=1e-10, atol=1e-12)
    r.to_csv(tmp_path / "run.csv")
    back = cd.Result.from_csv(tmp_path / "run.csv")
    assert getattr(back, "knots", None) is None
    on = np.ones(len(back.t), dtype=bool) if back.is_sample is None else np.asarray(back.is_sample)
    times, samples = np.asarray(back.t)[on], np.asarray(back["body.s"])[on]
    at = evaluate_metric(parse_metric("x", {"at_time": 0.4321, "of": "body.s"}), back)
    assert at == pytest.approx(float(np.interp(0.4321, times, samples)), rel=1e-12)
    first = evaluate_metric(parse_metric("y", {"initial": "body.s", "window": [0.1234, 0.9]}), back)
    assert first == pytest.approx(float(samples[times >= 0.1234][0]), rel=1e-12)
