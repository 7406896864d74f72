"""Discrete modes and transitions of the flat model (flatten stage).

A component's :class:`~cedecouple.core.component.Mode` s become symbols of the discrete
vector ``e`` (after the event times); its
:class:`~cedecouple.core.component.Transition` s become :class:`FlatTransition` records
with flat names: the condition and its direction, the guard (which mode values watch
it) and the action (new mode values, state resets) as expressions of flat symbols.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from ..core.component import Component, Transition
from ..errors import ModelError, suggest

__all__ = ["FlatMode", "FlatTransition", "declare_modes", "flat_transitions"]


@dataclass
class FlatMode:
    """A discrete variable: its flat name, symbol (an entry of e) and start value."""

    name: str
    symbol: ca.SX
    start: float
    owner: str
    doc: str = ""


@dataclass
class FlatTransition:
    """A transition with flat names: it fires when ``condition`` crosses zero in
    ``direction`` while every mode in ``guard`` (flat name -> value) has that value, and
    then sets ``sets`` (flat mode name -> SX) and ``resets`` (flat state name -> SX)."""

    name: str
    owner: str
    condition: ca.SX
    direction: int
    guard: dict[str, float] = field(default_factory=dict)
    sets: dict[str, ca.SX] = field(default_factory=dict)
    resets: dict[str, ca.SX] = field(default_factory=dict)
    doc: str = ""


def declare_modes(comp: Component, path: str, symbols: dict, modes: dict) -> None:
    """Create the symbols of the component's modes (into ``symbols`` by local name and
    ``modes`` by flat name)."""
    for mname, decl in type(comp)._modes.items():
        flat = f"{path}.{mname}"
        symbols[mname] = ca.SX.sym(flat)
        modes[flat] = FlatMode(flat, symbols[mname], decl.start, path, decl.doc)


def flat_transitions(comp: Component, path: str, scope) -> list[FlatTransition]:
    """The component's transitions with flat names, checked: guards and sets name its
    modes (numeric guard values), resets name its states."""
    cls = type(comp)
    out = []
    for tname, tr in comp.transitions(scope).items():
        if not isinstance(tr, Transition):
            raise ModelError(f"{cls.__name__} '{path}': transition '{tname}' is not a Transition")
        where = f"{cls.__name__} '{path}', transition '{tname}'"
        for key in (*tr.when, *tr.set):
            if key not in cls._modes:
                raise ModelError(f"{where}: '{key}' is not a mode." + suggest(key, cls._modes))
        for key in tr.reset:
            decl = cls._variables.get(key)
            if decl is None or not decl.is_state:
                states = [n for n, v in cls._variables.items() if v.is_state]
                raise ModelError(f"{where}: reset of '{key}', which is not a state."
                                 + suggest(key, states))
        try:
            guard = {f"{path}.{k}": float(v) for k, v in tr.when.items()}
        except (TypeError, ValueError):
            raise ModelError(f"{where}: mode values in 'when' must be numbers") from None
        out.append(FlatTransition(
            f"{path}.{tname}", path, ca.SX(tr.condition), tr.direction, guard,
            {f"{path}.{k}": ca.SX(v) for k, v in tr.set.items()},
            {f"{path}.{k}": ca.SX(v) for k, v in tr.reset.items()}, tr.doc))
    return out


def action_expressions(transitions: list[FlatTransition], state_names: list[str],
                       X: ca.SX, E: ca.SX, mode_slots: dict[str, int],
                       in_model_inputs) -> list[tuple[ca.SX, ca.SX]]:
    """Each transition's action as (x after, e after): the state vector ``X`` with the
    resets in place, the discrete vector ``E`` with the new mode values;
    ``in_model_inputs`` turns an expression of flat symbols into one of (t, x, z, p, e).
    A reset of a state that the compiler merged into another one is refused."""
    row_of = {name: i for i, name in enumerate(state_names)}
    out = []
    for tr in transitions:
        x_new, e_new = ca.vertsplit(X) if X.numel() else [], ca.vertsplit(E)
        for name, expr in tr.resets.items():
            if name not in row_of:
                raise ModelError(f"transition '{tr.name}' resets '{name}', which the compiler "
                                 "merged into another state (a rigid connection); reset the "
                                 "state it is joined to instead")
            x_new[row_of[name]] = in_model_inputs(expr)
        for name, expr in tr.sets.items():
            e_new[mode_slots[name]] = in_model_inputs(expr)
        out.append((ca.vertcat(*x_new) if x_new else ca.SX(0, 1), ca.vertcat(*e_new)))
    return out
