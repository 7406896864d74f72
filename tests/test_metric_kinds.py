"""The table of metric kinds: for every registered kind, the symbolic reduction on the
differentiable replay equals the numeric one on the Result, and its forward-AD gradient
equals central differences of simulations."""

import math

import casadi as ca
import numpy as np
import pytest

from cedecouple.analysis.metric_kinds import (KINDS, MetricKind, RunNeeds, SampledKind,
                                              metric_expression, register, sample_indices,
                                              unmet_needs)
from cedecouple.analysis.metrics import evaluate_metric, parse_metric
from cedecouple.analysis.sensitivity import build_graph
from cedecouple.errors import MetricWarning

from conftest import triggered_stop_system, value_of

TOL = dict(rtol=1e-10, atol=1e-12)
RUN = dict(t_end=0.5, n_out=1001, **TOL)
WRT = ["dead_time", "spring.c", "mass.m"]

#: one spec per registered kind (the test below fails for a kind without one); they run
#: over the trajectory of the triggered stop: time events, a sensor event, a contact switch
CASES = {
    "max": {"max": "stop.F"},
    "min": {"min": "mass.v", "window": [0.05, 0.5]},
    "final": {"final": "mass.s"},
    "initial": {"initial": "spring.f", "window": [0.2, 0.5]},
    "ks_max": {"ks_max": "spring.f", "sharpness": 0.05},
    "ks_min": {"ks_min": "mass.v", "sharpness": 5.0, "window": [0.1, 0.4]},
    "event": {"event": "sensor.fired"},
    "at_event": {"at_event": "sensor.fired", "of": "mass.v"},
    "at_time": {"at_time": "253.7 ms", "of": "spring.f"},
    # from the event (a crossing's knot) to a time between two samples (a bridge)
    "integral": {"integral": "stop.F", "after": "sensor.fired", "window": [0.0, 0.45371]},
}


@pytest.fixture(scope="module")
def model():
    return triggered_stop_system().compile()


@pytest.fixture(scope="module")
def run(model):
    r = model.simulate(exact_plan=True, metrics=CASES, **RUN)
    assert r.events["sensor.fired"] is not None and r.stats["switches"] >= 1
    return r


@pytest.fixture(scope="module")
def graph(model, run):
    return build_graph(model, run.plan)


@pytest.fixture(scope="module")
def sens(model):
    return model.sensitivities(metrics=CASES, wrt=WRT, **RUN)


def test_every_kind_has_a_case():
    assert set(CASES) == set(KINDS)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_symbolic_reduction_equals_the_numeric_one(model, run, graph, kind):
    metric = parse_metric(kind, CASES[kind])
    numeric = evaluate_metric(metric, run)
    assert math.isfinite(numeric)
    f = graph.function(kind, metric_expression(graph, run, metric))
    symbolic = float(f(model.parameter_vector()))
    assert symbolic == pytest.approx(numeric, rel=1e-12, abs=1e-14)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_undefined_metrics_are_nan_in_both(model, run, graph, kind):
    # a window after the end (sampled kinds) or an event that did not fire (the rest)
    spec = dict(CASES[kind])
    if isinstance(KINDS[kind], SampledKind):
        spec["window"] = [0.6, 0.7]
    elif KINDS[kind].target == "time":
        spec[kind] = 0.7
    else:
        run = _copy_without_event(run, "sensor.fired")
    metric = parse_metric(kind, spec)
    assert math.isnan(evaluate_metric(metric, run))
    assert math.isnan(float(ca.evalf(metric_expression(graph, run, metric))))


def _copy_without_event(result, name):
    from cedecouple.simulate.result import Result
    r = Result(result.t, result.values, {**result.events, name: None})
    return r


@pytest.mark.parametrize("param", WRT)
def test_gradients_equal_central_differences_for_every_kind(model, run, sens, param):
    # every kind is differentiable here: a max or min is the located extremum of the
    # continuous trajectory (its derivative: the variable's at the located time), an
    # integral the quadrature's
    p0 = sens.result.parameters[param]
    h = 1e-3 * abs(p0)
    rp = model.simulate(params={param: p0 + h}, metrics=CASES, **RUN)
    rm = model.simulate(params={param: p0 - h}, metrics=CASES, **RUN)
    for kind in CASES:
        fd = (rp.metrics[kind] - rm.metrics[kind]) / (2 * h)
        ad = sens.gradient[kind][param]
        noise = 1e-9 * max(abs(sens.values[kind]), 1e-3) / h
        assert abs(ad - fd) <= 2e-4 * abs(fd) + noise, (kind, param, ad, fd)


def test_a_new_kind_fits_in_one_place(model, run, graph):
    """A kind registered in the table is parsed, evaluated, replayed and differentiated
    with no change elsewhere (the mean of the selected samples, as an example)."""

    class Mean(SampledKind):
        name, doc = "test_mean", "mean of the selected samples"

        def reduce(self, metric, samples, result):
            return float(np.mean(samples))

        def reduce_symbolic(self, metric, row, idx, samples, shifts):
            return ca.sum2(ca.horzcat(*[row[int(k)] for k in idx])) / idx.size

    register(Mean)
    try:
        spec = {"test_mean": "mass.s", "window": [0.1, 0.3]}
        metric = parse_metric("m", spec)
        numeric = evaluate_metric(metric, run)
        idx = sample_indices(metric, run)
        assert numeric == pytest.approx(np.mean(run["mass.s"][run.is_sample][idx]), rel=1e-14)
        f = graph.function("m", metric_expression(graph, run, metric))
        assert float(f(model.parameter_vector())) == pytest.approx(numeric, rel=1e-12)
        S = model.sensitivities(metrics={"m": spec}, wrt=["spring.c"], **RUN)
        h = 0.4
        fd = (value_of(model.simulate(params={"spring.c": 400 + h}, **RUN), spec)
              - value_of(model.simulate(params={"spring.c": 400 - h}, **RUN), spec)) / (2 * h)
        assert S.gradient["m"]["spring.c"] == pytest.approx(fd, rel=1e-4)
    finally:
        del KINDS["test_mean"]


def test_a_kind_the_simulator_cannot_serve_is_refused_by_name(model):
    """A kind states what it needs from the run; the needs are checked against what the
    simulator provides (today: event states, any integral, any located extremum)."""

    class Integral(MetricKind):
        name, doc = "test_integral", "needs a quadrature"

        def run_needs(self, metric):
            return RunNeeds(quadratures=(metric.of,))

    register(Integral)
    try:
        metric = parse_metric("impulse", {"test_integral": "stop.F"})
        assert unmet_needs([metric]) == []
        # a simulator without quadratures would refuse it by name
        assert unmet_needs([metric], RunNeeds(event_values=True)) == [
            ("impulse", RunNeeds(quadratures=("stop.F",)))]
    finally:
        del KINDS["test_integral"]
    assert unmet_needs([parse_metric(k, s) for k, s in CASES.items()]) == []


def test_an_integral_without_knots_is_the_trapezoid_of_its_samples(tmp_path):
    """A model without states, or a result read back from its CSV, has nothing integrated
    along: the integral metric used to end in an AttributeError ('NoneType' object has no
    attribute 'located'), as the command line's simulate of such a model did."""
    from cedecouple import Result, System
    from cedecouple.library import Fixed, Position, Spring
    s = System("static")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=100.0))
    s.add("src", Position(function=lambda t: 0.01 * t))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "src.flange")
    s.metrics["impulse"] = {"integral": "spring.f"}
    result = s.compile().simulate(t_end=1.0, n_out=11)
    assert result.metrics["impulse"] == pytest.approx(0.5, rel=1e-12)  # int_0^1 100 * 0.01 t dt
    run = triggered_stop_system().compile().simulate(**RUN)
    path = tmp_path / "r.csv"
    run.to_csv(path)
    spec = parse_metric("i", {"integral": "mass.v", "window": [0.1, 0.4]})
    with pytest.warns(MetricWarning, match="'i' .integral. is evaluated on a Result read back"):
        back = evaluate_metric(spec, Result.from_csv(path))
    assert back == pytest.approx(evaluate_metric(spec, run), rel=1e-4)
