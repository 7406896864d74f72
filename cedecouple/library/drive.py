"""The robot's commanded motion: a trapezoidal velocity profile with a triggered stop."""

from __future__ import annotations

import casadi as ca

from ..core.component import Component, Parameter
from ..core.ports import Flange, RealInput

__all__ = ["TrapezoidalDrive", "trapezoid"]


def trapezoid(t, a, d, v_c, t_brake, s0=0.0):
    """Position [m] and velocity [m/s] of the trapezoidal profile at time t [s].

    From rest at t = 0 the drive accelerates at ``a`` [m/s^2] up to ``v_c`` [m/s] and
    cruises. From ``t_brake`` [s] on it decelerates at ``d`` [m/s^2] to rest and holds.
    Works on numbers (numpy) and on CasADi symbols alike.
    """
    if isinstance(t, (ca.SX, ca.MX)) or any(isinstance(q, (ca.SX, ca.MX)) for q in (a, d, v_c, t_brake, s0)):
        if_else, fmin = ca.if_else, ca.fmin
    else:
        import numpy as np
        if_else, fmin = np.where, np.minimum
    t1 = v_c / a                                          # end of the acceleration [s]

    def free(tt):  # no braking
        s = if_else(tt < t1, 0.5 * a * tt ** 2, 0.5 * a * t1 ** 2 + v_c * (tt - t1))
        # the velocity switches where the position does (tt < t1), so that at t1 (a time
        # event) both take the phase that starts there: fmin(a tt, v_c) alone has a time
        # derivative of a / 2 at the tie, half the acceleration, on a body driven rigidly
        return s, if_else(tt < t1, fmin(a * tt, v_c), v_c)

    s_free, v_free = free(t)
    s_b, v_b = free(t_brake)                              # state when braking starts
    tau = t - t_brake
    t_stop = v_b / d                                      # braking duration [s]
    # stopped from t >= t_brake + t_stop, the stop's time event itself (tau < t_stop rounds
    # either way there: the braking law could still hold at that event)
    braking = t < t_brake + t_stop
    s_brk = if_else(braking, s_b + v_b * tau - 0.5 * d * tau ** 2, s_b + 0.5 * v_b ** 2 / d)
    v_brk = if_else(braking, v_b - d * tau, 0 * tau)
    tpos = t > 0
    s = if_else(t < t_brake, s_free, s_brk)
    v = if_else(t < t_brake, v_free, v_brk)
    return s0 + if_else(tpos, s, 0 * t), if_else(tpos, v, 0 * t)


class TrapezoidalDrive(Component):
    """Position source with a trapezoidal velocity profile that brakes after a trigger.

    From rest at t = 0 it accelerates at ``a`` up to ``v_cruise`` and cruises. The input
    ``trigger`` carries the time [s] at which the trigger fired (``1e30`` until it does,
    as a :class:`~cedecouple.library.sensors.ThresholdSensor`'s ``fired_at`` output does).
    The drive keeps cruising until ``trigger + dead_time``, then decelerates at
    ``d`` to rest and holds its position. It imposes ``flange.s`` [m] and ``flange.v``
    [m/s]; the end of the acceleration, the start of braking and the stop are time events,
    so integration restarts at each kink.
    """

    a = Parameter(5.0, unit="m/s^2", doc="acceleration", positive=True)
    d = Parameter(9.0, unit="m/s^2", doc="deceleration", positive=True)
    v_cruise = Parameter(1.0, unit="m/s", doc="cruise speed", positive=True)
    dead_time = Parameter(0.07, unit="s", doc="delay between the trigger and the start of braking",
                          nonnegative=True)
    s0 = Parameter(0.0, unit="m", doc="initial position")
    trigger = RealInput("time at which the trigger fired [s] (1e30 until it fires)", unit="s")
    flange = Flange("driven flange")

    def profile(self, x):
        return trapezoid(x.time, x.a, x.d, x.v_cruise, x.trigger.u + x.dead_time, x.s0)

    def equations(self, x):
        s, v = self.profile(x)
        return {"flange.s = s_c(t)": x.flange.s - s, "flange.v = v_c(t)": x.flange.v - v}

    def time_events(self, x):
        t_brake = x.trigger.u + x.dead_time
        _, v_b = trapezoid(t_brake, x.a, x.d, x.v_cruise, t_brake + 1.0)
        return [x.v_cruise / x.a, t_brake, t_brake + v_b / x.d]
