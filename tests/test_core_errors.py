"""Bad systems and bad requests: a project exception whose message names the offender."""

from __future__ import annotations

import re

import casadi as ca
import numpy as np
import pytest

from cedecouple import (Component, ModelError, Parameter, ParameterError, PortConnectionError,
                        Result, State, StructuralSingularityError, System, Variable,
                        WellPosednessError)
from cedecouple.library import Damper, Fixed, Force, Mass, Position, Spring
from cedecouple.core.ports import Flange, HydraulicPort, RealInput


class Chamber(Component):
    """A test component with a hydraulic port (hydraulic ports are required)."""

    V = Parameter(1e-4, unit="m^3", doc="volume", positive=True)
    port = HydraulicPort("fluid port")

    def equations(self, x):
        return {"no flow": x.port.q}


class Gauge(Component):
    """A test component with a signal input (inputs are required)."""

    u = RealInput("reading")
    y = Variable()

    def equations(self, x):
        return {"y = u": x.y - x.u.u}


class Anchor(Component):
    """A test component whose flange is declared required."""

    flange = Flange("must be attached", required=True)

    def equations(self, x):
        return {"flange.s = 0": x.flange.s}


class Loose(Component):
    """Two unknowns, one equation."""

    a = Variable()
    b = Variable()

    def equations(self, x):
        return {"a + b = 1": x.a + x.b - 1.0}


def pushed_mass() -> System:
    s = System("pushed")
    s.add("mass", Mass(m=2.0))
    s.add("push", Force(F=1.0))
    s.connect("push.flange", "mass.flange_a")
    return s


# -- ports and connections ---------------------------------------------------------
@pytest.mark.parametrize("comp, port, kind", [(Chamber(), "c.port", "HydraulicPort"),
                                              (Gauge(), "c.u", "RealInput"),
                                              (Anchor(), "c.flange", "Flange")])
def test_unconnected_required_port(comp, port, kind):
    s = System("lonely")
    s.add("c", comp)
    with pytest.raises(PortConnectionError, match=re.escape(f"port '{port}' is not connected")) as err:
        s.compile()
    assert kind in str(err.value)


def test_translational_flanges_are_not_required():
    s = System("free")
    s.add("mass", Mass(m=1.0, v0=2.0))
    model = s.compile()  # both flanges free: no force, uniform motion
    r = model.simulate(t_end=1.0, n_out=11)
    np.testing.assert_allclose(r["mass.s"], 2.0 * r.t, rtol=0, atol=1e-9)


def test_unknown_port_name_suggests_the_closest():
    s = pushed_mass()
    with pytest.raises(PortConnectionError, match=r"no port 'flange_c'.*Did you mean") as err:
        s.connect("mass.flange_c", "push.flange")
    assert "flange_a" in str(err.value) and "Mass 'mass'" in str(err.value)


def test_unknown_component_name_suggests_the_closest():
    s = pushed_mass()
    with pytest.raises(PortConnectionError, match=r"no component 'mas'.*Did you mean 'mass'"):
        s.connect("mas.flange_b", "push.flange")


def test_domain_mismatch_names_both_ports():
    s = System("mixed")
    s.add("mass", Mass())
    s.add("chamber", Chamber())
    with pytest.raises(PortConnectionError) as err:
        s.connect("mass.flange_a", "chamber.port")
    msg = str(err.value)
    assert "'mass.flange_a' (translational)" in msg and "'chamber.port' (hydraulic)" in msg


def test_subsystem_port_must_be_exposed():
    sub = System("sub")
    sub.add("mass", Mass())
    sub.expose("a", "mass.flange_a")
    top = System("top")
    top.add("sub", sub)
    top.add("wall", Fixed())
    with pytest.raises(PortConnectionError, match=r"exposes no port 'mass\.flange_a'.*Exposed: a"):
        top.connect("wall.flange", "sub.mass.flange_a")


# -- well-posedness --------------------------------------------------------------
def test_two_fixed_points_on_one_mass_are_over_determined():
    """Regression: only 'unknown w1.flange.f appears in no equation' was reported, not the
    equation that cannot hold."""
    s = System("over")
    s.add("w1", Fixed(s0=0.0))
    s.add("w2", Fixed(s0=0.0))
    s.add("mass", Mass())
    s.connect("w1.flange", "mass.flange_a")
    s.connect("w2.flange", "mass.flange_a")
    with pytest.raises(WellPosednessError, match="over-determined") as err:
        s.compile()
    msg = str(err.value)
    assert "w2.flange.s = w1.flange.s" in msg  # the equation that cannot hold
    assert "w1.s0" in msg and "w2.s0" in msg  # and what fixed each side
    assert "w1.flange.f" in msg  # the reaction forces nothing determines


def test_position_imposed_twice_is_over_determined():
    s = System("over")
    s.add("src", Position(function=lambda t: 0.1 * t))
    s.add("wall", Fixed())
    s.add("mass", Mass(L=0.2))
    s.connect("src.flange", "mass.flange_a")
    s.connect("wall.flange", "mass.flange_b")
    with pytest.raises(WellPosednessError, match="over-determined") as err:
        s.compile()
    msg = str(err.value)
    assert "mass.flange_b.s = wall.flange.s" in msg  # the equation that cannot hold
    assert "fixed by 'src: flange.s = s0 + s_ref(t)'" in msg and "by 'wall: flange.s = s0'" in msg


def test_duplicate_equation_is_over_determined():
    class Twice(Component):
        """x is given twice with different values."""
        x = Variable()

        def equations(self, x):
            return {"x = 1": 2.0 * x.x - 2.0, "x = 2": 3.0 * x.x - 6.0}

    s = System("twice")
    s.add("t", Twice())
    with pytest.raises(WellPosednessError, match="over-determined") as err:
        s.compile()
    assert "t: x = 1" in str(err.value) and "t: x = 2" in str(err.value)


def test_under_determined_names_unknowns_and_equations():
    s = System("under")
    s.add("loose", Loose())
    with pytest.raises(WellPosednessError, match="under-determined") as err:
        s.compile()
    msg = str(err.value)
    assert "'loose.a'" in msg and "loose.b" in msg and "loose: a + b = 1" in msg
    assert "0 equations for 1 unknowns" in msg  # after a = 1 - b eliminated a


def test_under_determined_loop_names_unknowns_and_equations():
    class Loop(Component):
        """Three unknowns in two coupled equations."""
        a = Variable()
        b = Variable()
        c = Variable()

        def equations(self, x):
            return {"a b = c": x.a * x.b - x.c, "a + b + c = 1": x.a + x.b + x.c - 1.0}

    s = System("under")
    s.add("loop", Loop())
    with pytest.raises(WellPosednessError, match="under-determined") as err:
        s.compile()
    msg = str(err.value)
    assert "2 equations for 3 unknowns" in msg
    assert all(f"'loop.{v}'" in msg for v in "abc")
    assert "loop: a b = c" in msg and "loop: a + b + c = 1" in msg


def test_free_floating_spring_and_damper_are_under_determined():
    s = System("floating")
    s.add("k", Spring(c=1.0))
    s.add("d", Damper(d=1.0))
    s.connect("k.flange_b", "d.flange_a")
    with pytest.raises(WellPosednessError, match="under-determined") as err:
        s.compile()
    assert "k.flange_b" in str(err.value)


def test_force_on_nothing():
    s = System("orphan")
    s.add("push", Force(F=1.0))  # drives nothing: f = F contradicts the free end, f = 0
    with pytest.raises(WellPosednessError, match="over-determined") as err:
        s.compile()
    msg = str(err.value)
    assert "unconnected port push.flange: f = 0" in msg and "push.F" in msg
    assert "'push.flange.s'" in msg  # and nothing positions it


def test_unknown_in_no_equation():
    class Idle(Component):
        """Declares a variable that no equation uses."""
        x = State()
        y = Variable()

        def equations(self, x):
            return {"der(x) = 1": x.der(x.x) - 1.0}

    s = System("idle")
    s.add("idle", Idle())
    with pytest.raises(WellPosednessError, match=r"unknown 'idle\.y' appears in no equation"):
        s.compile()


def test_cancelling_unknown_leaves_an_impossible_equation():
    class Cancel(Component):
        """x cancels out of its only equation."""
        x = Variable()
        p = Parameter(1.0)

        def equations(self, x):
            return {"p x - p x = 1": x.p * x.x - x.x * x.p + ca.sin(x.x) - ca.sin(x.x) + 1.0}

    s = System("cancel")
    s.add("c", Cancel())
    with pytest.raises(WellPosednessError, match="over-determined") as err:
        s.compile()
    assert "c: p x - p x = 1" in str(err.value) and "'c.x'" in str(err.value)


def test_dependent_equations_are_singular():
    class Dependent(Component):
        """Two equations for a and b that say the same thing.

        Regression: the singular 2x2 block was "solved" symbolically into inf/NaN."""
        x = State(start=1.0)
        a = Variable()
        b = Variable()
        k = Parameter(2.0)

        def equations(self, x):
            return {"a + b = x": x.a + x.b - x.x, "k a + k b = k x": x.k * x.a + x.k * x.b - x.k * x.x,
                    "der(x) = -a": x.der(x.x) + x.a}

    s = System("dependent")
    s.add("d", Dependent())
    with pytest.raises(StructuralSingularityError, match="singular") as err:
        s.compile()
    msg = str(err.value)
    assert "d: a + b = x" in msg and "d: k a + k b = k x" in msg and "'d.a'" in msg and "'d.b'" in msg


# -- symbols that do not belong to the model -------------------------------------
def test_parameter_from_an_outer_system_is_refused():
    """Regression: a raw CasADi 'variables [top:k] are free' RuntimeError at generation."""
    top = System("top")
    k = top.parameter("k", 50.0)
    sub = System("cell")
    sub.add("spring", Spring(c=k))  # k belongs to 'top', not to 'cell'
    sub.add("mass", Mass())
    sub.connect("spring.flange_b", "mass.flange_a")
    top.add("cell", sub)
    with pytest.raises(ModelError) as err:
        top.compile()
    msg = str(err.value)
    assert "'cell.spring.c'" in msg and "parameter 'k' of system 'top'" in msg
    assert "params=" in msg  # the fix


def test_foreign_symbol_in_an_equation_is_refused():
    """Regression: a raw CasADi 'free variables' RuntimeError at generation."""
    stray = ca.SX.sym("stray")

    class Leaky(Component):
        """Uses a symbol created outside its scope."""
        x = State()

        def equations(self, x):
            return {"der(x) = stray": x.der(x.x) - stray}

    s = System("leaky")
    s.add("leak", Leaky())
    with pytest.raises(ModelError, match=r"'stray' in leak: der\(x\) = stray"):
        s.compile()


# -- parameters and options --------------------------------------------------------
def test_unknown_parameter_in_simulate_suggests_the_closest():
    model = pushed_mass().compile()
    with pytest.raises(ParameterError, match=r"no parameter 'mass\.mm'.*Did you mean.*'mass\.m'"):
        model.simulate(params={"mass.mm": 3.0}, t_end=1.0)


def test_setting_a_bound_parameter_is_refused():
    s = System("bound")
    m = s.parameter("m_total", 4.0, unit="kg")
    s.add("mass", Mass(m=m / 2))
    s.add("push", Force(F=1.0))
    s.connect("push.flange", "mass.flange_a")
    model = s.compile()
    with pytest.raises(ParameterError, match=r"parameter 'mass\.m' is bound.*m_total.*set those"):
        model.simulate(params={"mass.m": 1.0}, t_end=1.0)
    r = model.simulate(params={"m_total": 8.0}, t_end=1.0, n_out=3)
    assert r.parameters["mass.m"] == 4.0


def test_out_of_bounds_parameter_names_it():
    model = pushed_mass().compile()
    with pytest.raises(ParameterError, match=r"parameter 'mass\.m' must be positive"):
        model.simulate(params={"mass.m": -1.0}, t_end=1.0)


def test_unknown_override_in_add_names_the_subsystem():
    sub = System("cell")
    sub.add("mass", Mass())
    top = System("top")
    top.add("cell", sub, params={"mass.mm": 2.0})
    with pytest.raises(ParameterError, match=r"Mass 'cell\.mass' has no parameter 'mm'.*Did you mean 'm'"):
        top.compile()
    top = System("top")
    top.add("cell", sub, params={"mas.m": 2.0})
    with pytest.raises(ParameterError, match=r"system 'cell' has no parameter 'mas\.m'.*'mass\.m'"):
        top.compile()


def test_unknown_compile_option_suggests_the_closest():
    with pytest.raises(ModelError, match=r"unknown compile option 'jitt'.*Did you mean 'jit'"):
        pushed_mass().compile(jitt=True)
    with pytest.raises(ModelError, match=r"max_linear_block must be a non-negative integer"):
        pushed_mass().compile(max_linear_block=-3)


# -- results -----------------------------------------------------------------------
def test_result_access_by_unknown_name_suggests():
    r = pushed_mass().compile().simulate(t_end=1.0, n_out=5)
    with pytest.raises(KeyError, match=r"no variable 'mass\.ss'.*Did you mean.*'mass\.s'"):
        r["mass.ss"]


def test_result_csv_round_trip(tmp_path):
    r = pushed_mass().compile().simulate(t_end=1.0, n_out=21)
    r.events = {"sensor.fired": 0.123456789012345, "stop.hit": None}
    path = r.to_csv(tmp_path / "run.csv")
    back = Result.from_csv(path)
    np.testing.assert_array_equal(back.t, r.t)
    assert back.names == r.names
    for name in r.names:
        np.testing.assert_array_equal(back[name], r[name], err_msg=name)
    assert back.events == r.events
    assert back.parameters == r.parameters
    assert back.model_name == "pushed"
    assert not (tmp_path / "run.csv.tmp").exists()


def test_a_system_cannot_contain_itself():
    """Regression: compiling such a system ended in a RecursionError."""
    inner = System("inner")
    outer = System("outer")
    outer.add("inner", inner)
    with pytest.raises(ModelError, match="contain itself"):
        inner.add("outer", outer)
    with pytest.raises(ModelError, match="contain itself"):
        outer.add("me", outer)
