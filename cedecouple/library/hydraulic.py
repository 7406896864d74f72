"""Incompressible hydraulics: cylinder, orifice, adiabatic gas chamber, pressure source.

Sign conventions. A hydraulic port carries the pressure ``p`` [Pa] (across) and the
volumetric flow ``q`` [m^3/s] (through), positive INTO the component at that port.
Pressures are gauge pressures, relative to the ambient pressure, as in the paper (the
ambient pressure acts on both sides of the piston and its force cancels). By default the gas
chamber applies the adiabatic law to this gauge pressure, as the paper's eq. (1) does; a
real gas charge follows it in absolute pressure, its option ``absolute=True`` (see
docs/modelling.md, "Hydraulic end-effector"). Flange forces
follow :mod:`~cedecouple.library.translational`: ``flange.f`` is the force on the
component at that flange, positive in +x; the connected body receives ``-flange.f``.

The paper's hydraulic end-effector (Section 2) is::

    robot flange --flange_a [HydraulicCylinder] flange_b-- gripper
                                  port
                                   |
                        port_a [Orifice] port_b
                                            |
                                  port [AdiabaticGasChamber]

with Q = A_p (x_r' - x_t') (eq. 3) flowing from the cylinder through the orifice
(Delta p = p_cylinder - p_1, eq. 2) into the gas chamber (p_1, eq. 1); the cylinder
pushes the gripper with (p_1 + Delta p) A_p (eq. 4) and the robot flange with
-(p_1 + Delta p) A_p (eq. 7).
"""

from __future__ import annotations

import math

import casadi as ca

from ..core.component import Component, Option, Parameter, State, Variable, of_time
from ..errors import ModelError, ParameterError
from ..core.ports import Flange, HydraulicPort
from .translational import YAML_FUNCTION

__all__ = ["HydraulicCylinder", "Orifice", "AdiabaticGasChamber", "PressureSource"]


class HydraulicCylinder(Component):
    """Single-acting cylinder: translational-hydraulic transducer, A = pi R_p^2 [m^2].

    ``flange_a`` is the housing (cylinder bottom, e.g. the robot flange), ``flange_b`` the
    piston and rod (e.g. the gripper), which sits on the +x side of the chamber. The
    chamber volume grows as A (flange_b.s - flange_a.s); the oil is incompressible.

    * Flow pushed out of the chamber into the circuit at ``port`` (the paper's Q, eq. 3):
      ``Q = A (flange_a.v - flange_b.v)`` [m^3/s], positive when the housing moves toward
      the piston (the robot faster than the gripper). Since a port's q is positive into
      the component, ``port.q = -Q``.
    * Pressure force ``F = port.p A`` [N]: it pushes the piston (flange_b) in +x and the
      housing (flange_a) in -x, i.e. ``flange_b.f = -F`` and ``flange_a.f = +F``. With the
      orifice and gas chamber downstream, port.p = p_1 + Delta p and these are the
      pressure terms of eq. (4) (+(p_1 + Delta p) A_p on the gripper) and eq. (7)
      (-(p_1 + Delta p) A_p on the robot).

    The cylinder has no end-stops and no friction of its own: add a
    :class:`~cedecouple.library.contact.HuntCrossleyContact`,
    :class:`~cedecouple.library.contact.KelvinVoigtStop` and a
    :class:`~cedecouple.library.friction.Friction` between the same flanges.
    """

    R_p = Parameter(0.020, unit="m", doc="piston radius", positive=True)
    flange_a = Flange("housing (cylinder bottom)")
    flange_b = Flange("piston and rod")
    port = HydraulicPort("chamber port")
    Q = Variable(unit="m^3/s", doc="flow out of the chamber, A (flange_a.v - flange_b.v)")
    F = Variable(unit="N", doc="pressure force port.p A, pushing the flanges apart")

    def equations(self, x):
        A = math.pi * x.R_p ** 2
        return {
            "Q = A (v_a - v_b)": x.Q - A * (x.flange_a.v - x.flange_b.v),
            "port.q = -Q": x.port.q + x.Q,
            "F = p A": x.F - x.port.p * A,
            "flange_a.f = F": x.flange_a.f - x.F,
            "flange_b.f = -F": x.flange_b.f + x.F,
        }


class Orifice(Component):
    """Sharp-edged orifice: dp = p_a - p_b = rho / (2 Cd^2 A_o^2) q |q| [Pa], A_o = pi R_o^2.

    ``q`` [m^3/s] flows from port_a to port_b (``port_a.q = q``, ``port_b.q = -q``). The law
    is written as ``K q fabs(q)``: continuously differentiable, with derivative 2 K |q|.
    The paper's C = 16875 (printed as kg/m^7) multiplies the squared relative piston
    velocity, so it is 16875 kg/m^3 and dp = (C / A_p^2) Q|Q| (see docs/modelling.md,
    "Hydraulic end-effector"), which is this law with R_o = 8 mm, rho = 864 kg/m^3 and Cd = 1.

    Where the flow is fixed by the kinematics (a cylinder), dp is explicit. Where both
    pressures are known and q is the unknown, the law is solved for q as an algebraic
    state of a DAE (IDAS); its derivative vanishes at q = 0, so that case is only well
    conditioned away from zero flow. ``q_lam`` [m^3/s] (default 0: the pure turbulent law)
    adds a laminar term, dp = K q (|q| + q_lam), which keeps the derivative at least
    K q_lam; the relative change of dp is q_lam / |q|.
    """

    R_o = Parameter(0.008, unit="m", doc="orifice radius", positive=True)
    rho = Parameter(864.0, unit="kg/m^3", doc="oil density", positive=True)
    Cd = Parameter(1.0, unit="1", doc="discharge coefficient", positive=True)
    q_lam = Parameter(0.0, unit="m^3/s", doc="laminar regularisation flow (0: pure q|q| law)",
                      nonnegative=True)
    port_a = HydraulicPort("inlet (q > 0 flows in here)")
    port_b = HydraulicPort("outlet")
    q = Variable(unit="m^3/s", doc="flow from port_a to port_b")
    dp = Variable(unit="Pa", doc="pressure drop port_a.p - port_b.p")

    def equations(self, x):
        A_o = math.pi * x.R_o ** 2
        K = x.rho / (2 * x.Cd ** 2 * A_o ** 2)
        return {
            "port_a.q = q": x.port_a.q - x.q,
            "port_b.q = -q": x.port_b.q + x.q,
            "dp = port_a.p - port_b.p": x.dp - (x.port_a.p - x.port_b.p),
            "dp = K q (|q| + q_lam)": x.dp - K * x.q * (ca.fabs(x.q) + x.q_lam),
        }


class AdiabaticGasChamber(Component):
    """Gas-charged accumulator: p V^kappa = p0 V0^kappa, dV/dt = -port.q.

    A massless, frictionless floating piston separates the oil side (``port``) from the
    gas, so the oil pressure equals the gas pressure (eq. 1). Oil entering the port
    (port.q > 0) compresses the gas: the gas volume V [m^3], a state starting at V0,
    obeys dV/dt = -port.q. ``port.p`` [Pa] is a gauge pressure, like every port's.

    The pressure law (option ``absolute``):

    * ``absolute=False`` (default, the paper's eq. 1): the law acts on the gauge
      pressure, port.p = p0 (V0 / V)^kappa.
    * ``absolute=True`` (a real gas charge): the law acts on the absolute pressure
      p + p_amb, with the ambient pressure ``p_amb`` [Pa]:
      port.p = (p0 + p_amb) (V0 / V)^kappa - p_amb. The port, and so the force on a
      piston, keeps the gauge pressure (the ambient acts on both sides of the piston).
      ``p_amb`` is unused by the default law.

    Parameters: preload pressure p0 [Pa] (gauge) at volume V0 [m^3] (the paper's p10 and
    V_g0, the state at the forward end-stop), adiabatic exponent kappa. ``V_stroke``
    [m^3] is the largest oil volume the circuit can push into the chamber (A_p L for a
    cylinder of area A_p and stroke L); a chamber with V0 <= V_stroke cannot hold the
    stroke and is a parameter error. The default 0 leaves it unchecked. Whatever the
    parameters, the simulation stops with an error naming the chamber and the time if V
    reaches zero.
    """

    p0 = Parameter(1000.0, unit="Pa", doc="gas pressure at volume V0 (preload, gauge)", positive=True)
    V0 = Parameter(7.63e-5, unit="m^3", doc="initial gas volume", positive=True)
    kappa = Parameter(1.4, unit="1", doc="adiabatic exponent", positive=True)
    V_stroke = Parameter(0.0, unit="m^3", doc="oil volume of a full stroke (0: unchecked)",
                         nonnegative=True)
    p_amb = Parameter(101325.0, unit="Pa", doc="ambient pressure (used only with absolute=True)",
                      positive=True)
    absolute = Option(False, "apply the adiabatic law to the absolute pressure p + p_amb "
                             "(False: to the gauge pressure, as the paper's eq. 1)")
    port = HydraulicPort("oil side")
    V = State(unit="m^3", doc="gas volume", start="V0")

    def validate_options(self):
        if not isinstance(self.option_values["absolute"], bool):
            raise ModelError("AdiabaticGasChamber: option 'absolute' must be True or False, got "
                             f"{self.option_values['absolute']!r}")

    def equations(self, x):
        if x.options["absolute"]:
            law = {"p + p_amb = (p0 + p_amb) (V0/V)^kappa":
                   x.port.p - ((x.p0 + x.p_amb) * (x.V0 / x.V) ** x.kappa - x.p_amb)}
        else:
            law = {"p = p0 (V0/V)^kappa": x.port.p - x.p0 * (x.V0 / x.V) ** x.kappa}
        return {"dV/dt = -port.q": x.der(x.V) + x.port.q, **law}

    def invariants(self, x):
        return {"gas volume V reached zero (the chamber cannot absorb the oil pushed into "
                "it; increase V0 or limit the stroke)": x.V}

    def check_parameters(self, values, path):
        if values["V_stroke"] > 0 and not values["V0"] > values["V_stroke"]:
            raise ParameterError(
                f"parameter '{path}.V0' ({values['V0']:g} m^3) must exceed '{path}.V_stroke' "
                f"({values['V_stroke']:g} m^3): the gas volume cannot hold the stroke")


class PressureSource(Component):
    """Imposed pressure at ``port``: port.p = p + function(t) [Pa], gauge; any flow.

    With the defaults it is a tank at ambient pressure. ``function`` is a Python function
    of the CasADi time symbol (and of the parameters of the system that holds the source,
    kept symbolic), evaluated once when the system is flattened.
    """

    p = Parameter(0.0, unit="Pa", doc="constant pressure (added to the function, if any)")
    function = Option(None, "callable t -> pressure [Pa] on CasADi symbols", unit="Pa")
    port = HydraulicPort("pressurised port")

    def validate_options(self):
        fn = self.option_values["function"]
        if fn is not None and not callable(fn):
            raise ModelError("PressureSource: option 'function' must be callable (t -> pressure [Pa])"
                             + YAML_FUNCTION)

    def equations(self, x):
        fn = x.options["function"]
        p = x.p if fn is None else x.p + of_time("PressureSource: option 'function'", fn, x.time)
        return {"port.p = p(t)": x.port.p - p}
