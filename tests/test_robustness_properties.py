"""Property-based checks (Hypothesis) of everything a user types: YAML files (generated,
and the paper models mutated), ``--set`` values, units, expressions and simulation
settings. Whatever the input, the only exceptions are cedecouple's own (each a
subclass of a built-in), a YAML error names file, line and key, and what is accepted is
right (unit round trips, expressions against Python's arithmetic).

The default run is seeded and derandomised (the same cases on every machine, about
2,000 in all, under a minute); ``-m slow`` runs the same properties on twenty times as
many cases (see ``sizes``).
"""

from __future__ import annotations

import math
import warnings
import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cedecouple.cli.common import parse_sets
from cedecouple.core.expressions import expression_names, infer_dimension, parse_expression
from cedecouple.core.quantities import to_si
from cedecouple.core.units import parse_unit
from cedecouple.errors import CedecoupleError, MetricWarning, ParameterError, SimulationError
from cedecouple.io.yamlio import YamlError, loads
from cedecouple.simulate.settings import check_settings

ROOT = Path(__file__).resolve().parents[1]
PAPER = sorted((ROOT / "models" / "paper").glob("*.yaml"))
PARTS = sorted((ROOT / "models" / "effectors").glob("*.yaml")) + sorted(
    (ROOT / "models" / "robots").glob("*.yaml"))
EXAMPLES = sorted((ROOT / "models" / "examples").glob("*.yaml"))


def sizes(n: int):
    """Run a property test twice, with its Hypothesis ``settings`` as the argument
    ``size``: on n / 2 cases in the default suite (``[default]``: its time budget) and on
    10 n under ``-m slow`` (``[large]``). The test applies ``size`` to its property."""
    common = dict(derandomize=True, deadline=None, database=None, print_blob=True,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                         HealthCheck.filter_too_much])
    return pytest.mark.parametrize("size", [
        pytest.param(settings(max_examples=max(n // 2, 10), **common), id="default"),
        pytest.param(settings(max_examples=10 * n, **common), id="large", marks=pytest.mark.slow)])


# ----------------------------------------------------------------------- YAML documents

NASTY = ["1e999", ".inf", "-.inf", ".nan", "!!float 5 kg", "!!int 1.5", "9" * 400, "1 kN^200",
         "'k ** 1e309'", "'" + "-" * 300 + "x'", "[", "{", "}", ":", "&a x", "*a", "*nosuch",
         "!!python/object/apply:os.system ['true']", "~", "true", "1e-400", "0", "-1", "''",
         "{a: 1}", "[1, 2]", "<<: {a: 1}", "'\\xff'", "'" + "(" * 200 + "'", "1 mm", "2 s",
         "-5 kg", "1e308 GPa", "'sin(body.s)'", "'a.b + c.d'", "nosuch", "'time'", "|\n  text"]


@st.composite
def mutated(draw, sources):
    """A model file with a few random edits: a value replaced by a nasty one, a line
    deleted, duplicated or cut, characters inserted."""
    path = draw(st.sampled_from(sources))
    lines = path.read_text(encoding="utf-8").splitlines()
    for _ in range(draw(st.integers(1, 3))):
        k = draw(st.integers(0, len(lines) - 1))
        action = draw(st.sampled_from(["value", "delete", "duplicate", "cut", "insert"]))
        line = lines[k]
        if action == "value" and ":" in line:
            head = line[:line.index(":") + 1]
            lines[k] = head + " " + draw(st.sampled_from(NASTY))
        elif action == "delete":
            del lines[k]
        elif action == "duplicate":
            lines.insert(k, line)
        elif action == "cut":
            lines[k] = line[:draw(st.integers(0, len(line)))]
        else:
            at = draw(st.integers(0, len(line)))
            lines[k] = line[:at] + draw(st.text(max_size=4)) + line[at:]
        if not lines:
            lines = [""]
    return path, "\n".join(lines) + "\n"


scalars = st.one_of(st.none(), st.booleans(), st.integers(-10 ** 400, 10 ** 400),
                    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
                    st.sampled_from(NASTY))
KEYS = st.sampled_from(["name", "doc", "parameters", "components", "subsystems", "connections",
                        "outputs", "metrics", "simulation", "type", "file", "value", "unit",
                        "k", "m", "wall", "body", "t_end", "dt", "n_out", "rtol", "expr", "max",
                        "window", "Mass", "Fixed", "Spring", "x"])
documents = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(KEYS, inner, max_size=5)), max_leaves=25)


def check_yaml_error(err: Exception, file: str) -> None:
    """Only cedecouple's own errors; a YAML one as ``file:line: key: message``."""
    assert isinstance(err, CedecoupleError), f"{type(err).__name__}: {err}"
    assert isinstance(err, YamlError), f"not located in the file: {type(err).__name__}: {err}"
    assert re.match(r"^[^\n]+:\d+: ", str(err)), str(err)
    assert err.line >= 0 and err.file
    assert "object at 0x" not in str(err), str(err)
    assert len(str(err)) < 2000, f"the message quotes too much: {len(str(err))} characters"


def load_text(text: str, base: Path, check: bool) -> None:
    try:
        loads(text, "m.yaml", base_dir=base, check=check)
    except Exception as err:  # noqa: BLE001 - the property is about which ones
        check_yaml_error(err, "m.yaml")


@sizes(120)
def test_mutated_paper_models_load_or_fail_at_a_line(size):
    @size
    @given(mutated(PAPER + EXAMPLES))
    def holds(case):
        path, text = case
        load_text(text, path.parent, check=True)
    holds()


@sizes(400)
def test_mutated_subsystem_files_load_or_fail_at_a_line(size):
    @size
    @given(mutated(PARTS + EXAMPLES))
    def holds(case):
        path, text = case
        load_text(text, path.parent, check=False)
    holds()


def dump(doc) -> str:
    import yaml
    return yaml.safe_dump(doc, allow_unicode=True) if not isinstance(doc, str) else doc


@sizes(500)
def test_generated_documents_load_or_fail_at_a_line(size):
    @size
    @given(documents)
    def holds(doc):
        load_text(dump(doc), ROOT / "models" / "paper", check=True)
    holds()


# ----------------------------------------------------------------------- units

SYMBOLS = ["kg", "g", "m", "s", "N", "Pa", "J", "W", "Hz", "L", "bar", "rad", "deg", "mm", "ms",
           "kPa", "MPa", "um", "1", "km", "Gm", "ns", "xx", "Ns"]
unit_texts = st.one_of(
    st.builds(lambda parts: "".join(parts), st.lists(st.one_of(
        st.sampled_from(SYMBOLS), st.sampled_from([".", "*", "/", " ", "^", "(", ")", "**"]),
        st.builds(str, st.integers(-400, 400)), st.builds(str, st.floats(-30, 30))), max_size=7)),
    st.text(max_size=10))


def check_unit(text: str, value: float) -> None:
    """A unit either reads (finite factor, then ``value unit`` converts back exactly) or
    is a UnitError."""
    try:
        unit = parse_unit(text)
    except CedecoupleError:
        return
    assert math.isfinite(unit.factor) and unit.factor > 0
    try:
        si = to_si(f"{value!r} {text}", None)
    except CedecoupleError:
        return  # out of the float range once converted, or not a quantity
    assert si == pytest.approx(value * unit.factor, rel=1e-12)
    assert to_si(f"{value!r} {text}", text) == pytest.approx(value, rel=1e-12, abs=1e-300)


@sizes(800)
def test_units_read_or_fail_cleanly_and_convert_back(size):
    size(given(unit_texts, st.floats(-1e6, 1e6, allow_nan=False))(check_unit))()


# ----------------------------------------------------------------------- expressions

numbers = st.one_of(st.integers(0, 9), st.sampled_from(["0.5", "2.5e3", "1e309", "9" * 400]))


def expressions(names):
    leaves = st.one_of(numbers.map(str), st.sampled_from(names))
    return st.recursive(leaves, lambda e: st.one_of(
        st.tuples(e, st.sampled_from(["+", "-", "*", "/", "**", "<", ">="]), e).map(
            lambda t: f"({t[0]} {t[1]} {t[2]})"),
        e.map(lambda x: f"-{x}"),
        st.tuples(st.sampled_from(["abs", "sqrt", "exp", "log", "sin", "max", "min", "if_else",
                                   "nosuch", "__import__"]), st.lists(e, min_size=0, max_size=3))
        .map(lambda t: f"{t[0]}({', '.join(t[1])})")), max_leaves=30)


SYMS = {"a.x": ca.SX.sym("a_x"), "k": ca.SX.sym("k")}
DIMS = {"a.x": parse_unit("m").dims, "k": parse_unit("N/m").dims}


def check_expression(text: str) -> None:
    for f in (lambda: parse_expression(text, SYMS), lambda: infer_dimension(text, DIMS),
              lambda: expression_names(text)):
        try:
            f()
        except CedecoupleError:
            pass


@sizes(700)
def test_expressions_parse_or_fail_cleanly(size):
    texts = st.one_of(expressions(["a.x", "k", "nosuch", "time"]), st.text(max_size=30))
    size(given(texts)(check_expression))()


arithmetic = st.recursive(st.integers(1, 9).map(str), lambda e: st.tuples(
    e, st.sampled_from(["+", "-", "*", "/"]), e).map(lambda t: f"({t[0]} {t[1]} {t[2]})"),
    max_leaves=12)


def check_arithmetic(text: str) -> None:
    """An accepted expression of numbers has Python's value (the text is generated here)."""
    try:
        expected = eval(text, {"__builtins__": {}})  # noqa: S307 - generated arithmetic only
    except ZeroDivisionError:
        return
    got = float(ca.DM(parse_expression(text, {})))
    assert got == pytest.approx(expected, rel=1e-12, abs=1e-12)


@sizes(300)
def test_accepted_arithmetic_has_pythons_value(size):
    size(given(arithmetic)(check_arithmetic))()


# ----------------------------------------------------------------------- --set values

@pytest.fixture(scope="module")
def oscillator():
    return loads((ROOT / "models" / "examples" / "oscillator.yaml").read_text(encoding="utf-8"),
                 "oscillator.yaml").compile()


set_values = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr),
                       st.integers(-10 ** 400, 10 ** 400).map(str),
                       st.tuples(st.floats(-1e3, 1e3), st.sampled_from(SYMBOLS)).map(
                           lambda t: f"{t[0]!r} {t[1]}"),
                       st.sampled_from(NASTY), st.text(max_size=12))
set_names = st.sampled_from(["stiffness", "mass", "release", "body.m", "spring.c", "nosuch",
                             "", "=", "stiffness=1"])


def check_set(model, name: str, value: str) -> None:
    try:
        got = parse_sets(model, [f"{name}={value}"])
    except CedecoupleError:
        return
    assert set(got) == {name} and math.isfinite(got[name])
    try:
        model.parameter_vector(got)  # bounds of the accepted value: a ParameterError at most
    except ParameterError:
        pass


@sizes(500)
def test_set_values_parse_or_fail_cleanly(size, oscillator):
    @size
    @given(set_names, set_values)
    def holds(name, value):
        check_set(oscillator, name, value)
    holds()


# ----------------------------------------------------------------------- simulation settings

anything = st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True),
                     st.integers(-10 ** 30, 10 ** 30), st.text(max_size=5), st.booleans())
setting_dicts = st.fixed_dictionaries({}, optional={
    k: anything for k in ("t_end", "dt", "n_out", "rtol", "atol", "event_dt", "max_step",
                          "max_num_steps")} | {"t_eval": st.lists(anything, max_size=5)})


def check_setting_dict(options: dict) -> None:
    try:
        check_settings(**options)
    except ParameterError:
        pass


@sizes(800)
def test_simulation_settings_are_accepted_or_named(size):
    size(given(setting_dicts)(check_setting_dict))()


small_runs = st.fixed_dictionaries({"t_end": st.floats(1e-3, 0.5)}, optional={
    "n_out": st.integers(-3, 400), "rtol": st.sampled_from([1e-2, 1e-3, 1e-6, 0.0, -1.0, math.nan]),
    "atol": st.sampled_from([1e-10, 1e-6, 0.0, math.inf]),
    "max_step": st.sampled_from([1e-4, 1e-2, 0.0, -1.0, math.nan]),
    "max_num_steps": st.sampled_from([1, 10, 1000, 0, 1.5, math.nan]),
    "event_dt": st.sampled_from([1e-4, 1e-3, 0.0, math.inf])})


def check_run(model, options: dict) -> None:
    """A run with any small settings either succeeds on its grid or ends in a named error."""
    try:
        with warnings.catch_warnings():  # t_end < 0.3 s clips early_peak_speed's window: warned
            warnings.simplefilter("ignore", MetricWarning)
            r = model.simulate(**options)
    except (ParameterError, SimulationError):
        return
    assert r.t[0] == 0.0 and r.t[-1] == pytest.approx(options["t_end"], rel=1e-12)
    assert np.all(np.isfinite(r["body.s"]))


@sizes(40)
def test_runs_with_random_small_settings(size, oscillator):
    @size
    @given(small_runs)
    def holds(options):
        check_run(oscillator, options)
    holds()
