"""Index reduction (Pantelides, dummy derivatives): higher-index models compile and match
closed forms; sensitivities through a reduced model match central differences; models
that cannot be reduced get an error naming the equations and why."""

import casadi as ca
import numpy as np
import pytest

from cedecouple import System
from cedecouple.core.component import Component, Parameter
from cedecouple.core.ports import Flange
from cedecouple.errors import InitializationError, StructuralSingularityError
from cedecouple.library import (Accelerate, Constant, Damper, Fixed, Force, Mass, Position, Rod,
                                Spring)

TIGHT = {"rtol": 1e-10, "atol": 1e-12}
A0, M, C = 2.0, 3.0, 10.0


def accelerated_mass(spring: bool) -> System:
    """An Accelerate source (a = A0, from s0 = 0.05 m, v0 = 0.4 m/s) driving a mass at
    flange_a; with ``spring``, the mass's flange_b is tied to a wall at 0 by a spring."""
    s = System("accelerated")
    s.add("a_ref", Constant(k=A0))
    s.add("src", Accelerate(s0=0.05, v0=0.4))
    s.add("mass", Mass(m=M, L=0.02))
    s.connect("a_ref.y", "src.a_ref")
    s.connect("src.flange", "mass.flange_a")
    if spring:
        s.add("wall", Fixed())
        s.add("k", Spring(c=C))
        s.connect("wall.flange", "k.flange_a")
        s.connect("k.flange_b", "mass.flange_b")
    return s


@pytest.mark.parametrize("spring", [False, True], ids=["alone", "with_spring"])
def test_accelerate_source_drives_a_mass(spring):
    """s = s0 + v0 t + A0 t^2 / 2 for the source and the mass (its centre L/2 ahead); the
    source pushes with m A0 (+ c s_b through the spring)."""
    model = accelerated_mass(spring).compile()
    assert model.state_names == ["src.s", "src.v"]  # the source keeps its states (prefer)
    r = model.simulate(t_end=1.0, dt=0.05, **TIGHT)
    t = r.t
    s = 0.05 + 0.4 * t + A0 * t**2 / 2
    assert np.max(np.abs(r["mass.s"] - (s + 0.01))) < 1e-9
    assert np.max(np.abs(r["mass.v"] - (0.4 + A0 * t))) < 1e-9
    assert np.max(np.abs(r["mass.a"] - A0)) < 1e-9
    push = M * A0 + (C * (s + 0.02) if spring else 0.0)
    assert np.max(np.abs(r["mass.flange_a.f"] - push)) < 1e-8


def rod_pair(v2: float = 1.0) -> System:
    """wall - spring - m1 = rod (L = 0.1) = m2: the two masses each with their own states and
    start values (m2 at 0.1 m, both at 1 m/s unless ``v2`` says otherwise)."""
    s = System("rod")
    s.add("wall", Fixed())
    s.add("k", Spring(c=C))
    s.add("m1", Mass(m=1.0, s0=0.0, v0=1.0))
    s.add("rod", Rod(L=0.1))
    s.add("m2", Mass(m=2.0, s0=0.1, v0=v2))
    s.connect("wall.flange", "k.flange_a")
    s.connect("k.flange_b", "m1.flange_a")
    s.connect("m1.flange_b", "rod.flange_a")
    s.connect("rod.flange_b", "m2.flange_a")
    return s


def test_rod_between_two_masses_moves_them_as_one_body():
    """The pair oscillates on the spring as one body of 3 kg: s1 = sin(w t) / w,
    w = sqrt(c / 3); the rod pushes m2 with m2 * a2."""
    model = rod_pair().compile()
    assert model.state_names == ["m1.s", "m1.v"]
    r = model.simulate(t_end=2.0, dt=0.05, **TIGHT)
    w = np.sqrt(C / 3.0)
    assert np.max(np.abs(r["m1.s"] - np.sin(w * r.t) / w)) < 1e-8
    assert np.max(np.abs(r["m2.v"] - np.cos(w * r.t))) < 1e-8
    assert np.max(np.abs(r["m2.s"] - r["m1.s"] - 0.1)) < 1e-14
    assert np.max(np.abs(r["rod.flange_b.f"] - 2.0 * w * np.sin(w * r.t))) < 1e-7


def test_inconsistent_start_of_a_demoted_state_warns_and_follows_the_kept_one():
    """m2.v0 = 3 m/s contradicts the rod (m1 starts at 1 m/s): m2.v is no longer a state,
    so it starts at m1's velocity, with a warning naming both."""
    model = rod_pair(v2=3.0).compile()
    with pytest.warns(UserWarning, match=r"'m2\.v' is joined rigidly to 'm1\.v'.*m2\.v0 = 3"):
        r = model.simulate(t_end=0.5, dt=0.05, **TIGHT)
    assert r["m2.v"][0] == pytest.approx(1.0, abs=1e-12)


def test_sensitivity_through_the_reduced_model_matches_central_differences():
    model = rod_pair().compile()
    metrics = {"x_end": {"final": "m2.s"}, "v_end": {"final": "m2.v"}}
    S = model.sensitivities(metrics=metrics, wrt=["m2.m", "k.c"], t_end=1.0, **TIGHT)
    for name, h in (("m2.m", 1e-4), ("k.c", 1e-3)):
        p0 = model.defaults[name]
        up = model.simulate(params={name: p0 + h}, t_end=1.0, dt=0.5, **TIGHT)
        down = model.simulate(params={name: p0 - h}, t_end=1.0, dt=0.5, **TIGHT)
        for metric, var in (("x_end", "m2.s"), ("v_end", "m2.v")):
            fd = (up[var][-1] - down[var][-1]) / (2 * h)
            assert S.gradient[metric][name] == pytest.approx(fd, rel=1e-5, abs=1e-9)


def test_position_source_on_a_mass_whose_velocity_is_a_state():
    """s = 0.1 sin(3 t): the mass's states follow the source, the source pushes m s''."""
    s = System("shaken")
    s.add("src", Position(function=lambda t: 0.1 * ca.sin(3 * t)))
    s.add("mass", Mass(m=2.0))
    s.connect("src.flange", "mass.flange_a")
    r = s.compile().simulate(t_end=1.0, dt=0.05, **TIGHT)
    assert np.max(np.abs(r["mass.v"] - 0.3 * np.cos(3 * r.t))) < 1e-12
    assert np.max(np.abs(r["mass.flange_a.f"] + 2.0 * 0.9 * np.sin(3 * r.t))) < 1e-12


class Lever(Component):
    """Ideal lever: flange_b.s = ratio * flange_a.s, flange_a.f + ratio * flange_b.f = 0
    (no power lost), or with ``kink`` flange_b.s = ratio * |flange_a.s|."""

    ratio = Parameter(2.0, unit="1", doc="transmission ratio")
    flange_a = Flange("input")
    flange_b = Flange("output")
    kink = False

    def equations(self, x):
        sa = ca.fabs(x.flange_a.s) if self.kink else x.flange_a.s
        return {"flange_b.s = ratio*flange_a.s": x.flange_b.s - x.ratio * sa,
                "flange_a.f + ratio*flange_b.f = 0": x.flange_a.f + x.ratio * x.flange_b.f}


def levered(kink: bool = False) -> System:
    """A force F = 1 N on m1 (1 kg), m2 (0.5 kg) behind a lever of ratio 2: a position
    constraint between two states (index 3)."""
    s = System("lever")
    s.add("push", Force(F=1.0))
    s.add("m1", Mass(m=1.0, s0=0.1))
    lever = Lever()
    lever.kink = kink
    s.add("lever", lever)
    s.add("m2", Mass(m=0.5, s0=0.2))
    s.connect("push.flange", "m1.flange_a")
    s.connect("m1.flange_b", "lever.flange_a")
    s.connect("lever.flange_b", "m2.flange_a")
    return s


def test_lever_between_two_masses_is_reduced_from_index_three():
    """Effective mass m1 + r^2 m2 = 3 kg: s1 = 0.1 + t^2 / 6, s2 = 2 s1."""
    model = levered().compile()
    assert model.state_names == ["m1.s", "m1.v"]
    r = model.simulate(t_end=1.0, dt=0.05, **TIGHT)
    assert np.max(np.abs(r["m1.s"] - (0.1 + r.t**2 / 6))) < 1e-9
    assert np.max(np.abs(r["m2.s"] - 2 * r["m1.s"])) < 1e-12
    assert np.max(np.abs(r["m2.a"] - 2 / 3)) < 1e-9


def test_constraint_that_is_not_differentiable_is_named():
    with pytest.raises(StructuralSingularityError,
                       match=r"differentiate the equation lever: flange_b\.s = ratio\*flange_a\.s"
                             r".*fabs"):
        levered(kink=True).compile()


class FrictionlessGuide(Component):
    """A wrong model of a guide: it holds its flange on flange.s^2 = R^2 but takes no
    force (flange.f = 0), so nothing can keep a body on it."""

    R = Parameter(0.5, unit="m", doc="radius")
    flange = Flange("guided flange")

    def equations(self, x):
        return {"flange.s^2 = R^2": x.flange.s**2 - x.R**2, "flange.f = 0": x.flange.f}


def test_structurally_singular_model_says_differentiation_does_not_help():
    """A mass on a guide without reaction force (one equation too many there) and a spring
    floating in the air (one unknown too many): as many equations as unknowns, but
    differentiating the guide's constraint never gives it an unknown of its own."""
    s = System("floating")
    s.add("mass", Mass(m=M, s0=0.5))
    s.add("guide", FrictionlessGuide())
    s.connect("guide.flange", "mass.flange_a")
    s.add("k", Spring(c=C))
    with pytest.raises(StructuralSingularityError) as err:
        s.compile()
    msg = str(err.value)
    assert "structurally singular" in msg and "k.flange_a.s" in msg
    assert "Index reduction did not help" in msg and "guide: flange.s^2 = R^2" in msg


def test_velocity_of_a_node_fixed_by_a_spring_is_differentiated():
    """wall - spring - node - damper - force: c s = F fixes the node (s = F/c), so its
    velocity is 0 and the free end of the damper moves at F/d. (Was refused before index
    reduction, as 'unknown d.flange_b.s appears in no equation', then as needing it.)"""
    s = System("creep")
    s.add("wall", Fixed())
    s.add("k", Spring(c=100.0))
    s.add("d", Damper(d=5.0))
    s.add("push", Force(F=1.0))
    s.connect("wall.flange", "k.flange_a")
    s.connect("k.flange_b", "d.flange_a")
    s.connect("d.flange_b", "push.flange")
    r = s.compile().simulate(t_end=1.0, dt=0.25, **TIGHT)
    assert np.max(np.abs(r["k.flange_b.s"] - 0.01)) < 1e-14
    assert np.max(np.abs(r["k.flange_b.v"])) < 1e-14
    assert np.max(np.abs(r["push.flange.s"] - 0.2 * r.t)) < 1e-12


def test_rigidly_joined_masses_and_a_rod_together():
    """m1 and m2 in direct contact (merged by the aliases: a repeated der(s) = v, set
    aside) and m3 behind a rod: one body of 6 kg under F = 3 N."""
    s = System("train")
    s.add("push", Force(F=3.0))
    s.add("m1", Mass(m=1.0, L=0.1))
    s.add("m2", Mass(m=2.0, L=0.1, s0=0.1))
    s.add("rod", Rod(L=0.5))
    s.add("m3", Mass(m=3.0, s0=0.65))
    s.connect("push.flange", "m1.flange_a")
    s.connect("m1.flange_b", "m2.flange_a")
    s.connect("m2.flange_b", "rod.flange_a")
    s.connect("rod.flange_b", "m3.flange_a")
    model = s.compile()
    assert model.n_states == 2
    r = model.simulate(t_end=1.0, dt=0.1, **TIGHT)
    assert np.max(np.abs(r["m3.s"] - (0.65 + 0.25 * r.t**2))) < 1e-10
    assert np.max(np.abs(r["rod.flange_b.f"] + 1.5)) < 1e-10  # the rod pushes m3 with m3 a


def test_index_one_models_never_reach_index_reduction(monkeypatch):
    """No cost for index-1 models: the stage is not even entered."""
    def refuse(*args):
        raise AssertionError("index reduction entered")
    monkeypatch.setattr("cedecouple.compiler.wellposed.reduce_index", refuse)
    s = System("chain")
    s.add("wall", Fixed())
    s.add("k", Spring(c=C))
    s.add("mass", Mass(m=M, s0=0.1))
    s.connect("wall.flange", "k.flange_a")
    s.connect("k.flange_b", "mass.flange_a")
    assert s.compile().n_states == 2


def test_initialization_of_a_reduced_model():
    """steady on the rod pair: the one body at rest at the spring's rest length (0); a
    demoted state cannot be released, and the error says why."""
    s = rod_pair()
    s.initial(steady=["m1"])
    model = s.compile()
    x0 = dict(zip(model.state_names, model.initial_state()))
    assert x0["m1.s"] == pytest.approx(0.0, abs=1e-12) and x0["m1.v"] == pytest.approx(0.0, abs=1e-12)
    s = rod_pair()
    s.initial(free=["m2.v"], equations=["m2.v = 0"])
    with pytest.raises(InitializationError, match=r"'m2\.v' is an algebraic variable after index reduction"):
        s.compile()


ACCELERATED_YAML = """
name: accelerated
components:
  a_ref: {type: Constant, k: 2.0}
  src: {type: Accelerate, v0: 0.4 m/s}
  mass: {type: Mass, m: 3 kg}
  rod: {type: Rod, L: 0.2 m}
  m2: {type: Mass, m: 1 kg, s0: 0.2 m, v0: 0.4 m/s}
connections:
  - [a_ref.y, src.a_ref]
  - [src.flange, mass.flange_a]
  - [mass.flange_b, rod.flange_a]
  - [rod.flange_b, m2.flange_a]
"""


def test_accelerate_and_rod_from_yaml():
    """The source moves the mass and, through the rod, a second mass: both follow
    s = 0.4 t + t^2 (the rod 0.2 m ahead); the source pushes (3 + 1) kg * 2 m/s^2."""
    from cedecouple.io.yamlio import loads
    model = loads(ACCELERATED_YAML).compile()
    assert model.state_names == ["src.s", "src.v"]
    r = model.simulate(t_end=1.0, dt=0.1, **TIGHT)
    assert np.max(np.abs(r["m2.s"] - (0.2 + 0.4 * r.t + r.t**2))) < 1e-9
    assert np.max(np.abs(r["src.flange.f"] + 8.0)) < 1e-8
