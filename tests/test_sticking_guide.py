"""The bi-stable end-effector with the sticking guide (NormalForceStickSlip): its runs do
not depend on the output grid (against a 10 us-output run of the same model), and the
table of docs/paper-reproduction.md is the one examples/sticking_guide.py prints."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "examples"))
try:
    import sticking_guide as sg
finally:
    sys.path.pop(0)

#: metric agreement between output grids (relative, with a floor of the metric's scale)
METRIC_TOL = 1e-3
#: event times [s]
EVENT_TOL = 1e-7


@pytest.fixture(scope="module")
def variant(tmp_path_factory):
    return sg.sticking_models(tmp_path_factory.mktemp("sticking"))


def run(folder, name, dead_time, **grid):
    return sg.run(folder, name, dead_time, **grid)


def assert_same_metrics(r, ref, label):
    for name, value in ref.metrics.items():
        got = r.metrics[name]
        if name == "detection_time":
            assert abs(got - value) <= EVENT_TOL, f"{label} {name}: {got!r} vs {value!r}"
        else:
            scale = max(abs(value), 1e-3)   # mm, mm/s, mN: the metrics' resolution
            assert abs(got - value) <= METRIC_TOL * scale, f"{label} {name}: {got!r} vs {value!r}"


def test_sticking_guide_fires_the_sensor_at_the_impact_on_any_grid(variant):
    """The sensor fired at 5 ms (1 ms output) or 69.5 ms (default output) when the
    stuck slider's rounding-level velocity (1e-19 m/s) started a slide and the bridge
    did not see that crossing (the first crossing of the model, the sensor, was taken
    instead). Now: at the impact, as with the smooth law, on two grids."""
    coarse = run(variant, "bistable_small_object", 0.07, dt=1e-3)
    default = run(variant, "bistable_small_object", 0.07)
    assert coarse.metrics["detection_time"] == pytest.approx(0.3027, abs=1e-4)
    assert_same_metrics(coarse, default, "1 ms vs default")
    # the guide's rounding never starts a slide: the start transitions fire at t = 0 only
    starts = [s.at.t if hasattr(s, "at") else s.time for s in coarse.plan.steps
              if getattr(s, "crossing", None) is not None and ".start_" in s.crossing.name]
    assert all(t == 0.0 for t in starts), starts


@pytest.mark.slow
@pytest.mark.parametrize("dead_time", sg.DEAD_TIMES)
@pytest.mark.parametrize("name", sg.BISTABLE)
def test_sticking_guide_metrics_do_not_depend_on_the_output_grid(variant, name, dead_time):
    """Every metric from 1 ms, 0.5 ms, 0.1 ms and the file's default output agrees with a
    10 us-output run to 1e-3 (event times to 1e-7 s)."""
    ref = run(variant, name, dead_time, dt=1e-5)
    for grid in (dict(dt=1e-3), dict(dt=5e-4), dict(dt=1e-4), dict()):
        assert_same_metrics(run(variant, name, dead_time, **grid), ref, f"{name} {dead_time} {grid}")


@pytest.mark.slow
def test_the_documented_table_is_the_scripts(variant):
    doc = (ROOT / "docs" / "paper-reproduction.md").read_text()
    assert sg.markdown(sg.comparison(variant)) in doc


def test_a_start_held_by_stiction_is_not_called_an_unstable_rest(variant):
    """The gripper held on its stop by the sticking guide: the linearisation of its steady
    start has a rate of 5.9e-8 1/s, the rounding of the hold, not a rest it leaves (it
    warned "an unstable rest"); a disturbance would grow by 3e-8 over the run."""
    import warnings
    from cedecouple.errors import StartWarning
    with warnings.catch_warnings():
        warnings.simplefilter("error", StartWarning)
        r = run(variant, "bistable_small_object", 0.07)
    assert r.events["effector.sensor.fired"] is not None
