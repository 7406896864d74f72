"""Bad inputs end in a project error naming file, line and key (never a raw traceback),
and nonsense is refused rather than silently accepted (issue 13, items 5, 6 and 8)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from cedecouple.cli.main import main
from cedecouple.core.quantities import to_si
from cedecouple.core.units import MAX_UNIT_EXPONENT, UnitError
from cedecouple.errors import CedecoupleError, ParameterError
from cedecouple.io.yamlio import YamlError, load, loads
from cedecouple.simulate.settings import (MAX_DETECTION_POINTS, MAX_OUTPUT_POINTS, MAX_RTOL, MIN_RTOL,
                                          check_settings)

BASE = """\
name: osc
parameters:
  k: 100 N/m
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: k}
  body: {type: Mass, m: 1 kg, s0: 10 mm}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, body.flange_a]
outputs:
  f: -wall.flange.f
metrics:
  peak: {max: f}
simulation: {t_end: 1 s, dt: 1 ms}
"""


def yaml_error(text: str) -> YamlError:
    with pytest.raises(YamlError) as err:
        loads(text, "m.yaml")
    return err.value


# (what the issue lists, replaced text, replacement, line, key, words of the message)
BAD_FILES = [
    ("a float tag that does not convert", "k: 100 N/m", "k: !!float 5 kg", 3, "parameters.k",
     "cannot be read as !!float"),
    ("an int tag that does not convert", "k: 100 N/m", "k: !!int 1.5", 3, "parameters.k",
     "cannot be read as !!int"),
    ("an infinite integer setting", "dt: 1 ms", "n_out: .inf", 15, "simulation.n_out", "finite"),
    ("a NaN step count", "dt: 1 ms", "dt: 1 ms, max_num_steps: .nan", 15,
     "simulation.max_num_steps", "finite"),
    ("a 500-digit value", "k: 100 N/m", "k: " + "9" * 500, 3, "parameters.k", "finite"),
    ("a 500-digit number in an expression", "c: k", "c: '2*" + "9" * 500 + "'", 6,
     "components.spring.c", "not finite"),
    ("a unit power that overflows", "k: 100 N/m", "k: 1 kN^200", 3, "parameters.k",
     f"larger than {MAX_UNIT_EXPONENT}"),
    ("an infinite exponent", "c: k", "c: 'k ** 1e309'", 6, "components.spring.c", "not finite"),
    ("'-' repeated 1000 times", "c: k", "c: '" + "-" * 1000 + "k'", 6, "components.spring.c",
     "MAX_DEPTH"),
    ("event_dt = 0", "dt: 1 ms", "dt: 1 ms, event_dt: 0", 15, "simulation.event_dt", "positive"),
    ("an infinite parameter", "k: 100 N/m", "k: .inf", 3, "parameters.k", "finite"),
    ("1e999", "k: 100 N/m", "k: 1e999 N/m", 3, "parameters.k", "finite"),
    ("t_end: .inf", "t_end: 1 s", "t_end: .inf", 15, "simulation.t_end", "finite"),
    ("t_end: 1e400", "t_end: 1 s", "t_end: 1e400", 15, "simulation.t_end", "finite"),
    ("dt larger than t_end", "dt: 1 ms", "dt: 5 s", 15, "simulation.dt", "larger than t_end"),
    ("rtol 0.5", "dt: 1 ms", "dt: 1 ms, rtol: 0.5", 15, "simulation.rtol", "MAX_RTOL"),
    ("a window outside the run", "peak: {max: f}", "peak: {max: f, window: [2 s, 3 s]}", 14,
     "metrics.peak", "outside the run"),
    ("a time outside the run", "peak: {max: f}", "peak: {at_time: 5 s, of: f}", 14,
     "metrics.peak", "outside the run"),
    ("a sum of a length and a velocity", "f: -wall.flange.f", "f: body.s + body.v", 12,
     "outputs.f", "'+' of m (length) and m/s (velocity)"),
    ("the sine of a length", "f: -wall.flange.f", "f: sin(body.s)", 12, "outputs.f",
     "must be dimensionless"),
    ("a declared unit the expression does not have", "f: -wall.flange.f",
     "f: {expr: body.s, unit: N}", 12, "outputs.f", "declared unit is N"),
    ("a name that is a mapping", "name: osc", "name: {a: 1}", 1, "name", "{'a': 1}"),
    # used to say "unknown name 'time'. Did you mean 'time'?"
    ("time in a parameter value", "s0: 10 mm", "s0: 2*time", 7, "components.body.s0",
     "in '2*time': 'time' cannot be used here, the value is constant"),
    ("a decimal comma", "m: 1 kg", "m: '1,5 kg'", 7, "components.body.m",
     "a decimal comma? write '1.5 kg'"),  # was "invalid expression ... invalid syntax"
    ("a metric doc that is a list", "peak: {max: f}", "peak: {max: f, doc: [1]}", 14, "metrics.peak",
     "doc must be text, got [1]"),  # was stored as the text "[1]"
    # a metric's unit was not read at all: a typo, a kN label on newtons, another dimension
    ("a metric unit that does not parse", "peak: {max: f}", "peak: {max: f, unit: Nn}", 14,
     "metrics.peak.unit", "unknown unit 'Nn'"),
    ("a metric unit with a factor", "peak: {max: f}", "peak: {max: f, unit: kN}", 14,
     "metrics.peak.unit", "unit 'kN' is 1000 N, but a metric is computed in SI units"),
    ("a metric unit of another dimension", "peak: {max: f}", "peak: {integral: f, unit: N}", 14,
     "metrics.peak", "its declared unit is N (force, kg.m/s^2), but it has dimension kg.m/s"),
]


@pytest.mark.parametrize("what, old, new, line, key, words", BAD_FILES, ids=[c[0] for c in BAD_FILES])
def test_a_bad_file_is_an_error_at_its_line_and_key(what, old, new, line, key, words):
    assert old in BASE
    err = yaml_error(BASE.replace(old, new, 1))
    assert (err.file, err.line, err.key) == ("m.yaml", line, key), str(err)
    assert words in str(err)
    assert "object at 0x" not in str(err)
    assert len(str(err)) < 400, "the message quotes the whole value"


def test_deeply_nested_yaml_is_an_error_not_a_recursion_error():
    err = yaml_error(BASE + "doc: " + "[" * 2000 + "]" * 2000 + "\n")
    assert err.line == 16 and "MAX_YAML_DEPTH" in str(err)
    err = yaml_error(BASE + "doc: " + "[" * 60 + "]" * 60 + "\n")
    assert err.line == 16 and "MAX_YAML_DEPTH" in str(err)


def test_an_empty_model_does_not_validate():
    err = yaml_error("{}")
    assert "defines no components" in str(err)
    loads("{}", "fragment.yaml", check=False)  # a fragment may be empty


def test_a_non_utf8_subsystem_file_names_the_including_line(tmp_path):
    (tmp_path / "sub.yaml").write_bytes(b"components: {m: {type: Mass}}\n# \xff\xfe\n")
    main_file = tmp_path / "main.yaml"
    main_file.write_text("components: {wall: {type: Fixed}}\nsubsystems:\n  s: {file: sub.yaml}\n",
                         encoding="utf-8")
    with pytest.raises(YamlError) as err:
        load(main_file, check=False)
    assert err.value.line == 3 and err.value.key == "subsystems.s.file"
    assert "sub.yaml" in str(err.value) and "UTF-8" in str(err.value)


def test_an_included_text_file_is_quoted_by_a_short_excerpt(tmp_path):
    (tmp_path / "notes.txt").write_text("word " * 5000, encoding="utf-8")
    main_file = tmp_path / "main.yaml"
    main_file.write_text("components: {wall: {type: Fixed}}\nsubsystems:\n  s: {file: notes.txt}\n",
                         encoding="utf-8")
    with pytest.raises(YamlError) as err:
        load(main_file, check=False)
    assert "notes.txt:1:" in str(err.value) and len(str(err.value)) < 300


def test_a_fifo_given_as_the_file_is_refused_without_blocking(tmp_path):
    import os
    fifo = tmp_path / "model.yaml"
    os.mkfifo(fifo)
    with pytest.raises(YamlError, match="not a regular file"):
        load(fifo)


# ------------------------------------------------------------------ settings and values

@pytest.mark.parametrize("settings, words", [
    ({"t_end": 1.0, "dt": 0.0}, "dt must be a positive"),
    ({"t_end": 1.0, "dt": 2.0}, "larger than t_end"),
    ({"t_end": 1.0, "n_out": 1}, "n_out must be a whole number >= 2"),
    ({"t_end": math.inf}, "t_end must be a positive finite"),
    ({"t_end": 1.0, "event_dt": 0.0}, "event_dt must be a positive"),
    ({"t_end": 1.0, "max_num_steps": math.nan}, "max_num_steps must be a whole number"),
    ({"t_end": 1.0, "rtol": 0.5}, f"MAX_RTOL = {MAX_RTOL:g}"),
    ({"t_end": 1.0, "rtol": 1e-15}, f"MIN_RTOL = {MIN_RTOL:.3g}"),
    ({"t_eval": [0.0, math.nan, 1.0]}, "NaN"),
    ({"t_end": 1e6, "dt": 1e-3}, "MAX_OUTPUT_POINTS"),
    ({"t_end": 1e6, "n_out": 1001, "event_dt": 1e-3}, "MAX_DETECTION_POINTS"),
    ({"t_end": 1.0, "n_out": 3, "dt": 1e-3}, "give dt (the output step) or n_out"),  # n_out was ignored
])
def test_bad_simulation_settings_name_the_setting(settings, words):
    with pytest.raises(ParameterError, match=re.escape(words)):
        check_settings(**settings)


def test_runs_just_within_the_limits_are_accepted():
    check_settings(t_end=MAX_DETECTION_POINTS * 1e-3 * 0.99, n_out=1001, event_dt=1e-3)
    with pytest.raises(ParameterError, match="MAX_DETECTION_POINTS"):
        check_settings(t_end=MAX_DETECTION_POINTS * 1e-3 * 1.01, n_out=1001, event_dt=1e-3)
    check_settings(t_end=1e6, n_out=1001)  # without event_dt no detection grid: accepted
    check_settings(t_end=1.0, n_out=MAX_OUTPUT_POINTS, has_conditions=False)
    with pytest.raises(ParameterError, match="MAX_OUTPUT_POINTS"):
        check_settings(t_end=1.0, n_out=MAX_OUTPUT_POINTS + 1, has_conditions=False)


def test_the_simulator_refuses_the_settings_before_running():
    model = loads(BASE, "m.yaml").compile()
    for kwargs in ({"t_end": 1.0, "rtol": 0.5}, {"t_end": 1.0, "dt": 0.0},
                   {"t_eval": np.array([0.0, np.nan, 1.0])}, {"t_end": 0.5, "n_out": 1}):
        with pytest.raises(ParameterError):
            model.simulate(**kwargs)
    with pytest.raises(CedecoupleError, match="outside the run"):  # the metric window
        loads(BASE.replace("peak: {max: f}", "peak: {max: f, window: [0.5 s, 0.6 s]}"),
              "m.yaml").compile().simulate(t_end=0.2)


@pytest.mark.parametrize("value", ["1e999", 10 ** 400, math.inf, "-1e400 m", "1e300 GPa"])
def test_values_out_of_the_float_range_are_refused(value):
    with pytest.raises(UnitError, match="finite|range"):
        to_si(value, "Pa")


def test_model_parameters_must_be_finite():
    model = loads(BASE, "m.yaml").compile()
    with pytest.raises(ParameterError, match="infinite"):
        model.simulate(params={"k": math.inf}, t_end=0.1)



@pytest.mark.parametrize("params, words", [
    ({"k": 10 ** 400}, "parameter 'k': 10000000000000000000... is not a finite number"),
    ({3: 1.0}, "a parameter name must be text, got 3"),
])
def test_python_parameter_values_and_names_are_checked(params, words):
    # an OverflowError and a TypeError ('int' object is not iterable) used to escape
    model = loads(BASE, "m.yaml").compile()
    with pytest.raises(ParameterError) as err:
        model.simulate(params=params, t_end=0.1)
    assert words in str(err.value)
    with pytest.raises(ParameterError, match="method must be 'tangents' or 'replay'"):
        model.sensitivities(metrics={"x": {"final": "body.s"}}, method="adjoint", t_end=0.1)


# ------------------------------------------------------------------ command line

@pytest.mark.parametrize("args, words", [
    (["--dt", "0"], "dt must be a positive"),
    (["--dt", "5"], "larger than t_end"),
    (["--n-out", "1"], "n_out must be a whole number >= 2"),
    (["--t-end", "1e400"], "not a finite number"),
    (["--rtol", "0.5"], "MAX_RTOL"),
    (["--rtol", "1e-15"], "MIN_RTOL"),
    (["--n-out", "3", "--dt", "1ms"], "give dt (the output step) or n_out (the number of samples), not both"),
    (["--t-end", "1e6"], "MAX_OUTPUT_POINTS"),
    # the last one used to win silently
    (["--set", "k=100", "k=200"], "--set k is given twice (100 and 200)"),
    (["--set", "k=100N/m,k=200N/m"], "--set k is given twice (100N/m and 200N/m)"),
    (["--set", "k=1,5"], "--set k '1,5': a decimal comma? write '1.5'"),  # was "unit ',5': ..."
])
def test_bad_settings_on_the_command_line(tmp_path, capsys, args, words):
    path = tmp_path / "m.yaml"
    path.write_text(BASE, encoding="utf-8")
    assert main(["simulate", str(path), "-q", *args]) == 1
    err = capsys.readouterr().err
    assert err.startswith("cedecouple: error:") and words in err and "Traceback" not in err


@pytest.mark.parametrize("content, words", [
    ("time\n0\n1\n", "nothing to plot"),
    ("", "nothing to plot"),
    ("time,a\n0,1,2\nx\n", "not a result CSV"),
])
def test_plot_of_a_csv_without_data_is_an_error(tmp_path, capsys, content, words):
    path = tmp_path / "r.csv"
    path.write_text(content, encoding="utf-8")
    assert main(["plot", str(path), "-o", str(tmp_path / "x.png")]) == 1
    err = capsys.readouterr().err
    assert words in err and str(path) in err


def test_sweep_names_an_unknown_or_repeated_parameter(tmp_path, capsys):
    path = tmp_path / "m.yaml"
    path.write_text(BASE, encoding="utf-8")
    out = str(tmp_path / "s.csv")
    assert main(["sweep", str(path), "--param", "kk=1:2:3", "--out", out]) == 1
    assert "--param kk: the model has no parameter 'kk'. Did you mean 'k'?" in capsys.readouterr().err
    assert main(["sweep", str(path), "--param", "k=1:2:3", "--param", "k=3:4:2", "--out", out]) == 1
    assert "--param k is given twice" in capsys.readouterr().err


@pytest.mark.parametrize("spec, words", [
    ("k=1mm:2mm:3", "--param k START '1mm' has dimension m (length), expected N/m"),
    ("k=1:2mmm:3", "--param k STOP '2mmm': unknown unit 'mmm'"),
])
def test_sweep_names_a_range_end_of_the_wrong_unit(tmp_path, capsys, spec, words):
    """The unit's own error used to be replaced by 'START and STOP must be numbers'."""
    path = tmp_path / "m.yaml"
    path.write_text(BASE, encoding="utf-8")
    assert main(["sweep", str(path), "--param", spec, "--out", str(tmp_path / "s.csv")]) == 1
    assert words in capsys.readouterr().err


def test_optimisation_bounds_that_exclude_the_start_are_refused():
    from cedecouple.analysis.optimize import Scenario, optimize
    model = loads(BASE, "m.yaml").compile()
    with pytest.raises(ParameterError, match=r"initial value 100 N/m \(the model's value\) lies outside its "
                       r"bounds 200 N/m to 300 N/m; widen"):
        optimize([Scenario(model, {}, {"t_end": 0.1})], {"k": (200.0, 300.0)}, "peak", log=False)


def test_a_chain_of_double_includes_stops_at_the_instance_limit(tmp_path):
    """21 files, each including the next twice: 2^21 instances, refused at MAX_INSTANCES."""
    from cedecouple.io.yamlbuild import MAX_INSTANCES
    n = 21
    for i in range(n):
        sub = "" if i == n - 1 else (f"subsystems:\n  a: {{file: f{i + 1}.yaml}}\n"
                                     f"  b: {{file: f{i + 1}.yaml}}\n")
        (tmp_path / f"f{i}.yaml").write_text("components:\n  m: {type: Mass}\n" + sub,
                                             encoding="utf-8")
    with pytest.raises(YamlError, match=f"more than {MAX_INSTANCES} components") as err:
        load(tmp_path / "f0.yaml", check=False)
    assert err.value.file.endswith(".yaml") and err.value.line >= 1


def test_a_long_chain_of_includes_stops_at_the_depth_limit(tmp_path):
    """400 files, each including the next once, used to end in a RecursionError."""
    from cedecouple.io.yamlsubsystems import MAX_INCLUDE_DEPTH
    n = 400
    for i in range(n):
        sub = "" if i == n - 1 else f"subsystems:\n  a: {{file: f{i + 1}.yaml}}\n"
        (tmp_path / f"f{i}.yaml").write_text("components:\n  m: {type: Mass}\n" + sub, encoding="utf-8")
    with pytest.raises(YamlError, match=f"nested more than MAX_INCLUDE_DEPTH = {MAX_INCLUDE_DEPTH}") as err:
        load(tmp_path / "f0.yaml")
    assert err.value.file.endswith(f"f{MAX_INCLUDE_DEPTH - 1}.yaml") and err.value.key == "subsystems.a.file"


def test_a_bound_parameter_out_of_its_bounds_names_what_sets_it():
    """stiffness = -1 reaches the spring's c, a non-negative parameter: the error names the
    spring's parameter and the top-level one the user set."""
    from pathlib import Path
    model = load(Path(__file__).resolve().parents[1] / "models/examples/oscillator.yaml").compile()
    with pytest.raises(ParameterError, match=r"'spring\.c' must be non-negative.*'spring\.c' = stiffness"):
        model.simulate(params={"stiffness": -1.0})


def test_metric_numbers_that_yaml_reads_as_text_are_numbers():
    """YAML reads 1e2 (no decimal point) as text; sharpness, peak and level used to refuse
    it ("sharpness must be a positive number, got '1e2'"), unlike every other value."""
    text = BASE.replace("peak: {max: f}", "peak: {max: f}\n  smooth: {ks_max: f, sharpness: 1e2}\n"
                        "  first: {max: f, peak: 1, level: 1e-1}")
    metrics = loads(text, "m.yaml").compile().simulate().metrics
    plain = loads(text.replace("1e2", "100.0").replace("1e-1", "0.1"), "m.yaml").compile().simulate()
    assert metrics["smooth"] == plain.metrics["smooth"] and metrics["first"] == plain.metrics["first"]
    for spec, words in [("{ks_max: f, sharpness: 1e2 1/N}", "sharpness must be a positive number"),
                        ("{max: f, peak: 1.5, level: 0}", "peak must be a whole number"),
                        ("{max: f, peak: 1, level: .nan}", "level must be a number")]:
        assert words in str(yaml_error(BASE.replace("peak: {max: f}", "peak: " + spec)))


# ------------------------------------------------------------------ Python arguments of the wrong kind

@pytest.mark.parametrize("call, words", [
    (lambda m: m.simulate(params=[1, 2], t_end=0.1), "params must map parameter names to values, e.g. "
                                                     "{'k': 1.0}, got list [1, 2]"),
    (lambda m: m.simulate(params={"k": True}, t_end=0.1), "parameter 'k': expected a number"),
    (lambda m: m.simulate(t_end=True), "t_end must be a number, got True"),
    (lambda m: m.simulate(t_end=0.1, n_out=True), "n_out must be a whole number, got True"),
    (lambda m: m.sensitivities(metrics=["peak"], wrt=["k"], params="k=3", t_end=0.1),
     "params must map parameter names to values"),
])
def test_python_arguments_of_the_wrong_kind_are_named(call, words):
    """An AttributeError ('list' object has no attribute 'items') used to escape, and
    True was taken as 1 s or 1 N/m."""
    model = loads(BASE, "m.yaml").compile()
    with pytest.raises(ParameterError) as err:
        call(model)
    assert words in str(err.value)


def test_settings_given_as_text_or_nested_lists_run_as_numbers():
    """rtol='1e-6' passed the checks, then failed in the simulator with a TypeError
    ('>' between str and int); t_eval=[[0, 0.5, 1]] with one in float()."""
    model = loads(BASE, "m.yaml").compile()
    plain = model.simulate(t_eval=[0.0, 0.5, 1.0], rtol=1e-6)
    given = model.simulate(t_eval=[[0.0, 0.5, 1.0]], rtol="1e-6")
    assert np.array_equal(plain["body.s"], given["body.s"]) and plain.metrics == given.metrics


def test_a_sweep_or_an_optimisation_of_the_wrong_kind_is_named():
    from cedecouple.analysis.optimize import optimize
    from cedecouple.analysis.sweep import sweep
    model = loads(BASE, "m.yaml").compile()
    with pytest.raises(ParameterError, match=r"sweep: grid must map parameter names to values.*got list"):
        sweep(model, grid=[1, 2])
    with pytest.raises(ParameterError, match=r"sweep: fixed must map parameter names to values"):
        sweep(model, grid={"k": [100.0]}, fixed=[1])
    with pytest.raises(ParameterError, match=r"scenarios must be a list of Scenario or Model objects, got str"):
        optimize("m.yaml", {"k": (50.0, 200.0)}, "peak", log=False)
    with pytest.raises(ParameterError, match=r"minimize names one metric, got list"):  # was a TypeError
        optimize(model, {"k": (50.0, 200.0)}, ["peak"], log=False)
    with pytest.raises(ParameterError, match=r"vary maps each design variable to its bounds.*got list"):
        optimize(model, ["k"], "peak", log=False)  # was 'needs at least one design variable'
    one = optimize(model, {"k": (50.0, 200.0)}, "peak", log=False, max_iter=1)  # one model, no list
    assert set(one.optimum) == {"k"} and 50.0 <= one.optimum["k"] <= 200.0


def test_a_result_asked_for_a_number_names_it():
    result = loads(BASE, "m.yaml").compile().simulate(t_end=0.1)
    from cedecouple.errors import UnknownNameError
    with pytest.raises(UnknownNameError, match=r"result has no variable 0\. Variables are named by text"):
        result[0]
    with pytest.raises(UnknownNameError, match="result has no variable"):
        result[["body.s"]]


def test_a_system_built_in_python_names_a_bad_name_port_or_unit():
    """s.add(3, ...) and s.connect('wall.flange', 3) were TypeError/AttributeError
    tracebacks; a unit typo passed and failed only at the first quantity given."""
    from cedecouple import System
    from cedecouple.errors import ModelError, PortConnectionError
    from cedecouple.library import Fixed
    s = System("osc")
    s.add("wall", Fixed())
    with pytest.raises(ModelError, match="component name '3' must be a Python-style identifier"):
        s.add(3, Fixed())
    with pytest.raises(PortConnectionError, match="a port is named by a dotted path .*got 3"):
        s.connect("wall.flange", 3)
    with pytest.raises(ModelError, match=r"parameter 'k': unknown unit 'mmm' in 'N/mmm'\. Did you mean 'mm'"):
        s.parameter("k", 100.0, unit="N/mmm")
    assert "k" not in s.parameters


@pytest.mark.parametrize("unit, words", [
    ("Nn", "metric 'peak': unknown unit 'Nn'"),
    ("kN", "metric 'peak': unit 'kN' is 1000 N, but a metric is computed in SI units"),
    ("N.s", "metric 'peak': its declared unit is N.s (kg.m/s), but it has dimension kg.m/s^2 (force)"),
])
def test_a_python_metric_unit_is_checked_as_a_yaml_one(unit, words):
    """A metric's "unit" given in Python (System.metrics, or an ad-hoc spec of simulate)
    was ignored, where YAML's unit: is checked; both now go through the same checks
    (si_unit at flattening, check_metric_unit against the metric's dimension)."""
    from cedecouple.errors import ModelError
    from conftest import damped_oscillator

    def oscillator(**metrics):
        s = damped_oscillator()
        s.metrics.update(metrics)
        return s
    with pytest.raises(ModelError, match=re.escape(words)):
        oscillator(peak={"max": "spring.f", "unit": unit}).compile()
    model = oscillator(peak={"max": "spring.f", "unit": "N"}).compile()  # the right unit: fine
    assert model.simulate(t_end=0.1).metric_units == {"peak": "N"}
    with pytest.raises(ModelError, match=re.escape(words)):
        model.simulate(t_end=0.1, metrics={"peak": {"max": "spring.f", "unit": unit}})


@pytest.mark.parametrize("function, words", [
    (lambda t: 1 / 0, "Force: option 'function': the function raised ZeroDivisionError"),
    (lambda t: [t, t], "Force: option 'function': the function must return one number or expression of t"),
    ("sin(time)", "in a YAML file: function: {expression: TEXT}"),
])
def test_a_source_function_that_fails_is_named(function, words):
    """The function's own exception or CasADi's NotImplementedError used to escape from
    the flattening; a text given in Python or YAML did not say how a file writes one."""
    from cedecouple import System
    from cedecouple.errors import ModelError
    from cedecouple.library import Force, Mass
    with pytest.raises(ModelError) as err:
        s = System("pushed")
        s.add("src", Force(function=function))
        s.add("body", Mass())
        s.connect("src.flange", "body.flange_a")
        s.compile()
    assert words in str(err.value)


def test_a_sweep_of_too_many_points_is_refused_before_any_work(tmp_path, capsys):
    """N = 100000000 (a typo) used to build the points and their fingerprint for minutes,
    filling the memory, with nothing printed."""
    from cedecouple.analysis.sweep import MAX_SWEEP_POINTS, sweep
    path = tmp_path / "m.yaml"
    path.write_text(BASE, encoding="utf-8")
    out = tmp_path / "s.csv"
    assert main(["sweep", str(path), "--param", "k=1:2:100000000", "--out", str(out)]) == 1
    assert f"N = 100000000 is more than MAX_SWEEP_POINTS = {MAX_SWEEP_POINTS}" in capsys.readouterr().err
    model = loads(BASE, "m.yaml").compile()
    with pytest.raises(ParameterError, match=r"sweep: 1002001 points \(1001 k x 1001 body.m\)"):
        sweep(model, grid={"k": "1:2:1001", "body.m": "1:2:1001"}, out=out)
    assert not out.exists()


def test_an_optimisation_of_too_many_starts_is_refused(tmp_path, capsys):
    from cedecouple.analysis.multistart import MAX_STARTS
    path = tmp_path / "m.yaml"
    path.write_text(BASE, encoding="utf-8")
    assert main(["optimize", str(path), "--vary", "k=50:200", "--minimize", "peak", "-q",
                 "--starts", "100000000"]) == 1
    assert f"starts = 100000000 is more than MAX_STARTS = {MAX_STARTS}" in capsys.readouterr().err


def test_a_refused_option_leaves_the_system_as_it_was():
    """set_option('effector.gas.absolute', 'yes') raised, but kept 'yes': the next compile
    ran with a truthy option (the absolute-pressure law), silently."""
    from pathlib import Path
    from cedecouple.errors import ModelError
    system = load(Path(__file__).resolve().parents[1] / "models/paper/hydraulic_small_object.yaml")
    with pytest.raises(ModelError, match="option 'absolute' must be True or False, got 'yes'"):
        system.set_option("effector.gas.absolute", "yes")
    assert system.options()["effector.gas.absolute"][0] is False
    with pytest.raises(ModelError, match="has no component option '3'"):
        system.set_option(3, True)


def test_a_refused_subsystem_value_adds_nothing():
    """add() stored the subsystem before checking its values: after the error it was there
    without its overrides, and adding it again said 'exists already'."""
    from cedecouple import System
    from cedecouple.library import Mass
    inner = System("inner")
    inner.parameter("m", 1.0, unit="kg")
    inner.add("body", Mass())
    top = System("top")
    with pytest.raises(ParameterError, match="sub.m: expected a number"):
        top.add("sub", inner, params={"m": "abc"})
    assert "sub" not in top.components
    top.add("sub", inner, params={"m": 2.0})


def test_load_and_loads_name_an_argument_of_the_wrong_kind():
    """load(None) and loads({...}) were TypeError/AttributeError tracebacks."""
    from cedecouple.errors import ModelError
    with pytest.raises(ModelError, match="load\\(\\) takes the path of a YAML file, got NoneType None"):
        load(None)
    with pytest.raises(ModelError, match="loads\\(\\) takes YAML text, got dict"):
        loads({"components": {}}, "m.yaml")
