"""Units of signal ports that declare none, from the ports their values equal.

A signal port without a declared unit (a :class:`~cedecouple.library.Constant`'s ``y``, a
:class:`~cedecouple.library.Gain`'s ``u`` and ``y``) carries the unit of the ports its
value is equal to: those of its connection set (an output and the inputs it drives) and,
through a component, the ports it lists as having the same unit
(:attr:`~cedecouple.core.component.Component.SIGNAL_UNIT_LINKS`: a dimensionless gain's
input and output). A top-level input's declared unit (``System.input(name, unit=...)``)
is its signal port's, as a port declares one (:func:`declare_input_units`). The ports
joined so, across any number of blocks, are one class; a class with exactly one declared
unit gives it to all its ports (a fixed point reached at once). Propagation stops at a
block that lists no link (a ``ThresholdSensor``'s ``u`` and its outputs), since its
output's unit does not follow from its input's. A class whose ports declare several
units (a PositionSensor's m driving a SignalForce's N through a Gain) gives none: each of
its connection sets then takes the one unit its own ports declare, if they declare one.
The ports of one connection set carry one value: two declared units of different
dimension there (an input in m connected to a SignalForce's N) are a
:class:`~cedecouple.core.units.DimensionError` (``System.connect`` refuses two connected
directly; here, those joined through an output of no unit). Last, the parameters in the unit of a
signal (a threshold, a constant's level) are checked against it, and may give a unit
to a class that has none (:mod:`cedecouple.compiler.signal_parameters`).
"""

from __future__ import annotations

import copy

from ..core.system import SignalSource, unit_contradiction
from ..core.units import unit_dimension
from .signal_parameters import link_signal_parameters

__all__ = ["propagate_signal_units", "declare_input_units"]


def declare_input_units(fm, prefix: str, inputs) -> None:
    """Give the signal port (``NAME.y``) of each of a system's ``inputs`` (its path
    ``prefix``) the input's declared unit, as a declared port has one; an input declared
    without one (unit "") is left to take the unit of what it drives."""
    for name in inputs:
        unit = fm.parameters[prefix + name].decl.unit
        if unit_dimension(unit) is None:
            continue
        port = f"{prefix}{name}.y"
        decl = copy.copy(fm.port_decls[port])
        decl.unit = unit
        fm.port_decls[port] = decl
        fm.variables[f"{port}.u"].unit = unit


def propagate_signal_units(fm, signal_sets: list[list[str]]) -> None:
    """Set the unit of every undeclared signal port variable (``PORT.u``) of the flat
    model ``fm`` from its class of equal-valued ports, and the unit of the parameters in
    a signal's unit; ``signal_sets``: the connection sets of signal ports (lists of port
    paths)."""
    declared = {p: decl.unit for p, decl in fm.port_decls.items()
                if decl.ptype.domain == "signal" and unit_dimension(decl.unit) is not None}
    for members in signal_sets:
        _check_one_unit(fm, members, declared)
    known: dict[str, str] = {}  # port -> its unit, declared or carried
    regions: dict[str, list[str]] = {}  # port of no unit -> the ports a unit given to it reaches
    conflicting = []
    for ports in _classes(fm, signal_sets):
        units = _units_of(ports, declared)
        if len(units) > 1:
            conflicting.append(set(ports))
            continue
        for p in ports:
            if units:
                known[p] = units[0]
            else:
                regions[p] = ports
    for ports in conflicting:  # a class of several units: each set as it is alone
        for members in (m for m in signal_sets if ports.intersection(m)):
            units = _units_of(members, declared)
            for p in members:
                if units:
                    known[p] = units[0]
                else:
                    regions[p] = members
        for p in ports:
            if p not in known and p not in regions:
                regions[p] = [p]
    link_signal_parameters(fm, known, regions)
    for p, unit in known.items():
        fm.variables[f"{p}.u"].unit = unit


def _classes(fm, signal_sets: list[list[str]]) -> list[list[str]]:
    """The signal ports of ``fm`` joined by the connection ``signal_sets`` and by the
    leaves' :attr:`SIGNAL_UNIT_LINKS` (union-find), in the order of ``fm.port_decls``."""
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
    return list(classes.values())


def _units_of(ports: list[str], declared: dict[str, str]) -> list[str]:
    """The units ``ports`` declare, one per dimension, in the order of the ports."""
    out: dict = {}
    for p in ports:
        if p in declared:
            out.setdefault(tuple(unit_dimension(declared[p])), declared[p])
    return list(out.values())


def _check_one_unit(fm, members: list[str], declared: dict[str, str]) -> None:
    """A DimensionError naming both where two ports of the connection set ``members``
    declare units of different dimension (joined through several connections: two
    connected directly are refused by ``System.connect``)."""
    ports = [p for p in members if p in declared]
    for p in ports[1:]:
        if unit_dimension(declared[p]) != unit_dimension(declared[ports[0]]):
            raise unit_contradiction("", _port_of(fm, ports[0], declared), _port_of(fm, p, declared),
                                     members)


def _port_of(fm, port: str, declared: dict[str, str]) -> tuple[str, str, str]:
    """(``F`` for the signal of a top-level input, else the port's path, its unit,
    "input" or the class of its component), as :func:`unit_contradiction` takes it."""
    path = port.rpartition(".")[0]
    comp = fm.leaves.get(path)
    if isinstance(comp, SignalSource):
        return path, declared[port], "input"
    return port, declared[port], type(comp).__name__ if comp is not None else "?"
