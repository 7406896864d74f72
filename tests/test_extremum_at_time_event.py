"""A located max at a time event where its variable has a kink: the braked body of
models/examples/stick_slip.yaml (2 kg, 1 m/s, pushed by 5 N, braked by 20 N from
brake_time on) is fastest at the brake, v* = 1 + 2.5 brake_time m/s, so
dv*/d brake_time = 2.5 m/s^2 and dv*/d push = brake_time / 2 kg. Just before the brake
the right-hand side, evaluated at t = brake_time, already brakes: the search took that
jump of dv/dt for an interior root 1e-13 s before the knot, at a fixed time from the
output sample before it, and both methods gave dv*/d brake_time = 0."""

from pathlib import Path

import pytest

import cedecouple as cd

MODEL = Path(__file__).resolve().parents[1] / "models" / "examples" / "stick_slip.yaml"


@pytest.fixture(scope="module")
def model():
    return cd.load(MODEL).compile()


@pytest.mark.parametrize("method", ["tangents", "replay"])
@pytest.mark.parametrize("brake_time,grid", [(0.2, {"dt": 1e-3}), (0.2005, {"dt": 1e-3}),
                                             (0.2, {"n_out": 7})])
def test_max_at_a_time_event_moves_with_it(model, method, brake_time, grid):
    S = model.sensitivities(metrics={"top_speed": {"max": "body.v"}}, wrt=["brake_time", "push"],
                            params={"brake_time": brake_time}, method=method, t_end=1.0,
                            rtol=1e-10, atol=1e-12, **grid)
    assert S.values["top_speed"] == pytest.approx(1 + 2.5 * brake_time, abs=1e-8)
    assert S.gradient["top_speed"]["brake_time"] == pytest.approx(2.5, rel=1e-7)
    assert S.gradient["top_speed"]["push"] == pytest.approx(brake_time / 2, rel=1e-7)


# A window edge on the brake's time (brake_time = 0.2 s). The brake acts from t >= 0.2 s,
# so a window that starts there sees the braked law at its start, and the left limit
# just before the brake lies outside it. A window that ends there sees the body at its
# fastest at its end, v = 1.5 m/s on both sides, whose max is not differentiable in
# brake_time: it rises at 2.5 m/s^2 to the left and not at all to the right (the window
# ends before a later brake). The fixed end then takes the law before the brake (its
# right one-sided derivative, 0); it took the braked law, whose d/d brake_time of 10 is
# neither side's.
EDGE_METRICS = {
    "braked_max_accel": {"max": "body.a", "window": [0.2, 0.5]},  # -7.5 to the stop, then 0
    "pedal_min_braked": {"min": "pedal.y.u", "window": [0.2, 0.3]},  # 1 throughout
    "top_speed_to_brake": {"max": "body.v", "window": [0.0, 0.2]},  # 1 + 2.5 * 0.2
    # v at the brake: 1 + 2.5 bt - 7.5 (0.2 - bt) for bt < 0.2 (slope 10), 1.5 after (0)
    "speed_at_window_end": {"final": "body.v", "window": [0.1, 0.2]},
    "speed_at_window_start": {"initial": "body.v", "window": [0.2, 0.5]},
    "speed_gain_to_brake": {"integral": "body.a", "window": [0.1, 0.2]},
}
KINKED = ("speed_at_window_end", "speed_at_window_start", "speed_gain_to_brake")


@pytest.fixture(scope="module")
def brake_on_edges(model):
    run = lambda bt: model.simulate({"brake_time": bt}, t_end=1.0, rtol=1e-10, atol=1e-12, dt=1e-3,
                                    metrics=EDGE_METRICS).metrics
    return {d: run(0.2 + d) for d in (-1e-4, 0.0, 1e-4)}


def test_a_window_that_starts_on_a_time_event_sees_the_law_after_it(brake_on_edges):
    at = brake_on_edges[0.0]
    assert at["braked_max_accel"] == pytest.approx(0.0, abs=1e-9)  # was 2.5, the left limit
    assert at["pedal_min_braked"] == 1.0  # was 0
    assert at["top_speed_to_brake"] == pytest.approx(1.5, abs=1e-9)


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_a_max_at_a_window_end_on_a_time_event_has_a_one_sided_gradient(model, brake_on_edges, method):
    S = model.sensitivities(metrics=EDGE_METRICS, wrt=["brake_time"], method=method, t_end=1.0,
                            rtol=1e-10, atol=1e-12, dt=1e-3)
    h = 1e-4
    right = {k: (brake_on_edges[h][k] - brake_on_edges[0.0][k]) / h for k in EDGE_METRICS}
    left = (brake_on_edges[0.0]["top_speed_to_brake"] - brake_on_edges[-h]["top_speed_to_brake"]) / h
    assert left == pytest.approx(2.5, rel=1e-6) and right["top_speed_to_brake"] == pytest.approx(0, abs=1e-7)
    assert S.gradient["top_speed_to_brake"]["brake_time"] == pytest.approx(0.0, abs=1e-9)  # was 10
    for k in ("braked_max_accel", "pedal_min_braked"):
        assert S.values[k] == pytest.approx(brake_on_edges[0.0][k], abs=1e-12)
        assert S.gradient[k]["brake_time"] == pytest.approx(0.0, abs=1e-9)
    for k in KINKED:  # the left one-sided derivative, 10 (the right one is 0)
        assert right[k] == pytest.approx(0.0, abs=1e-7)
        assert S.gradient[k]["brake_time"] == pytest.approx(10.0, rel=1e-7)
        left_k = (brake_on_edges[0.0][k] - brake_on_edges[-h][k]) / h
        assert left_k == pytest.approx(10.0, rel=1e-6)
