"""Translational mechanics (1-D), after Modelica.Mechanics.Translational.

Sign conventions: positions ``s`` [m] and velocities ``v`` [m/s] are absolute and
positive in the +x direction. A flange force ``f`` [N] is the force acting *on* the
component at that flange (positive in +x, "into the component"). For a two-flange
element ``s_rel = flange_b.s - flange_a.s`` [m], ``v_rel = flange_b.v - flange_a.v``
[m/s], and as in Modelica ``flange_b.f = f``, ``flange_a.f = -f``: a stretched spring has
f > 0 and pulls the bodies at its two ends toward each other.
"""

from __future__ import annotations

import casadi as ca

from ..core.component import Component, Option, Parameter, State, Variable, of_time
from ..errors import ModelError
from ..core.ports import Flange, RealInput, RealOutput

#: the end of a message about a function option: how a YAML file gives one
YAML_FUNCTION = (" (in a YAML file: function: {expression: TEXT}, an expression of time and "
                 "the file's parameters)")

__all__ = [
    "Mass", "Spring", "Damper", "SpringDamper", "Fixed", "Force", "ConstantForce", "SignalForce",
    "Position", "PrescribedMotion", "Accelerate", "Rod", "ForceSensor", "PositionSensor",
    "RelativePositionSensor",
]


class Mass(Component):
    """Sliding mass: m der(v) = flange_a.f + flange_b.f [N], der(s) = v.

    ``s`` [m] is the position of the centre; the flanges sit at s - L/2 and s + L/2.
    """

    m = Parameter(1.0, unit="kg", doc="mass", positive=True)
    L = Parameter(0.0, unit="m", doc="length (flange_a at s - L/2, flange_b at s + L/2)", nonnegative=True)
    s0 = Parameter(0.0, unit="m", doc="initial position of the centre")
    v0 = Parameter(0.0, unit="m/s", doc="initial velocity")
    s = State(unit="m", doc="position of the centre", start="s0")
    v = State(unit="m/s", doc="velocity", start="v0")
    a = Variable(unit="m/s^2", doc="acceleration")
    flange_a = Flange("left end")
    flange_b = Flange("right end")

    def equations(self, x):
        return {
            "der(s) = v": x.der(x.s) - x.v,
            "der(v) = a": x.der(x.v) - x.a,
            "m*a = flange_a.f + flange_b.f": x.m * x.a - (x.flange_a.f + x.flange_b.f),
            "flange_a.s = s - L/2": x.flange_a.s - (x.s - x.L / 2),
            "flange_b.s = s + L/2": x.flange_b.s - (x.s + x.L / 2),
            "flange_a.v = v": x.flange_a.v - x.v,
            "flange_b.v = v": x.flange_b.v - x.v,
        }


class _TwoFlange(Component):
    """Two flanges and the relative quantities s_rel, v_rel; force f at flange_b."""

    flange_a = Flange("first end")
    flange_b = Flange("second end")
    f = Variable(unit="N", doc="force: flange_b.f = f, flange_a.f = -f")

    def compliant(self, x):
        return {
            "flange_b.f = f": x.flange_b.f - x.f,
            "flange_a.f = -f": x.flange_a.f + x.f,
        }

    def element_force(self, x, s_rel, v_rel):
        raise NotImplementedError

    def equations(self, x):
        s_rel = x.flange_b.s - x.flange_a.s
        v_rel = x.flange_b.v - x.flange_a.v
        eqs = self.compliant(x)
        eqs["force law"] = x.f - self.element_force(x, s_rel, v_rel)
        return eqs


class Spring(_TwoFlange):
    """Linear spring: f = c (s_rel - s_rel0) [N]."""

    c = Parameter(1.0, unit="N/m", doc="stiffness", nonnegative=True)
    s_rel0 = Parameter(0.0, unit="m", doc="unstretched length")

    def element_force(self, x, s_rel, v_rel):
        return x.c * (s_rel - x.s_rel0)


class Damper(_TwoFlange):
    """Linear damper: f = d v_rel [N]."""

    d = Parameter(0.0, unit="N.s/m", doc="damping coefficient", nonnegative=True)

    def element_force(self, x, s_rel, v_rel):
        return x.d * v_rel


class SpringDamper(_TwoFlange):
    """Spring and damper in parallel: f = c (s_rel - s_rel0) + d v_rel [N]."""

    c = Parameter(1.0, unit="N/m", doc="stiffness", nonnegative=True)
    d = Parameter(0.0, unit="N.s/m", doc="damping coefficient", nonnegative=True)
    s_rel0 = Parameter(0.0, unit="m", doc="unstretched length")

    def element_force(self, x, s_rel, v_rel):
        return x.c * (s_rel - x.s_rel0) + x.d * v_rel


class Fixed(Component):
    """Fixed point: flange.s = s0 [m] (its velocity is zero); takes any reaction force."""

    s0 = Parameter(0.0, unit="m", doc="position")
    flange = Flange("the fixed point")

    def equations(self, x):
        return {"flange.s = s0": x.flange.s - x.s0}


class Force(Component):
    """Force source: pushes ``flange`` with f [N] in +x (flange.f = -f), as Modelica's Force.

    The force is the ``function`` option (a Python function of the CasADi time symbol,
    evaluated once when the system is flattened, so the right-hand side holds no Python)
    or, without a function, the constant parameter ``F``. The function may use the
    parameters of the system that holds the source (they stay symbolic). A positive f
    accelerates a mass driven at either flange in +x. There is no support flange: the
    reaction goes to the inertial frame.
    """

    F = Parameter(0.0, unit="N", doc="constant force (used when no function is given)")
    function = Option(None, "callable t -> force [N] on CasADi symbols, e.g. lambda t: ca.sin(t)",
                      unit="N")
    flange = Flange("driven flange")

    def validate_options(self):
        if self.option_values["function"] is not None and not callable(self.option_values["function"]):
            raise ModelError("Force: option 'function' must be callable (t -> force)" + YAML_FUNCTION)

    def force(self, x):
        fn = x.options["function"]
        return x.F if fn is None else of_time("Force: option 'function'", fn, x.time)

    def equations(self, x):
        return {"flange.f = -f(t)": x.flange.f + self.force(x)}


class SignalForce(Component):
    """Force source driven by a signal, as Modelica's Force: pushes ``flange`` with the
    input ``f`` [N] in +x (flange.f = -f); the reaction goes to the inertial frame."""

    f = RealInput("the force [N], positive in +x", unit="N")
    flange = Flange("driven flange")

    def equations(self, x):
        return {"flange.f = -f": x.flange.f + x.f.u}


class ConstantForce(Force):
    """Constant force source: pushes ``flange`` with F [N] in +x."""


class Position(Component):
    """Position source: flange.s = s_ref(t) [m].

    The reference is ``s0 + function(t)``, ``function`` a Python function of the CasADi
    time symbol (and of the parameters of the system that holds the source, kept
    symbolic) evaluated once at flattening. Only the position is imposed; the compiler
    differentiates it where a component needs the flange velocity (a damper).
    """

    s0 = Parameter(0.0, unit="m", doc="offset added to the reference")
    function = Option(None, "callable t -> position [m] on CasADi symbols", unit="m")
    flange = Flange("driven flange")

    def validate_options(self):
        if not callable(self.option_values["function"]):
            raise ModelError("Position: option 'function' (t -> position [m]) is required" + YAML_FUNCTION)

    def equations(self, x):
        s_ref = of_time("Position: option 'function'", x.options["function"], x.time)
        return {"flange.s = s0 + s_ref(t)": x.flange.s - (x.s0 + s_ref)}


class PrescribedMotion(Component):
    """Motion source driven by signals: flange.s = s [m], flange.v = v [m/s].

    Both the position and the velocity are inputs (top-level inputs of an exported FMU,
    or signals of other components): the model never differentiates a signal, so a
    source that needs ``v`` gets it as its own signal. They should agree (v = ds/dt).
    """

    s = RealInput("imposed position [m]", unit="m")
    v = RealInput("imposed velocity [m/s]", unit="m/s")
    flange = Flange("driven flange")

    def equations(self, x):
        return {"flange.s = s": x.flange.s - x.s.u, "flange.v = v": x.flange.v - x.v.u}


class Accelerate(Component):
    """Acceleration source with its own states, as Modelica's Sources.Accelerate:
    der(s) = v, der(v) = a_ref [m/s^2], flange.s = s.

    The flange moves as the integral of the input, whatever is attached: driving a mass
    (or a body joined rigidly to it) makes the model of higher index, and the compiler's
    index reduction keeps ``s`` and ``v`` as the states (``State(prefer=True)``); the
    mass's own position and velocity follow them.
    """

    s0 = Parameter(0.0, unit="m", doc="initial position")
    v0 = Parameter(0.0, unit="m/s", doc="initial velocity")
    a_ref = RealInput("imposed acceleration [m/s^2]", unit="m/s^2")
    s = State(unit="m", doc="position of the flange", start="s0", prefer=True)
    v = State(unit="m/s", doc="velocity of the flange", start="v0", prefer=True)
    flange = Flange("driven flange")

    def equations(self, x):
        return {"der(s) = v": x.der(x.s) - x.v, "der(v) = a_ref": x.der(x.v) - x.a_ref.u,
                "flange.s = s": x.flange.s - x.s}


class Rod(Component):
    """Rigid massless rod, as Modelica's Components.Rod: flange_b.s = flange_a.s + L [m],
    flange_a.f + flange_b.f = 0 [N]. Joining two bodies that have their own states makes
    the model of higher index (one velocity follows the other: index reduction)."""

    L = Parameter(0.0, unit="m", doc="length (flange_b.s - flange_a.s)", nonnegative=True)
    flange_a = Flange("first end")
    flange_b = Flange("second end")

    def equations(self, x):
        return {"flange_b.s = flange_a.s + L": x.flange_b.s - (x.flange_a.s + x.L),
                "flange_a.f + flange_b.f = 0": x.flange_a.f + x.flange_b.f}


class ForceSensor(Component):
    """Ideal force sensor between two flanges: f = flange_a.f [N] (force passed from a to b).

    The flanges move together; ``f`` is positive when flange_a is pushed in +x by what it
    is connected to.
    """

    flange_a = Flange("input side")
    flange_b = Flange("output side")
    f = RealOutput("measured force [N]", unit="N")

    def equations(self, x):
        return {
            "flange_a.s = flange_b.s": x.flange_a.s - x.flange_b.s,
            "flange_a.f + flange_b.f = 0": x.flange_a.f + x.flange_b.f,
            "f = flange_a.f": x.f.u - x.flange_a.f,
        }


class PositionSensor(Component):
    """Absolute position sensor: s = flange.s [m]; draws no force."""

    flange = Flange("measured flange")
    s = RealOutput("measured position [m]", unit="m")

    def equations(self, x):
        return {"s = flange.s": x.s.u - x.flange.s, "flange.f = 0": x.flange.f}


class RelativePositionSensor(Component):
    """Relative position sensor: s_rel = flange_b.s - flange_a.s [m]; draws no force."""

    flange_a = Flange("reference flange")
    flange_b = Flange("measured flange")
    s_rel = RealOutput("flange_b.s - flange_a.s [m]", unit="m")

    def equations(self, x):
        return {
            "s_rel = flange_b.s - flange_a.s": x.s_rel.u - (x.flange_b.s - x.flange_a.s),
            "flange_a.f = 0": x.flange_a.f,
            "flange_b.f = 0": x.flange_b.f,
        }
