"""The compiled model's crossings: one named record per zero-crossing condition.

Components declare three kinds of conditions (:class:`CrossingKind`): state events
(:class:`~cedecouple.core.component.Event`, fire once, their time enters the equations),
invariants (quantities that must stay positive) and switches (surfaces where the
equations are discontinuous). The compiler joins their expressions into one conditions
vector (``CompiledModel.f_cond``); :func:`collect_crossings` names every row of it with a
:class:`Crossing`, so that the simulator and the sensitivity replay never count offsets.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import casadi as ca

__all__ = ["Crossing", "CrossingKind", "collect_crossings"]


class CrossingKind(str, enum.Enum):
    """What happens when a condition crosses zero."""

    EVENT = "event"          #: fires once; its time becomes an entry of the event-time vector e
    INVARIANT = "invariant"  #: must stay > 0; reaching zero stops the run with a SimulationError
    SWITCH = "switch"        #: the equations jump there; the integration restarts on it


@dataclass(frozen=True)
class Crossing:
    """One zero-crossing condition of a compiled model.

    ``index``: its row in the conditions vector ``g = f_cond(t, x, z, p, e)``;
    ``name``: dotted (``sensor.fired``, ``stop.touch``; an invariant:
    ``"owner: message"``); ``owner``: the component's path; ``direction``: +1 when it
    counts only upward crossings (g from < 0 to >= 0), -1 only downward (g from > 0 to
    <= 0; every invariant), 0 both; ``message``: the event's doc or the invariant's
    message; ``event_slot``: for an event, its position in the event-time vector e.
    """

    index: int
    name: str
    owner: str
    kind: CrossingKind
    direction: int
    message: str = ""
    event_slot: int | None = None

    def crossed(self, g0, g1):
        """Did the condition cross from ``g0`` to ``g1`` in this crossing's direction?
        Works on floats and elementwise on numpy arrays."""
        up, down = (g0 < 0) & (g1 >= 0), (g0 > 0) & (g1 <= 0)
        return up if self.direction > 0 else down if self.direction < 0 else up | down

    def strictly_past(self, g0, g1) -> bool:
        """Crossed, and ``g1`` is on the far side (not on the surface itself)."""
        return bool(self.crossed(g0, g1)) and g1 != 0.0


def collect_crossings(events, invariants, switches) -> tuple[list[Crossing], list[ca.SX]]:
    """The crossings and their condition expressions, in the order of the conditions
    vector: the events (in the order of the event-time vector), then the invariants,
    then the switches.

    events: the flat events (``name``, ``owner``, ``direction``, ``doc``, ``condition``);
    invariants: ``(owner, message, expression)``; switches: ``(name, expression,
    direction)`` as :class:`~cedecouple.compiler.flatten.FlatModel` holds them.
    """
    crossings: list[Crossing] = []
    exprs: list[ca.SX] = []

    def add(name, owner, kind, direction, message, expr, slot=None):
        crossings.append(Crossing(len(crossings), name, owner, kind, int(direction), message, slot))
        exprs.append(ca.SX(expr))

    for slot, ev in enumerate(events):
        add(ev.name, ev.owner, CrossingKind.EVENT, ev.direction, ev.doc, ev.condition, slot)
    for owner, message, expr in invariants:
        add(f"{owner}: {message}", owner, CrossingKind.INVARIANT, -1, message, expr)
    for name, expr, direction in switches:
        add(name, name.rpartition(".")[0], CrossingKind.SWITCH, direction, "", expr)
    return crossings, exprs
