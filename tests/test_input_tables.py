"""Input tables with rates (the cubic Hermite spline) and inputs that are the rate of
another input (rate_of): against scipy's spline, CasADi's derivatives against scipy's,
the driven oscillator against its closed form, and the errors of a bad rate_of."""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline

import cedecouple as cd
from cedecouple.errors import ParameterError, SimulationError
from cedecouple.simulate.tables import hermite_table, linear_table
from test_inputs import A, K, W, base_driven_oscillator, closed_form

RNG = np.random.default_rng(7)
TIMES = np.cumsum(RNG.uniform(0.05, 1.0, 9))  # uneven intervals, the first point > 0
VALUES, RATES = RNG.normal(size=9), RNG.normal(size=9)


@pytest.fixture(scope="module")
def oscillator():
    return base_driven_oscillator()


def spline_and_derivatives(times, values, rates):
    """The Hermite table's expression and its first two CasADi derivatives in t, as
    functions of t evaluated on many points at once."""
    t = ca.SX.sym("t")
    y = hermite_table("x", times, values, rates, t)
    dy = ca.jacobian(y, t)
    f = ca.Function("f", [t], [y, dy, ca.jacobian(dy, t)])
    return lambda tt: [np.asarray(o).ravel() for o in f.map(len(tt))(np.asarray(tt))]


def test_hermite_table_is_scipys_spline_at_and_between_the_points():
    evaluate = spline_and_derivatives(TIMES, VALUES, RATES)
    ref = CubicHermiteSpline(TIMES, VALUES, RATES)
    inside = np.concatenate([TIMES, RNG.uniform(TIMES[0], TIMES[-1], 500)])
    y, dy, d2y = evaluate(inside)
    np.testing.assert_allclose(y, ref(inside), rtol=0, atol=1e-14)
    np.testing.assert_allclose(dy, ref(inside, 1), rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[:9], VALUES, rtol=0, atol=1e-15)
    np.testing.assert_allclose(dy[:9], RATES, rtol=0, atol=1e-13)  # the ends too (held_time)
    between = inside[9:]  # the second derivative jumps at the points
    np.testing.assert_allclose(d2y[9:], ref(between, 2), rtol=0, atol=1e-10)


def test_tables_are_held_outside_their_range_with_no_rate():
    evaluate = spline_and_derivatives(TIMES, VALUES, RATES)
    y, dy, _ = evaluate([TIMES[0] - 0.3, TIMES[-1] + 2.0])
    np.testing.assert_allclose(y, [VALUES[0], VALUES[-1]], rtol=1e-15)
    assert list(dy) == [0.0, 0.0]


def test_a_linear_table_has_its_slope_at_its_first_point():
    """fmin/fmax clamped t for the table: at t = times[0] CasADi's derivative was half
    the first slope (0 at the last point), so rate_of a table started at half the rate."""
    t = ca.SX.sym("t")
    f = ca.Function("f", [t], [ca.jacobian(linear_table("x", TIMES, VALUES, t), t)])
    slopes = np.diff(VALUES) / np.diff(TIMES)
    assert float(f(TIMES[0])) == pytest.approx(slopes[0], rel=1e-14)
    assert float(f(TIMES[-1])) == pytest.approx(slopes[-1], rel=1e-14)


def test_hermite_tables_drive_the_oscillator_to_fourth_order(oscillator):
    """A table of the base motion with its exact rates, the velocity rate_of the
    position: the error is the spline's, O(h^4) (linear tables: O(h^2))."""
    t = np.linspace(0, 2.0, 401)
    errors = []
    for n in (51, 201):
        tt = np.linspace(0, 2.0, n)
        inputs = {"base_s": (tt, A * np.sin(W * tt), A * W * np.cos(W * tt)),
                  "base_v": cd.rate_of("base_s")}
        r = oscillator.simulate(t_eval=t, rtol=1e-11, atol=1e-13, inputs=inputs)
        errors.append(np.max(np.abs(r["mass.s"] - closed_form(t))))
        ref = CubicHermiteSpline(tt, A * np.sin(W * tt), A * W * np.cos(W * tt))
        np.testing.assert_allclose(r["base.flange.s"], ref(r.t), rtol=0, atol=1e-15)
        np.testing.assert_allclose(r["base.flange.v"], ref(r.t, 1), rtol=0, atol=1e-14)
    assert errors[1] < errors[0] / 100  # fourth order: 256 times smaller for 4 times the points
    assert errors[1] < 1e-8


def test_the_model_functions_take_the_rate_and_its_derivative(oscillator):
    """f_vars of the bound model: the base velocity is the spline's derivative, and its
    CasADi derivative in t (what event location and tangents use) the spline's second."""
    tt = np.linspace(0, 1.0, 11)
    s, v = A * np.sin(W * tt), A * W * np.cos(W * tt)
    bound = oscillator.with_inputs({"base_s": (tt, s, v), "base_v": cd.rate_of("base_s")})
    k = bound.var_names.index("base.flange.v")
    t, x = ca.SX.sym("t"), ca.SX.zeros(2)
    args = [t, x, ca.SX.zeros(bound.f_vars.sparsity_in(2).shape),
            ca.DM([bound.defaults[n] for n in bound.parameter_names]),
            ca.SX.zeros(bound.f_vars.sparsity_in(4).shape)]
    vel = bound.f_vars(*args)[k]
    f = ca.Function("f", [t], [vel, ca.jacobian(vel, t)])
    ref = CubicHermiteSpline(tt, s, v)
    for point in np.linspace(0.013, 0.987, 37):
        value, rate = (float(o) for o in f(point))
        assert value == pytest.approx(ref(point, 1), abs=1e-14)
        assert rate == pytest.approx(ref(point, 2), abs=1e-12)


def test_rate_of_is_the_derivative_of_any_signal(oscillator):
    """rate_of a linear table is its slope between the points; of a function of time,
    the function's derivative."""
    tt = np.linspace(0, 1.0, 21)
    s = A * np.sin(W * tt)
    mid = (tt[:-1] + tt[1:]) / 2
    r = oscillator.simulate(t_eval=mid, inputs={"base_s": (tt, s), "base_v": cd.rate_of("base_s")})
    np.testing.assert_allclose(r["base.flange.v"][r.is_sample], np.diff(s) / np.diff(tt), rtol=1e-13)
    t = np.linspace(0, 1.0, 41)
    r = oscillator.simulate(t_eval=t, inputs={"base_s": lambda t: A * ca.sin(W * t),
                                              "base_v": cd.rate_of("base_s")})
    np.testing.assert_allclose(r["base.flange.v"], A * W * np.cos(W * r.t), rtol=0, atol=1e-16)


def test_a_rate_of_is_cached_like_a_table(oscillator):
    tt = np.linspace(0, 1.0, 5)
    signals = lambda: {"base_s": (tt, tt ** 2, 2 * tt), "base_v": cd.rate_of("base_s")}  # noqa: E731
    assert oscillator.with_inputs(signals()) is oscillator.with_inputs(signals())


@pytest.mark.parametrize("inputs, words", [
    ({"base_v": cd.rate_of("base_x")}, r"input 'base_v': rate_of\('base_x'\): model 'driven' has no input 'base_x'"),
    ({"base_v": cd.rate_of("base_s")}, r"'base_s' has no signal \(it keeps its start value\)"),
    ({"base_s": cd.rate_of("base_v"), "base_v": cd.rate_of("base_s")},
     r"makes a cycle of rates \(base_s -> base_v -> base_s\)"),
    ({"base_s": 0.01, "base_v": cd.rate_of("base_s")}, "the signal of 'base_s' is the number 0.01, whose rate is 0"),
    ({"base_s": "1 cm", "base_v": cd.rate_of("base_s")}, "the signal of 'base_s' is the number 0.01"),
    ({"base_v": lambda t: t, "base_s": cd.rate_of("base_v")},
     r"input 'base_s': rate_of\('base_v'\) is in m/s\^2 \(acceleration\), not m \(length\)"),
    ({"base_s": ([0, 1], [0, 1], [0])}, "as many finite values and rates; it has 2 times, 2 values, 1 rates$"),
    ({"base_s": ([0, 1, 2], [0, 1], [0, 1, 0])}, "; it has 3 times, 2 values, 3 rates$"),
    ({"base_s": ([0, 1], [0, 1], [0, np.nan])}, "as many finite values and rates; its rates\\[1\\] is nan$"),
    ({"base_s": ([0, 2, 1], [0, 1, 2])}, r"as many finite values; its times\[2\] = 1 s does not follow "
                                         r"times\[1\] = 2 s$"),
    ({"base_s": ([0], [0], [0])}, "; it has 1 point$"),
    ({"base_s": ([0, 1], ["0 mm", "1 m/s"])}, r"input 'base_s': value '1 m/s' has dimension m/s \(velocity\), "
                                               r"expected m \(length\)"),
    ({"base_s": ([0, 1], [0, 1], [0, "1 mm"])}, r"input 'base_s': rate '1 mm' has dimension m \(length\), "
                                                r"expected m/s \(velocity\)$"),  # not (m)/s
    ({"base_s": "1 m/s"}, r"input 'base_s' '1 m/s' has dimension m/s \(velocity\), expected m"),
    ({"base_s": np.zeros((3, 4))}, r"\(times, values, rates\)"),
])
def test_a_bad_rate_or_rate_table_is_named(oscillator, inputs, words):
    with pytest.raises(ParameterError, match=words):
        oscillator.simulate(t_end=0.1, inputs=inputs)


def test_rate_tables_take_quantities(oscillator):
    """A table's rates may be quantities, in the input's unit per second."""
    given = {"base_s": ([0, "1 s"], ["0 mm", "10 mm"], ["0 cm/s", "5 cm/s"]), "base_v": cd.rate_of("base_s")}
    plain = {"base_s": ([0, 1.0], [0, 0.01], [0, 0.05]), "base_v": cd.rate_of("base_s")}
    a, b = (oscillator.simulate(t_end=1.0, inputs=s) for s in (given, plain))
    assert np.array_equal(a["mass.s"], b["mass.s"]) and a["base.flange.v"][-1] == pytest.approx(0.05)


def test_gradients_with_a_hermite_table_are_the_finite_differences(oscillator):
    tt = np.linspace(0, 1.0, 11)
    signals = {"base_s": (tt, A * np.sin(W * tt), A * W * np.cos(W * tt)), "base_v": cd.rate_of("base_s")}
    metric = {"x_end": {"final": "mass.s"}}
    S = oscillator.sensitivities(metrics=metric, wrt=["spring.c"], t_end=1.0, inputs=signals,
                                 rtol=1e-10, atol=1e-12)
    h = 1e-3 * K
    fd = [oscillator.simulate(params={"spring.c": K + d}, t_end=1.0, inputs=signals, rtol=1e-10,
                              atol=1e-12)["mass.s"][-1] for d in (h, -h)]
    assert S.gradient["x_end"]["spring.c"] == pytest.approx((fd[0] - fd[1]) / (2 * h), rel=1e-5)


# ------------------------------------------------- the driven end-effector, 10 ms samples

ROOT = Path(__file__).resolve().parents[1]
EFFECTOR_METRICS = ["detection_time", "peak_push_force", "max_stroke", "object_final_velocity"]
STRICT = dict(t_end=0.55, rtol=1e-12, atol=1e-14, max_num_steps=3000)  # the Hermite run needs < 1000


@pytest.fixture(scope="module")
def flange_motion():
    """The full paper model at rtol 1e-12 (its metrics) and its robot flange's position
    and velocity every 10 ms."""
    full = cd.load(ROOT / "models/paper/hydraulic_small_object.yaml").compile()
    run = full.simulate(t_end=0.55, dt=1e-3, rtol=1e-12, atol=1e-14)
    t, on = run.t[run.is_sample], run.is_sample
    every = np.abs(t / 0.01 - np.round(t / 0.01)) < 1e-6
    motion = [run[n][on][every] for n in ("robot.flange.s", "robot.flange.v")]
    assert np.allclose(np.diff(t[every]), 0.01)
    driven = cd.load(ROOT / "models/examples/hydraulic_effector_driven.yaml").compile()
    return driven, run.metrics, t[every], *motion


def test_the_driven_effector_runs_at_rtol_1e12_with_a_hermite_table(flange_motion):
    """The Hermite table of the flange's position with its velocity as the rates, the
    velocity its rate_of, runs at rtol 1e-12 in 20 000 steps with the full model's 3
    switches (linear tables chatter: the next test). Its metrics are the full model's to
    about the error of the 10 ms spline: 1e-5 m in the position (7e-4 of the 15 mm
    stroke), 3.5 mm/s in the velocity at the impact (3.4e-3 of its 1.03 m/s), which sets
    the peak force (3.1e-3 off; the others 2e-5 to 1.1e-4)."""
    driven, full_metrics, t, s, v = flange_motion
    r = driven.simulate(inputs={"mount_s": (t, s, v), "mount_v": cd.rate_of("mount_s")}, **STRICT)
    assert r.stats["switches"] == 3
    for name, tol in zip(EFFECTOR_METRICS, (1e-3, 1e-2, 1e-3, 1e-3)):
        assert r.metrics[name] == pytest.approx(full_metrics[name], rel=tol), name


@pytest.mark.slow
def test_linear_tables_of_the_flange_chatter_at_rtol_1e12(flange_motion):
    """Linear tables of the same position and velocity disagree by up to 25 mm/s: the
    gripper slides on its forward stop's switch, and the run fails within the step budget
    that the Hermite table keeps to. Either the switch chatters (CV_TOO_MUCH_WORK; 652 000
    steps, 495 switches at 1e-10), or, on the steps since the crossing clock, the probe for
    an excursion of the switch fails first (CV_ERR_FAILURE at 0.249 s). Both are a
    SimulationError that names the switch or the interval."""
    driven, _, t, s, v = flange_motion
    with pytest.raises(SimulationError, match="'effector.forward_stop.touch' chatters|locating a crossing"):
        driven.simulate(inputs={"mount_s": (t, s), "mount_v": (t, v)}, **STRICT)


def test_tangents_of_the_driven_effector_are_the_central_differences(flange_motion):
    """Gradients in orifice_radius by tangents, the mount on a Hermite table and its rate:
    central differences (h = 1e-6 m of 8 mm) agree to 5e-6 at rtol 1e-11, as for the full
    model (3e-6)."""
    driven, _, t, s, v = flange_motion
    bound = driven.with_inputs({"mount_s": (t, s, v), "mount_v": cd.rate_of("mount_s")})
    opts = dict(t_end=0.55, rtol=1e-11, atol=1e-13)
    S = bound.sensitivities(wrt=["orifice_radius"], metrics=EFFECTOR_METRICS, **opts)
    h = 1e-6
    runs = [bound.simulate(params={"orifice_radius": 0.008 + d}, **opts).metrics for d in (h, -h)]
    for name in EFFECTOR_METRICS:
        fd = (runs[0][name] - runs[1][name]) / (2 * h)
        assert S.gradient[name]["orifice_radius"] == pytest.approx(fd, rel=5e-5), name


def test_a_rate_is_converted_to_its_inputs_unit():
    """rate_of an input in mm is in mm/s: 1e-3 of it in an input in m/s; deg to rad/s."""
    from types import SimpleNamespace
    from cedecouple.simulate.inputs import _rate_factor
    model = SimpleNamespace(free_params={n: SimpleNamespace(decl=SimpleNamespace(unit=u)) for n, u in
                                         [("s", "mm"), ("v", "m/s"), ("angle", "deg"), ("w", "rad/s"),
                                          ("plain", "")]})
    assert _rate_factor(model, "v", "s") == pytest.approx(1e-3, rel=1e-15)
    assert _rate_factor(model, "w", "angle") == pytest.approx(np.pi / 180, rel=1e-15)
    assert _rate_factor(model, "plain", "s") == 1.0  # no declared unit: not converted
