"""A run's variables are evaluated when first read (cedecouple.simulate.samples): the
numbers must be those of evaluating every variable at once, bit for bit, whichever way
and in whichever order they are read."""

import numpy as np
import pytest

from conftest import charging_system, triggered_stop_system
from cedecouple.errors import UnknownNameError
from cedecouple.simulate.samples import Samples, run_samples


def columns(result):
    kn = result.knots
    on = kn.shown_arr
    return kn.t[on], kn.X[on], kn.Z[on], result.plan.p, kn.E[on]


def all_at_once(result):
    """Every variable on the result's columns, by one mapped call of the model's f_vars."""
    return result.simulator.evaluate(*columns(result))


def fresh(result) -> Samples:
    """The result's variables again, none evaluated yet."""
    return run_samples(result.simulator, *columns(result))


@pytest.fixture(scope="module", params=["triggered_stop", "charging"])
def model(request):
    system = triggered_stop_system() if request.param == "triggered_stop" else charging_system()
    return system.compile()


def test_each_variable_read_alone_equals_the_evaluation_of_all(model, monkeypatch):
    monkeypatch.setattr(Samples, "ONE_BY_ONE", 10**6)  # every name through its own function
    r = model.simulate(t_end=0.05, n_out=41)
    assert isinstance(r.values, Samples)
    reference = all_at_once(r)
    assert list(r.values) == list(reference)
    for name in reversed(list(reference)):  # order must not matter
        assert np.array_equal(r[name], reference[name], equal_nan=True), name


def test_reading_many_names_evaluates_the_rest_together(model):
    r = model.simulate(t_end=0.05, n_out=41)
    reference = all_at_once(r)
    names = list(reference)
    few = names[:Samples.ONE_BY_ONE]
    samples = fresh(r)
    for name in few:
        samples[name]
    assert set(samples._cache) == set(few) and samples._every is not None
    if len(names) > len(few):
        assert np.array_equal(samples[names[-1]], reference[names[-1]], equal_nan=True)
        assert set(samples._cache) == set(names) and samples._every is None
    for name, values in fresh(r).items():
        assert np.array_equal(values, reference[name], equal_nan=True), name


def test_listing_and_unknown_names(model):
    r = model.simulate(t_end=0.05, n_out=41)
    with pytest.raises(UnknownNameError):
        r["no.such.variable"]
    samples = fresh(r)
    names = model.var_names + model.out_names
    assert len(samples) == len(names) and all(n in samples for n in names)
    assert "no.such.variable" not in samples
    with pytest.raises(KeyError):
        samples["no.such.variable"]
    assert samples._cache == {}  # none of that evaluated anything
    assert [v.shape for v in samples.values()] == [r.t.shape] * len(names)


@pytest.mark.parametrize("n", [1, 15, 16, 17, 40])
def test_the_conditions_on_points_are_each_points_own(model, n):
    """conditions_at (the conditions blocked and mapped, padded to whole blocks) gives
    f_cond at each point bit for bit, however many points fill the last block."""
    from cedecouple.simulate.samples import conditions_at
    r = model.simulate(t_end=0.3, n_out=61)
    kn, sim = r.knots, model.simulator
    ts, X, Z = kn.t[:n], kn.X[:n].T, kn.Z[:n].T
    G = conditions_at(sim, ts, X, Z, r.plan.p, kn.E[0])
    assert G.shape == (len(model.crossings), n)
    for k in range(n):
        own = np.asarray(model.f_cond(ts[k], X[:, k], Z[:, k], r.plan.p, kn.E[0])).ravel()
        assert G[:, k].tobytes() == own.tobytes()
