"""A start value released twice (``initial: {free: [x, x]}``, a steady path listed twice
or under another, a free state under a steady path) and a state guessed twice are errors
that name the entry, at its line for a file; they were accepted silently."""

import re

import pytest

from cedecouple import System
from cedecouple.errors import InitializationError, ModelError
from cedecouple.io.yamlio import loads, locate_error
from cedecouple.io.yamlnodes import YamlError
from cedecouple.library import ConstantForce, Fixed, Mass, Spring
from test_initialization_audit import SPRING_MASS_YAML  # noqa: E402

#: the audit's spring-mass file up to its ``initial:`` line (line 11), for a section after it
SPRING_MASS = SPRING_MASS_YAML.lstrip("\n").replace("  INITIAL\n", "")
#: the rest: s = s_rel0 + F / c [m]
REST = 0.1 + 20.0 / 400.0


@pytest.mark.parametrize("section,line,message", [
    ("  free:\n    - mass.s\n    - mass.s\n  equations: ['der(mass.v) = 0']", 14,
     "initial free 'mass.s' is listed twice (first at line 13)"),
    ("  steady: [mass, mass]", 12, "initial steady 'mass' is listed twice (both on this line)"),
    ("  steady: [mass]\n  guess: {mass.s: 0.2, mass.s: 0.3}", 13, "duplicate key 'mass.s'"),
])
def test_an_entry_listed_twice_in_a_file_is_an_error_at_its_line(section, line, message):
    with pytest.raises(YamlError) as err:
        loads(SPRING_MASS + section)
    assert f"<string>:{line}:" in str(err.value) and message in str(err.value)


def test_a_free_state_under_a_steady_path_is_an_error_at_the_free_entry():
    """steady: [mass] releases mass.s already; free: [mass.s] released it a second time
    (silently, the same start); the error is at the file's ``free`` line."""
    system = loads(SPRING_MASS + "  steady: [mass]\n  free: [mass.s]")
    with pytest.raises(InitializationError) as err:
        system.compile()
    located = str(locate_error(system, err.value))
    assert re.search(r"<string>:13: initial.free: initial free 'mass.s' is released already by steady 'mass'",
                     located)
    assert loads(SPRING_MASS + "  steady: [mass]").compile().initial_state() == pytest.approx([REST, 0.0],
                                                                                               abs=1e-15)


def spring_mass(**initial) -> System:
    s = System("spring_mass")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=400.0, s_rel0=0.1))
    s.add("mass", Mass(m=2.0, s0=0.5))
    s.add("push", ConstantForce(F=20.0))
    for a, b in (("wall.flange", "spring.flange_a"), ("spring.flange_b", "mass.flange_a"),
                 ("push.flange", "mass.flange_b")):
        s.connect(a, b)
    s.initial(**initial)
    return s


@pytest.mark.parametrize("initial,message", [
    ({"steady": ["mass"], "free": ["mass.v"]}, "initial free 'mass.v' is released already by steady 'mass'"),
])
def test_a_start_value_released_twice_in_python_is_an_initialization_error(initial, message):
    with pytest.raises(InitializationError, match=re.escape(message)):
        spring_mass(**initial).compile()
    assert spring_mass(steady=["mass"]).compile().initial_state() == pytest.approx([REST, 0.0], abs=1e-15)


def test_an_entry_given_twice_to_one_system_is_an_error():
    with pytest.raises(ModelError, match="initial steady 'mass' is listed twice"):
        spring_mass(steady=["mass", "mass"])
    with pytest.raises(ModelError, match="initial free 'mass.s' is listed twice"):
        spring_mass(free=["mass.s"]).initial(free=["mass.s"])


def test_overlapping_steady_paths_release_their_union():
    """A steady path under another (a subsystem's own and the one of the system above, or
    'all' with a path) releases each state once, the same start as the outer path alone."""
    assert spring_mass(steady=["all", "mass"]).compile().initial_state() == pytest.approx([REST, 0.0], abs=1e-15)
    top = System("top")
    top.add("rig", spring_mass(steady=["mass"]))
    top.initial(steady=["rig"])
    assert top.compile().initial_state() == pytest.approx([REST, 0.0], abs=1e-15)


def test_a_state_guessed_twice_by_one_system_is_an_error_the_system_above_overrides():
    """Twice by two calls of one system: an error (the second guess replaced the first).
    A guess of the system above a subsystem overrides the subsystem's own, as its
    parameters do."""
    s = spring_mass(steady=["mass"], guess={"mass.s": 0.2})
    with pytest.raises(ModelError, match="initial guess 'mass.s' is given twice"):
        s.initial(guess={"mass.s": 0.3})
    top = System("top")
    top.add("rig", spring_mass(steady=["mass"], guess={"mass.s": 0.2}))
    top.initial(guess={"rig.mass.s": 0.3})
    assert top.compile().initial_state() == pytest.approx([REST, 0.0], abs=1e-15)
    alone = System("top")
    alone.add("rig", spring_mass(steady=["mass"], guess={"mass.s": 0.2}))
    assert alone.compile().initial_state() == pytest.approx([REST, 0.0], abs=1e-15)
