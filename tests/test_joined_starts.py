"""The start warning of a body joined rigidly to another (a rod pair, whose second body
index reduction demotes; masses touching, merged into one state): it states where the
body really starts, from the run's start state (solved by the initialization where a
start is released), and its advice fits: set the kept body's start, or, where that start
is solved, the joined body's start value has no effect."""

import re
import warnings

import pytest

from cedecouple import System
from cedecouple.library import ConstantForce, Fixed, Force, Mass, Rod, Spring

C, S_REL0, F, L = 200.0, 0.3, -4.9, 0.1  # N/m, m, N, m


def sprung_pair(steady: bool, joint: str = "rod") -> System:
    """wall (at 0) - spring (c, s_rel0) - mass, joined to m2 by a rod of length L (or
    touching it, ``joint="touch"``: mass.L = m2.L = L, so m2 sits L ahead), a constant
    force F on m2; mass.s0 = 1 and m2.s0 = 1.05 disagree with the joint (1.1)."""
    s = System("pair")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=C, s_rel0=S_REL0))
    s.add("pull", ConstantForce(F=F))
    s.connect("wall.flange", "spring.flange_a")
    if joint == "rod":
        s.add("mass", Mass(m=0.5, s0=1.0))
        s.add("rod", Rod(L=L))
        s.add("m2", Mass(m=0.25, s0=1.05))
        s.connect("mass.flange_b", "rod.flange_a")
        s.connect("rod.flange_b", "m2.flange_a")
    else:
        s.add("mass", Mass(m=0.5, L=L, s0=1.0))
        s.add("m2", Mass(m=0.25, L=L, s0=1.05))
        s.connect("mass.flange_b", "m2.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    s.connect("pull.flange", "m2.flange_b")
    if steady:
        s.initial(steady=["mass"])
    return s


def start_warnings(model, **run):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = model.simulate(t_end=0.01, dt=0.01, **run)
    return r, [str(w.message) for w in caught if "joined rigidly" in str(w.message)]


@pytest.mark.parametrize("joint", ["rod", "touch"])
def test_a_plain_start_warns_with_the_joint_position_and_to_set_the_kept_start(joint):
    """No initialization: the kept body starts at its s0 = 1, so m2 at 1 + L = 1.1."""
    model = sprung_pair(steady=False, joint=joint).compile()
    r, msgs = start_warnings(model)
    assert r["m2.s"][0] == pytest.approx(1.0 + L, abs=1e-12)
    assert msgs == [f"'m2.s' is joined rigidly to 'mass.s', so it starts where the joint puts it "
                    f"({1.0 + L:g}), not at m2.s0 = 1.05; set the start of 'mass.s' instead"]


@pytest.mark.parametrize("joint", ["rod", "touch"])
def test_a_steady_start_warns_with_the_solved_position_and_that_the_start_has_no_effect(joint):
    """steady: the spring holds the pair against F, s_mass = s_rel0 + F / c (0.2755 m at
    L = 0.1, 0.2255 m at L = 0.05), so m2 starts L ahead of it, not at 1 + L."""
    model = sprung_pair(steady=True, joint=joint).compile()
    for length in (L, L / 2):
        length_of = {"rod.L": length} if joint == "rod" else {"mass.L": length, "m2.L": length}
        r, msgs = start_warnings(model, params=length_of)
        s1 = S_REL0 + F / C + (length / 2 if joint == "touch" else 0.0)
        assert r["mass.s"][0] == pytest.approx(s1, abs=1e-12)
        assert r["m2.s"][0] == pytest.approx(s1 + length, abs=1e-12)
        assert msgs == [f"'m2.s' is joined rigidly to 'mass.s', so it starts where the joint puts it "
                        f"({s1 + length:g}), not at m2.s0 = 1.05: the initialization solves the "
                        "start of 'mass.s', so m2.s0 has no effect"]


def test_a_start_written_in_the_constructor_counts_as_set_even_at_the_default():
    """m2 = Mass(s0=0.0) (the class default, written): the joint puts it at 1.0, warned;
    left out, the default is no request and nothing is said."""
    for given, expected in (({"s0": 0.0}, 1), ({}, 0)):
        s = System("two")
        s.add("push", Force(F=1.0))
        s.add("m1", Mass(L=1.0, s0=0.0))
        s.add("m2", Mass(L=1.0, **given))
        s.connect("push.flange", "m1.flange_a")
        s.connect("m1.flange_b", "m2.flange_a")
        r, msgs = start_warnings(s.compile())
        assert r["m2.s"][0] == pytest.approx(1.0)
        assert len(msgs) == expected
        assert all(re.search(r"puts it \(1\), not at m2\.s0 = 0;", m) for m in msgs)
