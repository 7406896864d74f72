"""ks_max / ks_min as time integrals: (1/rho) log((1/T) int exp(rho y) dt) over the window,
independent of the output grid; checked against closed forms (a harmonic oscillator, a
ramp), a fine-output run and central differences of tight-tolerance runs."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.special import i0e, i1e

import cedecouple as cd
from cedecouple.library import Fixed, Mass, Spring

from test_exact import TIGHT, hunt_crossley_wall

MODELS = Path(__file__).resolve().parents[1] / "models" / "paper"
OMEGA = 20.0  # rad/s: k = 400 N/m, m = 1 kg
PERIOD = 2 * math.pi / OMEGA


@pytest.fixture(scope="module")
def oscillator():
    """x = A cos(20 t), undamped, A = 0.1 m (a parameter)."""
    s = cd.System("oscillator")
    A = s.parameter("A", 0.1, unit="m")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=400.0))
    s.add("mass", Mass(m=1.0, s0=A))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    return s.compile()


def log_i0(x):
    return math.log(i0e(x)) + x


def test_ks_of_a_cosine_over_whole_periods_is_the_bessel_closed_form(oscillator):
    # (1/T) int_0^T exp(rho A cos(w t)) dt = I0(rho A) over whole periods
    rho, A = 50.0, 0.1  # 1/m
    specs = {"ks": {"ks_max": "mass.s", "sharpness": rho},
             "ks_min": {"ks_min": "mass.s", "sharpness": rho},
             "ks_win": {"ks_max": "mass.s", "sharpness": rho, "window": [PERIOD, 3 * PERIOD]}}
    r = oscillator.simulate(t_end=3 * PERIOD, n_out=7, metrics=specs, **TIGHT)
    # to the integrator's accuracy (at rtol 1e-10 the phase drifts by ~3e-9 over 3 periods)
    assert r.metrics["ks"] == pytest.approx(log_i0(rho * A) / rho, rel=3e-8)
    assert r.metrics["ks_min"] == pytest.approx(-log_i0(rho * A) / rho, rel=3e-8)
    assert r.metrics["ks_win"] == pytest.approx(log_i0(rho * A) / rho, rel=3e-8)
    # its gradient: d/dA (1/rho) log I0(rho A) = I1(rho A) / I0(rho A)
    S = oscillator.sensitivities(metrics=specs, wrt=["A"], t_end=3 * PERIOD, n_out=7, **TIGHT)
    bessel = i1e(rho * A) / i0e(rho * A)
    assert S.gradient["ks"]["A"] == pytest.approx(bessel, rel=1e-6)
    assert S.gradient["ks_min"]["A"] == pytest.approx(-bessel, rel=1e-6)
    assert S.gradient["ks_win"]["A"] == pytest.approx(bessel, rel=1e-6)


def test_ks_of_a_ramp():
    """A free body at 2 m/s: y = 2 t, (1/rho) log((exp(rho v T) - 1) / (rho v T))."""
    s = cd.System("coasting")
    s.add("body", Mass(m=1.0, s0=0.0, v0=2.0))
    model = s.compile()
    rho, v, t0, t1 = 3.0, 2.0, 0.25, 1.0
    r = model.simulate(t_end=1.0, n_out=3, metrics={
        "ks": {"ks_max": "body.s", "sharpness": rho, "window": [t0, t1]}}, **TIGHT)
    a, b = rho * v * t0, rho * v * t1
    expected = (b + math.log((1 - math.exp(a - b)) / (b - a))) / rho
    assert r.metrics["ks"] == pytest.approx(expected, rel=1e-9)


SPECS = {"ks_F": {"ks_max": "contact.F", "sharpness": 1.0},        # 1/N; peak 114 N
         "ks_a": {"ks_min": "body.a", "sharpness": 0.01},          # s^2/m
         "ks_v": {"ks_max": "body.v", "sharpness": 10.0, "window": [0.0113, 0.0117]}}


@pytest.fixture(scope="module")
def wall():
    return hunt_crossley_wall()


def test_ks_does_not_depend_on_the_output_grid(wall):
    """The 0.35 ms impact falls between two samples of the 2 ms grid."""
    coarse = wall.simulate(t_end=0.02, dt=2e-3, metrics=SPECS, **TIGHT)
    fine = wall.simulate(t_end=0.02, dt=5e-6, metrics=SPECS, **TIGHT)
    for name in SPECS:
        assert coarse.metrics[name] == pytest.approx(fine.metrics[name], rel=1e-6), name
    # a sharp aggregate is just below the located peak
    peak = wall.simulate(t_end=0.02, dt=2e-3, metrics={"p": {"max": "contact.F"}}, **TIGHT).metrics["p"]
    assert peak - 10.0 < coarse.metrics["ks_F"] < peak


def test_ks_gradients_equal_central_differences(wall):
    S = wall.sensitivities(metrics=SPECS, wrt=["m"], t_end=0.02, dt=2e-3, **TIGHT)
    h = 1e-5  # kg, of 0.01 kg
    rp = wall.simulate(params={"m": 0.01 + h}, t_end=0.02, dt=2e-3, metrics=SPECS, **TIGHT)
    rm = wall.simulate(params={"m": 0.01 - h}, t_end=0.02, dt=2e-3, metrics=SPECS, **TIGHT)
    for name in SPECS:
        fd = (rp.metrics[name] - rm.metrics[name]) / (2 * h)
        assert S.gradient[name]["m"] == pytest.approx(fd, rel=1e-5), name


def test_ks_after_an_event_across_a_switch_equals_central_differences():
    """The triggered stop: the window starts at the sensor event (its time moves with the
    parameters) and the stop's force jumps at first touch (the stretch ends move too)."""
    from conftest import triggered_stop_system
    model = triggered_stop_system().compile()
    specs = {"ks": {"ks_max": "stop.F", "sharpness": 0.5, "after": "sensor.fired"},
             "ks_v": {"ks_min": "mass.v", "sharpness": 20.0, "after": "sensor.fired"}}
    run = dict(t_end=0.5, n_out=51, rtol=1e-12, atol=1e-14)  # rtol 1e-10: FD noise ~1e-4
    S = model.sensitivities(metrics=specs, wrt=["dead_time", "mass.m"], **run)
    for param in S.wrt:
        p0 = S.result.parameters[param]
        h = 1e-3 * abs(p0)  # smaller steps: the runs' noise (~1e-9 of the value) shows
        rp = model.simulate(params={param: p0 + h}, metrics=specs, **run)
        rm = model.simulate(params={param: p0 - h}, metrics=specs, **run)
        for name in specs:
            fd = (rp.metrics[name] - rm.metrics[name]) / (2 * h)
            assert S.gradient[name][param] == pytest.approx(fd, rel=1e-5), (name, param)


def _richardson_difference(model, param, metrics, settings):
    """d metric / d param from central differences of rtol-1e-12 runs with relative steps
    2e-3 and 1e-3, extrapolated (their h^2 term removed)."""
    p0 = model.defaults[param]
    tight = dict(settings, rtol=1e-12, atol=1e-14)
    diffs = []
    for rel in (2e-3, 1e-3):
        h = rel * p0
        v = [model.simulate(params={param: p0 + k * h}, metrics=metrics, **tight).metrics["ks"] for k in (-1, 1)]
        diffs.append((v[1] - v[0]) / (2 * h))
    return diffs[1] + (diffs[1] - diffs[0]) / 3


@pytest.mark.parametrize("file,metric,tolerances", [
    ("bistable_small_object", {"ks_max": "pull_force_nonneg", "sharpness": 2.0},
     {1e-8: 3e-4, 1e-10: 3e-5}),
    pytest.param("bistable_fixed_obstacle",
                 {"ks_max": "pull_force_nonneg", "sharpness": 2.0, "after": "effector.sensor.fired"},
                 {1e-8: 1e-4}, marks=pytest.mark.slow)])
def test_a_ks_of_a_kinked_variable_has_tangents_that_converge(file, metric, tolerances):
    """ks_max of the bi-stable pull force max(F, 0): where F turns positive the tangent of
    the integrand jumps, and the stretch's integration with the tangents of its quadrature
    in the error test stalls (they start at 0, and the bare absolute tolerance cannot be met
    across the jump). They were then taken on the states' steps alone: 1e-3..4.5e-3 off the
    central differences on the small object at rtol 1e-8..1e-10, 2.4 % and 1.5 % on the
    fixed obstacle. Scaled to the stretch's size, they converge with the tolerance
    (measured: 1.1e-4 and 8e-6 on the small object, below 1e-6 on the fixed obstacle)."""
    from cedecouple.io.yamlio import load, simulation_options
    system = load(MODELS / f"{file}.yaml")
    model, settings = system.compile(), simulation_options(system)
    metrics = {"ks": metric}
    reference = _richardson_difference(model, "dead_time", metrics, settings)
    for rtol, tol in tolerances.items():
        run = dict(settings, rtol=rtol, atol=rtol / 100)
        tangent = model.sensitivities(wrt=["dead_time"], metrics=metrics, **run).gradient["ks"]["dead_time"]
        assert tangent == pytest.approx(reference, rel=tol), rtol


def test_the_replay_that_stalls_on_a_kinked_ks_says_so_and_prints_nothing(capfd):
    """The replay has no fallback for the stretch of a kinked ks (above): its failure was
    CasADi's RuntimeError, after ~200 lines of the failing integrator's inputs on stderr.
    It is a SimulationError naming the metrics and the method that integrates them."""
    from cedecouple.io.yamlio import load, simulation_options
    system = load(MODELS / "bistable_small_object.yaml")
    model, settings = system.compile(), simulation_options(system)
    metrics = {"ks": {"ks_max": "pull_force_nonneg", "sharpness": 2.0}}
    with pytest.raises(cd.SimulationError, match=r"the replay's sensitivity integration failed for the "
                                                 r"metrics ks .*CV_TOO_MUCH_WORK.*method='tangents'"):
        model.sensitivities(wrt=["dead_time"], metrics=metrics, method="replay",
                            **dict(settings, max_num_steps=2000))  # fails sooner
    assert capfd.readouterr().err == ""


def test_the_stretch_that_stalls_is_remembered_so_later_calls_skip_the_stall(monkeypatch):
    """The kinked ks above, d/d dead_time at the file's rtol: of its 5 stretches one stalls
    (CV_TOO_MUCH_WORK after STALL_STEPS steps, ~40 % of the first call's time;
    docs/performance.md); later calls take its fallback at once (4 controlled
    integrations, none failing), with the same gradient bit for bit."""
    from cedecouple.analysis import tangent_integrators
    from cedecouple.io.yamlio import load, simulation_options
    system = load(MODELS / "bistable_small_object.yaml")
    model, settings = system.compile(), simulation_options(system)
    metrics = {"ks": {"ks_max": "pull_force_nonneg", "sharpness": 2.0}}
    attempts = []
    exp = tangent_integrators.Integrators.exp

    def counted(self, integrand, st, n, active, controlled=True):
        F = exp(self, integrand, st, n, active, controlled)

        def call(**args):
            try:
                r = F(**args)
            except RuntimeError:
                attempts.append(False)
                raise
            attempts.append(True)
            return r
        return call if controlled else F
    monkeypatch.setattr(tangent_integrators.Integrators, "exp", counted)
    first = model.sensitivities(wrt=["dead_time"], metrics=metrics, **settings).gradient["ks"]
    assert attempts == [True, True, True, False, True]
    attempts.clear()
    again = model.sensitivities(wrt=["dead_time"], metrics=metrics, **settings).gradient["ks"]
    assert attempts == [True] * 4 and again == first


JUMP_YAML = """name: jump
parameters:
  A: {value: 10}
  s1: {value: 0.3 m}
components:
  body: {type: Mass, m: 1 kg, s0: 0 m, v0: 1 m/s}
outputs:
  y: {expr: "if_else(body.s > s1, A, 0)", unit: "1"}
"""
JUMP_SPECS = {"ks": {"ks_max": "y", "sharpness": 5.0},
              "ks_win": {"ks_max": "y", "sharpness": 5.0, "window": [0.1, 0.9]}}
JUMP_RUN = dict(t_end=1.0, dt=0.1, rtol=1e-10, atol=1e-12, max_num_steps=5000)  # a quick stall


@pytest.fixture(scope="module")
def jump(tmp_path_factory):
    """y jumps from 0 to A = 10 at t = 0.3 s, inside one stretch (not a crossing): the
    integral before it is ~1e-10, held to the bare atol, and the stretch's controlled
    integration stalls there (CV_TOO_MUCH_WORK, as a gripper chattering on its stop)."""
    path = tmp_path_factory.mktemp("jump") / "jump.yaml"
    path.write_text(JUMP_YAML)
    return cd.load(path).compile()


def jump_ks(A, t0=0.0, t1=1.0, rho=5.0):
    """(1/rho) log((1/T) int exp(rho y) dt) of y = A after 0.3 s, 0 before, and d/dA."""
    high, low = t1 - 0.3, 0.3 - t0
    ks = A + math.log((high + low * math.exp(-rho * A)) / (t1 - t0)) / rho
    return ks, high / (high + low * math.exp(-rho * A))


def test_a_ks_whose_stretch_stalls_takes_the_scaled_fallback(jump):
    # it was a SimulationError (CV_TOO_MUCH_WORK in the stretch's integration)
    r = jump.simulate(metrics=JUMP_SPECS, **JUMP_RUN)
    assert r.metrics["ks"] == pytest.approx(jump_ks(10.0)[0], rel=1e-11, abs=0)
    assert r.metrics["ks_win"] == pytest.approx(jump_ks(10.0, 0.1, 0.9)[0], rel=1e-11, abs=0)


def test_the_gradients_of_a_ks_whose_value_took_the_fallback(jump):
    # the replay integrates the stretch scaled as the value did (it stalled too)
    for method in ("tangents", "replay"):
        S = jump.sensitivities(metrics=JUMP_SPECS, wrt=["A"], method=method, **JUMP_RUN)
        assert S.gradient["ks"]["A"] == pytest.approx(jump_ks(10.0)[1], rel=1e-9), method
        assert S.gradient["ks_win"]["A"] == pytest.approx(jump_ks(10.0, 0.1, 0.9)[1], rel=1e-9), method
    # the scale is a constant of the replay's graph, reused at other values: A = 9
    S = jump.sensitivities(metrics=JUMP_SPECS, wrt=["A"], method="replay", params={"A": 9.0}, **JUMP_RUN)
    assert S.values["ks"] == pytest.approx(jump_ks(9.0)[0], rel=1e-11, abs=0)
    assert S.gradient["ks"]["A"] == pytest.approx(jump_ks(9.0)[1], rel=1e-9)
