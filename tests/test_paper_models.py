"""The paper's eight simulations: each model loads, compiles and simulates, and its
metrics agree with the paper's qualitative claims where cedecouple supports them (see
docs/paper-reproduction.md for every claim, including those it does not support)."""

from pathlib import Path

import numpy as np
import pytest

import cedecouple
from cedecouple.io.yamlio import simulation_options

PAPER = Path(__file__).resolve().parent.parent / "models" / "paper"
NAMES = ["hydraulic_small_object", "hydraulic_fixed_obstacle", "bistable_small_object",
         "bistable_fixed_obstacle"]
REQUIRED = {"detection_time", "peak_push_force", "peak_pull_force", "max_stroke"}


@pytest.fixture(scope="module")
def runs():
    out = {}
    for name in NAMES:
        system = cedecouple.load(PAPER / f"{name}.yaml")
        model = system.compile()
        for dt in (0.07, 0.01):
            out[(name, dt)] = model.simulate(params={"dead_time": dt}, **simulation_options(system))
    return out


def episodes(x, threshold):
    on = np.asarray(x) > threshold
    return int(np.sum(on[1:] & ~on[:-1]) + on[0])


@pytest.mark.parametrize("name", NAMES)
def test_every_model_defines_the_metrics_in_si(runs, name):
    r = runs[(name, 0.07)]
    expected = set(REQUIRED)
    expected |= {"object_final_velocity"} if "small" in name else set()
    expected |= {"peak_gas_pressure"} if "hydraulic" in name else set()
    assert expected <= set(r.metrics)
    assert r.metrics["peak_push_force"] >= 0 and r.metrics["peak_pull_force"] >= 0
    # the impact (0.2 m ahead) happens during the cruise: t = 0.3 s, resp. 0.925 s
    t_impact = 0.3 if "small" in name else 0.925
    assert t_impact < r.metrics["detection_time"] < t_impact + 0.02
    assert r.metrics["max_stroke"] >= 0.0015  # the sensor fired, so the stroke passed 1.5 mm


def test_hydraulic_small_object(runs):
    slow, fast = runs[("hydraulic_small_object", 0.07)], runs[("hydraulic_small_object", 0.01)]
    # 70 ms: the object ends faster than the impact speed; 10 ms: slower (Figs. 4a, 7a)
    assert slow.metrics["object_final_velocity"] > 1.0 > fast.metrics["object_final_velocity"]
    # the forward-stop peak pulls the robot, and more strongly than the impact pushes it
    assert slow.metrics["peak_pull_force"] > slow.metrics["peak_push_force"] > 5.0
    # the dead time does not change the first peak; the second is smaller with 10 ms
    assert fast.metrics["peak_push_force"] == pytest.approx(slow.metrics["peak_push_force"], rel=1e-6)
    assert fast.metrics["peak_pull_force"] < slow.metrics["peak_pull_force"]
    # the gas pressure peaks when the relative velocity of flange and gripper vanishes (Fig. 5)
    for r in (slow, fast):
        k = int(np.argmax(r["gas_pressure"]))
        rel = r["flange_velocity"] - r["gripper_velocity"]
        assert rel[k - 2] > 0 > rel[k + 2]
    # the gripper and the object move together after the impact (one contact episode)
    assert episodes(slow["contact.F"], 1e-3) == 1


def test_bistable_small_object(runs):
    slow, fast = runs[("bistable_small_object", 0.07)], runs[("bistable_small_object", 0.01)]
    # 70 ms: the slider crosses the neutral position and hits the back stop; the object
    # ends well above the impact speed and faster than with the hydraulic end-effector
    assert slow.metrics["min_slider_x"] < -0.0235 < 0
    assert slow.metrics["object_final_velocity"] > 1.2
    hyd = runs[("hydraulic_small_object", 0.07)]
    assert slow.metrics["object_final_velocity"] > hyd.metrics["object_final_velocity"]
    # the first gripper-object collision is no peak on the robot: only the spring force
    t_det = slow.events["effector.sensor.fired"]
    early = (slow.t > t_det - 0.005) & (slow.t < t_det + 0.02)
    assert slow["push_force"][early].max() < 5.0 < slow.metrics["peak_push_force"]
    # 10 ms: much slower object, smaller back-stop impulse, fewer impulses
    assert fast.metrics["object_final_velocity"] < 0.5 * slow.metrics["object_final_velocity"]
    assert fast.metrics["peak_push_force"] < 0.6 * slow.metrics["peak_push_force"]
    assert episodes(fast["push_force"], 5.0) < episodes(slow["push_force"], 5.0)


def test_hydraulic_fixed_obstacle(runs):
    for dt in (0.07, 0.01):
        r = runs[("hydraulic_fixed_obstacle", dt)]
        after = r.t > r.events["effector.sensor.fired"]
        assert r["contact.F"][after].min() > 0  # the gripper stays on the obstacle
        assert r["gripper_velocity"][r.t > r.events["effector.sensor.fired"] + dt].min() < 0
    fast = runs[("hydraulic_fixed_obstacle", 0.01)]
    # 10 ms: the force on the robot is only the pressure's (no end-stop impact)
    assert fast["effector.back_stop.F"].max() == 0.0 and fast.metrics["peak_push_force"] < 5.0


def test_bistable_fixed_obstacle(runs):
    slow, fast = runs[("bistable_fixed_obstacle", 0.07)], runs[("bistable_fixed_obstacle", 0.01)]
    # 70 ms: crosses the neutral position, is thrown onto the back stop: a large impulse
    assert slow.metrics["min_slider_x"] < 0 and slow.metrics["peak_push_force"] > 20.0
    # 10 ms: the slider never crosses the neutral position, no peak (Fig. 12)
    assert fast.metrics["min_slider_x"] > 0
    assert fast["effector.back_stop.F"].max() == 0.0
    # ... and the force is slightly smaller than with the hydraulic end-effector
    hyd = runs[("hydraulic_fixed_obstacle", 0.01)]
    assert fast.metrics["peak_push_force"] < hyd.metrics["peak_push_force"]
