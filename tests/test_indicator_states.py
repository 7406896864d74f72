"""The condition indicators carried as states of the grid integrator (the default,
``indicator_states=True``; cedecouple.simulate.indicators) against quadrature indicators
(``indicator_states=False``, and every ``exact_plan`` run): the same crossings, however
brief, and the same results within the integration error; the metrics of a run and the
values of ``Model.sensitivities`` agree (bitwise with tangents, to the integration error
with the replay)."""

import os

import pytest

import cedecouple as cd
from cedecouple.library import Fixed, KelvinVoigtStop, Mass

HERE = os.path.dirname(os.path.abspath(__file__))
MODEL = os.path.join(HERE, "..", "models", "paper", "hydraulic_small_object.yaml")


def stop_impact():
    """A 0.01 kg body at 1 m/s onto a Kelvin-Voigt stop (k = 1e6 N/m, c = 5 N.s/m) 11.3 mm
    ahead: a touch switch at 11.3 ms and a contact of about 0.31 ms, between two samples
    of a 2 ms grid."""
    s = cd.System("stop_impact")
    s.add("body", Mass(m=0.01, s0=0.0, v0=1.0))
    s.add("stop", KelvinVoigtStop(k=1e6, c=5.0))
    s.add("wall", Fixed(s0=0.0113))
    s.connect("body.flange_b", "stop.flange_a")
    s.connect("stop.flange_b", "wall.flange")
    return s.compile()


def test_a_contact_between_two_samples_is_found_with_indicator_states():
    model = stop_impact()
    opts = dict(t_end=0.02, dt=2e-3, rtol=1e-10, atol=1e-12, metrics={})
    quad = model.simulate(indicator_states=False, **opts)
    fast = model.simulate(**opts)
    assert fast.plan.indicator_states and not quad.plan.indicator_states
    assert max(fast["stop.F"][fast.is_sample]) == 0.0  # no sample sees the contact
    assert fast.stats["switches"] == 1  # the touch, found between the samples at 10 and 12 ms
    touch = fast.t[~fast.is_sample]
    assert touch == pytest.approx([0.0113, 0.0113], abs=1e-12)  # 11.3 mm at 1 m/s
    # the rebound as with the quadrature indicators, and below 1 m/s (the damper)
    assert fast["body.v"][-1] == pytest.approx(quad["body.v"][-1], rel=1e-7)
    assert -1.0 < fast["body.v"][-1] < -0.5


def test_paper_metrics_agree_with_the_quadrature_indicators_within_the_integration_error():
    model = cd.load(MODEL).compile()
    tight = model.simulate(rtol=1e-12, atol=1e-14).metrics
    quad = model.simulate(indicator_states=False)
    fast = model.simulate()
    assert fast.plan.indicator_states and not quad.plan.indicator_states
    assert fast.stats["switches"] == quad.stats["switches"]
    for name, ref in tight.items():
        err_quad = abs(quad.metrics[name] - ref) / abs(ref)
        err_fast = abs(fast.metrics[name] - ref) / abs(ref)
        # both as close to the tight run as the tolerances allow (measured: <= 3.4e-6)
        assert err_fast <= 2e-5 and err_quad <= 2e-5, (name, err_quad, err_fast)
        assert fast.metrics[name] == pytest.approx(quad.metrics[name], rel=2e-6), name
    assert abs(fast.metrics["detection_time"] - tight["detection_time"]) < 1e-8  # [s]


def test_an_exact_plan_keeps_the_quadratures():
    model = cd.load(MODEL).compile()
    a = model.simulate(exact_plan=True, metrics={})
    b = model.simulate(exact_plan=True, indicator_states=False, metrics={})
    assert not a.plan.indicator_states
    assert (a["stroke"] == b["stroke"]).all()  # bitwise: the same integration


def test_simulated_metrics_and_tangent_sensitivity_values_are_bitwise_equal():
    """The default tangents differentiate the very run that simulate makes."""
    model = cd.load(MODEL).compile()
    metrics = model.simulate().metrics
    S = model.sensitivities(wrt=["orifice_radius"])
    assert S.result.plan.indicator_states
    assert S.values == metrics


@pytest.mark.slow
def test_replay_values_agree_with_the_simulated_metrics_to_the_integration_error():
    """The replay's exact-plan run integrates the indicators as quadratures, so its
    values agree with the default run's metrics to the integration error (measured:
    6.4e-7 relative at most, on the orifice energy) and its gradient with the tangents'
    to 5e-5 (the impulse on the robot)."""
    model = cd.load(MODEL).compile()
    metrics = model.simulate().metrics
    S = model.sensitivities(wrt=["orifice_radius"])
    R = model.sensitivities(wrt=["orifice_radius"], method="replay")
    assert not R.result.plan.indicator_states
    for name, value in metrics.items():
        assert R.values[name] == pytest.approx(value, rel=2e-6), name
        g_t, g_r = S.gradient[name]["orifice_radius"], R.gradient[name]["orifice_radius"]
        assert g_r == pytest.approx(g_t, rel=2e-4), name


def test_sensitivities_through_a_crossing_just_past_an_output_time_match_the_closed_form():
    """A body sliding to rest by friction at exactly t = v0 m / F_Coulomb = 1.8 s, an output
    time: with indicator states the transition is located 2 ulps past the sample, whose
    state is then the far side of it (once counted twice, an index error of the gradient).
    d s_end / d v0 = v0 m / F_Coulomb = 1.8 at v0 = 0.9, for both kinds of indicators."""
    from test_hybrid_friction import sliding_body
    for states in (True, False):
        S = sliding_body().sensitivities(
            metrics={"s_end": {"final": "body.s"}}, wrt=["body.v0"], t_end=3.0, n_out=301,
            params={"body.v0": 0.9, "body.smax": 5.0}, rtol=1e-11, atol=1e-13, indicator_states=states)
        assert S.result.is_sample.sum() == 301
        assert S.gradient["s_end"]["body.v0"] == pytest.approx(1.8, rel=1e-7)
