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

from ..errors import ModelError, suggest
from .units import DIMENSIONLESS, DimensionError, describe_dimension

__all__ = [
    "ExpressionError",
    "FUNCTIONS",
    "parse_expression",
    "expression_names",
    "rewrite_names",
    "infer_dimension",
    "time_function",
]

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

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}
_CMPOPS = {ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}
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


class _Tree:
    """A parsed, whitelisted expression; ``walk`` maps it with callbacks."""

    def __init__(self, text, what: str):
        if isinstance(text, bool):
            raise ExpressionError(f"{what}: expected an expression, got the boolean {text}")
        if isinstance(text, (int, float)):
            try:
                text = repr(float(text))
            except OverflowError:
                raise ExpressionError(f"{what}: the number {_excerpt(str(text), 30)} is not "
                                      "finite (the largest is about 1.8e308)") from None
        if not isinstance(text, str):
            raise ExpressionError(f"{what}: expected an expression (text), got "
                                  f"{_excerpt(repr(text))}")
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
            raise ExpressionError(f"{what}: invalid expression '{_excerpt(text)}'{col}: "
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
        return ExpressionError(f"{self.what}: in '{_excerpt(self.text)}': {msg}")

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
            raise self.error(f"the number {_excerpt(shown, 30)} is not finite (the largest "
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
            if type(node.op) not in _BINOPS:
                raise self.error(f"the operator {type(node.op).__name__} is not allowed "
                                 "(use + - * / **)")
            return node.left, node.right
        if isinstance(node, ast.UnaryOp):
            if not isinstance(node.op, (ast.USub, ast.UAdd)):
                raise self.error(f"the operator {type(node.op).__name__} is not allowed")
            return (node.operand,)
        if isinstance(node, ast.Compare):
            if len(node.ops) != 1 or type(node.ops[0]) not in _CMPOPS:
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

    def walk(self, node, leaf_name, leaf_const, binop, unary, call, compare, ifexp):
        def go(n):
            if isinstance(n, ast.Constant):
                return leaf_const(float(n.value))
            if isinstance(n, (ast.Name, ast.Attribute)):
                return leaf_name(_dotted(n), n)
            if isinstance(n, ast.BinOp):
                return binop(_BINOPS[type(n.op)], go(n.left), go(n.right), n)
            if isinstance(n, ast.UnaryOp):
                return unary("-" if isinstance(n.op, ast.USub) else "+", go(n.operand))
            if isinstance(n, ast.Compare):
                return compare(_CMPOPS[type(n.ops[0])], go(n.left), go(n.comparators[0]))
            if isinstance(n, ast.IfExp):
                return ifexp(go(n.test), go(n.body), go(n.orelse))
            if isinstance(n, ast.Call):
                return call(n.func.id, [go(a) for a in n.args])
            raise AssertionError(type(n))  # excluded by _check
        return go(node)


def _excerpt(text: str, limit: int = 80) -> str:
    """The text, cut to about ``limit`` characters for a message."""
    return text if len(text) <= limit else f"{text[:limit - 20]}...({len(text)} characters)"


def _const_value(node) -> float | None:
    """The value of a sub-expression made of numbers only (an exponent), else None."""
    if isinstance(node, ast.Constant):
        return float(node.value)
    if isinstance(node, ast.UnaryOp):
        v = _const_value(node.operand)
        return None if v is None else (-v if isinstance(node.op, ast.USub) else v)
    if isinstance(node, ast.BinOp):
        a, b = _const_value(node.left), _const_value(node.right)
        if a is None or b is None:
            return None
        op = _BINOPS[type(node.op)]
        try:
            out = {"+": a + b, "-": a - b, "*": a * b, "/": a / b if b else None,
                   "**": a ** b}[op]
        except (OverflowError, ZeroDivisionError, TypeError):
            return None
        return out if isinstance(out, float) else None  # a complex power: unknown
    return None


def parse_expression(text, names: Mapping[str, ca.SX], what: str = "expression") -> ca.SX:
    """Build the CasADi SX of ``text`` from the name table ``names`` (dotted name -> SX).

    ``what`` names the expression in errors (``"output 'push_force'"``). The constant
    ``pi`` is available unless the table defines it.
    """
    tree = _Tree(text, what)

    def name(n, node):
        if n in names:
            return ca.SX(names[n])
        if n in CONSTANTS:
            return ca.SX(CONSTANTS[n])
        unknown = ("'time' cannot be used here, the value is constant (an output may use it)"
                   if n == "time" else f"unknown name '{n}'." + _suggest_name(n, names))
        raise ExpressionError(f"{what}: in '{_excerpt(tree.text)}': {unknown}")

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

    out = tree.walk(tree.root, name, lambda v: ca.SX(v), binop,
                    lambda op, a: -a if op == "-" else a, call, compare,
                    lambda c, a, b: ca.if_else(c, a, b))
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
    tree = _Tree(text, what)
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
    tree = _Tree(text, what)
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


_ANY = "any"  # a plain number: fits any dimension in sums and comparisons


def infer_dimension(text, dims: Mapping[str, tuple | None], what: str = "expression"):
    """The dimension of ``text`` (a tuple of (kg, m, s) exponents), or None if unknown.

    ``dims`` maps names to dimensions (None: unknown). Numbers are dimensionless in
    products and fit any dimension in sums (``x + 1``). Raises
    :class:`~cedecouple.core.units.DimensionError` on a sum of two different known dimensions
    or a dimensional argument of exp/log/sin/cos/tan/tanh/atan.

    >>> infer_dimension("0.5 * m * v**2", {"m": (1, 0, 0), "v": (0, 1, -1)}) == (1, 2, -2)
    True
    """
    rules = _DimensionRules(_Tree(text, what), dims, what)
    tree = rules.tree
    out = tree.walk(tree.root, rules.name, lambda v: _ANY, rules.binop, lambda op, a: a, rules.call,
                    rules.compare, lambda c, a, b: rules.same(a, b, "if ... else"))
    return DIMENSIONLESS if out is _ANY else out


class _DimensionRules:
    """How each node of an expression combines dimensions (for :func:`infer_dimension`).

    A dimension is a tuple of exponents, None (unknown) or ``_ANY`` (a plain number)."""

    def __init__(self, tree: _Tree, dims: Mapping[str, tuple | None], what: str):
        self.tree, self.dims, self.what = tree, dims, what

    def same(self, a, b, op):
        """Operands that must agree (a sum, a comparison, min/max): their dimension."""
        if a is _ANY:
            return b
        if b is _ANY:
            return a
        if a is None or b is None:
            return None
        if tuple(a) != tuple(b):
            raise DimensionError(f"{self.what}: '{op}' of {describe_dimension(a)} and "
                                 f"{describe_dimension(b)} in '{_excerpt(self.tree.text)}'")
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
        e = _const_value(node.right)
        if a is _ANY:
            return _ANY
        if a is None:
            return None
        if e is None or not math.isfinite(e):
            return DIMENSIONLESS if tuple(a) == DIMENSIONLESS else None
        from fractions import Fraction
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
            if a is None or a is _ANY:
                return a
            return tuple(x / 2 for x in a)
        if f == "sign":
            return DIMENSIONLESS
        if a is not None and a is not _ANY and tuple(a) != DIMENSIONLESS:
            raise DimensionError(f"{self.what}: the argument of '{f}' must be dimensionless, not "
                                 f"{describe_dimension(a)}, in '{_excerpt(self.tree.text)}'")
        return DIMENSIONLESS

    def compare(self, op, a, b):
        self.same(a, b, op)
        return DIMENSIONLESS


def _as_dimension(d):
    """A plain number's dimension in a product: dimensionless."""
    return DIMENSIONLESS if d is _ANY else d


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
