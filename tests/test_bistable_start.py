"""The bi-stable paper models start at rest on the forward stop, the stop compressed by
the chevron's force, over the typical ranges of the chevron's geometry. The start is
solved by Newton's method from the start values (initial: steady); from the stop's edge
(the gripper's s0 = 0), the first step saw no stop and followed the chevron alone, and
where the chevron's force still rises with x at the stop (L0 >= 68 mm at H = 50 mm,
or H <= 35 mm at L0 = 62 mm) Newton went on to the unstable neutral point x = 0: the
gripper 23.5 mm behind its stop at t = 0, the sensor past its threshold (it never
fired), the robot pushing the obstacle with 893 N instead of 137 N. Checked against the
closed form of the equilibrium, k_fe d = N k_b (L0 - L) x / L at x = C1 + d."""

import math

import numpy as np
import pytest

import cedecouple as cd

MODELS = {"bistable_fixed_obstacle": 2.25e6, "bistable_small_object": 1e6}  # k_fe [N/m]


@pytest.fixture(scope="module", params=list(MODELS))
def paper(request):
    return request.param, cd.load(f"models/paper/{request.param}.yaml").compile()


def compression(k_fe, k_b, L0, H, C1):
    """The forward stop's compression d [m] at rest: k_fe d = k_b (L0 - L) x / L,
    x = C1 + d, L = sqrt(H^2 + x^2), by fixed-point iteration (a contraction: k_b << k_fe)."""
    d = 0.0
    for _ in range(60):
        x = C1 + d
        L = math.hypot(H, x)
        d = k_b * (L0 - L) * x / (L * k_fe)
    return d


GEOMETRIES = [(0.062, 0.05, 490.0, 0.0235), (0.07, 0.05, 490.0, 0.0235), (0.1, 0.05, 2000.0, 0.0235),
              (0.3, 0.15, 100.0, 0.1), (0.062, 0.03, 490.0, 0.0235), (0.02, 0.005, 1e5, 0.005)]


@pytest.mark.parametrize("L0, H, k_b, C1", GEOMETRIES)
def test_the_start_is_on_the_forward_stop(paper, L0, H, k_b, C1):
    name, model = paper
    params = {"effector.L0": L0, "effector.H": H, "effector.k_b": k_b, "effector.C1": C1, "effector.C2": C1}
    r = model.simulate(params=params, t_end=2e-3, dt=1e-3)
    d = compression(MODELS[name], k_b, L0, H, C1)
    assert -r["stroke"][0] == pytest.approx(d, rel=1e-9)
    assert r["slider_x"][0] == pytest.approx(C1 + d, rel=1e-12)
    assert abs(r["push_force"][0]) < 1e-9


def test_the_sensor_fires_with_a_long_spring():
    model = cd.load("models/paper/bistable_fixed_obstacle.yaml").compile()
    r = model.simulate(params={"dead_time": "120 ms", "effector.mu": 0.06, "effector.L0": "70 mm"})
    assert np.isfinite(r.metrics["detection_time"])
    assert r.metrics["detection_time"] == pytest.approx(0.93878, abs=1e-4)
    assert r.metrics["peak_push_force"] == pytest.approx(137.35, rel=1e-4)
