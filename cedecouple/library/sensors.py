"""Signal sources, a gain and the threshold sensor that triggers the robot's reaction."""

from __future__ import annotations

import casadi as ca

from ..core.component import Component, Event, Option, Parameter
from ..errors import ModelError
from ..core.ports import RealInput, RealOutput

__all__ = ["ThresholdSensor", "Constant", "Step", "Ramp", "Sine", "Gain"]


class Constant(Component):
    """Constant signal source: y = k.

    ``k`` is in the unit of ``y``: that of what ``y`` drives (a SignalForce's N), or the
    unit ``k`` is given in (``k: 5 N``), which ``y`` then carries; a quantity of another
    unit than the signal's is an error, a bare number is SI.
    """

    k = Parameter(0.0, unit="", doc="value of the signal, in the unit of y (any dimension)")
    y = RealOutput("the constant")

    SIGNAL_PARAMETERS = (("k", "y"),)

    def equations(self, x):
        return {"y = k": x.y.u - x.k}


class Step(Component):
    """Step signal source: y = offset, then offset + height from t = start_time [s] on.

    The jump is a time event: the integration restarts exactly there. ``height`` and
    ``offset`` are in the unit of ``y`` (as :class:`Constant`'s ``k``).
    """

    height = Parameter(1.0, unit="", doc="height of the step (any dimension)")
    offset = Parameter(0.0, unit="", doc="value before the step")
    start_time = Parameter(0.0, unit="s", doc="time of the step")
    y = RealOutput("the step")

    SIGNAL_PARAMETERS = (("height", "y"), ("offset", "y"))

    def time_events(self, x):
        return [x.start_time]

    def equations(self, x):
        return {"y = offset + step": x.y.u - (x.offset + ca.if_else(x.time >= x.start_time, x.height, 0))}


class Ramp(Component):
    """Ramp signal source: offset until start_time, then rising linearly by ``height``
    over ``duration`` [s], then constant (Modelica's Ramp). The kinks are time events;
    ``height`` and ``offset`` are in the unit of ``y`` (as :class:`Constant`'s ``k``)."""

    height = Parameter(1.0, unit="", doc="total rise (any dimension)")
    duration = Parameter(1.0, unit="s", doc="duration of the rise", positive=True)
    offset = Parameter(0.0, unit="", doc="value before the ramp")
    start_time = Parameter(0.0, unit="s", doc="start of the rise")
    y = RealOutput("the ramp")

    SIGNAL_PARAMETERS = (("height", "y"), ("offset", "y"))

    def time_events(self, x):
        return [x.start_time, x.start_time + x.duration]

    def equations(self, x):
        progress = ca.fmin(ca.fmax((x.time - x.start_time) / x.duration, 0), 1)
        return {"y = offset + height * progress": x.y.u - (x.offset + x.height * progress)}


class Sine(Component):
    """Sine signal source: y = offset + amplitude sin(2 pi f (t - start_time) + phase)
    from start_time [s] on, offset before (Modelica's Sine); f [Hz], phase [rad];
    ``amplitude`` and ``offset`` in the unit of ``y`` (as :class:`Constant`'s ``k``)."""

    amplitude = Parameter(1.0, unit="", doc="amplitude (any dimension)")
    f = Parameter(1.0, unit="Hz", doc="frequency", positive=True)
    phase = Parameter(0.0, unit="rad", doc="phase at start_time")
    offset = Parameter(0.0, unit="", doc="offset of the signal")
    start_time = Parameter(0.0, unit="s", doc="start of the oscillation")
    y = RealOutput("the sine")

    SIGNAL_PARAMETERS = (("amplitude", "y"), ("offset", "y"))

    def time_events(self, x):
        return [x.start_time]

    def equations(self, x):
        wave = x.amplitude * ca.sin(2 * ca.pi * x.f * (x.time - x.start_time) + x.phase)
        return {"y = offset + sine": x.y.u - (x.offset + ca.if_else(x.time >= x.start_time, wave, 0))}


class Gain(Component):
    """Gain: y = k u, with k dimensionless (Modelica's Gain).

    ``y`` has the unit of ``u``: a unit that one of them gets from its connection (a
    SignalForce's N on ``y``) is the other's too, through any chain of gains
    (:mod:`cedecouple.compiler.signal_units`). For a gain with a dimension (a force per
    metre) write the product in the driven component or in an output instead.
    """

    k = Parameter(1.0, unit="1", doc="gain (dimensionless)")
    u = RealInput("the input")
    y = RealOutput("k times the input, in the unit of the input")

    SIGNAL_UNIT_LINKS = (("u", "y"),)

    def equations(self, x):
        return {"y = k u": x.y.u - x.k * x.u.u}


class ThresholdSensor(Component):
    """Fires once when the input ``u`` crosses ``threshold`` in the given direction.

    direction ``"falling"``: fires when u goes from above to at or below the threshold;
    ``"rising"``: from below to at or above. The crossing is a state event located to
    1e-12 s; its time is the event ``fired`` and the output ``fired_at`` [s] (``1e30``
    until it fires). ``active`` is 0 before and 1 after. A crossing that is already past
    at t = 0 does not fire, and the run warns so (``StartWarning``).

    ``threshold`` is in the unit of ``u``, which ``u`` has from what drives it (a
    PositionSensor's m): a threshold given in another unit (``5 N`` on a position) is an
    error naming the sensor, a bare number is SI of u's unit, and the tables, ``--set``
    and :meth:`~cedecouple.model.Model.parameter_value` take it in that unit.
    """

    threshold = Parameter(0.0, unit="", doc="threshold, in the unit of u (any dimension)")
    direction = Option("falling", "'falling' or 'rising'")
    u = RealInput("measured quantity")
    fired_at = RealOutput("time at which the sensor fired [s], 1e30 before", unit="s")
    active = RealOutput("0 before the sensor fires, 1 after")
    fired = Event(direction=+1, doc="the sensor fired")

    SIGNAL_PARAMETERS = (("threshold", "u"),)

    def validate_options(self):
        if self.option_values["direction"] not in ("falling", "rising"):
            raise ModelError(f"ThresholdSensor: direction must be 'falling' or 'rising', "
                             f"got {self.option_values['direction']!r}")

    WARNS_ON_SOLVED_START = True  # a solved start past the threshold never fires either

    def conditions(self, x):
        sign = -1.0 if x.options["direction"] == "falling" else 1.0
        return {"fired": sign * (x.u.u - x.threshold)}

    def start_warnings(self, value, path: str) -> list[str]:
        falling = self.option_values["direction"] == "falling"
        u0, threshold = value("u.u"), value("threshold")
        if not (u0 <= threshold if falling else u0 >= threshold):
            return []
        return [f"sensor '{path}' starts past its threshold (u = {u0:.6g} at t = 0, threshold "
                f"{threshold:.6g}, {'falling' if falling else 'rising'}): it fires only after u has "
                f"come back {'above' if falling else 'below'} it and crosses it again"]

    def equations(self, x):
        return {
            "fired_at = t_fired": x.fired_at.u - x.fired,
            "active = (t >= t_fired)": x.active.u - ca.if_else(x.time >= x.fired, 1.0, 0.0),
        }
