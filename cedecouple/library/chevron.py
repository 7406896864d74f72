"""Chevron-type bi-stable spring, eq. (10)-(11) of the paper.

``flange_a`` is the housing (robot flange side), ``flange_b`` the slider (gripper
side). The slider coordinate, measured from the spring's neutral position, is

    x = (flange_b.s - flange_a.s) - x_offset                                    [m]

where ``x_offset`` [m] is the position of the neutral point relative to flange_a.
N springs of stiffness k_b and free length L0, anchored at a distance H from the guide,
have the length L = sqrt(H^2 + x^2) (eq. 11). The force along the guide is

    F_b = -N k_b (L0 - L) x / L                                              (eq. 10)

F_b is the force on the housing (the robot, eq. 12) in +x; the slider receives -F_b
(eq. 13). While the springs are compressed (L < L0) the slider is pushed away from the
neutral position, toward +x for x > 0 and toward -x for x < 0: the two stable positions
are x = +-sqrt(L0^2 - H^2), or the end-stops if those lie inside that range.

In the port convention this is a two-flange element with ``f = F_b``:
``flange_b.f = f``, ``flange_a.f = -f`` (as :mod:`~cedecouple.library.translational`).

The perpendicular component N k_b (L0 - L) H / L [N] is not balanced when N = 1 and
presses the slider on its guide; it is the output ``normal_force``, to be connected to
:class:`~cedecouple.library.friction.NormalForceFriction`. It is positive while the
springs are compressed. It counts all N springs as anchored on the same side of the
guide; springs placed in antagonist pairs (the paper's remark in Section 3) cancel their
perpendicular components, and the guide then sees no normal force from them: give the
friction a normal force of zero (a ``Constant``) rather than this output.
"""

from __future__ import annotations

import casadi as ca

from ..core.component import Component, Parameter, Variable
from ..errors import ParameterError
from ..core.ports import Flange, RealOutput

__all__ = ["ChevronSpring"]


class ChevronSpring(Component):
    """Chevron bi-stable spring: F_b = -N k_b (L0 - L) x / L, L = sqrt(H^2 + x^2) [N].

    x = (flange_b.s - flange_a.s) - x_offset [m] is the slider coordinate from the
    neutral position; ``f = F_b`` [N] acts on the housing (flange_a) in +x and ``-f`` on
    the slider (flange_b). Output ``normal_force`` = N k_b (L0 - L) H / L [N], all N
    springs on one side of the guide (antagonist pairs would cancel it). Defaults:
    Table V of the paper (N = 1, k_b = 490 N/m, L0 = 0.062 m) and H = 0.05 m, which the
    paper does not give. ``L0 > H`` is required (otherwise the spring is never
    compressed and the mechanism is not bi-stable).
    """

    N = Parameter(1.0, unit="1", doc="number of springs", positive=True)
    k_b = Parameter(490.0, unit="N/m", doc="stiffness of one spring", nonnegative=True)
    L0 = Parameter(0.062, unit="m", doc="free length of the springs", positive=True)
    H = Parameter(0.05, unit="m", doc="offset of the spring anchors from the guide", positive=True)
    x_offset = Parameter(0.0, unit="m", doc="neutral position relative to flange_a")
    flange_a = Flange("housing (robot flange side)")
    flange_b = Flange("slider (gripper side)")
    x = Variable(unit="m", doc="slider coordinate from the neutral position")
    L = Variable(unit="m", doc="spring length sqrt(H^2 + x^2)", start=0.05)
    f = Variable(unit="N", doc="F_b: force on the housing in +x; the slider receives -f")
    normal_force = RealOutput("force pressing the slider on its guide [N]", unit="N")

    def equations(self, x):
        return {
            "x = (flange_b.s - flange_a.s) - x_offset": x.x - ((x.flange_b.s - x.flange_a.s) - x.x_offset),
            "L = sqrt(H^2 + x^2)": x.L - ca.sqrt(x.H ** 2 + x.x ** 2),
            "F_b = -N k_b (L0 - L) x / L": x.f + x.N * x.k_b * (x.L0 - x.L) * x.x / x.L,
            "normal force = N k_b (L0 - L) H / L": x.normal_force.u - x.N * x.k_b * (x.L0 - x.L) * x.H / x.L,
            "flange_b.f = f": x.flange_b.f - x.f,
            "flange_a.f = -f": x.flange_a.f + x.f,
        }

    def check_parameters(self, values, path):
        if not values["L0"] > values["H"]:
            raise ParameterError(
                f"parameter '{path}.L0' ({values['L0']:g} m) must exceed '{path}.H' "
                f"({values['H']:g} m): otherwise the springs are never compressed and the "
                "chevron is not bi-stable")
