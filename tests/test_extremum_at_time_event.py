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
