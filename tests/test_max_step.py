"""``max_step`` [s] bounds every integrator step in seconds: the grid integrations', and
those of the integrators in scaled time (bridges to crossings, time events and probes;
ks stretches), whose tau in [0, 1] stands for a duration of their own."""

import numpy as np
import pytest

from conftest import damped_touch_system, triggered_stop_system
from cedecouple.simulate.plan import IntegratorSettings, spans
from test_dae_reset import DragBall

import cedecouple as cd


@pytest.mark.parametrize("max_step,span,expected", [(1e-4, 1e-3, 0.1), (2e-3, 1e-3, None),
                                                    (1e-3, 1e-3, None), (1e-4, None, None),
                                                    (None, 1e-3, None)])
def test_a_scaled_integrators_largest_step_is_max_step_over_its_span(max_step, span, expected):
    """tau in [0, 1] over at most ``span`` seconds: max_step / span of tau, so a bridge of
    T <= span steps at most T max_step / span <= max_step seconds; none where max_step
    covers the span, or without one; the run's own time keeps max_step itself."""
    s = IntegratorSettings(1e-8, 1e-10, max_step, bridge_span=span)
    assert s.scaled_options(span).get("max_step_size") == expected
    assert s.options().get("max_step_size") == (float(max_step) if max_step else None)


def test_the_spans_of_a_runs_points():
    """The largest spacing (the longest a bridge covers) and the run's length."""
    assert spans(np.array([0.0, 0.1, 0.3, 0.35])) == pytest.approx((0.2, 0.35), rel=1e-14)


def _dragball():
    s = cd.System("dragball")
    s.add("ball", DragBall())
    return s


@pytest.mark.parametrize("build,t_end", [(triggered_stop_system, 0.3), (damped_touch_system, 0.3),
                                         (_dragball, 2.0)])
def test_a_max_step_of_a_tenth_of_the_spacing_costs_about_the_steps_it_asks_for(build, t_end):
    """With max_step a tenth of the output spacing, a run needs at least t_end / max_step
    steps, and each of its bridges (to a crossing, a time event, a probe) about ten: the
    run takes at most that and its steps without max_step, with room (twice). Bridges
    used to take max_step as a fraction of their scaled time (1e-4 of tau: 10 000 steps
    each, whatever their length). The metrics stay those of the run without max_step,
    to its tolerance."""
    model = build().compile()
    grid = np.linspace(0.0, t_end, 101)
    spacing = t_end / 100
    free = model.simulate(t_eval=grid, rtol=1e-8, atol=1e-10)
    bounded = model.simulate(t_eval=grid, rtol=1e-8, atol=1e-10, max_step=spacing / 10)
    calls, steps = bounded.stats["integrator_calls"], bounded.stats["nsteps"]
    assert calls > bounded.stats["segments"]  # bridges besides the grid integrations
    needed = t_end / (spacing / 10) + 11 * calls  # each call covers at most one span
    assert steps <= 2 * (needed + free.stats["nsteps"])
    assert bounded.events.keys() == free.events.keys()
    for name, time in free.events.items():
        assert bounded.events[name] == pytest.approx(time, abs=1e-6)
    name = model.state_names[0]
    y0, y1 = np.asarray(free.values[name]), np.asarray(bounded.values[name])
    assert np.allclose(y1, y0, rtol=1e-5, atol=1e-6 * np.abs(y0).max())
