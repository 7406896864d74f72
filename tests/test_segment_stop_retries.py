"""A segment's stop that came before the point past its crossing (a trial step longer than
the crossing clock's limit, which the clock counts whole) is integrated again once, past
the crossing (cedecouple.simulate.segment_stops.later_stops), and the integrands of an
integral metric, which take steps of their own, reach every point the states reached
(cedecouple.simulate.indicators): the run is the one without stops, bit for bit."""

import numpy as np

import cedecouple.simulate.indicators as indicators
import cedecouple.simulate.run as run_module
import cedecouple.simulate.simulator as simulator_module
from cedecouple.simulate.indicators import PAST_STEPS, SCALE, last_stop
from conftest import damped_touch_system
from test_indicator_states import stop_impact
from test_lookahead import assert_same, run_with_hints
from test_segment_stops import without_stops


def starts_of_advances(monkeypatch):
    """The start times [s] of every integration of a segment a run makes (a list that
    fills as the model runs)."""
    starts, advance = [], run_module.Run.advance

    def counted(self, segment, *args, **kwargs):
        starts.append(segment.start.t)
        return advance(self, segment, *args, **kwargs)

    monkeypatch.setattr(run_module.Run, "advance", counted)
    return starts


def test_a_stop_before_the_touch_is_integrated_again_once_past_it(monkeypatch):
    """The damped body's free flight crosses the touch (0.1116 s) in steps of ~12 ms, 20
    spacings of the 0.6 ms grid: the trial step across the touch passes the clock's
    limit (1.5 spacings) and ends the first integration before the touch's point. Integrated
    again with the limit raised by two of those steps, the segment stops past the touch:
    two integrations of the first segment (the stop, the one past it), not three (the
    stop, a stop a few points further that the same trial step ends again, the whole
    segment), and fewer steps than the run without stops (393 against 495; 571 before)."""
    model = damped_touch_system().compile()
    model.test_grid = np.linspace(0.0, 0.3, 501)
    with monkeypatch.context() as patch:  # the solver's counts read without stops too
        patch.setattr(run_module, "segment_stops", lambda run, segment: None)
        plain = run_with_hints(model, ())
        plain.stats.complete()
    starts = starts_of_advances(monkeypatch)
    stopped = run_with_hints(model, ())
    assert stopped.stats["stops_without_crossing"] == 1 and starts.count(0.0) == 2
    assert stopped.stats["nsteps"] < 0.9 * plain.stats["nsteps"]
    assert_same(stopped, plain)


def test_the_raised_limit_is_the_clock_s_own_plus_two_steps(monkeypatch):
    """The stops of the integration again: the first stop's rows, thresholds and t_stop,
    the clock's limit T raised by PAST_STEPS times the step the first stop's integration
    was taking where it wrote its last point (SCALE times [s])."""
    model = damped_touch_system().compile()
    model.test_grid = np.linspace(0.0, 0.3, 501)
    seen, later = [], indicators.integrate_points

    def recorded(sim, t0, pts, x, z, pe, settings, watch, stats, states, stops=None):
        out = later(sim, t0, pts, x, z, pe, settings, watch, stats, states, stops)
        if stops is not None:
            seen.append((np.array(stops), last_stop(sim)))
        return out

    monkeypatch.setattr(simulator_module, "integrate_points", recorded)
    run_with_hints(model, ())
    (first, (t_reached, step)), (again, _) = seen[:2]
    assert 0.105 < t_reached < 0.1116 and step > 10 * 6e-4  # long steps of the free flight
    assert np.array_equal(np.delete(first, -2), np.delete(again, -2))
    assert again[-2] == SCALE * (first[-2] / SCALE + PAST_STEPS * step)


def test_the_integrands_reach_every_point_the_states_reached(monkeypatch):
    """The body onto a stiff stop, an integral metric: the integrands' own integration
    stops where the states' did, and its steps, longer there than the states', used to end
    it a point or two short of the states' last point (a trial step past the states'
    first point not reached), which lost the point past the crossing. Each integrands'
    integration now reaches the states' points; the run is the one without stops."""
    model = stop_impact()
    model.test_grid = np.linspace(0.0, 0.03, 501)
    metrics = {"area": {"integral": "body.v"}, "top": {"max": "body.s"}}
    reached, integrands_to = [], indicators._integrands_to

    def recorded(sim, t0, pts, n, *args):
        q, both = integrands_to(sim, t0, pts, n, *args)
        if n < len(pts):
            reached.append((n, both))
        return q, both

    monkeypatch.setattr(indicators, "_integrands_to", recorded)
    stopped = run_with_hints(model, (), metrics=metrics)
    assert reached and all(both == n for n, both in reached)
    assert_same(stopped, without_stops(model, monkeypatch, metrics=metrics))
