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
from ..core.expressions import ExpressionError, infer_dimension, parse_expression, time_function
from ..core.system import System
from ..core.units import (DimensionError, UnitError, describe_dimension, is_quantity, to_si,
                    unit_dimension, unit_text)
from .yamlnodes import Node, NodeReader

__all__ = ["ValueReader"]


class ValueReader(NodeReader):
    """Values and units of one file; tracks the dimensions of its top-level parameters."""

    def __init__(self, file: str, system: System):
        super().__init__(file)
        self.system = system
        self.param_dims: dict[str, Any] = {}  # top-level parameter -> dimension (None: unknown)
        self.unknown_unit: set[str] = set()  # top-level parameters without a unit so far

    def value(self, node: Node, unit: str | None, key: str, names: dict, dims: dict):
        """A parameter value: number, quantity text or an expression of ``names``.

        Returns a float (SI, in ``unit``) or an SX of the system parameter symbols."""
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
                hint = "" if isinstance(err, DimensionError) else _unit_hint(unit)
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
                               f"{describe_dimension(expected, unit)}")
        bare = text.strip()
        if bare in self.unknown_unit and unit is not None:
            self.system.parameters[bare].unit = unit  # adopts the unit of its first use
            self.param_dims[bare] = expected
            self.unknown_unit.discard(bare)
        if isinstance(expr, ca.SX) and expr.is_constant():
            return float(ca.DM(expr))
        return expr

    def declared_value(self, node: Node, decl, key: str, name: str):
        """The value of the declared parameter ``name`` (of a component or a subsystem):
        :meth:`value` in the declared unit, a number also checked against the declaration."""
        value = self.value(node, decl.unit, key, dict(self.system.parameter_symbols),
                           dict(self.param_dims))
        if isinstance(value, float):
            try:
                decl.check(name, value)
            except ParameterError as err:
                raise self.err(node.line, key, str(err)) from None
        return value

    def option(self, node: Node, key: str):
        if node.kind == "map" and set(node.value) == {"expression"}:
            text = node.value["expression"].value
            try:
                return time_function(text, what="option")
            except ExpressionError as err:
                raise self.err(node.line, key, str(err) + " (an option expression may use only "
                               "'time' and numbers)") from None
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
    return bool(re.match(r"\s*[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?\s*[A-Za-zµμ]", text))


def _unit_hint(unit):
    return f" (the declared unit is {unit})" if unit and unit not in ("1", "") else ""


def _find_parameter(system: System, dotted: str):
    """The Parameter declaration behind a subsystem override key, or None."""
    head, _, rest = dotted.partition(".")
    if not rest:
        return system.parameters.get(head)
    comp = system.components.get(head)
    if comp is None:
        return None
    if isinstance(comp, System):
        return _find_parameter(comp, rest)
    return type(comp)._parameters.get(rest)


def _parameter_paths(system: System, prefix: str = "") -> list[str]:
    out = [prefix + p for p in system.parameters]
    for cname, comp in system.components.items():
        if isinstance(comp, System):
            out += _parameter_paths(comp, f"{prefix}{cname}.")
        else:
            out += [f"{prefix}{cname}.{p}" for p in type(comp)._parameters]
    return out
