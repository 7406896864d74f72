"""Chevron bi-stable spring against eq. (10)-(11): force curve, stable points, snap-through."""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from cedecouple import ParameterError, System
from cedecouple.library import (ChevronSpring, Fixed, Friction, HuntCrossleyContact,
                                KelvinVoigtStop, Mass, NormalForceFriction, Position)

RTOL, ATOL = 1e-10, 1e-12
N, K_B, L0, H = 1.0, 490.0, 0.062, 0.05
X_STABLE = math.sqrt(L0 ** 2 - H ** 2)  # 0.0367 m


def eq10(x, N=N, k_b=K_B, L0=L0, H=H):
    """F_b of eq. (10) (force on the housing) and the normal force, at slider coordinate x."""
    L = np.sqrt(H ** 2 + x ** 2)
    return -N * k_b * (L0 - L) * x / L, N * k_b * (L0 - L) * H / L


def test_quasi_static_force_curve_matches_eq10():
    """Slider driven through x = -45..45 mm at 61+ points; the housing at 0.3 m."""
    s_a, x_offset, x_max = 0.3, 0.01, 0.045
    s = System("curve")
    s.add("housing", Fixed(s0=s_a))
    s.add("spring", ChevronSpring(x_offset=x_offset))
    # slider position s_a + x_offset + x(t), x(t) = -x_max .. x_max over 1 s
    s.add("slider", Position(function=lambda t: s_a + x_offset + x_max * (2 * t - 1)))
    # core issue: a model without any state cannot be simulated (see the report); an
    # isolated mass gives the integrator a state and does not touch the spring
    s.add("dummy", Mass())
    s.connect("housing.flange", "spring.flange_a")
    s.connect("spring.flange_b", "slider.flange")
    r = s.compile().simulate(t_end=1.0, n_out=201, rtol=RTOL, atol=ATOL)
    x = x_max * (2 * r.t - 1)
    np.testing.assert_allclose(r["spring.x"], x, rtol=0, atol=1e-15)
    F_b, normal = eq10(x)
    assert np.ptp(F_b) > 1.0
    np.testing.assert_allclose(r["spring.f"], F_b, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(r["spring.normal_force.u"], normal, rtol=1e-12)
    # F_b acts on the housing (the body at flange_a) in +x; the slider receives -F_b
    np.testing.assert_allclose(r["housing.flange.f"], F_b, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(r["slider.flange.f"], -F_b, rtol=1e-12, atol=1e-14)
    # sign pattern of the paper: F_b < 0 for x > 0, F_b > 0 for x < 0 while L < L0,
    # i.e. |x| < sqrt(L0^2 - H^2); beyond, the springs are stretched and it reverses
    inner = np.abs(x) < X_STABLE - 1e-9
    outer = np.abs(x) > X_STABLE + 1e-9
    assert inner.sum() > 100 and outer.sum() > 20
    assert np.all(F_b[inner & (x > 1e-9)] < 0) and np.all(F_b[inner & (x < -1e-9)] > 0)
    assert np.all(np.sign(F_b[outer]) == np.sign(x[outer]))
    assert np.all(normal[inner] > 0) and np.all(normal[outer] < 0)


def test_stable_and_unstable_positions():
    x = np.array([-X_STABLE, 0.0, X_STABLE])
    F_b, _ = eq10(x)
    np.testing.assert_allclose(F_b, 0.0, atol=1e-12)
    # the force on the slider, F_s = -F_b, restores at +-X_STABLE and repels at 0
    h = 1e-6
    dFs = -(eq10(x + h)[0] - eq10(x - h)[0]) / (2 * h)
    assert dFs[0] < 0 and dFs[2] < 0 and dFs[1] > 0


@pytest.mark.parametrize("x0", [0.02, 0.05, -0.02, -0.05])
def test_damped_slider_settles_at_the_nearer_stable_position(x0):
    m, b = 0.048, 3.0
    s = System("settle")
    s.add("housing", Fixed())
    s.add("spring", ChevronSpring())
    s.add("damper", Friction(b=b, d=0.0))
    s.add("slider", Mass(m=m, s0=x0))
    s.connect("housing.flange", "spring.flange_a")
    s.connect("housing.flange", "damper.flange_a")
    s.connect("spring.flange_b", "slider.flange_a")
    s.connect("damper.flange_b", "slider.flange_a")
    r = s.compile().simulate(t_end=2.0, n_out=201, rtol=RTOL, atol=ATOL)
    assert r["spring.x"][-1] == pytest.approx(math.copysign(X_STABLE, x0), rel=1e-6)
    assert abs(r["spring.f"][-1]) < 1e-5


@pytest.mark.parametrize("x0", [1e-4, -1e-4])
def test_snap_through_past_neutral(x0):
    """At rest slightly past the neutral point, the slider snaps to that side."""
    m, b = 0.048, 3.0
    s = System("snap")
    s.add("housing", Fixed(s0=0.1))
    s.add("spring", ChevronSpring(x_offset=0.02))
    s.add("damper", Friction(b=b, d=0.0))
    s.add("slider", Mass(m=m, s0=0.1 + 0.02 + x0))
    s.connect("housing.flange", "spring.flange_a")
    s.connect("housing.flange", "damper.flange_a")
    s.connect("spring.flange_b", "slider.flange_a")
    s.connect("damper.flange_b", "slider.flange_a")
    r = s.compile().simulate(t_end=2.0, n_out=401, rtol=RTOL, atol=ATOL)
    x = r["spring.x"]
    assert np.all(np.sign(x) == np.sign(x0))  # never comes back across the neutral point
    assert abs(x).max() > 0.9 * X_STABLE
    assert x[-1] == pytest.approx(math.copysign(X_STABLE, x0), rel=1e-6)
    # early on it accelerates away from neutral
    assert np.sign(r["slider.a"][0]) == np.sign(x0)


@pytest.mark.parametrize("x0", [0.01, -0.01])
def test_slider_rests_on_the_end_stops_of_the_paper_geometry(x0):
    """Stroke C1 = C2 = 23.5 mm lies inside the stable points: the slider ends pressed on
    a stop, the stop's static force balancing the spring's (forward: Kelvin-Voigt
    k d = F_s; back: Hunt-Crossley k d^1.5 = -F_s). Guide friction mu |normal force|."""
    m, C1, C2, x_off, s_h = 0.048, 0.0235, 0.0235, 0.0235, 0.2
    k_fe, k_be = 1e6, 1e6
    s = System("stops")
    s.add("housing", Fixed(s0=s_h))
    s.add("spring", ChevronSpring(x_offset=x_off))
    s.add("guide", NormalForceFriction(mu=0.12, b=1.0))
    s.add("slider", Mass(m=m, s0=s_h + x_off + x0))
    # forward stop: slider (flange_a) against housing (flange_b), touching at x = C1
    s.add("fwd", KelvinVoigtStop(k=k_fe, c=200.0, gap=x_off + C1))
    # back stop: housing (flange_a) against slider (flange_b), touching at x = -C2
    s.add("back", HuntCrossleyContact(k=k_be, chi=3.5e6, gap=C2 - x_off))
    for comp in ("spring", "guide"):
        s.connect("housing.flange", comp + ".flange_a")
        s.connect(comp + ".flange_b", "slider.flange_a")
    s.connect("slider.flange_b", "fwd.flange_a")
    s.connect("fwd.flange_b", "housing.flange")
    s.connect("housing.flange", "back.flange_a")
    s.connect("back.flange_b", "slider.flange_a")
    s.connect("spring.normal_force", "guide.normal_force")
    r = s.compile().simulate(t_end=1.0, n_out=201, rtol=RTOL, atol=ATOL)

    def F_s(x):  # force of the spring on the slider, +x
        return -eq10(x)[0]

    if x0 > 0:
        delta = brentq(lambda d: k_fe * d - F_s(C1 + d), 0.0, 1e-3, xtol=1e-18)
        assert r["fwd.d"][-1] == pytest.approx(delta, rel=1e-6)
        assert r["spring.x"][-1] == pytest.approx(C1 + delta, rel=1e-9)
        assert r["back.F"][-1] == 0.0
    else:
        delta = brentq(lambda d: k_be * d ** 1.5 + F_s(-C2 - d), 0.0, 1e-2, xtol=1e-18)
        assert r["back.d"][-1] == pytest.approx(delta, rel=1e-6)
        assert r["spring.x"][-1] == pytest.approx(-C2 - delta, rel=1e-9)
        assert r["fwd.F"][-1] == 0.0
    # the guide friction saw the spring's normal force
    assert r["spring.normal_force.u"][-1] > 0
    assert np.abs(r["guide.f"]).max() > 0.0


def test_undamped_snap_through_conserves_energy():
    """No friction: kinetic + spring energy N k_b (L - L0)^2 / 2 is constant."""
    m, x0 = 0.048, 1e-3
    s = System("free")
    s.add("housing", Fixed())
    s.add("spring", ChevronSpring())
    s.add("slider", Mass(m=m, s0=x0))
    s.connect("housing.flange", "spring.flange_a")
    s.connect("spring.flange_b", "slider.flange_a")
    r = s.compile().simulate(t_end=0.5, n_out=501, rtol=RTOL, atol=ATOL)
    E = 0.5 * m * r["slider.v"] ** 2 + 0.5 * N * K_B * (r["spring.L"] - L0) ** 2
    assert r["slider.v"].max() > 0.1
    np.testing.assert_allclose(E, E[0], rtol=1e-7)


def test_chevron_parameter_checks():
    with pytest.raises(ParameterError, match=r"'ChevronSpring\.H' must be positive"):
        ChevronSpring(H=0.0)
    with pytest.raises(ParameterError, match=r"'ChevronSpring\.k_b'"):
        ChevronSpring(k_b=-1.0)
    s = System("bad")
    s.add("housing", Fixed())
    s.add("spring", ChevronSpring())
    s.add("slider", Mass(m=0.048, s0=0.01))
    s.connect("housing.flange", "spring.flange_a")
    s.connect("spring.flange_b", "slider.flange_a")
    model = s.compile()
    with pytest.raises(ParameterError, match=r"'spring\.L0'.*'spring\.H'.*bi-stable"):
        model.simulate({"spring.H": 0.07}, t_end=0.01)


def test_normal_force_counts_all_springs_on_one_side_of_the_guide():
    """The documented choice: N springs press the slider on its guide N times as hard as
    one (not antagonist pairs, whose perpendicular components would cancel)."""
    s = System("two")
    s.add("housing", Fixed(s0=0.0))
    s.add("one", ChevronSpring())
    s.add("two", ChevronSpring(N=2.0))
    s.add("slider", Position(function=lambda t: 0.01 + 0.01 * t))
    s.add("dummy", Mass())
    for name in ("one", "two"):
        s.connect("housing.flange", f"{name}.flange_a")
        s.connect(f"{name}.flange_b", "slider.flange")
    r = s.compile().simulate(t_end=1.0, n_out=11, rtol=RTOL, atol=ATOL)
    _, normal = eq10(0.01 + 0.01 * r.t)
    np.testing.assert_allclose(r["one.normal_force.u"], normal, rtol=1e-12)
    np.testing.assert_allclose(r["two.normal_force.u"], 2 * normal, rtol=1e-12)
