"""Signal sources and the threshold sensor that triggers the robot's reaction."""

from __future__ import annotations

import casadi as ca

from ..core.component import Component, Event, Option, Parameter
from ..errors import ModelError
from ..core.ports import RealInput, RealOutput

__all__ = ["ThresholdSensor", "Constant"]


class Constant(Component):
    """Constant signal source: y = k."""

    k = Parameter(0.0, unit="", doc="value of the signal (any dimension)")
    y = RealOutput("the constant")

    def equations(self, x):
        return {"y = k": x.y.u - x.k}


class ThresholdSensor(Component):
    """Fires once when the input ``u`` crosses ``threshold`` in the given direction.

    direction ``"falling"``: fires when u goes from above to at or below the threshold;
    ``"rising"``: from below to at or above. The crossing is a state event located to
    1e-12 s; its time is the event ``fired`` and the output ``fired_at`` [s] (``1e30``
    until it fires). ``active`` is 0 before and 1 after. A crossing that is already past
    at t = 0 does not fire.
    """

    threshold = Parameter(0.0, unit="", doc="threshold, in the unit of u (any dimension)")
    direction = Option("falling", "'falling' or 'rising'")
    u = RealInput("measured quantity")
    fired_at = RealOutput("time at which the sensor fired [s], 1e30 before", unit="s")
    active = RealOutput("0 before the sensor fires, 1 after")
    fired = Event(direction=+1, doc="the sensor fired")

    def validate_options(self):
        if self.option_values["direction"] not in ("falling", "rising"):
            raise ModelError(f"ThresholdSensor: direction must be 'falling' or 'rising', "
                             f"got {self.option_values['direction']!r}")

    def conditions(self, x):
        sign = -1.0 if x.options["direction"] == "falling" else 1.0
        return {"fired": sign * (x.u.u - x.threshold)}

    def equations(self, x):
        return {
            "fired_at = t_fired": x.fired_at.u - x.fired,
            "active = (t >= t_fired)": x.active.u - ca.if_else(x.time >= x.fired, 1.0, 0.0),
        }
