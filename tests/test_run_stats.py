"""A run leaves the integrators' statistics out and fills them in when they are read
(cedecouple.simulate.stats): the counts must be those of a run that read them after every
integrator call, and a run whose statistics are never read must not read any."""

import numpy as np
import pytest

from conftest import charging_system, triggered_stop_system
from cedecouple.simulate import buffers
from cedecouple.simulate.run import Run
from cedecouple.simulate.stats import STAT_KEYS, RunStats


@pytest.fixture(scope="module", params=["triggered_stop", "charging"])
def model(request):
    system = triggered_stop_system() if request.param == "triggered_stop" else charging_system()
    return system.compile()


def read_as_it_goes(result):
    """The statistics of the same run made with the integrators' statistics read after
    every call (what every run did before)."""
    plan, sim = result.plan, result.simulator
    run = Run(sim, plan.p, plan.det, plan.is_out, plan.settings, exact=plan.exact, watch=result.watch,
              indicator_states=plan.indicator_states, solver_stats=True)
    run.integrate()
    return run.stats


@pytest.mark.parametrize("options", [{}, {"exact_plan": True}, {"indicator_states": True}])
def test_counts_filled_in_equal_those_read_as_the_run_goes(model, options):
    r = model.simulate(t_end=0.05, n_out=41, **options)
    assert isinstance(r.stats, RunStats) and not r.stats.solver
    reference = read_as_it_goes(r)
    assert reference["nsteps"] > 0 and reference["integrator_calls"] == r.stats["integrator_calls"]
    for k in STAT_KEYS:
        assert r.stats[k] == reference[k], k
    assert list(r.stats) == list(reference) + ["wall_time", "integrator", "rtol", "atol"]


def test_a_run_reads_no_solver_statistics_until_asked(model, monkeypatch):
    reads = []
    original = buffers.IntegratorCall.stats
    monkeypatch.setattr(buffers.IntegratorCall, "stats", lambda self: reads.append(1) or original(self))
    r = model.simulate(t_end=0.05, n_out=41)
    assert reads == [] and r.stats["integrator_calls"] > 0 and "nsteps" in r.stats
    assert r["t"].shape == r.t.shape and reads == []
    n = r.stats["nsteps"]  # the run is integrated again, reading them
    assert n > 0 and len(reads) == r.stats["integrator_calls"]
    assert r.stats["nsteps"] == n and len(reads) == r.stats["integrator_calls"]  # once


def test_every_way_of_reading_the_statistics_fills_them_in(model):
    ways = [dict, lambda s: s.items(), lambda s: list(s), lambda s: s.get("nfevals"), repr, len,
            lambda s: s == {}, lambda s: s.copy()]
    for way in ways:
        r = model.simulate(t_end=0.05, n_out=41)
        assert r.stats._fill is not None
        way(r.stats)
        assert r.stats._fill is None and all(k in dict.keys(r.stats) for k in STAT_KEYS)
    assert np.isfinite(float(r.stats["wall_time"]))
