"""Equation labels: checked against their residuals where they state an equation,
generated from the residual where a component gives none."""

from __future__ import annotations

import casadi as ca
import pytest

import cedecouple.library as lib
from cedecouple import Component, Parameter, State, System, Variable
from cedecouple.compiler import labels
from cedecouple.compiler.flatten import FlatModel, _instantiate
from cedecouple.core.ports import Flange
from cedecouple.errors import ModelError, WellPosednessError
from cedecouple.library import Mass


def _point_mass(equations):
    """A one-flange mass whose equations() is ``equations``."""
    class PointMass(Component):
        m = Parameter(2.0, unit="kg", positive=True)
        s = State(unit="m")
        v = State(unit="m/s")
        a = Variable(unit="m/s^2")
        flange = Flange("the body")
    PointMass.equations = lambda self, x: equations(x)
    return PointMass


def _compile(cls):
    s = System("one")
    s.add("body", cls())
    return s.compile()


def test_a_label_that_disagrees_with_its_residual_is_refused():
    cls = _point_mass(lambda x: {
        "der(s) = v": x.der(x.s) - x.v,
        "der(v) = -a": x.der(x.v) - x.a,  # the label has the wrong sign
        "m a = f": x.m * x.a - x.flange.f,
        "flange.s = s": x.flange.s - x.s,
        "flange.v = v": x.flange.v - x.v,
    })
    with pytest.raises(ModelError, match=r"PointMass 'body': the equation labelled 'der\(v\) = -a' "
                                         r"does not agree with its residual"):
        _compile(cls)


def test_a_label_may_state_the_equation_scaled_by_parameters():
    """'a = flange.f/m' for the residual m a - f: the factor m depends on no unknown."""
    cls = _point_mass(lambda x: {
        "der(s) = v": x.der(x.s) - x.v,
        "der(v) = a": x.der(x.v) - x.a,
        "a = flange.f/m": x.m * x.a - x.flange.f,
        "flange.s = s": x.flange.s - x.s,
        "flange.v^2 = v^2": x.flange.v - x.v,  # agrees only where v = flange.v, not everywhere
    })
    with pytest.raises(ModelError, match=r"'flange.v\^2 = v\^2'"):
        _compile(cls)
    cls = _point_mass(lambda x: {
        "der(s) = v": x.der(x.s) - x.v,
        "der(v) = a": x.der(x.v) - x.a,
        "a = flange.f/m": x.m * x.a - x.flange.f,
        "flange.s = s": x.flange.s - x.s,
        "kinematics of the flange": x.flange.v - x.v,  # a description: not checked
    })
    assert _compile(cls).n_states == 2


def test_unlabelled_residuals_get_their_own_text_as_label():
    """Two walls of a list-returning kind on one node: the message shows the equations."""
    class Pin(Component):
        s0 = Parameter(0.0, unit="m")
        flange = Flange("the pin")

        def equations(self, x):
            return [x.flange.s - x.s0]

    s = System("pinned_twice")
    s.add("pin1", Pin(s0=0.0))
    s.add("pin2", Pin(s0=0.1))
    s.add("mass", Mass())
    s.connect("pin1.flange", "mass.flange_a")
    s.connect("pin2.flange", "mass.flange_a")
    with pytest.raises(WellPosednessError, match=r"pin2: \(flange.s-s0\) = 0") as err:
        s.compile()
    assert "pin1: (flange.s-s0) = 0" in str(err.value)


def test_the_library_labels_that_state_equations_are_checked():
    """Every library label that parses agrees with its residual; the ones that state the
    basic laws do parse (so a wrong sign there would be caught)."""
    parsed = []
    real = labels.label_equation

    def spy(label, names):
        out = real(label, names)
        if out is not None:
            parsed.append(label)
        return out

    labels.label_equation = spy
    saved = set(labels._checked)
    labels._checked.clear()
    try:
        for name in lib.__all__:
            cls = getattr(lib, name)
            try:
                comp = cls()
            except ModelError:
                continue  # needs an option (Position's function)
            _instantiate(comp, "c", {}, {}, FlatModel(name, ca.SX.sym("time")))  # checks the labels
    finally:
        labels.label_equation = real
        labels._checked.update(saved)
    for label in ("der(s) = v", "der(v) = a", "m*a = flange_a.f + flange_b.f", "flange_a.s = s - L/2",
                  "L = sqrt(H^2 + x^2)", "dp = port_a.p - port_b.p", "flange.s = s0"):
        assert label in parsed
    assert len(parsed) >= 45
