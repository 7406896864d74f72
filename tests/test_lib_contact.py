"""Contact laws against closed forms: Hunt-Crossley restitution, Kelvin-Voigt half-oscillation.

A mass on the -x side of the contact (flange_a) hits a fixed wall (flange_b) with the
velocity v_in; its penetration is d = s - s_wall and d' = v.
"""

import math
import re

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.optimize import brentq

from cedecouple import ParameterError, System
from cedecouple.errors import PortConnectionError, StartWarning
from cedecouple.library import Fixed, HuntCrossleyContact, KelvinVoigtStop, Mass, Position

RTOL, ATOL = 1e-10, 1e-12
D0 = 1e-4  # initial clearance [m]: first touch at t = D0 / v_in


def impact(contact, m, v_in, t_end, n_out=4001, wall=0.0):
    """A mass flying at v_in toward a wall at ``wall`` through ``contact``; result."""
    s = System("impact")
    s.add("mass", Mass(m=m, s0=wall - D0, v0=v_in))
    s.add("c", contact)
    s.add("wall", Fixed(s0=wall))
    s.connect("mass.flange_b", "c.flange_a")
    s.connect("c.flange_b", "wall.flange")
    model = s.compile()
    return model.simulate(t_end=t_end, n_out=n_out, rtol=RTOL, atol=ATOL)


# ---------------------------------------------------------------- Hunt-Crossley
def hc_exit_velocity(lam, v_in):
    """Exact exit velocity of m d'' = -k d^n (1 + lam d') from d = 0, d' = v_in > 0.

    In the phase plane m v dv/dd = -k d^n (1 + lam v), so
    m g(v) + k d^(n+1)/(n+1) is constant with g(v) = v/lam - ln(1 + lam v)/lam^2;
    at exit d = 0 again: g(v_out) = g(v_in) with -1/lam < v_out < 0.
    """
    def g(v):
        return v / lam - math.log1p(lam * v) / lam ** 2

    target = g(v_in)
    return brentq(lambda v: g(v) - target, -(1 - 1e-12) / lam, -1e-15, xtol=1e-16, rtol=1e-15)


@pytest.mark.parametrize("lam_v", [0.1, 0.5, 2.0])
def test_hunt_crossley_restitution_exact(lam_v):
    m, k, v_in, n = 0.05, 1e6, 0.5, 1.5
    lam = lam_v / v_in
    r = impact(HuntCrossleyContact(k=k, chi=lam * k, n=n), m, v_in, t_end=0.012)
    v_out = hc_exit_velocity(lam, v_in)
    assert r["c.d"][-1] < 0, "the mass must have left the wall"
    assert r["mass.v"][-1] == pytest.approx(v_out, rel=1e-6)
    e = -v_out / v_in
    assert 0 < e < 1


def test_hunt_crossley_small_damping_matches_hunt_crossley_relation():
    # Hunt & Crossley (1975): chi = (3/2) alpha k with alpha = (1 - e)/v_in for e near 1,
    # i.e. 1 - e = (2/3) (chi/k) v_in to first order in (chi/k) v_in
    m, k, v_in = 0.05, 1e6, 0.5
    lam = 0.006 / v_in
    r = impact(HuntCrossleyContact(k=k, chi=lam * k), m, v_in, t_end=0.012)
    e = -r["mass.v"][-1] / v_in
    assert (1 - e) == pytest.approx(2 / 3 * lam * v_in, rel=0.01)


def test_hunt_crossley_law_sign_and_dissipated_energy():
    m, k, n, v_in = 0.05, 1e6, 1.5, 0.5
    chi = 1.0 * k
    t_end = 0.012
    r = impact(HuntCrossleyContact(k=k, chi=chi, n=n), m, v_in, t_end=t_end, n_out=40001)
    d, v, F = r["c.d"], r["mass.v"], r["c.F"]
    inside = d > 0
    assert inside.sum() > 1000
    # the law itself, at every sample, and exactly zero outside contact
    law = k * d[inside] ** n + chi * d[inside] ** n * v[inside]
    np.testing.assert_allclose(F[inside], law, rtol=1e-9, atol=1e-9 * F.max())
    assert np.all(F[~inside] == 0.0)
    assert F.min() >= 0.0
    # it pushes the flanges apart: the mass (on flange_a) is pushed in -x
    np.testing.assert_allclose(r["c.flange_a.f"], F, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["mass.flange_b.f"], -F, rtol=0, atol=1e-12)
    # dissipated energy = integral of the damping force times d' = loss of kinetic energy
    p_diss = np.where(inside, chi * np.maximum(d, 0) ** n * v ** 2, 0.0)
    dissipated = np.trapezoid(p_diss, r.t)
    ke_loss = 0.5 * m * (v_in ** 2 - r["mass.v"][-1] ** 2)
    assert ke_loss > 0.1 * 0.5 * m * v_in ** 2
    assert dissipated == pytest.approx(ke_loss, rel=1e-6)


def test_hunt_crossley_gap_and_clamp():
    # a wall at 0.3 m, and a gap of 2 mm: first touch when the mass reaches 0.302 m
    m, k, v_in, gap = 0.05, 1e6, 0.5, 0.002
    s = System("gap")
    s.add("mass", Mass(m=m, s0=0.3, v0=v_in))
    s.add("c", HuntCrossleyContact(k=k, chi=0.0, gap=gap))
    s.add("wall", Fixed(s0=0.3))
    s.connect("mass.flange_b", "c.flange_a")
    s.connect("c.flange_b", "wall.flange")
    r = s.compile().simulate(t_end=0.012, n_out=6001, rtol=RTOL, atol=ATOL)
    first = np.flatnonzero(r["c.F"] > 0)[0]
    assert r.t[first - 1] - 1e-12 <= gap / v_in <= r.t[first] + 1e-12
    assert r["mass.v"][-1] == pytest.approx(-v_in, rel=1e-7)  # elastic: e = 1


def test_hunt_crossley_never_pulls():
    # the wall withdraws faster than 1/lam: k + chi d' < 0 while d > 0; the force is 0
    m, k, lam = 0.05, 1e6, 2.0
    s = System("pull")
    s.add("mass", Mass(m=m, s0=0.0))
    s.add("c", HuntCrossleyContact(k=k, chi=lam * k))
    s.add("wall", Position(function=lambda t: -1e-3 + 1.0 * t))  # d = 1e-3 - t, d' = -1
    s.connect("mass.flange_b", "c.flange_a")
    s.connect("c.flange_b", "wall.flange")
    with pytest.warns(StartWarning, match="starts with its bodies 1 mm inside"):  # on purpose here
        r = s.compile().simulate(t_end=2e-3, n_out=201, rtol=RTOL, atol=ATOL)
    d = r["c.d"]
    unclamped = k * np.maximum(d, 0) ** 1.5 * (1 + lam * (r["mass.v"] - 1.0))
    assert np.any((d > 0) & (unclamped < 0))
    assert np.all(r["c.F"] == 0.0)
    np.testing.assert_allclose(r["mass.s"], 0.0, atol=1e-15)


def test_hertz_contact_peak_and_duration():
    """chi = 0 (Hertz, F = k d^1.5): the largest penetration (5 m v^2 / (4 k))^(2/5), the
    peak force k d_max^1.5 and the duration 2.94327 d_max / v (2 d_max / v times the
    integral of 1 / sqrt(1 - u^2.5) over [0, 1]); e = 1."""
    from scipy.integrate import quad
    m, k, v_in = 0.05, 1e6, 0.5
    d_max = (5 * m * v_in ** 2 / (4 * k)) ** 0.4
    shape, _ = quad(lambda u: 1 / math.sqrt(1 - u ** 2.5), 0, 1, limit=200)
    t_c = 2 * shape * d_max / v_in
    assert t_c * v_in / d_max == pytest.approx(2.94327, rel=1e-5)
    r = impact(HuntCrossleyContact(k=k, chi=0.0), m, v_in, t_end=2 * D0 / v_in + 1.5 * t_c,
               n_out=20001)
    # 0.44 us output: the sampled extrema are within 1e-7 of the true ones
    assert r["c.d"].max() == pytest.approx(d_max, rel=1e-7)
    assert r["c.F"].max() == pytest.approx(k * d_max ** 1.5, rel=1e-7)
    d, t = r["c.d"], r.t
    i, j = np.flatnonzero(d > 0)[[0, -1]]
    t_in = t[i - 1] + d[i - 1] / (d[i - 1] - d[i]) * (t[i] - t[i - 1])
    t_out = t[j] + d[j] / (d[j] - d[j + 1]) * (t[j + 1] - t[j])
    assert t_out - t_in == pytest.approx(t_c, rel=1e-8)
    assert r["mass.v"][-1] == pytest.approx(-v_in, rel=1e-8)


HC_LINEAR_YAML = """
name: linear_hc
components:
  mass: {type: Mass, m: 0.05 kg, s0: -0.1 mm, v0: 0.5 m/s}
  c: {type: HuntCrossleyContact, k: K, chi: CHI, n: 1}
  wall: {type: Fixed}
connections:
  - [mass.flange_b, c.flange_a]
  - [c.flange_b, wall.flange]
"""


def _linear_hc(k="1e5", chi="1e5", n="1", parameters=""):
    from cedecouple.io.yamlio import loads
    text = HC_LINEAR_YAML.replace("K,", k + ",").replace("CHI", chi)
    text = text.replace(", n: 1}", "}" if n is None else f", n: {n}}}")  # None: the default
    return loads(parameters + text)


def test_hunt_crossley_units_follow_its_exponent_from_yaml():
    """With n = 1 the units of k and chi are N/m and N.s/m^2: the quantities 1e5 N/m and
    1e5 N.s/m^2 give the run of the bare SI numbers (bitwise) and the exact exit velocity
    of lam = chi / k = 1 s/m; the units table says so, and a sweep of n needs no new model."""
    bare = _linear_hc().compile()
    model = _linear_hc("1e5 N/m", "1e5 N.s/m^2").compile()
    assert (model.units["c.k"], model.units["c.chi"]) == ("N/m", "N.s/m^2")
    assert model.defaults["c.k"] == bare.defaults["c.k"] == 1e5
    r = model.simulate(t_end=0.01, n_out=101, rtol=RTOL, atol=ATOL)
    r_bare = bare.simulate(t_end=0.01, n_out=101, rtol=RTOL, atol=ATOL)
    np.testing.assert_array_equal(r["mass.v"], r_bare["mass.v"])
    assert r["mass.v"][-1] == pytest.approx(hc_exit_velocity(1.0, 0.5), rel=1e-7)
    # n stays a symbolic parameter: n = 2 (N/m^2 in SI numbers) on the same model, against
    # the closed forms: k d_max^(n+1) / (n+1) = m g(v_in) (g of hc_exit_velocity, lam = 1
    # s/m), the exit velocity independent of n
    assert "c.n" in model.parameter_names
    g = 0.5 - math.log1p(0.5)
    for n in (1.0, 2.0):
        rn = model.simulate({"c.n": n}, t_end=0.1, n_out=101, rtol=RTOL, atol=ATOL,
                            metrics={"d_max": {"max": "c.d"}, "v_out": {"final": "mass.v"}})
        assert rn.metrics["d_max"] == pytest.approx(((n + 1) * 0.05 * g / 1e5) ** (1 / (n + 1)), rel=1e-7)
        assert rn.metrics["v_out"] == pytest.approx(hc_exit_velocity(1.0, 0.5), rel=1e-7)
    # n = 2: k in N/m^2, quantities converted with their prefixes
    k2 = _linear_hc("1e-1 N/mm^2", "1e5 N.s/m^3", "2").compile()
    assert k2.units["c.k"] == "N/m^2" and k2.defaults["c.k"] == pytest.approx(1e5, rel=1e-15)


@pytest.mark.parametrize("name, value, unit", [("k", "1e5 N/m", "N/m^1.5"),
                                               ("chi", "1e5 N.s/m^2", "N.s/m^2.5")])
def test_hunt_crossley_units_at_the_default_exponent_refuse_those_of_n_1(name, value, unit):
    """n = 1.5 (given or by default): N/m and N.s/m^2 are refused, naming the component's
    key, the unit expected and why."""
    from cedecouple.io.yamlnodes import YamlError
    k, chi = (value, "1e5") if name == "k" else ("1e5", value)
    for n in ("1.5", None):
        with pytest.raises(YamlError, match=rf"components\.c\.{name}: value '{re.escape(value)}' has dimension .* "
                           rf"expected {re.escape(unit)} .*HuntCrossleyContact's {name} follows n: "
                           rf"{re.escape(unit)} at n = 1\.5"):
            _linear_hc(k, chi, n)


def test_hunt_crossley_exponent_of_a_parameter_checks_units_at_the_default():
    """n an expression of a top-level parameter (sweepable): k and chi are checked in the
    units of n = 1.5, with a message saying so; bare numbers run as at n = 1."""
    from cedecouple.io.yamlnodes import YamlError
    top = "parameters: {exponent: 1}\n"
    with pytest.raises(YamlError, match=r"components\.c\.k: .*expected N/m\^1\.5 .*given here as "
                       r"an expression of parameters .*give n as a plain number, or k as a bare number"):
        _linear_hc("1e5 N/m", n="exponent", parameters=top)
    model = _linear_hc(n="exponent", parameters=top).compile()
    assert model.units["c.k"] == "N/m^1.5"
    r = model.simulate(t_end=0.01, n_out=101, rtol=RTOL, atol=ATOL)
    assert r["mass.v"][-1] == pytest.approx(hc_exit_velocity(1.0, 0.5), rel=1e-7)


def test_hunt_crossley_units_follow_an_exponent_set_on_a_subsystem(tmp_path):
    """An including file's ``c.n: 1`` sets the unit of its ``c.k`` (read first, whatever the
    order); without it the included file's n (the default) holds, and N/m is refused."""
    from cedecouple.io.yamlio import load
    from cedecouple.io.yamlnodes import YamlError
    (tmp_path / "sub.yaml").write_text(HC_LINEAR_YAML.replace("K,", "1e5,").replace("CHI", "0")
                                       .replace(", n: 1}", "}"))
    main = tmp_path / "main.yaml"
    main.write_text("subsystems:\n  s: {file: sub.yaml, parameters: {c.k: 2e5 N/m, c.n: 1}}\n")
    model = load(main).compile()
    assert (model.units["s.c.k"], model.defaults["s.c.k"], model.defaults["s.c.n"]) == ("N/m", 2e5, 1.0)
    main.write_text("subsystems:\n  s: {file: sub.yaml, parameters: {c.k: 2e5 N/m}}\n")
    with pytest.raises(YamlError, match=r"s\.parameters\.c\.k: .*expected N/m\^1\.5"):
        load(main)


@pytest.mark.parametrize("included, words", [
    ("k: 1e5 N/m, chi: 0, n: 1", r"s\.parameters\.c\.n: c\.n sets the unit of c\.k to N/m\^2, but "
                                 r"\S*sub\.yaml gives c\.k in N/m: set c\.k here too \(in N/m\^2\)"),
    ("chi: 2e3, n: 1", r"c\.n sets the unit of c\.chi to N\.s/m\^3, but \S*sub\.yaml gives "
                       r"c\.chi in N\.s/m\^2"),
])
def test_an_exponent_set_on_a_subsystem_may_not_move_the_unit_of_its_files_values(tmp_path, included, words):
    """``c.n: 2`` over an included file's ``c.k: 1e5 N/m`` (n = 1) made k 1e5 N/m^2, a
    contact 1000 times softer at 1 mm, silently: refused, naming both units, unless the
    including file sets c.k too (a zero, the same in every unit, needs nothing)."""
    from cedecouple.io.yamlio import load
    from cedecouple.io.yamlnodes import YamlError
    (tmp_path / "sub.yaml").write_text(HC_LINEAR_YAML.replace("k: K, chi: CHI, n: 1", included))
    main = tmp_path / "main.yaml"
    main.write_text("subsystems:\n  s: {file: sub.yaml, parameters: {c.n: 2}}\n")
    with pytest.raises(YamlError, match=words):
        load(main)
    main.write_text("subsystems:\n  s: {file: sub.yaml, parameters: {c.n: 2, c.k: 1e5 N/m^2, "
                    "c.chi: 2e3 N.s/m^3}}\n")
    model = load(main).compile()
    assert (model.units["s.c.k"], model.defaults["s.c.k"], model.defaults["s.c.n"]) == ("N/m^2", 1e5, 2.0)
    nested = tmp_path / "top.yaml"  # through a file that includes it, its own n given again
    nested.write_text("subsystems:\n  t: {file: main.yaml, parameters: {s.c.n: 1}}\n")
    with pytest.raises(YamlError, match=r"t\.parameters\.s\.c\.n: s\.c\.n sets the unit of s\.c\.k to "
                                        r"N/m, but \S*main\.yaml gives s\.c\.k in N/m\^2"):
        load(nested)


def test_hunt_crossley_units_from_python_and_set():
    """In Python the instance's n sets the units of the model's table and of a quantity
    given to ``simulate`` or ``--set``; the class keeps the default's units."""
    from cedecouple.core.units import DimensionError
    s = System("hc")
    s.add("c", HuntCrossleyContact(k=1e5, chi=0.0, n=1))
    s.add("a", Fixed())
    s.add("b", Fixed())
    s.connect("a.flange", "c.flange_a")
    s.connect("c.flange_b", "b.flange")
    model = s.compile()
    assert model.units["c.k"] == "N/m" and HuntCrossleyContact.k.unit == "N/m^1.5"
    assert model.parameter_value("c.k", "2 kN/m") == pytest.approx(2000.0, rel=1e-15)
    with pytest.raises(DimensionError, match=r"expected N.s/m\^2 "):
        model.parameter_value("c.chi", "1 N.s/m^2.5")
    assert HuntCrossleyContact(n=2).parameter_declaration("chi").unit == "N.s/m^3"


# ---------------------------------------------------------------- Kelvin-Voigt
def kv_closed_form(m, k, c, v_in):
    """Half-oscillation of m d'' = -(k d + c d') from d = 0, d' = v_in, until the force
    k d + c d' reaches zero (the stop cannot pull): end time, d and d' there."""
    w0 = math.sqrt(k / m)
    sigma = c / (2 * m)
    wd = math.sqrt(w0 ** 2 - sigma ** 2)
    # k d + c d' = 0  <=>  (k - c sigma) sin(wd t) + c wd cos(wd t) = 0
    t_end = (math.pi - math.atan2(c * wd, k - c * sigma)) / wd
    ex = math.exp(-sigma * t_end)
    d = v_in / wd * ex * math.sin(wd * t_end)
    v = v_in * ex * (math.cos(wd * t_end) - sigma / wd * math.sin(wd * t_end))
    return t_end, d, v


def test_kelvin_voigt_contact_duration_and_exit_velocity():
    m, k, c, v_in = 0.1, 1e5, 20.0, 0.5
    t_touch = D0 / v_in
    t_f, d_f, v_out = kv_closed_form(m, k, c, v_in)
    assert d_f > 0 and v_out < 0  # the force vanishes before the mass leaves
    t_sep = t_f + d_f / -v_out  # afterwards the mass flies free at v_out
    r = impact(KelvinVoigtStop(k=k, c=c), m, v_in, t_end=0.006, n_out=6001)
    assert r["mass.v"][-1] == pytest.approx(v_out, rel=1e-6)
    # the force jumps to c v_in at first touch (paper's law)
    first = np.flatnonzero(r["c.F"] > 0)[0]
    assert r.t[first - 1] - 1e-12 <= t_touch <= r.t[first] + 1e-12
    assert r["c.F"][first] == pytest.approx(c * v_in, rel=0.05)
    # end of the force: last sample with F > 0, first with F = 0
    last = np.flatnonzero(r["c.F"] > 0)[-1]
    assert r.t[last] <= t_touch + t_f <= r.t[last + 1]
    # separation: d is linear in t after the force vanished, so interpolation is exact
    d = r["c.d"]
    j = np.flatnonzero((d[:-1] > 0) & (d[1:] <= 0))[-1]
    t_zero = r.t[j] + d[j] / (d[j] - d[j + 1]) * (r.t[j + 1] - r.t[j])
    assert t_zero == pytest.approx(t_touch + t_sep, rel=1e-7)
    assert r["c.F"].min() >= 0.0


def test_kelvin_voigt_continuous_variant():
    """ElastoGap-style bound: F = 2 k d while c d' > k d, then k d + c d' until it is 0."""
    m, k, c, v_in = 0.1, 1e5, 20.0, 0.5
    # phase 1: m d'' = -2 k d until c d' = k d
    w1 = math.sqrt(2 * k / m)
    t1 = math.atan(c * w1 / k) / w1
    y1 = np.array([v_in / w1 * math.sin(w1 * t1), v_in * math.cos(w1 * t1)])
    # phase 2: m d'' = -(k d + c d') until k d + c d' = 0
    A = np.array([[0.0, 1.0], [-k / m, -c / m]])

    def force(tau):
        y = expm(A * tau) @ y1
        return k * y[0] + c * y[1]

    t2 = brentq(force, 1e-6, math.pi / math.sqrt(k / m), xtol=1e-15)
    v_out = (expm(A * t2) @ y1)[1]

    r = impact(KelvinVoigtStop(k=k, c=c, continuous=True), m, v_in, t_end=0.006, n_out=6001)
    assert r["mass.v"][-1] == pytest.approx(v_out, rel=1e-6)
    F, d = r["c.F"], r["c.d"]
    first = np.flatnonzero(F > 0)[0]
    # no jump at first touch: the force at the first sample in contact is small
    assert F[first] < 0.02 * c * v_in
    assert np.all(F <= 2 * k * np.maximum(d, 0) * (1 + 1e-12) + 1e-12)
    assert F.min() >= 0.0
    # it differs from the paper's law (which is the default)
    r0 = impact(KelvinVoigtStop(k=k, c=c), m, v_in, t_end=0.006, n_out=6001)
    assert abs(r0["mass.v"][-1] - r["mass.v"][-1]) > 1e-3


# ---------------------------------------------------------------- parameters
@pytest.mark.parametrize("cls,kw,name", [
    (HuntCrossleyContact, {"k": 0.0}, "k"),
    (HuntCrossleyContact, {"chi": -1.0}, "chi"),
    (HuntCrossleyContact, {"n": 0.5}, "n"),
    (KelvinVoigtStop, {"k": -1.0}, "k"),
    (KelvinVoigtStop, {"c": -1.0}, "c"),
])
def test_contact_parameter_errors_name_the_parameter(cls, kw, name):
    with pytest.raises(ParameterError, match=rf"\.{name}'"):
        cls(**kw)


def test_contact_parameter_error_at_simulation_names_the_flat_parameter():
    s = System("impact")
    s.add("mass", Mass(m=0.1, s0=-D0, v0=0.5))
    s.add("stop", KelvinVoigtStop())
    s.add("wall", Fixed())
    s.connect("mass.flange_b", "stop.flange_a")
    s.connect("stop.flange_b", "wall.flange")
    model = s.compile()
    with pytest.raises(ParameterError, match=r"'stop\.k' must be positive"):
        model.simulate({"stop.k": 0.0}, t_end=1e-3)


def test_kelvin_voigt_option_must_be_boolean():
    with pytest.raises(ValueError, match="continuous"):
        KelvinVoigtStop(continuous="yes")


@pytest.mark.parametrize("cls", [HuntCrossleyContact, KelvinVoigtStop])
@pytest.mark.parametrize("open_flange", ["flange_a", "flange_b"])
def test_contact_with_an_open_flange_is_an_error_naming_it(cls, open_flange):
    """A contact left with one flange open compiled and failed in the integrator (IDAS:
    'IDA_NO_RECOVERY' or 'DAE outputs must be dense'): nothing places the open flange."""
    s = System("open")
    s.add("mass", Mass(m=1.0, v0=1.0))
    s.add("c", cls())
    s.connect("mass.flange_b", "c.flange_b" if open_flange == "flange_a" else "c.flange_a")
    with pytest.raises(PortConnectionError, match=rf"'c\.{open_flange}' is not connected.*"
                                                  "never transmits a force"):
        s.compile()
