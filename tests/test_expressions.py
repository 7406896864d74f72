"""The restricted expression parser: what it builds, what it refuses, dimensions."""

import builtins
import math

import casadi as ca
import numpy as np
import pytest

from cedecouple.errors import ModelError
from cedecouple.core.expressions import (ExpressionError, expression_names, infer_dimension,
                                    parse_expression, rewrite_names, time_function)
from cedecouple.core.dimensions import DIMENSIONLESS
from cedecouple.core.units import DimensionError, parse_unit

X, Y = ca.SX.sym("x"), ca.SX.sym("y")
NAMES = {"a.x": X, "b.y": Y, "x": X, "time": ca.SX.sym("t")}


def value(text, x=0.7, y=-1.3):
    expr = parse_expression(text, NAMES)
    f = ca.Function("f", [X, Y], [expr], {"allow_free": True})
    return float(f(x, y))


@pytest.mark.parametrize("text, expected", [
    ("-a.x", -0.7),
    ("2 * a.x + b.y / 4", 2 * 0.7 - 1.3 / 4),
    ("a.x ** 2 - (b.y - 1) ** 3", 0.49 - (-2.3) ** 3),
    ("+a.x", 0.7),
    ("abs(b.y)", 1.3),
    ("sqrt(a.x)", math.sqrt(0.7)),
    ("exp(b.y) + log(a.x)", math.exp(-1.3) + math.log(0.7)),
    ("tanh(a.x / 1e-3)", math.tanh(700)),
    ("sin(a.x) * cos(b.y) + tan(0.1) + atan(b.y)", math.sin(.7) * math.cos(-1.3) + math.tan(.1) + math.atan(-1.3)),
    ("sign(b.y)", -1.0),
    ("min(a.x, b.y)", -1.3),
    ("max(a.x, b.y, 5)", 5.0),
    ("if_else(a.x > 0, 1, 2)", 1.0),
    ("1 if b.y >= 0 else 2", 2.0),
    ("(a.x < b.y) + (a.x <= 0.7)", 1.0),
    ("pi", math.pi),
    ("2.19e5", 2.19e5),
])
def test_expressions_evaluate_like_python(text, expected):
    assert value(text) == pytest.approx(expected, rel=1e-14)


def test_a_name_in_the_table_shadows_the_constant_pi():
    p = ca.SX.sym("p")
    assert ca.is_equal(parse_expression("pi", {"pi": p}), p)


def test_numbers_are_accepted_as_expressions():
    assert float(parse_expression(3, {})) == 3.0


@pytest.mark.parametrize("text, fragment", [
    ("__import__('os')", "function '__import__' is not allowed"),
    ("__import__('os').system('true')", "not allowed"),
    ("open('/etc/passwd')", "function 'open' is not allowed"),
    ("eval('1')", "function 'eval' is not allowed"),
    ("a.x.__class__", "the name 'a.x.__class__' is not allowed"),
    ("(a.x).__class__.__bases__", "not allowed"),
    ("().__class__", "allowed only on dotted names"),
    ("max(a.x, 1).real", "attribute access is allowed only on dotted names"),
    ("a.x[0]", "subscripts"),
    ("lambda: 1", "lambda"),
    ("'text'", "the constant 'text' is not allowed"),
    ("True", "the constant True is not allowed"),
    ("[a.x for a in b]", "comprehensions"),
    ("a.x % 2", "operator Mod is not allowed"),
    ("a.x // 2", "not allowed"),
    ("not a.x", "not allowed"),
    ("a.x and b.y", "'and'/'or'"),
    ("0 < a.x < 1", "single comparisons"),
    ("a.x == 1", "single comparisons"),
    ("max(a.x)", "'max' takes 2 or more argument(s), got 1"),
    ("sqrt(a.x, 2)", "'sqrt' takes 1 argument(s), got 2"),
    ("max(a.x, key=b.y)", "no keyword arguments"),
    ("math.sqrt(a.x)", "function 'math.sqrt' is not allowed"),
    ("a.x +", "invalid expression"),
    ("", "empty expression"),
    ("(" * 500 + "a.x" + ")" * 500, ""),
])
def test_anything_outside_the_whitelist_is_refused(text, fragment):
    with pytest.raises(ExpressionError) as err:
        parse_expression(text, NAMES, what="output 'y'")
    assert str(err.value).startswith("output 'y': ")
    assert fragment in str(err.value)


def test_the_parser_never_calls_eval_or_exec(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("eval/exec called")
    monkeypatch.setattr(builtins, "eval", forbidden)
    monkeypatch.setattr(builtins, "exec", forbidden)
    assert value("2 * a.x") == pytest.approx(1.4)
    with pytest.raises(ExpressionError):
        parse_expression("__import__('os').system('echo unsafe')", NAMES)


def test_unknown_name_names_the_expression_and_suggests():
    with pytest.raises(ExpressionError) as err:
        parse_expression("-robot.flang.f", {"robot.flange.f": X, "robot.flange.s": Y},
                         what="output 'push_force'")
    msg = str(err.value)
    assert msg.startswith("output 'push_force': in '-robot.flang.f': unknown name 'robot.flang.f'")
    assert "Did you mean" in msg and "'robot.flange.f'" in msg
    assert isinstance(err.value, ModelError) and isinstance(err.value, ValueError)


def test_names_rewrite_and_time_functions():
    assert expression_names("max(a.x, b.y) * a.x + time") == ["a.x", "b.y", "time"]
    assert rewrite_names("-robot.flange.f+robot.flange.f*2", {"robot.flange.f": "r.m.fb.f"}) \
        == "-r.m.fb.f+r.m.fb.f*2"
    assert rewrite_names("µ + a.x", {"a.x": "q"}) == "µ + q"   # non-ASCII offsets
    f = time_function("0.01 * sin(10 * time)")
    t = ca.SX.sym("t")
    g = ca.Function("g", [t], [f(t)])
    np.testing.assert_allclose(float(g(0.3)), 0.01 * math.sin(3.0), rtol=1e-15)
    with pytest.raises(ExpressionError, match="unknown name 'amplitude'"):
        time_function("amplitude * time")


def d(unit):
    return parse_unit(unit).dims


def test_dimension_inference():
    dims = {"f": d("N"), "m": d("kg"), "v": d("m/s"), "k": d("N/m"), "x": d("m"), "q": None}
    assert infer_dimension("-f * 2 + 3", dims) == d("N")
    assert infer_dimension("0.5 * m * v**2", dims) == d("J")
    assert infer_dimension("sqrt(k / m)", dims) == d("1/s")
    assert infer_dimension("max(f, k * x)", dims) == d("N")
    assert infer_dimension("tanh(v / v)", dims) == DIMENSIONLESS
    assert infer_dimension("x ** (1/2)", dims) == tuple(e / 2 for e in d("m"))
    assert infer_dimension("q * x", dims) is None           # unknown stays unknown
    assert infer_dimension("pi * x**2", dims) == d("m^2")
    assert infer_dimension("2", dims) == DIMENSIONLESS
    with pytest.raises(DimensionError, match=r"'\+' of m \(length\) and kg \(mass\)"):
        infer_dimension("x + m", dims)
    with pytest.raises(DimensionError, match="argument of 'exp' must be dimensionless"):
        infer_dimension("exp(x)", dims)


def test_free_numbers_may_carry_any_unit_in_products_only():
    """free_numbers (function options): a product with a number fits any dimension, a sum
    with one takes the other operand's; without it a number is dimensionless in products."""
    m, s = (0, 1, 0), (0, 0, 1)
    dims = {"A": m, "time": s}
    assert infer_dimension("2 * A", dims) == m
    assert infer_dimension("2 * A", dims, free_numbers=True) is None
    assert infer_dimension("A + 2 * time", dims, free_numbers=True) == m
    assert infer_dimension("A * sin(10 * time)", dims, free_numbers=True) == m
    with pytest.raises(DimensionError, match="argument of 'sin' must be dimensionless"):
        infer_dimension("A * sin(time)", dims, free_numbers=True)
    with pytest.raises(DimensionError, match="'\\+' of m"):
        infer_dimension("A + A * time", dims, free_numbers=True)
