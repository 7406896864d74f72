"""Units of signal ports that declare none, from the ports their values equal.

A signal port without a declared unit (a :class:`~cedecouple.library.Constant`'s ``y``, a
:class:`~cedecouple.library.Gain`'s ``u`` and ``y``) carries the unit of the ports its
value is equal to: those of its connection set (an output and the inputs it drives) and,
through a component, the ports it lists as having the same unit
(:attr:`~cedecouple.core.component.Component.SIGNAL_UNIT_LINKS`: a dimensionless gain's
input and output). The ports joined so, across any number of blocks, are one class; a
class with exactly one declared unit gives it to all its ports (a fixed point reached at
once). Propagation stops at a block that lists no link (a ``ThresholdSensor``'s ``u``
and its outputs, a unit-less source's parameter: Constant's ``k``, a top-level input's
value), since its output's unit does not follow from its input's. A class whose ports
declare several units (a PositionSensor's m driving a SignalForce's N through a Gain)
gives none: each of its connection sets then takes the one unit its own ports declare,
if they declare one, as a set alone does.
"""

from __future__ import annotations

__all__ = ["propagate_signal_units"]


def propagate_signal_units(fm, signal_sets: list[list[str]]) -> None:
    """Set the unit of every undeclared signal port variable (``PORT.u``) of the flat
    model ``fm`` from its class of equal-valued ports; ``signal_sets``: the connection
    sets of signal ports (lists of port paths)."""
    parent = {p: p for p, decl in fm.port_decls.items() if decl.ptype.domain == "signal"}

    def find(p):
        while parent[p] != p:
            parent[p] = parent[parent[p]]
            p = parent[p]
        return p

    def join(a, b):
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[rb] = ra

    for members in signal_sets:
        for m in members[1:]:
            join(members[0], m)
    for path, comp in fm.leaves.items():
        for a, b in getattr(type(comp), "SIGNAL_UNIT_LINKS", ()):
            join(f"{path}.{a}", f"{path}.{b}")
    classes: dict[str, list[str]] = {}
    for p in parent:
        classes.setdefault(find(p), []).append(p)
    conflicting = set()
    for ports in classes.values():
        if not _give_unit(fm, ports):
            conflicting.update(ports)
    for members in signal_sets:  # a class of several units: each set as it is alone
        if conflicting.intersection(members):
            _give_unit(fm, members)


def _give_unit(fm, ports: list[str]) -> bool:
    """Give the undeclared ``ports`` the one unit the others declare; False where they
    declare several (nothing given), True otherwise."""
    declared = {fm.port_decls[p].unit for p in ports if fm.port_decls[p].unit}
    if len(declared) > 1:
        return False
    if declared:
        unit = declared.pop()
        for p in ports:
            if not fm.port_decls[p].unit:
                fm.variables[f"{p}.u"].unit = unit
    return True
