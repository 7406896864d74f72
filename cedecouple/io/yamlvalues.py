"""Parameter values of a YAML file: numbers, quantities and expressions, in SI.

A value is a number, a quantity such as ``8 mm`` (converted to the declared unit's SI
form) or an expression of the top-level parameters, checked against the declared
dimension. A top-level parameter declared without a unit adopts the unit of its first
use as a component parameter. Options may be ``{expression: ...}`` functions of time.
"""

from __future__ import annotations

import re
from typing import Any

import casadi as ca

from ..errors import ParameterError
from ..core.expressions import (ExpressionError, expression_names, infer_dimension, parse_expression,
                                time_function)
from ..core.parameter import GivenQuantity
from ..core.system import System
from ..core.dimensions import describe_dimension, solve_dimension
from ..core.quantities import is_quantity, to_si
from ..core.unitformat import unit_text
from ..core.units import DimensionError, UnitError, parse_unit, unit_dimension
from .yamlnodes import Node, NodeReader

__all__ = ["ValueReader"]


class ValueReader(NodeReader):
    """Values and units of one file; tracks the dimensions of its top-level parameters."""

    def __init__(self, file: str, system: System):
        super().__init__(file)
        self.system = system
        self.param_dims: dict[str, Any] = {}  # top-level parameter -> dimension (None: unknown)
        self.unknown_unit: set[str] = set()  # top-level parameters without a unit so far

    def value(self, node: Node, unit: str | None, key: str, names: dict, dims: dict,
              note: str = ""):
        """A parameter value: number, quantity text or an expression of ``names``.

        Returns a float (SI, in ``unit``) or an SX of the system parameter symbols.
        ``note`` ends the message of a value of another dimension (why ``unit``)."""
        note = f"; {note}" if note else ""
        if node.kind != "scalar":
            raise self.err(node.line, key, "expected a number, a quantity such as '8 mm' or an "
                           "expression of the top-level parameters")
        v = node.value
        if v is None:
            raise self.err(node.line, key, "no value given")
        if isinstance(v, bool):
            raise self.err(node.line, key, f"a boolean ({v}) is not a parameter value")
        if isinstance(v, (int, float)):
            try:
                return to_si(v, unit, what="value")
            except UnitError as err:
                raise self.err(node.line, key, str(err)) from None
        text = str(v)
        if is_quantity(text):
            try:
                return to_si(text, unit, what="value")
            except UnitError as err:
                hint = note if isinstance(err, DimensionError) else _unit_hint(unit)
                raise self.err(node.line, key, str(err) + hint) from None
        # an expression of the top-level parameters
        try:
            expr = parse_expression(text, names, what="value")
        except ExpressionError as err:
            msg = str(err).removeprefix("value: ")
            if _looks_like_bad_quantity(text):
                try:
                    to_si(text, unit, what="value")
                except UnitError as uerr:
                    msg = str(uerr)
            raise self.err(node.line, key, msg + (" (top-level parameters: "
                           + ", ".join(names) + ")" if names and "unknown name" in msg else "")) from None
        expected = unit_dimension(unit)
        if expected is not None:
            try:
                got = infer_dimension(text, dims, what="value")
            except DimensionError as err:
                raise self.err(node.line, key, str(err).removeprefix("value: ")) from None
            if got is not None and tuple(got) != tuple(expected):
                raise self.err(node.line, key, f"value '{text}' has dimension "
                               f"{describe_dimension(got, unit_text(got))}, expected "
                               f"{describe_dimension(expected, unit)}" + note)
        if expected is not None:
            self._adopt_unit(text, unit, expected, dims)
        if isinstance(expr, ca.SX) and expr.is_constant():
            return float(ca.DM(expr))
        return expr

    def _adopt_unit(self, text: str, unit: str, expected, dims: dict) -> None:
        """A top-level parameter of no unit so far takes the unit of its first use of a
        dimension (a threshold, of any dimension, leaves it to a later use: the signal's
        unit is checked when flattening): ``unit`` where the value ``text`` is its name,
        the one that makes an expression of it ``expected`` (``m: 2 * p`` gives p kg)."""
        bare = text.strip()
        if bare in self.unknown_unit:
            self._give_unit(bare, unit, expected)
            return
        unknown = [n for n in dict.fromkeys(expression_names(text)) if n in self.unknown_unit]
        if len(unknown) != 1:
            return
        name = unknown[0]

        def dimension_with(x):
            try:
                return infer_dimension(text, {**dims, name: x})
            except DimensionError:
                return None

        solved = solve_dimension(dimension_with, expected)
        if solved is not None:
            self._give_unit(name, unit_text(solved), solved)

    def _give_unit(self, name: str, unit: str, dims) -> None:
        self.system.parameters[name].unit = unit
        self.param_dims[name] = dims
        self.unknown_unit.discard(name)

    def parameter_spec(self, spec: dict[str, Node], key: str):
        """The parts of a top-level parameter written as a mapping (``{value: 23, unit: mm,
        doc: ..., positive: true}``): (its SI unit or None, the factor from the declared
        unit to SI for a plain number, doc, the sign bounds, the value node or None)."""
        unit, factor, bounds = None, 1.0, {}
        if "unit" in spec:
            unit = spec["unit"].value
            if not isinstance(unit, (str, int)):
                raise self.err(spec["unit"].line, key + ".unit", "a unit must be text")
            try:
                parsed = parse_unit(str(unit))
            except UnitError as err:
                raise self.err(spec["unit"].line, key + ".unit", str(err)) from None
            unit, factor = parsed.si_text, parsed.factor
        doc = self.text(spec["doc"], key + ".doc") if "doc" in spec else ""
        vnode = spec.get("value")
        for b in ("positive", "nonnegative"):
            if b in spec:
                if not isinstance(spec[b].value, bool):
                    raise self.err(spec[b].line, f"{key}.{b}", "expected true or false")
                bounds[b] = spec[b].value
        return unit, factor, doc, bounds, vnode

    def parameter_value(self, vnode: Node | None, unit: str | None, factor: float, key: str):
        """A top-level parameter's value (None if not given: a free parameter without a
        default) and its unit: the declared one, else that of a quantity ("8 mm" declares
        m) or the dimension of an expression ("pi * radius**2" declares m^2), else None.
        A plain number is in the declared unit: times ``factor`` to SI."""
        value = None
        if vnode is not None and not (vnode.kind == "scalar" and vnode.value is None):
            if unit is None and vnode.kind == "scalar" and isinstance(vnode.value, str) \
                    and is_quantity(vnode.value) and _unit_part(vnode.value):
                unit = parse_unit(_unit_part(vnode.value)).si_text  # "8 mm" declares m
            value = self.value(vnode, unit, key, dict(self.system.parameter_symbols),
                               dict(self.param_dims))
            if _plain_number(vnode):
                value = value * factor
            if unit is None and isinstance(value, ca.SX):
                try:
                    got = infer_dimension(str(vnode.value), self.param_dims)
                except DimensionError:
                    got = None
                if got is not None:
                    unit = unit_text(got)  # "pi * radius**2" declares m^2
        return value, unit

    def parameter_bounds(self, spec: dict[str, Node], unit, factor: float, key: str,
                         bounds: dict):
        """Add the ``min``, ``max`` and ``typical`` entries of a parameter mapping to
        ``bounds``, in SI (a plain number is in the declared unit: times ``factor``); the
        parameter's unit, which a bound given with one declares where neither ``unit`` nor
        the value did (``{value: 3, min: 1 mm}``: m), as a value's unit does."""
        if unit is None:
            ends = [spec[b] for b in ("min", "max") if b in spec]
            if "typical" in spec and spec["typical"].kind == "seq":
                ends += spec["typical"].value
            units = [_unit_part(n.value) for n in ends if n.kind == "scalar" and isinstance(n.value, str)
                     and is_quantity(n.value) and _unit_part(n.value)]
            unit = parse_unit(units[0]).si_text if units else None
        for b in ("min", "max"):
            if b in spec:
                bnode = spec[b]
                bounds[b] = self.value(bnode, unit, f"{key}.{b}", {}, {})
                if _plain_number(bnode):
                    bounds[b] *= factor
        if "typical" in spec:
            bounds["typical"] = self.typical_range(spec["typical"], unit, factor, key)
        return unit

    def typical_range(self, node: Node, unit, factor: float, key: str) -> tuple[float, float]:
        """``typical: [1 mm, 50 mm]``: (low, high) in the parameter's unit."""
        if node.kind != "seq" or len(node.value) != 2:
            raise self.err(node.line, f"{key}.typical", "expected a list of two values, "
                           "e.g. typical: [1 mm, 50 mm]")
        lo, hi = (self.value(n, unit, f"{key}.typical", {}, {}) * (factor if _plain_number(n) else 1.0)
                  for n in node.value)
        if not lo <= hi:
            raise self.err(node.line, f"{key}.typical", f"the low end ({lo:g}) exceeds the high end ({hi:g})")
        return lo, hi

    def declared_value(self, node: Node, decl, key: str, name: str, note: str = ""):
        """The value of the declared parameter ``name`` (of a component or a subsystem):
        :meth:`value` in the declared unit (``note``: why it is that unit, for a message),
        a number also checked against the declaration. A quantity given to a parameter of
        any dimension (``threshold: 5 mm``) keeps its unit: a :class:`GivenQuantity`."""
        value = self.value(node, decl.unit, key, dict(self.system.parameter_symbols),
                           dict(self.param_dims), note)
        text = node.value
        if unit_dimension(decl.unit) is None and isinstance(text, str) and is_quantity(text) \
                and _unit_part(text):  # any dimension (a threshold): checked at flattening
            value = GivenQuantity(value, parse_unit(_unit_part(text)).si_text)
        if isinstance(value, float):
            try:
                decl.check(name, value)
            except ParameterError as err:
                raise self.err(node.line, key, str(err)) from None
        return value

    def option(self, node: Node, key: str):
        """An option's value: ``{expression: TEXT}`` is a function of ``time`` [s] and the
        file's top-level parameters; any other value is taken as it is."""
        if node.kind == "map" and set(node.value) == {"expression"}:
            text = node.value["expression"].value
            try:
                return time_function(text, "option", self.system.parameter_symbols)
            except ExpressionError as err:
                params = ", ".join(self.system.parameters) or "none"
                raise self.err(node.line, key, str(err) + " (an option expression may use "
                               f"'time', numbers and the top-level parameters: {params})") from None
        return self.plain(node, key)


def _plain_number(node: Node) -> bool:
    v = node.value
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return True
    return isinstance(v, str) and is_quantity(v) and not _unit_part(v)


def _unit_part(text: str) -> str:
    m = re.match(r"\s*[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?\s*(.*)$", text)
    return m.group(1) if m else ""


def _looks_like_bad_quantity(text: str) -> bool:
    return bool(re.match(r"\s*[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?\s*(?:[A-Za-zµμ]|,\d)", text))


def _unit_hint(unit):
    return f" (the declared unit is {unit})" if unit and unit not in ("1", "") else ""


def _find_parameter(system: System, dotted: str, given: dict | None = None):
    """The Parameter declaration behind a subsystem override key, with the unit of its
    component instance, and why it has that unit (:meth:`Component.unit_note`); (None, "")
    if there is none. ``given``: the values set beside it (dotted keys relative to
    ``system``): a component's unit may follow one of them (a contact's ``n``)."""
    given = given or {}
    head, _, rest = dotted.partition(".")
    if not rest:
        return system.parameters.get(head), ""
    comp = system.components.get(head)
    if comp is None:
        return None, ""
    inner = {k[len(head) + 1:]: v for k, v in given.items() if k.startswith(head + ".")}
    if isinstance(comp, System):  # the outer values win over those given at add()
        return _find_parameter(comp, rest, {**system.overrides.get(head, {}), **inner})
    cls = type(comp)
    if rest not in cls._parameters:
        return None, ""
    values = {**comp.values, **{k: v for k, v in inner.items() if "." not in k}}
    return cls.declaration(rest, values), cls.unit_note(rest, values)


def _sets_units(system: System, dotted: str) -> bool:
    """Whether the override key ``dotted`` names a parameter that sets other parameters'
    units (:attr:`Component.UNIT_SETTERS`): such values are read first."""
    head, _, rest = dotted.partition(".")
    comp = system.components.get(head)
    if comp is None or not rest:
        return False
    if isinstance(comp, System):
        return _sets_units(comp, rest)
    return rest in type(comp).UNIT_SETTERS


def moved_unit_error(sub: System, overrides: dict, shown: str) -> tuple[str, str] | None:
    """``(override key, message)`` where a subsystem's ``overrides`` set a unit setter
    (``c.n: 2``) that changes the unit of a value its file ``shown`` gives (``c.k: 1e5
    N/m``) without setting that value too: its number would be read in the other unit."""
    for key in (k for k in overrides if _sets_units(sub, k)):
        moved = _moved_unit(sub, key, overrides)
        if moved:
            name, old, new = moved
            return key, (f"{key} sets the unit of {name} to {new}, but {shown} gives {name} in "
                         f"{old}: set {name} here too (in {new}), so that its number is not taken "
                         "in the other unit")
    return None


def _moved_unit(system: System, dotted: str, given: dict, base: dict | None = None):
    """``(key, unit in the file, unit now)`` of a parameter, given in ``system``'s file
    (or by a file it includes), whose unit the override ``dotted`` of a unit setter (a
    contact's ``n``) changes, the other ``given`` overrides (relative keys) not setting it
    again; None if there is none. ``base``: the values the files below set (their
    subsystems' ``parameters``)."""
    base = base or {}
    head, _, rest = dotted.partition(".")
    comp = system.components.get(head)
    given_here, base_here = ({k[len(head) + 1:]: v for k, v in d.items() if k.startswith(head + ".")}
                             for d in (given, base))
    if isinstance(comp, System):
        found = _moved_unit(comp, rest, given_here, {**system.overrides.get(head, {}), **base_here})
        return found and (f"{head}.{found[0]}", *found[1:])
    cls = type(comp)
    before = {**comp.values, **base_here}
    after = {**before, **given_here}
    for name in cls._parameters:
        zero = isinstance(before.get(name), (int, float)) and before[name] == 0  # in any unit
        if name in before and not zero and name not in given_here and name not in cls.UNIT_SETTERS:
            old, new = cls.unit_of(name, before), cls.unit_of(name, after)
            if old != new:
                return f"{head}.{name}", old, new
    return None


def _parameter_paths(system: System, prefix: str = "") -> list[str]:
    out = [prefix + p for p in system.parameters]
    for cname, comp in system.components.items():
        if isinstance(comp, System):
            out += _parameter_paths(comp, f"{prefix}{cname}.")
        else:
            out += [f"{prefix}{cname}.{p}" for p in type(comp)._parameters]
    return out

