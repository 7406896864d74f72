"""The dimension of an expression, inferred from its names' dimensions.

The rules (numbers fit any dimension in a sum, exponents must be numbers, the arguments
of exp/log/trigonometric functions must be dimensionless) are those of
:func:`infer_dimension`; the expression language itself is in
:mod:`cedecouple.core.expressions`.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Mapping

from .expression_tree import CONSTANTS, ExpressionTree, constant_value, excerpt
from .dimensions import DIMENSIONLESS, describe_dimension
from .units import DimensionError

__all__ = ["infer_dimension"]

_ANY = "any"  # a plain number: fits any dimension in sums and comparisons
_FREE = "free"  # a product with a number that may carry any unit: fits any dimension


def infer_dimension(text, dims: Mapping[str, tuple | None], what: str = "expression", *,
                    free_numbers: bool = False):
    """The dimension of ``text`` (a tuple of (kg, m, s) exponents), or None if unknown.

    ``dims`` maps names to dimensions (None: unknown). Numbers are dimensionless in
    products and fit any dimension in sums (``x + 1``). Raises
    :class:`~cedecouple.core.units.DimensionError` on a sum of two different known dimensions
    or a dimensional argument of exp/log/sin/cos/tan/tanh/atan.

    ``free_numbers``: a number may carry any unit (the SI value of a quantity written
    without its unit, as a function option's ``0.01 * sin(10 * time)``: 10 in 1/s, 0.01
    in m), so a product or quotient with a number in it fits any dimension; None where
    the whole expression does (``0.1 * time``). ``sin(time)`` is still refused.

    >>> infer_dimension("0.5 * m * v**2", {"m": (1, 0, 0), "v": (0, 1, -1)}) == (1, 2, -2)
    True
    >>> infer_dimension("v * time + 0.01 * sin(10 * time)", {"v": (0, 1, -1), "time": (0, 0, 1)},
    ...                 free_numbers=True) == (0, 1, 0)
    True
    """
    rules = _DimensionRules(ExpressionTree(text, what), dims, what)
    tree = rules.tree
    number = _FREE if free_numbers else _ANY
    out = tree.walk(tree.root, rules.name, lambda v: number, rules.binop, lambda op, a: a, rules.call,
                    rules.compare, lambda c, a, b: rules.same(a, b, "if ... else"))
    if out is _FREE:
        return None
    return DIMENSIONLESS if out is _ANY else out


class _DimensionRules:
    """How each node of an expression combines dimensions (for :func:`infer_dimension`).

    A dimension is a tuple of exponents, None (unknown) or ``_ANY`` (a plain number)."""

    def __init__(self, tree: ExpressionTree, dims: Mapping[str, tuple | None], what: str):
        self.tree, self.dims, self.what = tree, dims, what

    def same(self, a, b, op):
        """Operands that must agree (a sum, a comparison, min/max): their dimension."""
        if _numeric(a):
            return b
        if _numeric(b):
            return a
        if a is None or b is None:
            return None
        if tuple(a) != tuple(b):
            raise DimensionError(f"{self.what}: '{op}' of {describe_dimension(a)} and "
                                 f"{describe_dimension(b)} in '{excerpt(self.tree.text)}'")
        return a

    def name(self, n, node):
        if n in self.dims:
            return self.dims[n]
        if n in CONSTANTS:
            return _ANY
        return None

    def binop(self, op, a, b, node):
        if op in "+-":
            return self.same(a, b, op)
        if op == "**":
            return self.power(a, node)
        if a is _FREE or b is _FREE:
            return _FREE
        if a is None or b is None:
            return None
        if a is _ANY and b is _ANY:
            return _ANY
        a, b = _as_dimension(a), _as_dimension(b)
        sign = 1 if op == "*" else -1
        return tuple(x + sign * y for x, y in zip(a, b))

    def power(self, a, node):
        """``a ** e``: exponents times a constant ``e``; unknown for a variable exponent of
        a dimensional base."""
        e = constant_value(node.right)
        if _numeric(a):
            return a
        if a is None:
            return None
        if e is None or not math.isfinite(e):
            return DIMENSIONLESS if tuple(a) == DIMENSIONLESS else None
        fe = Fraction(e).limit_denominator(1000)
        return tuple(x * fe for x in a)

    def call(self, f, args):
        if f in ("min", "max"):
            out = args[0]
            for a in args[1:]:
                out = self.same(out, a, f)
            return out
        if f == "if_else":
            return self.same(args[1], args[2], "if_else")
        a = args[0]
        if f == "abs":
            return a
        if f == "sqrt":
            if a is None or _numeric(a):
                return a
            return tuple(x / 2 for x in a)
        if f == "sign":
            return DIMENSIONLESS
        if a is not None and not _numeric(a) and tuple(a) != DIMENSIONLESS:
            raise DimensionError(f"{self.what}: the argument of '{f}' must be dimensionless, not "
                                 f"{describe_dimension(a)}, in '{excerpt(self.tree.text)}'")
        return DIMENSIONLESS

    def compare(self, op, a, b):
        self.same(a, b, op)
        return DIMENSIONLESS


def _numeric(d) -> bool:
    """A plain number (``_ANY``) or a product with a number of any unit (``_FREE``)."""
    return d is _ANY or d is _FREE


def _as_dimension(d):
    """A plain number's dimension in a product: dimensionless."""
    return DIMENSIONLESS if d is _ANY else d
