"""The tangent method (numeric forward sensitivities, plan step by plan step) against the
symbolic replay differentiated by CasADi, against central differences on a DAE model,
and its pieces against closed forms."""

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.analysis.metrics import evaluate_metrics
from cedecouple.analysis.tangents import direction_seeds, run_tangents
from cedecouple.library import AdiabaticGasChamber, Mass, Orifice, PressureSource

from conftest import triggered_stop_system
from test_sensitivity import SPECS, TOL

WRT = ["dead_time", "spring.c", "stop.c", "mass.m"]


@pytest.fixture(scope="module")
def model():
    return triggered_stop_system().compile()


def test_tangents_agree_with_the_replay(model):
    # Both integrate the same steps' sensitivity equations; they differ by the integrators'
    # own error on the sensitivities (the replay leaves them out of the error test, the
    # tangents include them), far below the tolerance of the central-difference checks
    opts = dict(metrics=SPECS, wrt=WRT, t_end=0.5, n_out=1001, **TOL)
    tangents = model.sensitivities(**opts)
    replay = model.sensitivities(method="replay", **opts)
    for name in SPECS:
        scale = max(abs(replay.gradient[name][p]) for p in WRT)
        for p in WRT:
            assert tangents.gradient[name][p] == pytest.approx(replay.gradient[name][p],
                                                               abs=1e-6 * scale + 1e-14), (name, p)


def test_state_tangents_equal_the_closed_form_of_a_free_mass():
    # a free mass: s = s0 + v0 t, so ds/dv0 = t at every detection point and dv/dv0 = 1
    # (the direction is scaled by |v0|, see direction_seeds)
    s = cd.System("free")
    s.add("mass", Mass(m=0.5, s0=0.1, v0=2.0))
    model = s.compile()
    r = model.simulate(t_end=0.3, n_out=31, **TOL)
    dP, scale = direction_seeds(model, ["mass.v0"], r.plan.p)
    tr = run_tangents(model, r.plan, dP)
    ks, kv = model.state_names.index("mass.s"), model.state_names.index("mass.v")
    assert tr.filled.all()
    np.testing.assert_allclose(tr.DX[:, ks, 0] / scale[0], r.plan.det, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(tr.DX[:, kv, 0] / scale[0], 1.0, rtol=1e-9)
    S = model.sensitivities(metrics={"s": {"final": "mass.s"}}, wrt=["mass.v0", "mass.s0", "mass.m"],
                            t_end=0.3, n_out=31, **TOL)
    assert S.gradient["s"]["mass.v0"] == pytest.approx(0.3, rel=1e-9)
    assert S.gradient["s"]["mass.s0"] == pytest.approx(1.0, rel=1e-9)
    assert abs(S.gradient["s"]["mass.m"]) < 1e-12


def _charging():
    s = cd.System("charge")
    s.add("src", PressureSource(p=2e5))
    s.add("orifice", Orifice(R_o=5e-4, q_lam=2e-6))
    s.add("gas", AdiabaticGasChamber(p0=1e5, V0=1e-4))
    s.connect("src.port", "orifice.port_a")
    s.connect("orifice.port_b", "gas.port")
    return s.compile()


def test_dae_gradients_match_central_differences():
    model = _charging()
    assert model.is_dae
    metrics = {"V_end": {"final": "gas.V"}, "q_mid": {"at_time": 0.25, "of": "orifice.q"},
               # IDAS with the integrand and its tangents as quadratures, a located extremum
               "inflow": {"integral": "orifice.q", "window": [0.0, 0.3337]},
               "q_min": {"min": "orifice.q", "window": [0.1234, 0.5]}}
    wrt = ["orifice.R_o", "gas.V0"]
    S = model.sensitivities(metrics=metrics, wrt=wrt, t_end=0.5, n_out=201, **TOL)
    for p in wrt:
        p0 = S.result.parameters[p]
        h = 1e-5 * p0
        rp = model.simulate(params={p: p0 + h}, t_end=0.5, n_out=201, **TOL)
        rm = model.simulate(params={p: p0 - h}, t_end=0.5, n_out=201, **TOL)
        vp = evaluate_metrics(rp, {k: ("", v) for k, v in metrics.items()})
        vm = evaluate_metrics(rm, {k: ("", v) for k, v in metrics.items()})
        for name in metrics:
            fd = (vp[name] - vm[name]) / (2 * h)
            assert S.gradient[name][p] == pytest.approx(fd, rel=1e-5, abs=1e-9 * abs(S.values[name]) / h), (name, p)


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_dae_gradients_at_the_start_match_central_differences(method):
    """The orifice's flow at t = 0 is the run's consistent value, not the start guess
    q = 0: its tangent is the implicit function's, dq = -A_q^-1 A_p dp. The tangents gave
    d q(0) / d R_o = 0 (a peak at the start, 0.0478 m^2/s by differences), and the replay
    started IDAS's sensitivities from the guess: IDA_LINESEARCH_FAIL."""
    model = _charging()
    metrics = {"q_start": {"at_time": 0.0, "of": "orifice.q"}, "q_peak": {"max": "orifice.q"},
               "V_end": {"final": "gas.V"}}
    wrt = ["orifice.R_o", "gas.V0", "src.p"]
    opts = dict(t_end=0.1, n_out=101, **TOL)
    S = model.sensitivities(metrics=metrics, wrt=wrt, method=method, **opts)
    for p in wrt:
        p0 = S.result.parameters[p]
        h = 1e-5 * p0
        vp, vm = (model.simulate(params={p: p0 + d * h}, metrics=metrics, **opts).metrics for d in (1, -1))
        for name in metrics:
            fd = (vp[name] - vm[name]) / (2 * h)
            assert S.gradient[name][p] == pytest.approx(fd, rel=1e-5, abs=1e-9 * abs(S.values[name]) / h), (name, p)
    assert S.gradient["q_start"]["orifice.R_o"] > 0.04  # m^2/s: a wider orifice, more flow


def test_a_sweep_adds_the_gradients_of_every_point(model):
    from cedecouple.analysis.sweep import gradient_column, sweep
    metrics = {"t_det": SPECS["t_det"], "x_end": SPECS["x_end"]}
    wrt = ["spring.c", "mass.m"]
    opts = dict(t_end=0.5, n_out=501, **TOL)
    res = sweep(model, grid={"spring.c": [350.0, 450.0]}, metrics=metrics, wrt=wrt, backend="serial",
                progress=False, **opts)
    assert not res.failed
    for row in res.rows:
        S = model.sensitivities(metrics=metrics, wrt=wrt, params={"spring.c": row["spring.c"]}, **opts)
        for name in metrics:
            assert row[name] == S.values[name]
            for p in wrt:
                assert row[gradient_column(name, p)] == pytest.approx(S.gradient[name][p], rel=1e-12)
    # and the gradient columns are the derivatives: fourth-order central differences of the
    # metric columns of tight runs (at the gradient's tolerance, the runs' own noise, ~2e-11 s
    # on the detection time after two contacts, and the second-order stencil's truncation,
    # ~4e-5, leave ~1e-4: no test of the gradient)
    h = 1e-3 * 400.0
    fd = sweep(model, grid={"spring.c": [400.0 + k * h for k in (-2, -1, 1, 2)]}, metrics=metrics,
               backend="serial", progress=False, **dict(opts, rtol=1e-12, atol=1e-14))
    mid = sweep(model, grid={"spring.c": [400.0]}, metrics=metrics, wrt=wrt, backend="serial",
                progress=False, **opts)
    for name in metrics:
        v = [row[name] for row in fd.rows]
        diff = (8.0 * (v[2] - v[1]) - (v[3] - v[0])) / (12.0 * h)
        assert mid.rows[0][gradient_column(name, "spring.c")] == pytest.approx(diff, rel=1e-5)


def test_located_extrema_and_integrals_have_tangents_that_agree_with_the_replay(model):
    # every metric kind (located max/min, integrals from an event to a point between
    # samples, ...) is differentiated by the tangents, on a plain run (no exact_plan), and
    # agrees with the replay of the exact run to the integrators' accuracy
    from test_metric_kinds import CASES, RUN
    wrt = ["dead_time", "spring.c", "mass.m"]
    tangents = model.sensitivities(metrics=CASES, wrt=wrt, **RUN)
    assert not tangents.result.plan.exact
    replay = model.sensitivities(metrics=CASES, wrt=wrt, method="replay", **RUN)
    assert replay.result.plan.exact
    for name in CASES:
        scale = max(abs(replay.gradient[name][p]) for p in wrt)
        assert scale > 0, name
        for p in wrt:
            assert tangents.gradient[name][p] == pytest.approx(replay.gradient[name][p],
                                                               abs=1e-6 * scale), (name, p)


def test_a_smooth_max_up_to_a_contact_switch_matches_central_differences(model):
    # the stop force jumps at the switch (Kelvin-Voigt: c d' at first touch); the stretch
    # of the ks integral that ends on the side before it stops short and finishes with a
    # trapezoid, in the value and in the tangents alike (else the second integration,
    # 1e-13 s from the root, can step past it into an exponentially large integrand)
    metrics = {"ks_stop": {"ks_max": "stop.F", "sharpness": 0.5}}
    S = model.sensitivities(metrics=metrics, wrt=WRT, t_end=0.5, n_out=1001, **TOL)
    for p in WRT:
        p0 = S.result.parameters[p]
        h = 1e-3 * abs(p0)
        v = [model.simulate(params={p: p0 + k * h}, metrics=metrics, t_end=0.5, n_out=1001,
                            **TOL).metrics["ks_stop"] for k in (1, -1)]
        fd = (v[0] - v[1]) / (2 * h)
        noise = 1e-9 * abs(S.values["ks_stop"]) / h
        assert abs(S.gradient["ks_stop"][p] - fd) <= 2e-4 * abs(fd) + noise, (p, S.gradient["ks_stop"][p], fd)


@pytest.mark.slow
def test_the_smooth_pull_force_of_the_paper_model_has_a_gradient():
    # regression: at rtol 1e-10 the stretch of the pull force's ks integral that ends just
    # before the forward stop's first touch (t = 0.429 s) stalled CVODES (CV_TOO_MUCH_WORK)
    # in the value at a perturbed design and in the tangents: the second integration
    # stepped past the root, where the stop force jumps and exp(5/N * F) explodes
    from pathlib import Path
    from cedecouple.io.yamlio import simulation_options
    system = cd.load(Path(__file__).resolve().parent.parent / "models/paper/hydraulic_small_object.yaml")
    model = system.compile()
    opts = simulation_options(system, rtol=1e-10, atol=1e-12)
    metrics = {"pull_ks": {"ks_max": "flange_force", "sharpness": 5.0}}
    S = model.sensitivities(metrics=metrics, wrt=["orifice_radius"], **opts)
    p0 = S.result.parameters["orifice_radius"]
    h = 1e-4 * p0
    v = [model.simulate(params={"orifice_radius": p0 + k * h}, metrics=metrics, **opts).metrics["pull_ks"]
         for k in (1, -1)]
    assert S.gradient["pull_ks"]["orifice_radius"] == pytest.approx((v[0] - v[1]) / (2 * h), rel=1e-4)
