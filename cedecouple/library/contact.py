"""Unilateral contacts (1-D): Hunt-Crossley impact law and Kelvin-Voigt end-stop.

Convention, common to every contact here (with a picture in docs/modelling.md,
'Contacts'). ``flange_a`` belongs to the body on the -x
side of the contact and ``flange_b`` to the body on the +x side. The penetration
[m] and its rate [m/s] are

    d  = (flange_a.s - flange_b.s) - gap
    d' = flange_a.v - flange_b.v

so the bodies touch when flange_a has advanced ``gap`` beyond flange_b. ``gap`` [m] is
the clearance between the two contact surfaces when the two flange positions coincide
(the clearance is ``flange_b.s - flange_a.s + gap``; it may be of either sign):

* gripper-object contact: flange_a = gripper front, flange_b = object surface, gap = 0,
  so d = x_t - x_p as in eq. (6) of the paper;
* back end-stop of an end-effector whose gripper sits at the robot flange position when
  on its forward stop: flange_a = robot flange (housing), flange_b = gripper, gap = the
  stroke L, so d = (x_r - x_t) - L, positive once the gripper has been pushed back by more
  than L;
* forward end-stop: flange_a = gripper, flange_b = robot flange, gap = 0, so d = x_t - x_r.

The contact force ``F`` [N] is compressive and never negative: it pushes the bodies
apart, flange_b's body in +x and flange_a's body in -x. In the port convention (force
on the component, positive in +x) ``flange_a.f = F`` and ``flange_b.f = -F``; in the
sign convention of :mod:`~cedecouple.library.translational` this is a two-flange element
with ``f = -F``. For d <= 0 the force is exactly zero.
"""

from __future__ import annotations

from fractions import Fraction

import casadi as ca

from ..core.component import Component, Option, Parameter, Variable
from ..errors import ModelError
from ..core.ports import Flange
from ..core.units import UnitError, parse_unit

__all__ = ["HuntCrossleyContact", "KelvinVoigtStop"]

#: why a contact's flanges are required (an open one would never touch anything)
_OPEN_FLANGE = ("a contact touches the bodies at both its flanges: with one open it never "
                "transmits a force, and nothing determines the open flange's position")


class _Contact(Component):
    """Two flanges, penetration ``d``, its rate and the compressive force ``F``.

    A run that starts with ``d`` above :attr:`START_TOLERANCE` warns: the bodies start
    inside each other, usually because ``gap`` has the wrong sign."""

    #: penetration [m] at the start of a run above which the contact warns
    START_TOLERANCE = 1e-5

    gap = Parameter(0.0, unit="m", doc="clearance between the contact surfaces when the flanges coincide")
    flange_a = Flange("body on the -x side of the contact", required=True, why=_OPEN_FLANGE)
    flange_b = Flange("body on the +x side of the contact", required=True, why=_OPEN_FLANGE)
    d = Variable(unit="m", doc="penetration (flange_a.s - flange_b.s) - gap; contact when > 0")
    F = Variable(unit="N", doc="contact force >= 0, pushing the flanges apart")

    def contact_force(self, x, d, d_dot):
        raise NotImplementedError

    def start_warnings(self, value, path: str) -> list[str]:
        d0 = value("d")
        if not d0 > self.START_TOLERANCE:
            return []
        return [f"contact '{path}' starts with its bodies {d0 * 1e3:.4g} mm inside each other "
                f"(force {value('F'):.4g} N at t = 0): check the sign of its gap "
                f"(gap = {value('gap') * 1e3:.4g} mm; the bodies touch when flange_a has advanced "
                "gap beyond flange_b, see docs/modelling.md, 'Contacts')"]

    def equations(self, x):
        d_dot = x.flange_a.v - x.flange_b.v
        return {
            "d = (flange_a.s - flange_b.s) - gap": x.d - ((x.flange_a.s - x.flange_b.s) - x.gap),
            "F = contact law": x.F - self.contact_force(x, x.d, d_dot),
            "flange_a.f = F": x.flange_a.f - x.F,
            "flange_b.f = -F": x.flange_b.f + x.F,
        }


class HuntCrossleyContact(_Contact):
    """Hunt-Crossley contact: F = max(0, k d^n + chi d^n d') for d > 0, else 0 [N].

    ``d`` [m] is the penetration and ``d'`` [m/s] its rate (see docs/modelling.md, 'Contacts',
    for the flange convention, ``gap`` and a picture). The law is written as
    ``F = fmax(0, fmax(d, 0)^n (k + chi d'))``: zero for d <= 0, continuous at first touch
    (n >= 1; for n > 1 its derivative with respect to d is continuous as well), and
    clamped so that it never pulls. For a free body bouncing off a wall the clamp never
    acts (1 + (chi/k) d' stays positive). Writing chi = (3/2) alpha k gives Hunt and
    Crossley's damping factor alpha [s/m].

    Units: k [N/m^n], chi [N.s/m^(n+1)], for the instance's n where it is a plain number
    (``n: 1`` makes them N/m and N.s/m^2: ``k: 1e5 N/m``; without n, the default 1.5:
    N/m^1.5 and N.s/m^2.5, the units the table lists); a quantity of another dimension is
    refused, naming the unit expected. Where n is an expression of system parameters
    (``n: exponent``, a value a sweep may change) k and chi are checked in the units of
    n's default 1.5: give them as bare numbers in SI then. A sweep, ``--set`` or an
    optimisation of n itself keeps k's and chi's SI numbers, and their units stay those
    of the n the system was built with. The defaults are the paper's gripper-object
    values (Table III).
    """

    k = Parameter(0.6e6, unit="N/m^1.5", doc="contact stiffness, N/m^n (N/m^1.5 at the default n)",
                  positive=True)
    chi = Parameter(1.35e6, unit="N.s/m^2.5", doc="hysteresis damping, N.s/m^(n+1) (N.s/m^2.5 at "
                    "the default n)", nonnegative=True)
    n = Parameter(1.5, unit="1", doc="exponent of the penetration (>= 1); sets the units of k and chi",
                  min=1.0)

    UNIT_SETTERS = ("n",)
    #: the power of metres each parameter's unit divides by, as a function of n
    _PER_METRE = {"k": ("N", 0.0), "chi": ("N.s", 1.0)}

    @classmethod
    def unit_of(cls, name, values):
        if name not in cls._PER_METRE:
            return super().unit_of(name, values)
        n = _plain_exponent(values.get("n", cls.n.default))
        head, extra = cls._PER_METRE[name]
        unit = _per_metre_power(head, (cls.n.default if n is None else n) + extra)
        return unit if unit is not None else super().unit_of(name, values)

    @classmethod
    def unit_note(cls, name, values):
        if name not in cls._PER_METRE:
            return ""
        n = _plain_exponent(values.get("n", cls.n.default))
        unit = cls.unit_of(name, values)
        head, extra = cls._PER_METRE[name]
        if n is None:
            return (f"the unit of {cls.__name__}'s {name} follows n, which is given here as an expression of "
                    f"parameters (a value a sweep may change): {name} is checked in {unit}, its "
                    f"unit at n's default {cls.n.default:g}; give n as a plain number, or "
                    f"{name} as a bare number in SI")
        if _per_metre_power(head, n + extra) is None:
            return (f"the unit of {cls.__name__}'s {name} follows n, whose value {n:g} is beyond the largest unit "
                    f"exponent: {name} is checked in {unit}, its unit at n's default "
                    f"{cls.n.default:g}; give {name} as a bare number in SI")
        return f"the unit of {cls.__name__}'s {name} follows n: {unit} at n = {n:g}"

    def contact_force(self, x, d, d_dot):
        # d^n only where d > 0: the derivative of d^n with respect to n is log(d) d^n,
        # NaN at d = 0, and if_else keeps that NaN out of the sensitivity equations
        dn = ca.if_else(d > 0, ca.fmax(d, 1e-300) ** x.n, 0)
        return ca.fmax(0, dn * (x.k + x.chi * d_dot))


class KelvinVoigtStop(_Contact):
    """Kelvin-Voigt end-stop: F = max(0, k d + c d') for d > 0, else 0 [N].

    ``d`` [m] is the penetration and ``d'`` [m/s] its rate (see docs/modelling.md, 'Contacts').
    Default (``continuous=False``): the paper's law, clamped so that it never pulls; the
    force jumps from 0 to c d' at first touch. First touch (d crossing zero upward) is a
    *switch*: the simulator locates it, restarts the integration there, and the
    sensitivities include the jump it causes.

    ``continuous=True``: the damping part is bounded by the elastic part, as Modelica's
    ElastoGap does: F = k d + min(max(c d', -k d), k d) for d > 0, so F is continuous at
    first touch, never pulls (0 <= F <= 2 k d) and equals the paper's law while
    |c d'| <= k d.

    Units: k [N/m], c [N.s/m]. The defaults are the paper's forward end-stop (Table III).
    """

    k = Parameter(1.0e6, unit="N/m", doc="stiffness", positive=True)
    c = Parameter(200.0, unit="N.s/m", doc="damping coefficient", nonnegative=True)
    continuous = Option(False, "bound the damping force by the elastic force (ElastoGap)")

    def validate_options(self):
        if not isinstance(self.option_values["continuous"], bool):
            raise ModelError("KelvinVoigtStop: option 'continuous' must be True or False, got "
                             f"{self.option_values['continuous']!r}")

    def switches(self, x):
        if x.options["continuous"]:
            return {}
        return {"touch": (x.d, +1)}

    def contact_force(self, x, d, d_dot):
        f_c = x.k * ca.fmax(d, 0)
        f_d = x.c * d_dot
        if x.options["continuous"]:
            return f_c + ca.fmin(ca.fmax(f_d, -f_c), f_c)
        return ca.if_else(d > 0, ca.fmax(0, f_c + f_d), 0)


def _plain_exponent(value) -> float | None:
    """``value`` as a number where it is one (a number, a constant SX), else None (an
    expression of system parameters)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(value, (ca.SX, ca.DM)) and value.numel() == 1 and value.is_constant():
        return float(ca.DM(value))
    return None


def _per_metre_power(head: str, exponent: float) -> str | None:
    """The unit text ``head/m^exponent`` (``N/m``, ``N/m^1.5``, ``N.s/m^2``), the exponent
    a ratio of whole numbers up to 1000 as a unit's is; None where no unit of that
    exponent can be written (beyond the unit exponent limit)."""
    e = Fraction(exponent).limit_denominator(1000)
    if e == 1:
        return parse_unit(f"{head}/m").si_text
    shown = str(e.numerator) if e.denominator == 1 else (
        f"{float(e):g}" if float(e) == round(float(e), 6) else f"{e.numerator}/{e.denominator}")
    try:
        return parse_unit(f"{head}/m^{shown}").si_text
    except UnitError:
        return None
