"""Modelica Standard Library 4.1.0 Translational examples rebuilt from cedecouple components.

Reference trajectories (Dymola, tolerance 1e-6) are in tests/data; agreement is checked at
every reference sample: 1e-4 in positions, 1e-3 in velocities. Modelica's Mass has
length L with flange_a at s - L/2 and flange_b at s + L/2, like cedecouple's Mass.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from cedecouple import Component, Parameter, System
from cedecouple.library import Damper, Fixed, Force, Mass, Spring, SpringDamper
from cedecouple.core.ports import Flange

from conftest import read_reference

POS_TOL, VEL_TOL = 1e-4, 1e-3
SIM = dict(rtol=1e-10, atol=1e-12)


def compare(result, ref, signals):
    """Every reference sample of each (cedecouple name, reference name, tolerance)."""
    for ours, theirs, tol in signals:
        np.testing.assert_allclose(result[ours], ref[theirs], rtol=0, atol=tol,
                                   err_msg=f"{ours} vs reference {theirs}")


class SupportedForce(Component):
    """Modelica Force with useSupport=true: f pushes ``flange`` in +x, ``support`` in -x."""

    F = Parameter(0.0, unit="N", doc="force")
    flange = Flange("driven flange")
    support = Flange("reaction flange")

    def equations(self, x):
        return {"flange.f = -f": x.flange.f + x.F, "support.f = f": x.support.f - x.F}


def test_oscillator():
    t_ref, ref = read_reference("Oscillator")
    freq = 15.9155  # Hz, Modelica.Blocks.Sources.Sine(freqHz=15.9155), amplitude 1
    s = System("Oscillator")
    for k in (1, 2):
        s.add(f"mass{k}", Mass(m=1.0, L=1.0, s0=-0.5, v0=0.0))
        s.add(f"spring{k}", Spring(c=1e4, s_rel0=1.0))
        s.add(f"fixed{k}", Fixed(s0=1.0))
        s.add(f"force{k}", Force(function=lambda t: ca.sin(2 * ca.pi * freq * t)))
        s.connect(f"force{k}.flange", f"mass{k}.flange_a")
        s.connect(f"mass{k}.flange_b", f"spring{k}.flange_a")
        s.connect(f"spring{k}.flange_b", f"fixed{k}.flange")
    s.add("damper1", Damper(d=10.0))
    s.connect("spring2.flange_a", "damper1.flange_a")
    s.connect("damper1.flange_b", "spring2.flange_b")
    model = s.compile()
    assert model.n_states == 4
    r = model.simulate(t_eval=t_ref, **SIM)
    v_rel = r["damper1.flange_b.v"] - r["damper1.flange_a.v"]
    s_rel = r["damper1.flange_b.s"] - r["damper1.flange_a.s"]
    compare(r, ref, [("mass1.s", "mass1.s", POS_TOL), ("mass1.v", "mass1.v", VEL_TOL)])
    np.testing.assert_allclose(s_rel, ref["damper1.s_rel"], rtol=0, atol=POS_TOL)
    np.testing.assert_allclose(v_rel, ref["damper1.v_rel"], rtol=0, atol=VEL_TOL)
    assert np.ptp(ref["mass1.s"]) > 50 * POS_TOL  # the comparison is not vacuous
    # mass1 also has an exact solution: x'' + w0^2 x = sin(w t) / m, at rest at t = 0
    w0, w = 100.0, 2 * np.pi * freq
    x = (np.sin(w * t_ref) - w / w0 * np.sin(w0 * t_ref)) / (w0 ** 2 - w ** 2)
    np.testing.assert_allclose(r["mass1.s"], -0.5 + x, rtol=0, atol=1e-8)


def test_damper():
    t_ref, ref = read_reference("Damper")
    s = System("Damper")
    for k in (1, 2, 3):
        s.add(f"mass{k}", Mass(m=1.0, L=1.0, s0=3.0, v0=10.0))
        s.add(f"fixed{k}", Fixed(s0=4.5))
    s.add("damper1", Damper(d=25.0))
    s.connect("mass1.flange_b", "damper1.flange_a")
    s.connect("damper1.flange_b", "fixed1.flange")
    s.add("damper2", Damper(d=25.0))
    s.add("spring2", Spring(c=1.0, s_rel0=1.0))
    s.connect("mass2.flange_b", "damper2.flange_a")
    s.connect("damper2.flange_a", "spring2.flange_a")
    s.connect("damper2.flange_b", "spring2.flange_b")
    s.connect("damper2.flange_b", "fixed2.flange")
    s.add("springDamper3", SpringDamper(c=1.0, d=25.0, s_rel0=1.0))
    s.connect("mass3.flange_b", "springDamper3.flange_a")
    s.connect("springDamper3.flange_b", "fixed3.flange")
    model = s.compile()
    assert model.n_states == 6
    r = model.simulate(t_eval=t_ref, **SIM)
    for name in ("damper1", "damper2", "springDamper3"):
        s_rel = r[f"{name}.flange_b.s"] - r[f"{name}.flange_a.s"]
        v_rel = r[f"{name}.flange_b.v"] - r[f"{name}.flange_a.v"]
        np.testing.assert_allclose(s_rel, ref[f"{name}.s_rel"], rtol=0, atol=POS_TOL, err_msg=name)
        np.testing.assert_allclose(v_rel, ref[f"{name}.v_rel"], rtol=0, atol=VEL_TOL, err_msg=name)


def test_sign_convention():
    """1 N pushing at flange_a, pulling at flange_b, and from a force source whose
    support is fixed: every 1 kg mass follows s = t^2/2 in +x."""
    t_ref, ref = read_reference("SignConvention")
    s = System("SignConvention")
    for k in (1, 2, 3):
        s.add(f"mass{k}", Mass(m=1.0, L=1.0))
    s.add("force1", Force(F=1.0))
    s.connect("force1.flange", "mass1.flange_a")
    s.add("force2", Force(function=lambda t: 1.0))
    s.connect("force2.flange", "mass2.flange_b")
    s.add("force3", SupportedForce(F=1.0))
    s.add("fixed", Fixed())
    s.connect("mass3.flange_b", "force3.flange")
    s.connect("fixed.flange", "force3.support")
    model = s.compile()
    assert model.n_states == 6
    r = model.simulate(t_eval=t_ref, **SIM)
    signals = [(f"mass{k}.{q}", f"mass{k}.{q}", POS_TOL if q == "s" else VEL_TOL)
               for k in (1, 2, 3) for q in ("s", "v")]
    compare(r, ref, signals)
    np.testing.assert_allclose(ref["mass3.s"], t_ref ** 2 / 2, rtol=0, atol=POS_TOL)
    np.testing.assert_allclose(r["fixed.flange.f"], -1.0, rtol=0, atol=1e-12)  # reaction on the support


@pytest.mark.parametrize("where", ["flange_a", "flange_b"])
def test_force_source_pushes_in_positive_direction(where):
    """Modelica's Force: flange.f = -f, so a positive f accelerates what it drives in +x."""
    s = System("push")
    s.add("mass", Mass(m=2.0, L=1.0))
    s.add("force", Force(F=3.0))
    s.connect("force.flange", f"mass.{where}")
    model = s.compile()
    a = model.rhs(0.0, model.initial_state())[model.state_names.index("mass.v")]
    assert a == pytest.approx(1.5, rel=1e-14)
