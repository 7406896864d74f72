"""The compiled model's crossings: one named record per zero-crossing condition.

Components declare three kinds of conditions (:class:`CrossingKind`): state events
(:class:`~cedecouple.core.component.Event`, fire once, their time enters the equations),
invariants (quantities that must stay positive), switches (surfaces where the
equations are discontinuous) and transitions (located changes of modes and resets of
states, :class:`~cedecouple.core.component.Transition`). The compiler joins their expressions into one conditions
vector (``CompiledModel.f_cond``); :func:`collect_crossings` names every row of it with a
:class:`Crossing`, so that the simulator and the sensitivity replay never count offsets.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import casadi as ca

from ..core.component import Event

__all__ = ["Crossing", "CrossingKind", "collect_crossings"]


class CrossingKind(str, enum.Enum):
    """What happens when a condition crosses zero."""

    EVENT = "event"          #: fires once; its time becomes an entry of the event-time vector e
    INVARIANT = "invariant"  #: must stay > 0; reaching zero stops the run with a SimulationError
    SWITCH = "switch"        #: the equations jump there; the integration restarts on it
    TRANSITION = "transition"  #: watched while its guard holds; its action sets modes, resets states


@dataclass(frozen=True)
class Crossing:
    """One zero-crossing condition of a compiled model.

    ``index``: its row in the conditions vector ``g = f_cond(t, x, z, p, e)``;
    ``name``: dotted (``sensor.fired``, ``stop.touch``; an invariant:
    ``"owner: message"``); ``owner``: the component's path; ``direction``: +1 when it
    counts only upward crossings (g from < 0 to >= 0), -1 only downward (g from > 0 to
    <= 0; every invariant), 0 both; ``message``: the event's doc or the invariant's
    message; ``event_slot``: for an event, its position in the event-time vector e;
    ``guard``: for a transition, the (slot of e, value) pairs that must all hold for it
    to be watched; ``action``: for a transition, its row in ``CompiledModel.f_actions``.
    """

    index: int
    name: str
    owner: str
    kind: CrossingKind
    direction: int
    message: str = ""
    event_slot: int | None = None
    guard: tuple = ()
    action: int | None = None

    def watched(self, e) -> bool:
        """Is it watched with discrete variables ``e``? An event until it has fired, a
        transition while its guard holds, every invariant and switch."""
        if self.event_slot is not None:
            return bool(e[self.event_slot] >= Event.NOT_FIRED)
        return all(e[slot] == value for slot, value in self.guard)

    def holds(self, g) -> bool:
        """Is the condition strictly on its far side (``direction * g > 0``)?"""
        return bool(self.direction * g > 0)

    def crossed(self, g0, g1):
        """Did the condition cross from ``g0`` to ``g1`` in this crossing's direction?
        Works on floats and elementwise on numpy arrays (the other direction's test is
        made only for a crossing that counts both)."""
        if self.direction > 0:
            return (g0 < 0) & (g1 >= 0)
        if self.direction < 0:
            return (g0 > 0) & (g1 <= 0)
        return ((g0 < 0) & (g1 >= 0)) | ((g0 > 0) & (g1 <= 0))

    def strictly_past(self, g0, g1) -> bool:
        """Crossed, and ``g1`` is on the far side (not on the surface itself)."""
        return bool(self.crossed(g0, g1)) and g1 != 0.0


def collect_crossings(events, invariants, switches, transitions=(),
                      mode_slots=None) -> tuple[list[Crossing], list[ca.SX]]:
    """The crossings and their condition expressions, in the order of the conditions
    vector: the events (in the order of the event-time vector), then the invariants,
    then the switches, then the transitions (their actions numbered in that order).

    events: the flat events (``name``, ``owner``, ``direction``, ``doc``, ``condition``);
    invariants: ``(owner, message, expression)``; switches: ``(name, expression,
    direction)``; transitions: :class:`~cedecouple.compiler.modes.FlatTransition`, as
    :class:`~cedecouple.compiler.flatten.FlatModel` holds them; ``mode_slots``: flat
    mode name -> its slot in e.
    """
    crossings: list[Crossing] = []
    exprs: list[ca.SX] = []

    def add(name, owner, kind, direction, message, expr, slot=None, guard=(), action=None):
        crossings.append(Crossing(len(crossings), name, owner, kind, int(direction), message,
                                  slot, guard, action))
        exprs.append(ca.SX(expr))

    for slot, ev in enumerate(events):
        add(ev.name, ev.owner, CrossingKind.EVENT, ev.direction, ev.doc, ev.condition, slot)
    for owner, message, expr in invariants:
        add(f"{owner}: {message}", owner, CrossingKind.INVARIANT, -1, message, expr)
    for name, expr, direction in switches:
        add(name, name.rpartition(".")[0], CrossingKind.SWITCH, direction, "", expr)
    for k, tr in enumerate(transitions):
        guard = tuple((mode_slots[m], v) for m, v in tr.guard.items())
        add(tr.name, tr.owner, CrossingKind.TRANSITION, tr.direction, tr.doc, tr.condition,
            guard=guard, action=k)
    return crossings, exprs
