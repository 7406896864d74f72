"""Friction between two flanges: viscous and regularised Coulomb terms.

Sign convention, as for :class:`~cedecouple.library.translational.Damper`: with
``v_rel = flange_b.v - flange_a.v`` [m/s] the element force is ``f`` [N] and
``flange_b.f = f``, ``flange_a.f = -f``. The force on the body at flange_b is therefore
``-f`` and the force on the body at flange_a is ``+f``: friction opposes the relative
velocity. The sign of v_rel is regularised as ``tanh(v_rel / v_s)``, so the force is
smooth, zero at v_rel = 0, and within ``tanh(3) = 99.5 %`` of the Coulomb level once
|v_rel| > 3 v_s. A regularised law cannot hold a body still against a steady force
smaller than the Coulomb level: it creeps at a speed of order v_s.

With flange_a = robot flange and flange_b = gripper (piston), ``f`` is the paper's
F_f = d sgn(x_t' - x_r') + b (x_t' - x_r') of eq. (5).
"""

from __future__ import annotations

import casadi as ca

from ..core.component import Component, Parameter, Variable
from ..core.ports import Flange, RealInput

__all__ = ["Friction", "NormalForceFriction"]


class _FrictionBase(Component):
    flange_a = Flange("reference side (e.g. housing, guide)")
    flange_b = Flange("sliding side (e.g. piston, slider)")
    f = Variable(unit="N", doc="friction force: flange_b.f = f, flange_a.f = -f")
    v_rel = Variable(unit="m/s", doc="relative velocity flange_b.v - flange_a.v")

    def friction_force(self, x):
        raise NotImplementedError

    def equations(self, x):
        return {
            "v_rel = flange_b.v - flange_a.v": x.v_rel - (x.flange_b.v - x.flange_a.v),
            "f = friction law": x.f - self.friction_force(x),
            "flange_b.f = f": x.flange_b.f - x.f,
            "flange_a.f = -f": x.flange_a.f + x.f,
        }


class Friction(_FrictionBase):
    """Viscous and Coulomb friction: f = b v_rel + d tanh(v_rel / v_s) [N].

    b [N.s/m] viscous coefficient, d [N] Coulomb (dry) friction level, v_s [m/s] the
    velocity scale of the regularised sign. The defaults are the paper's piston friction
    (Table IV: b = 0.5 N.s/m, d = 0).
    """

    b = Parameter(0.5, unit="N.s/m", doc="viscous friction coefficient", nonnegative=True)
    d = Parameter(0.0, unit="N", doc="Coulomb friction level", nonnegative=True)
    v_s = Parameter(1e-3, unit="m/s", doc="velocity scale of the regularised sign", positive=True)

    def friction_force(self, x):
        return x.b * x.v_rel + x.d * ca.tanh(x.v_rel / x.v_s)


class NormalForceFriction(_FrictionBase):
    """Coulomb friction proportional to a normal force signal, plus a viscous term.

    f = mu |N| tanh(v_rel / v_s) + b v_rel [N], where N [N] is the input signal
    ``normal_force`` (only its magnitude counts), mu [1] the friction coefficient, v_s [m/s]
    the velocity scale of the regularised sign and b [N.s/m] an optional viscous
    coefficient. Used for the chevron slider on its guide, with ``normal_force`` connected
    to :class:`~cedecouple.library.chevron.ChevronSpring`'s output of the same name.
    The default mu = 0.12 is the paper's (Table V).
    """

    mu = Parameter(0.12, unit="1", doc="friction coefficient", nonnegative=True)
    b = Parameter(0.0, unit="N.s/m", doc="viscous friction coefficient", nonnegative=True)
    v_s = Parameter(1e-3, unit="m/s", doc="velocity scale of the regularised sign", positive=True)
    normal_force = RealInput("normal force pressing the surfaces together [N]", unit="N")

    def friction_force(self, x):
        return x.mu * ca.fabs(x.normal_force.u) * ca.tanh(x.v_rel / x.v_s) + x.b * x.v_rel
