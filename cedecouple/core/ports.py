"""Port types: the variables a component shares with what it is connected to.

A port type lists its variables. *Across* variables are equal at a connection, *through*
variables sum to zero (positive into the component), and an unconnected through
variable is zero. *Signal* ports are causal: an output drives every input it is
connected to.

Translational flange: position ``s`` [m] (across), force ``f`` [N] (through, positive
into the component), and velocity ``v`` [m/s], which is the time derivative of ``s``.
A component may define ``v`` itself (a mass does); where none does, the compiler
differentiates the position of the connection (``v = ds/dt``), so any component may use
the velocity of any flange.

Hydraulic port: pressure ``p`` [Pa] (across), volumetric flow ``q`` [m^3/s] (through,
positive into the component).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "PortVariable",
    "PortType",
    "TRANSLATIONAL",
    "HYDRAULIC",
    "SIGNAL_IN",
    "SIGNAL_OUT",
    "Port",
    "Flange",
    "HydraulicPort",
    "RealInput",
    "RealOutput",
]


@dataclass(frozen=True)
class PortVariable:
    """One variable of a port type.

    kind is ``"across"``, ``"through"`` or ``"signal"``; ``derivative_of`` names the
    across variable whose time derivative this one is (the flange velocity).
    """

    name: str
    kind: str
    unit: str
    doc: str = ""
    derivative_of: str | None = None


@dataclass(frozen=True)
class PortType:
    """A domain and its variables; ports of different domains cannot be connected."""

    domain: str
    variables: tuple[PortVariable, ...]
    direction: str = ""  # "in" or "out" for signal ports


TRANSLATIONAL = PortType(
    "translational",
    (
        PortVariable("s", "across", "m", "absolute position"),
        PortVariable("v", "across", "m/s", "absolute velocity, ds/dt", derivative_of="s"),
        PortVariable("f", "through", "N", "force into the component"),
    ),
)
HYDRAULIC = PortType(
    "hydraulic",
    (
        PortVariable("p", "across", "Pa", "pressure"),
        PortVariable("q", "through", "m^3/s", "volumetric flow into the component"),
    ),
)
SIGNAL_IN = PortType("signal", (PortVariable("u", "signal", "1", "signal value"),), "in")
SIGNAL_OUT = PortType("signal", (PortVariable("u", "signal", "1", "signal value"),), "out")


class Port:
    """Declaration of a port on a component class.

    ``required=True`` makes an unconnected port a well-posedness error; ``why`` says
    why in that error (default: the port type's ports are all required).
    """

    ptype: PortType = TRANSLATIONAL
    default_required = False

    def __init__(self, doc: str = "", required: bool | None = None, unit: str | None = None,
                 why: str = ""):
        self.doc = doc
        self.required = self.default_required if required is None else required
        self.why = why or f"{type(self).__name__} ports are required"
        self.unit = unit  # signal ports: the unit of the carried value
        self.name = ""

    def __set_name__(self, owner, name):
        self.name = name

    @property
    def domain(self) -> str:
        return self.ptype.domain

    def describe(self) -> str:
        kind = type(self).__name__
        return f"{kind}" + (f" ({self.doc})" if self.doc else "")


class Flange(Port):
    """Translational flange: ``s`` [m], ``v`` [m/s], ``f`` [N] (positive into the component)."""

    ptype = TRANSLATIONAL


class HydraulicPort(Port):
    """Hydraulic port: ``p`` [Pa], ``q`` [m^3/s] (positive into the component). Required."""

    ptype = HYDRAULIC
    default_required = True


class RealInput(Port):
    """Causal real input ``u``; must be connected to an output."""

    ptype = SIGNAL_IN
    default_required = True


class RealOutput(Port):
    """Causal real output ``u``; may drive any number of inputs."""

    ptype = SIGNAL_OUT
