"""The whitelisted syntax tree of an expression (parsed with :mod:`ast`, never eval'd).

:class:`ExpressionTree` parses a text, checks every node against the whitelist of
:mod:`cedecouple.core.expressions` and the size limits below, collects the dotted names,
and maps the tree with callbacks (``walk``): building CasADi symbols
(:func:`~cedecouple.core.expressions.parse_expression`) and inferring a dimension
(:func:`~cedecouple.core.expression_dimensions.infer_dimension`) are two such maps.
"""

from __future__ import annotations

import ast
import math
from typing import Callable

import casadi as ca

from ..errors import ModelError, suggest

#: longest expression text, in characters
MAX_LENGTH = 10000
#: most syntax-tree nodes in one expression
MAX_NODES = 5000
#: deepest nesting of operations in one expression (``-`` repeated, parentheses)
MAX_DEPTH = 200


class ExpressionError(ModelError):
    """An expression is malformed, uses something not allowed, or names an unknown name."""


def _fold(fn):
    def apply(*args):
        out = args[0]
        for a in args[1:]:
            out = fn(out, a)
        return out
    return apply


#: name -> (minimum arguments, maximum arguments or None, CasADi implementation)
FUNCTIONS: dict[str, tuple[int, int | None, Callable]] = {
    "abs": (1, 1, ca.fabs),
    "sqrt": (1, 1, ca.sqrt),
    "exp": (1, 1, ca.exp),
    "log": (1, 1, ca.log),
    "tanh": (1, 1, ca.tanh),
    "sin": (1, 1, ca.sin),
    "cos": (1, 1, ca.cos),
    "tan": (1, 1, ca.tan),
    "atan": (1, 1, ca.atan),
    "sign": (1, 1, ca.sign),
    "min": (2, None, _fold(ca.fmin)),
    "max": (2, None, _fold(ca.fmax)),
    "if_else": (3, 3, ca.if_else),
}
CONSTANTS = {"pi": math.pi}

BINARY_OPERATORS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
COMPARISONS = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}
_NODE_WORDS = {
    "Subscript": "subscripts ([...])", "Lambda": "lambda", "Str": "text", "JoinedStr": "f-strings",
    "List": "lists", "Tuple": "tuples", "Dict": "dicts", "Set": "sets", "BoolOp": "'and'/'or'",
    "NamedExpr": "':='", "Starred": "'*' arguments", "ListComp": "comprehensions",
    "GeneratorExp": "comprehensions", "Await": "await", "Yield": "yield",
}


def _dotted(node) -> str | None:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        parts.append(node.id)
        return ".".join(reversed(parts))
    return None


class ExpressionTree:
    """A parsed, whitelisted expression; ``walk`` maps it with callbacks."""

    def __init__(self, text, what: str):
        if isinstance(text, bool):
            raise ExpressionError(f"{what}: expected an expression, got the boolean {text}")
        if isinstance(text, (int, float)):
            try:
                text = repr(float(text))
            except OverflowError:
                raise ExpressionError(f"{what}: the number {excerpt(str(text), 30)} is not "
                                      "finite (the largest is about 1.8e308)") from None
        if not isinstance(text, str):
            raise ExpressionError(f"{what}: expected an expression (text), got "
                                  f"{excerpt(repr(text))}")
        self.text = text
        self.what = what
        if len(text) > MAX_LENGTH:
            raise ExpressionError(f"{what}: expression longer than {MAX_LENGTH} characters")
        if not text.strip():
            raise ExpressionError(f"{what}: empty expression")
        try:
            tree = ast.parse(text.strip(), mode="eval")
        except SyntaxError as err:
            col = f" at column {err.offset}" if err.offset else ""
            raise ExpressionError(f"{what}: invalid expression '{excerpt(text)}'{col}: "
                                  f"{err.msg}") from None
        except (RecursionError, MemoryError, ValueError):
            raise ExpressionError(f"{what}: expression '{text[:60]}...' is too deeply nested "
                                  "or not valid") from None
        self.root = tree.body
        self.names: list[tuple[str, ast.AST]] = []
        self._check_size(tree.body)
        self._check(self.root)

    def _check_size(self, root):
        """At most MAX_NODES nodes nested at most MAX_DEPTH deep (checked without recursion)."""
        stack, n = [(root, 1)], 0
        while stack:
            node, depth = stack.pop()
            n += 1
            if n > MAX_NODES:
                raise ExpressionError(f"{self.what}: expression too large (more than {MAX_NODES} "
                                      "terms, the limit MAX_NODES)")
            if depth > MAX_DEPTH:
                raise ExpressionError(f"{self.what}: expression nested more than {MAX_DEPTH} levels "
                                      "deep (the limit MAX_DEPTH)")
            stack.extend((child, depth + 1) for child in ast.iter_child_nodes(node))

    def error(self, msg):
        return ExpressionError(f"{self.what}: in '{excerpt(self.text)}': {msg}")

    def _check(self, node):
        """Raise unless ``node`` and everything under it is whitelisted; collect the names."""
        if isinstance(node, ast.Constant):
            self._check_number(node)
        elif isinstance(node, (ast.Name, ast.Attribute)):
            self._check_name(node)
        else:
            for operand in self._operands(node):
                self._check(operand)

    def _check_number(self, node: ast.Constant):
        """A constant must be a finite int or float (no text, booleans, None or inf)."""
        if isinstance(node.value, bool) or not isinstance(node.value, (int, float)):
            shown = repr(node.value)
            shown = shown if len(shown) <= 40 else shown[:37] + "..."
            raise self.error(f"the constant {shown} is not allowed (numbers only)")
        try:
            finite = math.isfinite(float(node.value))
        except OverflowError:
            finite = False
        if not finite:
            shown = ast.get_source_segment(self.text.strip(), node) or "given"
            raise self.error(f"the number {excerpt(shown, 30)} is not finite (the largest "
                             "is about 1.8e308)")

    def _check_name(self, node):
        """A name or dotted name without dunder parts, recorded in ``self.names``."""
        name = _dotted(node)
        if name is None:
            raise self.error("attribute access is allowed only on dotted names")
        if any(part.startswith("__") for part in name.split(".")):
            raise self.error(f"the name '{name}' is not allowed")
        self.names.append((name, node))

    def _operands(self, node):
        """The operands of an allowed operator, comparison, conditional or call, after
        checking the node itself; any other kind of node is an error."""
        if isinstance(node, ast.BinOp):
            if type(node.op) not in BINARY_OPERATORS:
                raise self.error(f"the operator {type(node.op).__name__} is not allowed "
                                 "(use + - * / **)")
            return node.left, node.right
        if isinstance(node, ast.UnaryOp):
            if not isinstance(node.op, (ast.USub, ast.UAdd)):
                raise self.error(f"the operator {type(node.op).__name__} is not allowed")
            return (node.operand,)
        if isinstance(node, ast.Compare):
            if len(node.ops) != 1 or type(node.ops[0]) not in COMPARISONS:
                raise self.error("only single comparisons < <= > >= are allowed")
            return node.left, node.comparators[0]
        if isinstance(node, ast.IfExp):
            return node.test, node.body, node.orelse
        if isinstance(node, ast.Call):
            return self._call_arguments(node)
        kind = type(node).__name__
        raise self.error(f"{_NODE_WORDS.get(kind, kind)} not allowed")

    def _call_arguments(self, node: ast.Call):
        """The arguments of a call of a function of FUNCTIONS with its number of arguments
        and no keywords, one by one (a generator: an argument is checked before the next
        one is refused for a ``*``)."""
        fname = node.func.id if isinstance(node.func, ast.Name) else _dotted(node.func)
        if fname is None or not isinstance(node.func, ast.Name) or fname not in FUNCTIONS:
            shown = fname or ast.unparse(node.func)
            raise self.error(f"the function '{shown}' is not allowed."
                             + suggest(shown, FUNCTIONS) + f" Functions: {', '.join(FUNCTIONS)}")
        if node.keywords:
            raise self.error(f"'{fname}' takes no keyword arguments")
        lo, hi, _ = FUNCTIONS[fname]
        n = len(node.args)
        if n < lo or (hi is not None and n > hi):
            want = str(lo) if lo == hi else (f"{lo} or more" if hi is None else f"{lo} to {hi}")
            raise self.error(f"'{fname}' takes {want} argument(s), got {n}")
        for a in node.args:
            if isinstance(a, ast.Starred):
                raise self.error("'*' arguments are not allowed")
            yield a

    def walk(self, node, leaf_name, leaf_const, binop, unary, call, compare, ifexp, made=None):
        """The callbacks' value of ``node``; ``made(value, n)``, if given, sees the value of
        every operation ``n`` (not of a number or a name) as it is made."""
        def go(n):
            if isinstance(n, ast.Constant):
                return leaf_const(float(n.value))
            if isinstance(n, (ast.Name, ast.Attribute)):
                return leaf_name(_dotted(n), n)
            out = operation(n)
            if made is not None:
                made(out, n)
            return out

        def operation(n):
            if isinstance(n, ast.BinOp):
                return binop(BINARY_OPERATORS[type(n.op)], go(n.left), go(n.right), n)
            if isinstance(n, ast.UnaryOp):
                return unary("-" if isinstance(n.op, ast.USub) else "+", go(n.operand))
            if isinstance(n, ast.Compare):
                return compare(COMPARISONS[type(n.ops[0])], go(n.left), go(n.comparators[0]))
            if isinstance(n, ast.IfExp):
                return ifexp(go(n.test), go(n.body), go(n.orelse))
            if isinstance(n, ast.Call):
                return call(n.func.id, [go(a) for a in n.args])
            raise AssertionError(type(n))  # excluded by _check
        return go(node)


def excerpt(text: str, limit: int = 80) -> str:
    """The text, cut to about ``limit`` characters for a message."""
    return text if len(text) <= limit else f"{text[:limit - 20]}...({len(text)} characters)"


def constant_value(node) -> float | None:
    """The value of a sub-expression made of numbers only (an exponent), else None."""
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.UnaryOp):
        v = constant_value(node.operand)
        return None if v is None else (-v if isinstance(node.op, ast.USub) else v)
    if isinstance(node, ast.BinOp):
        a, b = constant_value(node.left), constant_value(node.right)
        if a is None or b is None:
            return None
        op = BINARY_OPERATORS[type(node.op)]
        try:
            out = {"+": a + b, "-": a - b, "*": a * b, "/": a / b if b else None,
                   "**": a ** b}[op]
        except (OverflowError, ZeroDivisionError, TypeError):
            return None
        return out if isinstance(out, float) else None  # a complex power: unknown
    return None
