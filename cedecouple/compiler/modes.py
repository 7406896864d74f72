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
    then sets ``sets`` (flat mode name -> SX) and ``resets`` (flat name of a state or a
    flange velocity -> SX)."""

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
    modes (numeric guard values), resets name its states or flange velocities."""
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
            port, _, var = key.partition(".")
            if (decl is None or not decl.is_state) and not (port in cls._ports and var == "v"):
                states = [n for n, v in cls._variables.items() if v.is_state]
                raise ModelError(f"{where}: reset of '{key}', which is not a state nor a "
                                 "flange velocity." + suggest(key, states))
        try:
            guard = {f"{path}.{k}": float(v) for k, v in tr.when.items()}
        except (TypeError, ValueError):
            raise ModelError(f"{where}: mode values in 'when' must be numbers") from None
        out.append(FlatTransition(
            f"{path}.{tname}", path, ca.SX(tr.condition), tr.direction, guard,
            {f"{path}.{k}": ca.SX(v) for k, v in tr.set.items()},
            {f"{path}.{k}": ca.SX(v) for k, v in tr.reset.items()}, tr.doc))
    return out


#: what a reset or held target may also be: a state demoted by index reduction that
#: follows one kept state rigidly (``codegen._followed_states``)
_NOT_RIGID = (", nor a state that index reduction removed and that follows one kept state "
              "rigidly (as k * state + c, k of the parameters: the second body of a rod pair, "
              "or behind a lever)")


def action_expressions(transitions: list[FlatTransition], X: ca.SX, E: ca.SX,
                       mode_slots: dict[str, int], in_model_inputs,
                       state_target) -> list[tuple[ca.SX, ca.SX]]:
    """Each transition's action as (x after, e after): the state vector ``X`` with the
    resets in place, the discrete vector ``E`` with the new mode values.

    ``in_model_inputs`` turns an expression of flat symbols into one of (t, x, z, p, e);
    ``state_target(name)`` gives the state a reset target stands for: (row in X, sign,
    offset) with target = sign * state + offset (a flange velocity is an alias of the
    velocity of the mass it is joined to), or None if it stands for none."""
    out = []
    for tr in transitions:
        x_new, e_new = ca.vertsplit(X) if X.numel() else [], ca.vertsplit(E)
        for name, expr in tr.resets.items():
            target = state_target(name)
            if target is None:
                raise ModelError(f"transition '{tr.name}' of '{tr.owner}' resets '{name}', which is "
                                 f"not a state of the compiled model nor joined to one{_NOT_RIGID} "
                                 "(connect that flange to a body that has a velocity state)")
            row, sign, offset = target
            x_new[row] = in_model_inputs((expr - offset) / sign)
        for name, expr in tr.sets.items():
            e_new[mode_slots[name]] = in_model_inputs(expr)
        out.append((ca.vertcat(*x_new) if x_new else ca.SX(0, 1), ca.vertcat(*e_new)))
    return out


def held_rates(holds: list, ode: ca.SX, time: ca.SX, state_target, variable_target) -> ca.SX:
    """der(x) with the held states' rates set exactly (``Component.holds``) while their
    condition is > 0: zero, or the rate of another variable (``(condition, other)``).
    For a held alias ``target = sign * state + offset`` (joined to the state, or a
    demoted state that follows it rigidly) the state's rate is the one that gives the
    target that rate. ``variable_target(name)``: (row or None when the variable
    is known, sign, offset)."""
    if not holds:
        return ode
    rates = ca.vertsplit(ode)
    for name, condition, other in holds:
        target = state_target(name)
        if target is None:
            raise ModelError(f"'{name}' is held by its component '{name.rsplit('.', 1)[0]}' but "
                             f"is not a state of the compiled model nor joined to one{_NOT_RIGID}")
        row, sign, offset = target
        goal = ca.SX(0)
        if other is not None:
            o_row, o_sign, o_offset = variable_target(other)
            goal = ca.jacobian(o_offset, time) + (0 if o_row is None else o_sign * ode[o_row])
        rate = (goal - ca.jacobian(offset, time)) / sign
        rates[row] = ca.if_else(condition > 0, rate, rates[row])
    return ca.vertcat(*rates)
