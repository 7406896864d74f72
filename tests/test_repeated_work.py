"""A run does not evaluate again what it has evaluated (the Python around the integrator,
docs/performance.md section 1): the conditions at a located crossing's search start and
at its restart point are the search's own for every later check (an earlier crossing
possible, a smooth root first, the crossings fired with it, the next segment's start),
and the time events are evaluated once per value of the discrete variables. The numbers
are those of the evaluations left out (tests/test_lookahead.py, benchmarks/paper_metrics.py
compare whole runs bit for bit)."""

import collections

import numpy as np
import pytest

from conftest import triggered_stop_system
from cedecouple.simulate.simulator import Simulator


def point(t, x, z, e) -> tuple:
    return (float(t),) + tuple(np.asarray(v, dtype=float).tobytes() for v in (x, z, e))


@pytest.fixture(scope="module")
def model():
    return triggered_stop_system().compile()


def counted_run(model, monkeypatch, **options):
    """A run of ``model`` and how often the conditions were evaluated at each point, the
    time events for each value of the discrete variables."""
    conditions, time_events = collections.Counter(), collections.Counter()
    evaluate, call_numeric = Simulator.conditions, Simulator.call_numeric

    def counted_conditions(self, t, x, z, p, e):
        conditions[point(t, x, z, e)] += 1
        return evaluate(self, t, x, z, p, e)

    def counted_call(self, f, *args):
        if f is self.model.f_time_events:
            time_events[np.asarray(args[1], dtype=float).tobytes()] += 1
        return call_numeric(self, f, *args)
    monkeypatch.setattr(Simulator, "conditions", counted_conditions)
    monkeypatch.setattr(Simulator, "call_numeric", counted_call)
    result = model.simulate(t_end=0.5, dt=1e-3, rtol=1e-8, atol=1e-10, **options)
    return result, conditions, time_events


@pytest.mark.parametrize("hints", [False, True], ids=["first run", "repeated run"])
def test_a_crossing_s_conditions_are_evaluated_once(model, monkeypatch, hints):
    if hints:
        model.simulate(t_end=0.5, dt=1e-3, rtol=1e-8, atol=1e-10)
    else:
        model.simulator.thread_cache("hints").clear()
    result, conditions, time_events = counted_run(model, monkeypatch)
    steps = result.plan.crossing_steps
    assert len(steps) >= 3  # the stop touched and left, the sensor fired
    knots = result.knots
    for s, step in enumerate(result.plan.steps):
        if step not in steps:
            continue
        # the search's own evaluation (and an excursion probe's, where one found the bracket)
        assert conditions[point(step.start.t, step.x0, step.z0, step.e0)] <= 2
        i = knots.refs.index(("after", s))
        assert knots.t[i] == step.time
        # the restart point, with the discrete variables the search had: the search's alone
        assert conditions[point(step.time, knots.X[i], knots.Z[i], step.e0)] == 1
    assert time_events and max(time_events.values()) == 1
