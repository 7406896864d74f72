"""Whole models against closed-form solutions (analytic references, explicit tolerances)."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from cedecouple import System
from cedecouple.library import Damper, Fixed, Force, Mass, Position, Spring

TOL = dict(rtol=1e-10, atol=1e-12)  # integrator tolerances of every simulation here
T = np.linspace(0.0, 2.0, 401)


def oscillator(m, c, d, x0, v0) -> System:
    """wall - (spring || damper) - mass, the spring unstretched at x = 0."""
    s = System("oscillator")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=c))
    s.add("damper", Damper(d=d))
    s.add("mass", Mass(m=m, s0=x0, v0=v0))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("wall.flange", "damper.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    s.connect("damper.flange_b", "mass.flange_a")
    return s


def damped_closed_form(t, m, c, d, x0, v0):
    """Position and velocity of m x'' + d x' + c x = 0, x(0) = x0, x'(0) = v0."""
    w0 = math.sqrt(c / m)
    zeta = d / (2.0 * math.sqrt(c * m))
    if zeta < 1.0:
        wd = w0 * math.sqrt(1.0 - zeta ** 2)
        sig = zeta * w0
        A, B = x0, (v0 + sig * x0) / wd
        e = np.exp(-sig * t)
        x = e * (A * np.cos(wd * t) + B * np.sin(wd * t))
        v = e * ((B * wd - sig * A) * np.cos(wd * t) - (A * wd + sig * B) * np.sin(wd * t))
    elif zeta == 1.0:
        B = v0 + w0 * x0
        e = np.exp(-w0 * t)
        x = (x0 + B * t) * e
        v = (B - w0 * (x0 + B * t)) * e
    else:
        q = w0 * math.sqrt(zeta ** 2 - 1.0)
        r1, r2 = -zeta * w0 + q, -zeta * w0 - q
        A = (v0 - r2 * x0) / (r1 - r2)
        B = x0 - A
        x = A * np.exp(r1 * t) + B * np.exp(r2 * t)
        v = A * r1 * np.exp(r1 * t) + B * r2 * np.exp(r2 * t)
    return x, v


@pytest.mark.parametrize("zeta", [0.2, 1.0, 2.5], ids=["under", "critical", "over"])
def test_damped_oscillator_matches_closed_form(zeta):
    m, c, x0, v0 = 2.0, 50.0, 0.1, -0.3
    d = 2.0 * zeta * math.sqrt(c * m)
    model = oscillator(m, c, d, x0, v0).compile()
    assert model.n_states == 2
    r = model.simulate(t_eval=T, **TOL)
    x, v = damped_closed_form(T, m, c, d, x0, v0)
    np.testing.assert_allclose(r["mass.s"], x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(r["mass.v"], v, rtol=0, atol=1e-6)
    # the spring and damper forces follow from the same trajectory
    np.testing.assert_allclose(r["spring.f"], c * x, rtol=0, atol=1e-4)
    np.testing.assert_allclose(r["damper.f"], d * v, rtol=0, atol=1e-4)


def test_undamped_chain_conserves_energy():
    n = 4
    s = System("chain")
    s.add("wall_a", Fixed())
    s.add("wall_b", Fixed(s0=5.0))
    prev = "wall_a.flange"
    for i in range(1, n + 1):
        s.add(f"k{i}", Spring(c=40.0 * i, s_rel0=0.5))
        s.add(f"m{i}", Mass(m=0.5 + 0.25 * i, L=0.5, s0=1.0 * i + 0.05 * (-1) ** i, v0=0.2 * i))
        s.connect(prev, f"k{i}.flange_a")
        s.connect(f"k{i}.flange_b", f"m{i}.flange_a")
        prev = f"m{i}.flange_b"
    s.add(f"k{n + 1}", Spring(c=70.0, s_rel0=0.5))
    s.connect(prev, f"k{n + 1}.flange_a")
    s.connect(f"k{n + 1}.flange_b", "wall_b.flange")
    model = s.compile()
    assert model.n_states == 2 * n
    r = model.simulate(t_end=3.0, n_out=601, rtol=1e-11, atol=1e-12)
    p = r.parameters
    kinetic = sum(0.5 * p[f"m{i}.m"] * r[f"m{i}.v"] ** 2 for i in range(1, n + 1))
    potential = sum(0.5 * p[f"k{i}.c"] * (r[f"k{i}.flange_b.s"] - r[f"k{i}.flange_a.s"]
                                          - p[f"k{i}.s_rel0"]) ** 2 for i in range(1, n + 2))
    energy = kinetic + potential
    assert energy[0] > 0.1  # the test means something: the chain is moving
    assert np.ptp(kinetic) > 0.1 * energy[0]  # energy is exchanged between the two forms
    np.testing.assert_allclose(energy, energy[0], rtol=1e-7, atol=0)


def test_directly_connected_masses_move_as_one():
    m1, m2, F = 1.5, 2.5, 3.0
    s = System("two_masses")
    s.add("push", Force(F=F))
    s.add("m1", Mass(m=m1, L=0.4))
    s.add("m2", Mass(m=m2, L=0.6, s0=0.5))  # m1.flange_b at 0.2 meets m2.flange_a at 0.2
    s.connect("push.flange", "m1.flange_a")
    s.connect("m1.flange_b", "m2.flange_a")
    model = s.compile()
    assert model.n_states == 2
    r = model.simulate(t_eval=T, **TOL)
    s_expected = F * T ** 2 / (2.0 * (m1 + m2))
    np.testing.assert_allclose(r["m1.s"], s_expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r["m2.s"], 0.5 + s_expected, rtol=0, atol=1e-9)
    np.testing.assert_allclose(r["m2.v"], F * T / (m1 + m2), rtol=0, atol=1e-9)
    # the contact force accelerates m2 alone
    np.testing.assert_allclose(r["m2.flange_a.f"], m2 * F / (m1 + m2), rtol=1e-9, atol=0)


def test_position_source_drives_damper_and_mass():
    A, w, d, m = 0.2, 3.0, 4.0, 2.0
    s = System("driven")
    s.add("src", Position(function=lambda t: A * ca.sin(w * t)))
    s.add("damper", Damper(d=d))
    s.add("mass", Mass(m=m))
    s.connect("src.flange", "damper.flange_a")
    s.connect("damper.flange_b", "mass.flange_a")
    model = s.compile()
    assert model.n_states == 2
    r = model.simulate(t_eval=T, **TOL)
    # the compiler derives the source's velocity symbolically
    np.testing.assert_allclose(r["src.flange.v"], A * w * np.cos(w * T), rtol=0, atol=1e-12)
    # m v' = d (A w cos(w t) - v), v(0) = 0
    lam = d / m
    k = lam * A * w / (lam ** 2 + w ** 2)
    C = -lam * k
    v = k * (lam * np.cos(w * T) + w * np.sin(w * T)) + C * np.exp(-lam * T)
    x = k * (lam * np.sin(w * T) / w + 1.0 - np.cos(w * T)) + C * (1.0 - np.exp(-lam * T)) / lam
    np.testing.assert_allclose(r["mass.v"], v, rtol=0, atol=1e-6)
    np.testing.assert_allclose(r["mass.s"], x, rtol=0, atol=1e-6)
    np.testing.assert_allclose(r["src.flange.s"], A * np.sin(w * T), rtol=0, atol=1e-12)


def test_maxwell_element_matches_closed_form():
    """wall - spring(c) - massless node - damper(d) - mass(m), the mass launched at v0.

    The spring stretch x (= node position) obeys x'' + (c/d) x' + (c/m) x = 0 with
    x(0) = 0, x'(0) = v0, and the mass velocity is v = x' + (c/d) x.
    """
    c, d, m, v0 = 100.0, 10.0, 1.0, 1.5
    s = System("maxwell")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=c))
    s.add("damper", Damper(d=d))
    s.add("mass", Mass(m=m, v0=v0))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "damper.flange_a")
    s.connect("damper.flange_b", "mass.flange_a")
    model = s.compile()
    assert model.n_states == 3  # the node position becomes a state
    assert len(model.promoted_states) == 1
    r = model.simulate(t_eval=T, **TOL)
    sig = c / (2.0 * d)
    wd = math.sqrt(c / m - sig ** 2)
    e, cs, sn = np.exp(-sig * T), np.cos(wd * T), np.sin(wd * T)
    x = v0 / wd * e * sn
    v = v0 * e * (cs + sig / wd * sn)
    w2 = sig ** 2 + wd ** 2
    int_cos = (sig + e * (wd * sn - sig * cs)) / w2
    int_sin = (wd - e * (sig * sn + wd * cs)) / w2
    pos = v0 * (int_cos + sig / wd * int_sin)
    np.testing.assert_allclose(r["damper.flange_a.s"], x, rtol=0, atol=1e-7)
    np.testing.assert_allclose(r["mass.v"], v, rtol=0, atol=1e-6)
    np.testing.assert_allclose(r["mass.s"], pos, rtol=0, atol=1e-6)
    np.testing.assert_allclose(r["spring.f"], c * x, rtol=0, atol=1e-5)
    np.testing.assert_allclose(r["damper.f"], c * x, rtol=0, atol=1e-5)  # massless node


def test_force_through_a_damper_integrates_the_free_flange():
    """wall - damper - force: no component positions the driven flange, its velocity is
    F/d, so the compiler makes its position a state and s = F t / d.

    Regression: rejected as 'unknown d.flange_b.s appears in no equation'."""
    F, d = 2.0, 8.0
    s = System("creep")
    s.add("wall", Fixed())
    s.add("damper", Damper(d=d))
    s.add("push", Force(F=F))
    s.connect("wall.flange", "damper.flange_a")
    s.connect("damper.flange_b", "push.flange")
    model = s.compile()
    assert model.n_states == 1 and model.promoted_states == model.state_names
    r = model.simulate(t_eval=T, **TOL)
    np.testing.assert_allclose(r["push.flange.s"], F * T / d, rtol=0, atol=1e-10)
    np.testing.assert_allclose(r["damper.flange_b.v"], F / d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["wall.flange.f"], F, rtol=0, atol=1e-12)  # pulled in +x
