"""Integrating ahead to the crossing the previous run found (cedecouple.simulate.lookahead)
must not change a run: with any hints, right, wrong or none, every number of the result
is the same bit for bit, only the integration work differs."""

import numpy as np
import pytest

import cedecouple as cd
from conftest import damped_touch_system, triggered_stop_system
from cedecouple.simulate.plan import ActionStep, CrossingStep
from test_dae_reset import DragBall

#: the model and its output grid [s]: time events, a state event and switches (ODE); a
#: switch; transitions of a DAE (IDAS), the ball bouncing at 0.46 s and after
CASES = {"triggered_stop": (triggered_stop_system, np.linspace(0.0, 0.3, 301)),
         "damped_touch": (damped_touch_system, np.linspace(0.0, 0.3, 601)),
         "dragball_dae": (None, np.linspace(0.0, 2.0, 401))}


def dragball():
    s = cd.System("dragball")
    s.add("ball", DragBall())
    return s


@pytest.fixture(scope="module", params=list(CASES))
def model(request):
    build, grid = CASES[request.param]
    m = (dragball() if request.param == "dragball_dae" else build()).compile()
    m.test_grid = grid
    return m


def run_with_hints(model, hints, **options):
    model.simulator.thread_cache("hints")["last"] = tuple(hints)
    return model.simulate(t_eval=model.test_grid, **options)


def assert_same(a, b):
    assert np.array_equal(a.t, b.t) and a.events == b.events
    assert list(a.values) == list(b.values)
    for name, values in a.values.items():
        assert np.array_equal(values, b[name], equal_nan=True), name
    assert a.event_values == b.event_values and a.metrics == b.metrics
    assert np.array_equal(a.plan.XS, b.plan.XS) and len(a.plan.steps) == len(b.plan.steps)
    for sa, sb in zip(a.plan.steps, b.plan.steps):
        assert type(sa) is type(sb)
        if isinstance(sa, ActionStep):  # a transition fired where it became watched: no start
            assert sa.at == sb.at and np.array_equal(sa.x0, sb.x0) and np.array_equal(sa.e0, sb.e0)
            continue
        assert sa.start == sb.start
        if isinstance(sa, CrossingStep):
            assert sa.duration == sb.duration and np.array_equal(sa.x0, sb.x0)


@pytest.mark.parametrize("options", [{}, {"indicator_states": False}, {"exact_plan": True}])
def test_hints_change_no_number(model, options):
    plain = run_with_hints(model, (), **options)
    crossings = [s.time for s in plain.plan.steps if isinstance(s, CrossingStep)]
    assert crossings and plain.stats["lookaheads"] == 0
    right = run_with_hints(model, crossings, **options)
    assert right.stats["lookaheads"] > 0  # the look-ahead was made
    assert_same(plain, right)
    # crossings expected where there are none, or too late: the segment integrated in full
    wrong = run_with_hints(model, [t + 0.004 for t in crossings] + [0.001, 0.0213, 0.1], **options)
    assert_same(plain, wrong)
    # the solver's counts filled in later are those of the run as it was made
    assert right.stats["nsteps"] == run_with_hints(model, crossings, **options).stats["nsteps"]


def test_a_run_leaves_its_crossings_as_the_next_runs_hints(model):
    r = run_with_hints(model, ())
    assert model.simulator.thread_cache("hints")["last"] == tuple(
        s.time for s in r.plan.steps if isinstance(s, CrossingStep))
    assert r.plan.hints == ()


def test_hints_change_no_number_with_integral_metrics(model):
    """A run with an integral metric integrates its integrand in a second,
    error-controlled integration: integrated ahead too, the knots' quadratures, the
    metrics and every sample stay bit for bit those of the run without a look-ahead."""
    s, v = model.state_names[:2]
    metrics = {"area": {"integral": v}, "top": {"max": s}, "low": {"min": v}}
    plain = run_with_hints(model, (), metrics=metrics)
    crossings = [st.time for st in plain.plan.steps if isinstance(st, CrossingStep)]
    right = run_with_hints(model, crossings, metrics=metrics)
    assert right.stats["lookaheads"] > 0
    assert_same(plain, right)
    assert np.array_equal(plain.knots.Q, right.knots.Q) and np.array_equal(plain.knots.t, right.knots.t)
    assert plain.knots.Q.shape[1] > 1 and all(np.isfinite(list(plain.metrics.values())))


def test_hints_a_hair_late_are_the_crossings_the_segments_start_on():
    """Hints from a run of other steps (quadrature indicators after indicator states: the
    hydraulic file's crossings 1e-10 s apart): a hint just past a segment's start is the
    crossing the segment starts on, not one to come. Hints 2e-10 s late give the look-aheads
    and steps of exact hints (before: each segment after a touch integrated 2 points ahead,
    found nothing there and stopped by itself, 3181 steps instead of 2862), the same run."""
    from pathlib import Path
    model = cd.load(Path(__file__).resolve().parents[1] / "models" / "paper" / "hydraulic_small_object.yaml").compile()
    model.test_grid = np.linspace(0.0, 0.55, 1101)
    plain = run_with_hints(model, ())
    crossings = [s.time for s in plain.plan.steps if isinstance(s, CrossingStep)]
    exact = run_with_hints(model, crossings)
    late = run_with_hints(model, [t + 2e-10 for t in crossings])
    assert late.stats["stops_past_crossing"] == exact.stats["stops_past_crossing"] == 0
    assert late.stats["lookaheads"] == exact.stats["lookaheads"] > 0
    assert late.stats["nsteps"] == exact.stats["nsteps"]
    assert_same(exact, late)
    assert_same(plain, late)
