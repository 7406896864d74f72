"""Friction laws against closed forms: a sliding mass decelerated by its friction.

While the speed is far above the regularisation scale v_s (tanh(20) = 1 - 8e-18), the
regularised Coulomb force is the constant d and m v' = -d - b v integrates in closed
form: v(t) = (v0 + d/b) exp(-b t/m) - d/b, or v0 - d t/m for b = 0.
"""

import math

import numpy as np
import pytest

from cedecouple import ParameterError, System
from cedecouple.library import Constant, Fixed, Friction, Mass, NormalForceFriction

RTOL, ATOL = 1e-10, 1e-12


def sliding(friction, m, v0, t_end, mass_on="b", normal=None, n_out=1001):
    """A mass sliding at v0 on a fixed guide through ``friction``; result."""
    s = System("slide")
    s.add("mass", Mass(m=m, v0=v0))
    s.add("fr", friction)
    s.add("guide", Fixed())
    if mass_on == "b":
        s.connect("guide.flange", "fr.flange_a")
        s.connect("fr.flange_b", "mass.flange_a")
    else:
        s.connect("mass.flange_b", "fr.flange_a")
        s.connect("fr.flange_b", "guide.flange")
    if normal is not None:
        s.add("normal", Constant(k=normal))
        s.connect("normal.y", "fr.normal_force")
    return s.compile().simulate(t_end=t_end, n_out=n_out, rtol=RTOL, atol=ATOL)


def fast(r, v_s, factor=20):
    return np.abs(r["mass.v"]) > factor * v_s


@pytest.mark.parametrize("v0,mass_on", [(1.0, "b"), (-1.0, "b"), (1.0, "a"), (-1.0, "a")])
def test_coulomb_friction_decelerates_at_d_over_m(v0, mass_on):
    m, d, v_s = 0.5, 2.0, 1e-3
    r = sliding(Friction(b=0.0, d=d, v_s=v_s), m, v0, t_end=0.3, mass_on=mass_on)
    ok = fast(r, v_s)
    assert ok.sum() > 500
    expected = v0 - math.copysign(d / m, v0) * r.t
    np.testing.assert_allclose(r["mass.v"][ok], expected[ok], rtol=0, atol=1e-9)
    # the Coulomb force approaches d sign(v_rel) for |v_rel| >> v_s
    v_rel = r["fr.v_rel"]
    np.testing.assert_allclose(r["fr.f"][ok], d * np.sign(v_rel[ok]), rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_rel, r["mass.v"] if mass_on == "b" else -r["mass.v"], atol=1e-15)


def test_coulomb_friction_is_regularised_by_tanh():
    m, d, v_s = 0.5, 2.0, 1e-3
    r = sliding(Friction(b=0.0, d=d, v_s=v_s), m, 1.0, t_end=0.3)
    np.testing.assert_allclose(r["fr.f"], d * np.tanh(r["fr.v_rel"] / v_s), rtol=1e-12, atol=1e-14)
    # after the stop the mass creeps toward rest (time constant m v_s / d); it never
    # reverses beyond the integrator's absolute tolerance
    assert r["mass.v"].min() >= -10 * ATOL
    assert abs(r["mass.v"][-1]) < 1e-3 * v_s
    # in the linear range the force is about d v / v_s (it is not the Coulomb level)
    slow = (r["mass.v"] > 1e-9) & (r["mass.v"] < 0.01 * v_s)
    assert slow.any()
    np.testing.assert_allclose(r["fr.f"][slow], d * r["mass.v"][slow] / v_s, rtol=1e-3)


def test_viscous_friction_exponential_decay():
    m, b, v0 = 0.5, 3.0, 1.0
    r = sliding(Friction(b=b, d=0.0), m, v0, t_end=0.5)
    np.testing.assert_allclose(r["mass.v"], v0 * np.exp(-b * r.t / m), rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(r["fr.f"], b * r["fr.v_rel"], rtol=1e-12)


def test_viscous_and_coulomb_friction_combined():
    m, b, d, v0, v_s = 0.5, 3.0, 2.0, 1.0, 1e-3
    r = sliding(Friction(b=b, d=d, v_s=v_s), m, v0, t_end=0.5)
    ok = fast(r, v_s)
    expected = (v0 + d / b) * np.exp(-b * r.t / m) - d / b
    assert ok.sum() > 100
    np.testing.assert_allclose(r["mass.v"][ok], expected[ok], rtol=0, atol=1e-9)


@pytest.mark.parametrize("normal", [5.0, -5.0])
def test_normal_force_friction_scales_with_abs_normal_force(normal):
    m, mu, v0, v_s = 0.5, 0.12, 1.0, 1e-3
    r = sliding(NormalForceFriction(mu=mu, v_s=v_s), m, v0, t_end=0.5, normal=normal)
    ok = fast(r, v_s)
    assert ok.sum() > 500
    expected = v0 - mu * abs(normal) / m * r.t
    np.testing.assert_allclose(r["mass.v"][ok], expected[ok], rtol=0, atol=1e-9)
    np.testing.assert_allclose(r["fr.f"], mu * abs(normal) * np.tanh(r["fr.v_rel"] / v_s),
                               rtol=1e-12, atol=1e-14)


def test_normal_force_friction_viscous_term_and_doubling():
    m, mu, b, v0 = 0.5, 0.12, 3.0, 1.0
    r1 = sliding(NormalForceFriction(mu=mu, b=b), m, v0, t_end=0.05, normal=4.0)
    r2 = sliding(NormalForceFriction(mu=mu, b=b), m, v0, t_end=0.05, normal=8.0)
    for r, n in ((r1, 4.0), (r2, 8.0)):
        c = mu * n
        expected = (v0 + c / b) * np.exp(-b * r.t / m) - c / b
        np.testing.assert_allclose(r["mass.v"], expected, rtol=0, atol=1e-9)
    # twice the normal force, twice the Coulomb part of the force
    coul1 = r1["fr.f"] - b * r1["fr.v_rel"]
    coul2 = r2["fr.f"] - b * r2["fr.v_rel"]
    np.testing.assert_allclose(coul2[:10], 2 * coul1[:10], rtol=1e-9)


@pytest.mark.parametrize("cls,kw,name", [
    (Friction, {"v_s": 0.0}, "v_s"),
    (Friction, {"d": -1.0}, "d"),
    (Friction, {"b": -1.0}, "b"),
    (NormalForceFriction, {"mu": -0.1}, "mu"),
    (NormalForceFriction, {"v_s": -1e-3}, "v_s"),
])
def test_friction_parameter_errors_name_the_parameter(cls, kw, name):
    with pytest.raises(ParameterError, match=rf"\.{name}'"):
        cls(**kw)
