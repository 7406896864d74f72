"""Stick-slip friction, hard stops and a brake, after Modelica.Mechanics.Translational.

Each element has a friction ``mode`` (a :class:`~cedecouple.core.component.Mode`):
-1 sliding backward, 0 stuck, +1 sliding forward, as Modelica's ``mode`` signal.

* Sliding (mode = +-1): the friction force is the sliding law of the relative velocity,
  ``f = f_slide(v)``, with the sign of the mode.
* Stuck (mode = 0): the relative acceleration is held at zero, ``a = 0``, and ``f`` is
  whatever force keeps it there (the solution of the same linear block, so the
  equations have one structure in every mode: ``stuck * a + (1 - stuck) (f - f_slide)``).
* Transitions (located crossings): a sliding body whose velocity reaches zero sticks
  (its velocity is reset to exactly 0); a stuck body breaks away forward when
  ``f > f0_max`` and backward when ``f < -f0_max``, f0_max the static limit. Where the
  body is held beyond the limit at the instant it sticks, the event iteration takes it
  straight into sliding the other way. The sliding force at zero speed (f0) is below
  f0_max (hysteresis), so a body that broke away accelerates and there is no chattering.
  A body that starts with v != 0 starts sliding that way, at the start only (as
  Modelica's ``initial() and v > 0``): the mode ``started`` is 0 until the start's event
  iteration is over, then 1. While stuck on a moving support, v is held at zero only up
  to the rounding of the integration (~1e-18 m/s), which must not start a slide.

Sign convention, as the rest of the translational library: a flange force is positive
into the element. For the two-flange elements ``v_rel = flange_b.v - flange_a.v`` [m/s],
``flange_b.f = f`` and ``flange_a.f = -f`` [N], so the friction force on the body at
flange_b is ``-f``: it opposes v_rel. For the mass, ``f`` is the friction force of the
ground on the body, counted against its motion: ``m a = flange_a.f + flange_b.f - f``.
"""

from __future__ import annotations

import casadi as ca

from ..core.component import Component, Mode, Option, Parameter, State, Transition, Variable
from ..core.ports import Flange, RealInput
from ..errors import ModelError

__all__ = ["MassWithStopAndFriction", "SupportFriction", "Brake", "NormalForceStickSlip"]

#: Modelica's static limit of MassWithStopAndFriction: f0_max = 1.001 f0
STATIC_PEAK = 1.001


def stick_slip_transitions(x, v, f, f0_max, reset, can_forward=None, can_backward=None,
                           reset_value=0.0) -> dict:
    """The transitions of the friction state machine for a relative velocity ``v``
    [m/s] and friction force ``f`` [N] (the variable of the element), with static limit
    ``f0_max`` [N]; ``reset``: the state (name) set to ``reset_value`` when sticking;
    ``can_forward``/``can_backward``: expressions > 0 where breaking away that way is
    possible (a body on its upper stop cannot break away forward). The start
    transitions are watched only before ``started`` (the last transition, which fires in
    the start's event iteration after the others had their turn) is set."""
    fwd = f - f0_max if can_forward is None else ca.if_else(can_forward > 0, f - f0_max, -1.0)
    bwd = -f - f0_max if can_backward is None else ca.if_else(can_backward > 0, -f - f0_max, -1.0)
    return {
        "start_forward": Transition(v, +1, when={"mode": 0, "started": 0}, set={"mode": 1},
                                    doc="stuck with a forward velocity (at the start): slide"),
        "start_backward": Transition(-v, +1, when={"mode": 0, "started": 0}, set={"mode": -1},
                                     doc="stuck with a backward velocity (at the start): slide"),
        "break_forward": Transition(fwd, +1, when={"mode": 0}, set={"mode": 1},
                                    doc="the holding force exceeds the static limit forward"),
        "break_backward": Transition(bwd, +1, when={"mode": 0}, set={"mode": -1},
                                     doc="the holding force exceeds the static limit backward"),
        "stick_forward": Transition(v, -1, when={"mode": 1}, set={"mode": 0},
                                    reset={reset: reset_value}, doc="forward sliding comes to rest"),
        "stick_backward": Transition(v, +1, when={"mode": -1}, set={"mode": 0},
                                     reset={reset: reset_value}, doc="backward sliding comes to rest"),
    }


def started_transition() -> Transition:
    """The end of the start: fires at once in the start's event iteration (its condition
    holds), after every transition declared before it, and ends the start transitions."""
    return Transition(1.0, +1, when={"started": 0}, set={"started": 1},
                      doc="the start's event iteration is over (start transitions no longer watched)")


def held_or_sliding(mode, a, f, f_slide):
    """The mode-dependent residual: ``a = 0`` when stuck (mode 0), ``f = f_slide`` when
    sliding; linear in (a, f) with coefficients of the mode alone."""
    stuck = ca.if_else(mode == 0, 1.0, 0.0)
    return stuck * a + (1 - stuck) * (f - f_slide)


class MassWithStopAndFriction(Component):
    """Sliding mass with Stribeck friction against the ground and hard stops.

    Modelica's MassWithStopAndFriction: ``s`` [m] is the centre (flanges at s -+ L/2),
    ``m a = flange_a.f + flange_b.f - f`` [N]. Sliding forward (mode +1) the friction
    force is ``f = F_prop v + F_Coulomb + F_Stribeck exp(-fexp |v|)``, backward (mode -1)
    ``f = F_prop v - F_Coulomb - F_Stribeck exp(-fexp |v|)``; stuck (mode 0) ``a = 0`` and f
    holds the body, up to ``f0_max = 1.001 (F_Coulomb + F_Stribeck)``. The hard stops: when
    the centre reaches ``smax - L/2`` (``smin + L/2``) its position is set there and its
    velocity to zero (reinit) and it is held (mode 0) until the force pulls it away
    from the stop by more than f0_max. Units: F_prop [N.s/m], F_Coulomb, F_Stribeck [N],
    fexp [s/m].
    """

    m = Parameter(1.0, unit="kg", doc="mass", positive=True)
    L = Parameter(0.0, unit="m", doc="length (flange_a at s - L/2, flange_b at s + L/2)", nonnegative=True)
    smin = Parameter(-1.0, unit="m", doc="lower stop of flange_a (centre at smin + L/2)")
    smax = Parameter(1.0, unit="m", doc="upper stop of flange_b (centre at smax - L/2)")
    F_prop = Parameter(1.0, unit="N.s/m", doc="velocity-proportional friction coefficient", nonnegative=True)
    F_Coulomb = Parameter(5.0, unit="N", doc="Coulomb friction force", nonnegative=True)
    F_Stribeck = Parameter(10.0, unit="N", doc="Stribeck friction force (peak above Coulomb)", nonnegative=True)
    fexp = Parameter(2.0, unit="s/m", doc="exponential decay of the Stribeck term", positive=True)
    s0 = Parameter(0.0, unit="m", doc="initial position of the centre")
    v0 = Parameter(0.0, unit="m/s", doc="initial velocity")
    s = State(unit="m", doc="position of the centre", start="s0")
    v = State(unit="m/s", doc="velocity", start="v0")
    a = Variable(unit="m/s^2", doc="acceleration")
    f = Variable(unit="N", doc="friction force of the ground, against the motion")
    mode = Mode(0.0, doc="-1 sliding backward, 0 stuck (or held at a stop), +1 sliding forward")
    started = Mode(0.0, doc="0 during the start's event iteration, then 1")
    flange_a = Flange("left end")
    flange_b = Flange("right end")

    def check_parameters(self, values, path):
        if not values["smax"] - values["smin"] > values["L"]:
            from ..errors import ParameterError
            raise ParameterError(f"{path}: the stops leave no room (smax - smin = "
                                 f"{values['smax'] - values['smin']:g} m <= L = {values['L']:g} m)")

    def sliding_force(self, x):
        """F_prop v + mode (F_Coulomb + F_Stribeck exp(-fexp |v|)) [N]."""
        return x.F_prop * x.v + x.mode * (x.F_Coulomb + x.F_Stribeck * ca.exp(-x.fexp * ca.fabs(x.v)))

    def equations(self, x):
        return {
            "der(s) = v": x.der(x.s) - x.v,
            "der(v) = a": x.der(x.v) - x.a,
            "m*a = flange_a.f + flange_b.f - f": x.m * x.a - (x.flange_a.f + x.flange_b.f - x.f),
            "stuck: a = 0, sliding: f = Stribeck law": held_or_sliding(x.mode, x.a, x.f,
                                                                        self.sliding_force(x)),
            "flange_a.s = s - L/2": x.flange_a.s - (x.s - x.L / 2),
            "flange_b.s = s + L/2": x.flange_b.s - (x.s + x.L / 2),
            "flange_a.v = v": x.flange_a.v - x.v,
            "flange_b.v = v": x.flange_b.v - x.v,
        }

    def holds(self, x):
        return {"v": ca.if_else(x.mode == 0, 1.0, 0.0)}

    def transitions(self, x):
        upper, lower = x.smax - x.L / 2, x.smin + x.L / 2
        f0_max = STATIC_PEAK * (x.F_Coulomb + x.F_Stribeck)
        out = stick_slip_transitions(x, x.v, x.f, f0_max, "v", can_forward=upper - x.s,
                                     can_backward=x.s - lower)
        out["hit_upper_stop"] = Transition(x.s - upper, +1, when={"mode": 1}, set={"mode": 0},
                                           reset={"s": upper, "v": 0.0},
                                           doc="the centre reaches smax - L/2")
        out["hit_lower_stop"] = Transition(lower - x.s, +1, when={"mode": -1}, set={"mode": 0},
                                           reset={"s": lower, "v": 0.0},
                                           doc="the centre reaches smin + L/2")
        out["started"] = started_transition()
        return out


class _TwoFlangeStickSlip(Component):
    """Two flanges with stick-slip friction between them (see the module docstring).

    ``v_a``, ``v_b`` are the flange velocities as states that follow the bodies they are
    joined to (so their derivatives, the flange accelerations, are known to the element);
    sticking resets the body on flange_b to the velocity of flange_a, and while stuck
    its acceleration is that of flange_a exactly.
    """

    flange_a = Flange("reference side (the support, the brake housing)")
    flange_b = Flange("sliding side (the body)")
    v_a = State(unit="m/s", doc="velocity of flange_a (the body's there)", follows=True)
    v_b = State(unit="m/s", doc="velocity of flange_b (the body's there)", follows=True)
    v_rel = Variable(unit="m/s", doc="relative velocity flange_b.v - flange_a.v")
    a_rel = Variable(unit="m/s^2", doc="relative acceleration")
    f = Variable(unit="N", doc="friction force: flange_b.f = f, flange_a.f = -f")
    mode = Mode(0.0, doc="-1 sliding backward, 0 stuck, +1 sliding forward")
    started = Mode(0.0, doc="0 during the start's event iteration, then 1")

    def sliding_force(self, x):
        raise NotImplementedError

    def static_limit(self, x):
        raise NotImplementedError

    def equations(self, x):
        return {
            "v_a = flange_a.v": x.v_a - x.flange_a.v,
            "v_b = flange_b.v": x.v_b - x.flange_b.v,
            "v_rel = v_b - v_a": x.v_rel - (x.v_b - x.v_a),
            "a_rel = der(v_b) - der(v_a)": x.a_rel - (x.der(x.v_b) - x.der(x.v_a)),
            "stuck: a_rel = 0, sliding: f = friction law": held_or_sliding(
                x.mode, x.a_rel, x.f, self.sliding_force(x)),
            "flange_b.f = f": x.flange_b.f - x.f,
            "flange_a.f = -f": x.flange_a.f + x.f,
        }

    def transitions(self, x):
        out = stick_slip_transitions(x, x.v_rel, x.f, self.static_limit(x), "v_b",
                                     reset_value=x.v_a)
        out["started"] = started_transition()
        return out

    def holds(self, x):
        return {"v_b": (ca.if_else(x.mode == 0, 1.0, 0.0), "v_a")}


def _table_law(table, v):
    """Linear interpolation of f(|v|) on the rows (v_k, f_k) of ``table`` (v_0 = 0,
    increasing), extrapolated with the last slope: f_0 + sum of ramps max(0, |v| - v_k)."""
    speed = ca.fabs(v)
    vs, fs = [float(r[0]) for r in table], [float(r[1]) for r in table]
    slopes = [(fs[k + 1] - fs[k]) / (vs[k + 1] - vs[k]) for k in range(len(vs) - 1)]
    out = fs[0] + slopes[0] * speed
    for k in range(1, len(slopes)):
        out = out + (slopes[k] - slopes[k - 1]) * ca.fmax(0.0, speed - vs[k])
    return out


class SupportFriction(_TwoFlangeStickSlip):
    """Stick-slip friction between two flanges, its characteristic given as a table.

    Modelica's SupportFriction: sliding, ``f = sign(v_rel) f_pos(|v_rel|)`` [N], with
    ``f_pos`` the table option (rows [v_rel >= 0 in m/s, f in N], the first at v_rel = 0;
    linear interpolation, linear extrapolation); stuck, v_rel is held and f up to
    ``f0_max = peak f_pos(0)``. Put the body on flange_b: its velocity is the state that
    v_rel follows.
    """

    peak = Parameter(1.0, unit="1", doc="static limit as a multiple of f_pos(0)", min=1.0)
    f_pos = Option(((0.0, 1.0), (1.0, 1.0)),
                   "friction table: rows (v_rel [m/s] >= 0 from 0, increasing; force [N])")

    def validate_options(self):
        table = self.option_values["f_pos"]
        try:
            rows = [(float(r[0]), float(r[1])) for r in table]
        except (TypeError, ValueError, IndexError):
            raise ModelError("SupportFriction: f_pos must be rows (v_rel, f) of numbers") from None
        if len(rows) < 2 or rows[0][0] != 0.0 or any(b[0] <= a[0] for a, b in zip(rows, rows[1:])):
            raise ModelError("SupportFriction: f_pos needs >= 2 rows, the first at v_rel = 0, "
                             "velocities increasing")
        self.option_values["f_pos"] = tuple(rows)

    def sliding_force(self, x):
        return x.mode * _table_law(x.options["f_pos"], x.v_rel)

    def static_limit(self, x):
        return x.peak * x.options["f_pos"][0][1]


class Brake(_TwoFlangeStickSlip):
    """Brake: Coulomb friction pressed by a normal force signal, with sticking.

    Modelica's Brake: the normal force is ``fn = fn_max f_normalized`` [N] (the input in
    [0, 1]); sliding, ``f = mu fn sign(v_rel)`` [N]; stuck, v_rel is held at zero and f up
    to ``f0_max = peak mu fn``. A braked body therefore comes to rest and stays at rest
    exactly, while the force on it stays below f0_max. Put the body on flange_b (the
    housing, e.g. a Fixed, on flange_a).
    """

    mu = Parameter(0.5, unit="1", doc="friction coefficient", nonnegative=True)
    fn_max = Parameter(1.0, unit="N", doc="normal force at f_normalized = 1", nonnegative=True)
    peak = Parameter(1.0, unit="1", doc="static limit as a multiple of the sliding force", min=1.0)
    f_normalized = RealInput("normalized normal force (0: released, 1: fully applied)")

    def normal_force(self, x):
        return x.fn_max * ca.fmax(x.f_normalized.u, 0.0)

    def sliding_force(self, x):
        return x.mode * x.mu * self.normal_force(x)

    def static_limit(self, x):
        return x.peak * x.mu * self.normal_force(x)


class NormalForceStickSlip(_TwoFlangeStickSlip):
    """Coulomb friction pressed by a normal force signal, with sticking: the slider on
    its guide of :class:`~cedecouple.library.friction.NormalForceFriction` without the
    regularisation.

    Sliding, ``f = mu |N| sign(v_rel) + b v_rel`` [N] (N [N] the input ``normal_force``);
    stuck, the slider moves with the guide exactly and f holds it, up to ``mu |N|``
    (times ``peak``). Flange convention as NormalForceFriction: flange_a the guide,
    flange_b the slider.
    """

    mu = Parameter(0.12, unit="1", doc="friction coefficient", nonnegative=True)
    b = Parameter(0.0, unit="N.s/m", doc="viscous friction coefficient", nonnegative=True)
    peak = Parameter(1.0, unit="1", doc="static limit as a multiple of mu |N|", min=1.0)
    normal_force = RealInput("normal force pressing the surfaces together [N]", unit="N")

    def sliding_force(self, x):
        return x.mode * x.mu * ca.fabs(x.normal_force.u) + x.b * x.v_rel

    def static_limit(self, x):
        return x.peak * x.mu * ca.fabs(x.normal_force.u)
