"""A restricted expression language for outputs and parameter values, parsed, never eval'd.

The text is parsed with Python's :mod:`ast` and every node is checked against a
whitelist before anything is built:

- numbers (``2``, ``0.5``, ``2.19e5``) and the constant ``pi``;
- dotted names (``robot.flange.f``, ``dead_time``, ``time``), looked up in a name table;
- ``+ - * / **``, unary ``-`` and ``+``, parentheses;
- comparisons ``< <= > >=`` (value 1 or 0) and ``a if cond else b``;
- the functions ``abs sqrt exp log tanh sin cos tan atan sign`` (one argument),
  ``min max`` (two or more arguments, CasADi ``fmin``/``fmax``) and
  ``if_else(cond, a, b)``.

Anything else (attribute access on a call, subscripts, lambdas, keywords, strings,
``__import__``...) is refused with an :class:`ExpressionError` naming the expression.
An unknown name is reported with the closest known names.

>>> import casadi as ca
>>> x = ca.SX.sym("x")
>>> parse_expression("-2 * mass.v + max(x, 0)", {"mass.v": x, "x": x})
SX(((-2*x)+fmax(x,0)))
"""

from __future__ import annotations

import ast
import math
from typing import Callable, Mapping

import casadi as ca

from ..errors import suggest
from .expression_dimensions import infer_dimension
# the syntax tree, its whitelist and size limits (MAX_*: importable from here too)
from .expression_tree import (CONSTANTS, FUNCTIONS, MAX_DEPTH, MAX_LENGTH, MAX_NODES,  # noqa: F401
                              ExpressionError, ExpressionTree, excerpt)

__all__ = [
    "ExpressionError",
    "FUNCTIONS",
    "parse_expression",
    "expression_names",
    "rewrite_names",
    "infer_dimension",
    "time_function",
]


def parse_expression(text, names: Mapping[str, ca.SX], what: str = "expression") -> ca.SX:
    """Build the CasADi SX of ``text`` from the name table ``names`` (dotted name -> SX).

    ``what`` names the expression in errors (``"output 'push_force'"``). The constant
    ``pi`` is available unless the table defines it.
    """
    tree = ExpressionTree(text, what)

    def name(n, node):
        if n in names:
            return ca.SX(names[n])
        if n in CONSTANTS:
            return ca.SX(CONSTANTS[n])
        unknown = ("'time' cannot be used here, the value is constant (an output may use it)"
                   if n == "time" else f"unknown name '{n}'." + _suggest_name(n, names))
        raise ExpressionError(f"{what}: in '{excerpt(tree.text)}': {unknown}")

    def binop(op, a, b, node):
        if op == "+":
            return a + b
        if op == "-":
            return a - b
        if op == "*":
            return a * b
        if op == "/":
            return a / b
        return a ** b

    def call(f, args):
        return ca.SX(FUNCTIONS[f][2](*args))

    def compare(op, a, b):
        return {"<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[op]

    def made(value, node):  # '1e308 * 10', '1/0', 'log(0)': a constant that is no number,
        folded = [value] if value.is_constant() else [  # or one CasADi folded into a product
            value.dep(i) for i in range(value.n_dep()) if value.dep(i).is_constant()]
        bad = next((float(c) for c in folded if not math.isfinite(float(c))), None)
        if bad is not None:
            verb = "is" if folded[0] is value else "holds the constant"
            raise tree.error(f"'{excerpt(ast.unparse(node), 40)}' {verb} {bad}, not a finite number "
                             "(the largest is about 1.8e308; no division by zero, root or "
                             "logarithm of a negative number)")

    out = tree.walk(tree.root, name, lambda v: ca.SX(v), binop,
                    lambda op, a: -a if op == "-" else a, call, compare,
                    lambda c, a, b: ca.if_else(c, a, b), made)
    return ca.SX(out)


def _suggest_name(n: str, names) -> str:
    keys = list(names) + list(CONSTANTS) + (["time"] if "time" not in names else [])
    hint = suggest(n, keys)
    if hint:
        return hint
    # same last part under another prefix (a moved component)
    last = n.rsplit(".", 1)[-1]
    head = n.rsplit(".", 1)[0] if "." in n else ""
    same = [k for k in keys if k.rsplit(".", 1)[-1] == last and k.startswith(head)]
    if same and len(same) <= 5:
        return " Did you mean one of " + ", ".join(f"'{s}'" for s in same) + "?"
    if head:
        under = [k for k in keys if k.startswith(head + ".")]
        if under:
            return (f" Names under '{head}': " + ", ".join(under[:12])
                    + (", ..." if len(under) > 12 else ""))
    return ""


def expression_names(text, what: str = "expression") -> list[str]:
    """The dotted names an expression uses, in order of appearance (functions excluded).

    >>> expression_names("max(a.b, c) * 2")
    ['a.b', 'c']
    """
    tree = ExpressionTree(text, what)
    seen: list[str] = []
    for n, _ in sorted(tree.names, key=lambda item: (item[1].lineno, item[1].col_offset)):
        if n not in seen:
            seen.append(n)
    return seen


def rewrite_names(text: str, mapping: Mapping[str, str], what: str = "expression") -> str:
    """Replace the dotted names of ``mapping`` in ``text``, keeping the rest as written.

    >>> rewrite_names("-robot.flange.f + 2", {"robot.flange.f": "robot.mass.flange_b.f"})
    '-robot.mass.flange_b.f + 2'
    """
    tree = ExpressionTree(text, what)
    src = text.strip()
    data = src.encode("utf-8")
    starts = [0]
    for line in src.split("\n")[:-1]:
        starts.append(starts[-1] + len(line.encode("utf-8")) + 1)
    spans = []
    for n, node in tree.names:
        if n in mapping and mapping[n] != n:
            a = starts[node.lineno - 1] + node.col_offset
            b = starts[node.end_lineno - 1] + node.end_col_offset
            spans.append((a, b, mapping[n]))
    for a, b, new in sorted(spans, reverse=True):
        data = data[:a] + new.encode("utf-8") + data[b:]
    return data.decode("utf-8")


def time_function(text, what: str = "expression", names: Mapping | None = None) -> Callable:
    """A function ``t -> SX`` of an expression of ``time`` [s] and ``names`` (a system's
    parameter symbols), for component options such as a position source's reference;
    checked now so errors come early.

    >>> float(time_function("0.01 * sin(10 * time)")(ca.SX(0.0)))
    0.0
    """
    names = dict(names or {})
    parse_expression(text, {**names, "time": ca.SX.sym("time")}, what)

    def fn(t):
        return parse_expression(text, {**names, "time": t}, what)
    fn.expression = text
    return fn
