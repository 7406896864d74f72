"""More inputs found by fuzzing that reached the user as something else than a project
error naming the offender, or were accepted with a wrong number (the first rounds:
tests/test_robustness_fuzzed.py and tests/test_robustness_fuzzed_units.py); each with its
closed form, a round trip or its message, file, line and key."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from cedecouple.core.units import DimensionError
from cedecouple.io.yamlio import YamlError, load, loads

ROOT = Path(__file__).resolve().parents[1]

PUSHED_SENSOR = """\
name: inner
parameters:
  thr: 0.5
components:
  body: {type: Mass, m: 1 kg}
  push: {type: ConstantForce, F: 1 N}
  pos: {type: PositionSensor}
  sensor: {type: ThresholdSensor, threshold: THRESHOLD, direction: rising}
connections:
  - [push.flange, body.flange_a]
  - [body.flange_b, pos.flange]
  - [pos.s, sensor.u]
"""


def _outer(tmp_path, inner: str, parameters: str) -> Path:
    (tmp_path / "inner.yaml").write_text(inner)
    outer = tmp_path / "outer.yaml"
    outer.write_text(f"name: outer\nsubsystems:\n  sub: {{file: inner.yaml, parameters: {{{parameters}}}}}\n")
    return outer


@pytest.mark.parametrize("threshold", ["thr", "2 * thr"])
def test_a_dimensionless_quantity_through_a_subsystems_parameter_is_refused_as_given_directly(
        tmp_path, threshold):
    """'threshold: 3.0 1' on a position is refused (a quantity of another unit than its
    signal's); the same '3.0 1' given to the subsystem's parameter of no unit that the
    threshold is bound to was taken for a bare number, 3 m (the sensor fired at sqrt(6) s).
    Now both are refused, the subsystem's at the outer file's line that gave it; a bare
    3.0 is 3 m either way: the mass pushed from rest by 1 N passes it at sqrt(2 * 3) s."""
    with pytest.raises(YamlError) as direct:
        loads(PUSHED_SENSOR.replace("THRESHOLD", "3.0 1"), "inner.yaml")
    assert (direct.value.line, direct.value.key) == (8, "components.sensor.threshold")
    assert "is given in 1 (dimensionless), but it is in the unit of its signal u, which carries m" \
        in str(direct.value)
    inner = PUSHED_SENSOR.replace("THRESHOLD", threshold)
    with pytest.raises(YamlError) as through:
        load(_outer(tmp_path, inner, "thr: 3.0 1"))
    assert (through.value.line, through.value.key) == (3, "subsystems.sub.parameters.thr")
    assert through.value.file.endswith("outer.yaml")
    assert "parameter 'sub.thr' is given in 1 (dimensionless), but parameter 'sub.sensor.threshold'" \
        in str(through.value)
    assert "give 'sub.thr' in" in str(through.value)
    factor = 2.0 if threshold != "thr" else 1.0
    for given in ("3.0", "3.0 m", "3000 mm"):
        run = load(_outer(tmp_path, inner, f"thr: {given}")).compile().simulate(t_end=5, rtol=1e-10, atol=1e-12)
        assert run.events["sub.sensor.fired"] == pytest.approx(math.sqrt(2 * 3.0 * factor), abs=1e-8)


def test_a_dimensionless_quantity_through_a_subsystems_parameter_fits_a_dimensionless_signal(tmp_path):
    """On a signal of no unit (a Constant's level compared with a threshold) '3.0 1' is in
    the signal's unit both ways: the Constant 5 is above 3.0 from the start."""
    inner = """\
name: inner
parameters:
  thr: 0.5
components:
  level: {type: Constant, k: 5}
  sensor: {type: ThresholdSensor, threshold: thr, direction: rising}
  body: {type: Mass, m: 1 kg}
connections:
  - [level.y, sensor.u]
"""
    model = load(_outer(tmp_path, inner, "thr: 3.0 1")).compile()
    assert model.units["sub.sensor.threshold"] == "1"
    assert model.parameter_value("sub.thr", "4 1") == 4.0


OSCILLATOR_OF_K = """\
name: osc
parameters:
  k: 100 N/m
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: k}
  body: {type: Mass, m: 1 kg, s0: 0.1 m}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, body.flange_a]
metrics:
  end: {final: body.s}
"""


def _nested(tmp_path, parameters: dict[str, str]) -> Path:
    (tmp_path / "osc.yaml").write_text(OSCILLATOR_OF_K)
    (tmp_path / "mid.yaml").write_text("name: mid\nparameters:\n  kk: 100 N/m\nsubsystems:\n"
                                       "  x: {file: osc.yaml, parameters: {k: 2 * kk}}\n")
    top = tmp_path / "top.yaml"
    top.write_text("name: top\nsubsystems:\n  sub:\n    file: mid.yaml\n    parameters:\n"
                   + "".join(f"      {k}: {v}\n" for k, v in parameters.items()))
    return top


@pytest.mark.parametrize("fed, inner, given_at", [("kk", "x.spring.c", "osc.yaml:6"),
                                                  ("x.k", "x.spring.c", "osc.yaml:6"),
                                                  ("kk", "x.k", "mid.yaml:5")])
def test_a_subsystems_parameter_and_an_inner_value_it_feeds_set_together_are_an_error(
        tmp_path, monkeypatch, fed, inner, given_at):
    """'k: 400 N/m' beside 'spring.c: 900 N/m' where the file gives 'c: k': the inner value
    replaced k's silently (a spring of 900 N/m, k set for nothing). Now an error naming
    both settings and their lines, and where the value of the inner one is given; each
    set alone is the oscillator s = 0.1 cos(sqrt(c / m) t) of its stiffness."""
    monkeypatch.chdir(tmp_path)
    top = _nested(tmp_path, {fed: "400 N/m", inner: "900 N/m"})
    with pytest.raises(YamlError) as info:
        load(top.name)
    assert (info.value.file, info.value.line, info.value.key) == (
        "top.yaml", 7, f"subsystems.sub.parameters.{inner}")
    assert (f"subsystem 'sub': '{fed}' (line 6) and '{inner}' (line 7) are both set, but {given_at} "
            f"gives '{inner}' from '{fed}': the value set for '{inner}' replaces that, so '{fed}' "
            "would not reach it; set only one of them") in str(info.value)
    stiffness = {"kk": 2 * 400.0, "x.k": 400.0}[fed]
    for given, c in ((fed, stiffness), (inner, 900.0)):
        model = load(_nested(tmp_path, {given: "400 N/m" if given == fed else "900 N/m"}).name).compile()
        end = model.simulate(t_end=0.3, rtol=1e-10, atol=1e-12).metrics["sub.x.end"]
        assert end == pytest.approx(0.1 * math.cos(math.sqrt(c) * 0.3), abs=1e-8)


def test_the_same_pair_set_from_python_is_an_error_too():
    """System.add(params=...) with k and spring.c, where the subsystem gives spring.c from
    k: the same error (a ModelError naming both), and each alone the oscillator of its
    stiffness, s = 0.1 cos(sqrt(c / m) t)."""
    import cedecouple as cd
    from cedecouple.errors import ModelError
    from cedecouple.library import Fixed, Mass, Spring

    def oscillator():
        sub = cd.System("osc")
        k = sub.parameter("k", 100.0, unit="N/m")
        sub.add("wall", Fixed())
        sub.add("spring", Spring(c=k))
        sub.add("body", Mass(m=1.0, s0=0.1))
        sub.connect("wall.flange", "spring.flange_a")
        sub.connect("spring.flange_b", "body.flange_a")
        return sub
    top = cd.System("top")
    with pytest.raises(ModelError, match="'sub' is given both 'k' and 'spring.c', but osc gives "
                                         "'spring.c' from 'k'"):
        top.add("sub", oscillator(), params={"k": 400.0, "spring.c": 900.0})
    assert "sub" not in top.components
    for params, c in (({"k": 400.0}, 400.0), ({"spring.c": 900.0}, 900.0)):
        system = cd.System("top")
        system.add("sub", oscillator(), params=params)
        r = system.compile().simulate(t_end=0.3, n_out=31, rtol=1e-10, atol=1e-12)
        s = np.asarray(r.values["sub.body.s"])
        assert s[-1] == pytest.approx(0.1 * math.cos(math.sqrt(c) * 0.3), abs=1e-8)


SETTINGS_FILE = """\
name: osc
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: 100 N/m}
  body: {type: Mass, m: 1 kg, s0: 0.1 m}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, body.flange_a]
simulation: {t_end: 0.5 s, KEY: VALUE}
"""


@pytest.mark.parametrize("key, value", [("max_num_steps", 1), ("max_num_steps", 0), ("max_num_steps", 2.5),
                                        ("max_num_steps", -1), ("n_out", 1), ("n_out", 2), ("n_out", 2.5)])
def test_a_count_in_the_simulation_section_follows_the_rule_of_the_python_settings(key, value):
    """'max_num_steps: 1' was refused in a file ('expected a whole number >= 2', the rule of
    n_out, whose grid needs two points) and accepted by Model.simulate: a file now takes
    what check_settings takes (max_num_steps a whole number >= 1, n_out >= 2) and refuses
    the rest with its message, at the setting's line."""
    from cedecouple.errors import ParameterError
    from cedecouple.simulate.settings import check_settings
    try:
        check_settings(t_end=0.5, **{key: value})
        python = None
    except ParameterError as err:
        python = str(err)
    text = SETTINGS_FILE.replace("KEY", key).replace("VALUE", str(value))
    if python is None:
        assert loads(text, "osc.yaml").simulation[key] == value
        return
    with pytest.raises(YamlError) as info:
        loads(text, "osc.yaml")
    assert (info.value.line, info.value.key) == (9, f"simulation.{key}")
    assert str(info.value) == f"osc.yaml:9: simulation.{key}: {python}"


def test_max_num_steps_one_runs_as_from_python():
    """The file's 'max_num_steps: 1' reaches the integrator: the run fails as Model.simulate's
    with max_num_steps=1 does, naming the setting; 50 steps between the 1 ms samples of
    the oscillator are enough for both, s = 0.1 cos(10 t) at the end."""
    from cedecouple.errors import SimulationError
    text = SETTINGS_FILE.replace("KEY", "max_num_steps").replace("VALUE", "1")
    model = loads(text, "osc.yaml").compile()
    with pytest.raises(SimulationError) as from_file:
        model.simulate()
    with pytest.raises(SimulationError) as from_python:
        loads(SETTINGS_FILE.replace(", KEY: VALUE", ""), "osc.yaml").compile().simulate(max_num_steps=1)
    assert "max_num_steps = 1 steps" in str(from_file.value)
    assert str(from_file.value) == str(from_python.value)
    run = model.simulate(max_num_steps=50, rtol=1e-10, atol=1e-12)
    assert run["body.s"][-1] == pytest.approx(0.1 * math.cos(10 * 0.5), abs=1e-8)


def _project_units() -> list[str]:
    """The units of the library's parameters, the named ones outputs are shown in, every
    symbol of the parser (some with a prefix) and a few compound ones."""
    from cedecouple.core.registry import component_types
    from cedecouple.core.unitformat import _PREFERRED
    declared = {decl.unit for cls in component_types().values() for decl in cls._parameters.values()}
    symbols = ["g", "m", "s", "N", "Pa", "J", "W", "Hz", "L", "bar", "rad", "deg"]
    extra = ["mm", "ms", "kPa", "MPa", "um", "kN/m", "deg/s", "N/Pa", "(m/s)/Pa", "N/(m.s)",
             "Pa.s", "kg.m^2", "m^-1"]
    return sorted((declared | set(_PREFERRED) | set(symbols) | set(extra)) - {""})


def test_every_quantity_format_quantity_prints_parses_back_to_its_value():
    """format_quantity printed the prefixes of matplotlib's EngFormatter, 'q' to 'Q' ('1 qm',
    '100 pN', '3 TPa', '1 mdeg', '1 mmm'), which the unit parser refuses: a message's
    'did you mean 1 pm?' could not be typed back; the largest float in N printed as
    '1.798e+308 N', which is past it. From 1e-300 to 1e300, both signs, in the project's
    units, every printed text now parses, in the value's unit, to its value to the digits
    shown (6 significant ones with a prefix, 4 without); the values are those whose SI
    number is a normal float (a value's SI number is what the project keeps)."""
    import random
    import sys
    from cedecouple.core.quantities import parse_quantity, to_si
    from cedecouple.core.unitformat import format_quantity
    from cedecouple.core.units import parse_unit
    rng = random.Random(4)
    values = [0.0, sys.float_info.min, sys.float_info.max, 999.9996, 999999.6, 9.999995e-10, 0.008, 2.19e5]
    values += [rng.uniform(1, 10) * 10.0 ** e for e in range(-300, 301, 7)]
    values += [rng.uniform(1, 10) * 10.0 ** e for e in range(-30, 31) for _ in range(3)]
    values += [10.0 ** e for e in range(-30, 31)]
    checked = prefixed = 0
    for unit in _project_units():
        factor = parse_unit(unit).factor
        for v in values + [-x for x in values]:
            if v and not sys.float_info.min <= abs(v * factor) <= sys.float_info.max:
                continue
            text = format_quantity(v, unit)
            number, shown = parse_quantity(text)
            back = to_si(text, unit) if shown is not None else number
            with_prefix = text.partition(" ")[2] not in (unit, "")
            digits = 6 if with_prefix else 4
            assert back == pytest.approx(v, rel=0.5 * 10.0 ** (1 - digits), abs=0), (v, unit, text)
            checked += 1
            prefixed += with_prefix
    assert checked > 20000 and prefixed > 2000


@pytest.mark.parametrize("edit, fault", [
    (lambda rows: rows.__setitem__(5, ",".join(rows[5].split(",")[:-3])),
     "line 6 holds 3 values, but the header names 6 columns"),
    (lambda rows: rows.__setitem__(3, rows[3] + ",7"), "line 4 holds 7 values, but the header names 6 columns"),
    (lambda rows: rows.__setitem__(3, " "), "line 4 holds 1 value, but the header names 6 columns"),
    (lambda rows: rows.__setitem__(4, rows[4].replace(",", ",abc", 1)),
     "line 5, column 2 ('wall.flange.s'): 'abc0' is not a number"),
    (lambda rows: rows.__setitem__(4, '"' + rows[4]), "line 5, column 1 ('time'): '\"0.003' is not a number"),
    (lambda rows: rows.__setitem__(2, rows[2].replace(",", ",,", 1).rsplit(",", 1)[0]),
     "line 3, column 2 ('wall.flange.s'): '' is not a number"),
])
def test_a_damaged_result_table_is_named_by_its_line_not_by_numpy(tmp_path, capsys, edit, fault):
    """A result CSV with a short, long or blank row, or a value that is not a number, was
    refused with numpy's text: 'the number of columns changed from 29 to 26 at row 5; use
    `usecols` to select a subset and avoid this error', and 'at row 3' for what is line 5
    of the file (numpy counts the rows of values, from 0 or from 1 depending on the fault).
    Now the project's message names the file's line (the header is line 1), from Python
    and from 'cedecouple plot'."""
    import cedecouple as cd
    from cedecouple.cli.main import main
    from cedecouple.errors import ResultFileError
    path = tmp_path / "run.csv"
    header = "time,wall.flange.s,body.s,body.v,spring.f,energy"
    rows = [header] + [f"{0.001 * i:g},0,{0.1 * math.cos(0.01 * i):.17g},{-0.001 * i:g},4,0.02"
                       for i in range(6)]
    path.write_text("\n".join(rows) + "\n")
    assert cd.Result.from_csv(path).t[-1] == pytest.approx(0.005, abs=1e-15)  # the table as written reads
    edit(rows)
    path.write_text("\n".join(rows) + "\n")
    with pytest.raises(ResultFileError) as info:
        cd.Result.from_csv(path)
    assert str(info.value) == f"{path}: not a result table: {fault}"
    assert main(["plot", str(path), "-o", str(tmp_path / "run.png")]) == 1
    err = capsys.readouterr().err
    assert err.startswith(f"cedecouple: error: {path}: not a result CSV of ") and f"(not a result table: {fault})" in err
    assert "usecols" not in err and "row" not in err


def test_a_result_table_of_bytes_that_are_not_utf8_is_named_by_its_line(tmp_path):
    """A byte 0xff on line 3 gave Python's "'utf-8' codec can't decode byte 0xff in position
    14"; the line is named now."""
    import cedecouple as cd
    from cedecouple.errors import ResultFileError
    path = tmp_path / "run.csv"
    path.write_bytes(b"time,x\n0,1\n\xff,2\n")
    with pytest.raises(ResultFileError, match=r"not a result table: line 3 is not UTF-8 text \(byte 0xff\)$"):
        cd.Result.from_csv(path)


@pytest.mark.parametrize("make, message", [
    (lambda lib: lib.Mass(1), "Mass takes its parameters and options by name (Mass(m=1)), got 1 value by "
                              "position; Mass's parameters: m, L, s0, v0"),
    (lambda lib: lib.Spring(100, 0.1), "Spring takes its parameters and options by name (Spring(c=100)), got 2 "
                                       "values by position; Spring's parameters: c, s_rel0"),
    (lambda lib: lib.Mass("body"), "got 1 value by position (a component's name is given where it is added: "
                                   "system.add('body', Mass(...)))"),
    (lambda lib: lib.ThresholdSensor(0.1), "ThresholdSensor's parameters: threshold; options: direction"),
    (lambda lib: __import__("cedecouple.core.component", fromlist=["Component"]).Component(),
     "Component is the base class of the components"),
])
def test_a_component_called_with_values_by_position_says_what_it_takes(make, message):
    """Mass(1) raised Python's 'Component.__init__() takes 1 positional argument but 2 were
    given', naming neither Mass nor its parameters; Component() an AttributeError. Now an
    ArgumentError (a TypeError) naming the class and its parameters; by name the same
    values build the components, whose parameters are the numbers given."""
    import cedecouple.library as lib
    from cedecouple.errors import ArgumentError
    with pytest.raises(ArgumentError) as info:
        make(lib)
    assert isinstance(info.value, TypeError) and message in str(info.value)
    assert "__init__" not in str(info.value)
    assert lib.Mass(m=1).values == {"m": 1.0}
    assert lib.Spring(c=100, s_rel0=0.1).values == {"c": 100.0, "s_rel0": 0.1}


OVERFLOWING = """\
name: osc
parameters:
  L0: 1 m
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: 100 N/m}
  body: {type: Mass, m: 1.5 kg, s0: 0.1 m}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, body.flange_a]
outputs:
  position: body.s
  huge: EXPR
metrics:
  total: {integral: huge}
simulation: {t_end: 0.1 s, dt: 1 ms}
"""


@pytest.mark.parametrize("expr, part, value", [("1e308*10", "1e+308 * 10", "is inf"),
                                               ("body.s * 1e308 * 10", "body.s * 1e+308 * 10", "holds the constant inf"),
                                               ("body.s / L0 + log(0)", "log(0)", "is -inf"),
                                               ("sqrt(-1) * body.s", "sqrt(-1)", "is nan")])
def test_an_output_of_a_constant_that_is_not_a_finite_number_is_refused_at_its_line(expr, part, value):
    """'1e308*10' is folded to inf when the output is built: its integral then failed in
    CVODES ('CV_FIRST_QRHSFUNC_ERR'), blamed on 'a very stiff or discontinuous force'. A
    constant that is no number is now refused where it is written, naming the output, its
    line and the part of the expression; the output written finite integrates to its
    closed form, the integral of 0.1 cos(sqrt(100 / 1.5) t) over 0.1 s."""
    with pytest.raises(YamlError) as info:
        loads(OVERFLOWING.replace("EXPR", expr), "osc.yaml")
    assert (info.value.line, info.value.key) == (13, "outputs.huge")
    assert f"output 'huge': in '{expr}': '{part}' {value}, not a finite number" in str(info.value)
    model = loads(OVERFLOWING.replace("EXPR", "body.s * 1e300 * 1e-300"), "osc.yaml").compile()
    w = math.sqrt(100 / 1.5)
    total = model.simulate(rtol=1e-10, atol=1e-12).metrics["total"]
    assert total == pytest.approx(0.1 * math.sin(w * 0.1) / w, rel=1e-6)


def test_the_integral_of_an_output_that_overflows_in_the_run_names_it():
    """exp(1e4 s / L0) is inf from the start (exp(1000)): the integral's failure said 'a very
    stiff or discontinuous force'. It now names the output, its metric, its value and the
    time; the max of it is inf with the output's warning and no numpy RuntimeWarning."""
    import warnings
    from cedecouple.errors import OutputWarning, SimulationError
    model = loads(OVERFLOWING.replace("EXPR", "exp(1e4 * body.s / L0)"), "osc.yaml").compile()
    with pytest.raises(SimulationError) as info:
        model.simulate()
    assert ("is not a finite number: output 'huge' (of the metric 'total') is inf at t = 0 s; an overflow"
            in str(info.value))
    assert "stiff" not in str(info.value)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.warns(OutputWarning, match="output 'huge' is not finite"):
            assert model.simulate(metrics={"peak": {"max": "huge"}}).metrics["peak"] == math.inf


@pytest.mark.parametrize("name", ["paper/hydraulic_small_object", "paper/bistable_fixed_obstacle",
                                  "examples/oscillator", "examples/robot_pushes_mass"])
def test_a_long_t_end_with_the_files_output_step_is_refused_naming_a_step_that_fits(tmp_path, name):
    """'t_end: 1e5' with the file's output step (0.5 ms, 1 ms) asks for 1e8-2e8 samples:
    refused before the run, at t_end's line, as 'use a larger dt'. The message now names
    t_end, dt and the finest step of 1, 2 or 5 times a power of ten that fits, which the
    settings then accept (the next finer one, 0.2 s, they refuse)."""
    import re
    import shutil
    from cedecouple.errors import ParameterError
    from cedecouple.simulate.settings import MAX_OUTPUT_POINTS, check_settings
    shutil.copytree(ROOT / "models", tmp_path / "models")
    path = tmp_path / "models" / f"{name}.yaml"
    text = path.read_text()
    dt = float(re.search(r"simulation: \{t_end: [^,]*, dt: ([0-9.]+) ms", text).group(1)) * 1e-3
    path.write_text(re.sub(r"(simulation: \{)t_end: [^,]*,", r"\1t_end: 1e5 s,", text))
    with pytest.raises(YamlError) as info:
        load(path)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if row.startswith("simulation:"))
    assert (info.value.line, info.value.key) == (line, "simulation.t_end")
    step = 0.5  # 1e5 s / 0.2 s is one sample too many
    assert (f"t_end / dt = 100000 s / {dt:g} s asks for {1e5 / dt + 1:.3g} output samples, more than "
            f"MAX_OUTPUT_POINTS = {MAX_OUTPUT_POINTS}: give a dt of at least {step:g} s, or a shorter "
            "t_end") in str(info.value)
    check_settings(t_end=1e5, dt=step, has_conditions=False)
    with pytest.raises(ParameterError, match="MAX_OUTPUT_POINTS"):
        check_settings(t_end=1e5, dt=0.2, has_conditions=False)


def test_the_step_suggested_for_a_long_t_end_is_the_finest_that_fits():
    """From 1 ms to 1e12 s: the suggested step (1, 2 or 5 times a power of ten) makes a grid
    the settings accept, and the next finer of those steps one they refuse."""
    from cedecouple.errors import ParameterError
    from cedecouple.simulate.settings import check_settings, coarser_step
    for t_end in np.logspace(-3, 12, 301):
        step = coarser_step(float(t_end))
        check_settings(t_end=float(t_end), dt=step, has_conditions=False)
        mantissa, power = f"{step:e}".split("e")
        finer = {1: 0.5, 2: 1, 5: 2}[round(float(mantissa))] * 10.0 ** int(power)
        with pytest.raises(ParameterError, match="MAX_OUTPUT_POINTS"):
            check_settings(t_end=float(t_end), dt=finer, has_conditions=False)


@pytest.mark.parametrize("name,value,shown", [("n_out", 1e300, "1e+300"), ("max_num_steps", 3e20, "3e+20"),
                                              ("n_out", 600000, "600000")])
def test_a_count_above_its_limit_is_shown_as_given_not_by_its_digits(name, value, shown):
    """``n_out: 1e300`` printed the 301 digits of int(1e300) in its message."""
    from cedecouple.errors import ParameterError
    from cedecouple.simulate.settings import check_settings
    with pytest.raises(ParameterError) as err:
        check_settings(t_end=1.0, **{name: value})
    text = str(err.value)
    assert f"{name} = {shown} is above the limit" in text and len(text) < 120
