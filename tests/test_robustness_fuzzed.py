"""Inputs found by fuzzing (mutated model files, signal chains, command lines and saved
results) that reached the user as something else than a project error naming the
offender, or were accepted with a wrong number: each now has its closed form or its
message, file, line and key."""

from __future__ import annotations

import json
import math
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cedecouple.cli.main import main
from cedecouple.core.units import DimensionError
from cedecouple.errors import ParameterError
from cedecouple.io.yamlio import YamlError, loads

from fmu_support import needs_cc

ROOT = Path(__file__).resolve().parents[1]

CONSTANT_OUTPUTS = """\
name: osc
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: 100 N/m}
  body: {type: Mass, m: 1.5 kg, s0: 0.1 m}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, body.flange_a]
outputs:
  five: "5"
  twice_mass: 2 * body.m
metrics:
  peak_five: {max: five}
  low_five: {min: five, window: [10 ms, 50 ms]}
  smooth_five: {ks_max: five}
  peak_twice_mass: {max: twice_mass}
simulation: {t_end: 0.1 s, dt: 1 ms}
"""


def test_extrema_of_a_constant_output_are_its_value_and_its_derivative():
    """A max, min or ks_max of an output of no state (a number, a parameter's multiple):
    its rate is structurally zero, and the quadrature locating its extrema was a sparse
    column that CVODES refused: 'integration failed ... DAE outputs must be dense',
    blamed on a stiff force. Now the extremum is the constant, d/d body.m of 2 body.m is 2."""
    model = loads(CONSTANT_OUTPUTS, "osc.yaml").compile()
    metrics = model.simulate().metrics
    assert metrics["peak_five"] == metrics["low_five"] == 5.0
    assert metrics["smooth_five"] == pytest.approx(5.0, abs=1e-12)
    assert metrics["peak_twice_mass"] == pytest.approx(3.0, abs=1e-15)
    sens = model.sensitivities(metrics=["peak_five", "peak_twice_mass", "smooth_five"],
                               wrt=["body.m", "spring.c"])
    assert sens.gradient["peak_twice_mass"]["body.m"] == pytest.approx(2.0, abs=1e-12)
    assert sens.gradient["peak_five"]["body.m"] == 0.0
    assert sens.gradient["smooth_five"]["spring.c"] == pytest.approx(0.0, abs=1e-12)


@needs_cc
def test_an_fmu_written_to_a_device_is_written_or_named(tmp_path, capsys):
    """'export --fmu /dev/null' ended in a struct.error traceback: the zip seeks back to
    its start, which a device cannot. The archive is built in memory, then written: to
    /dev/null, to /dev/full (an error naming it) and to a file that reads back."""
    model = str(ROOT / "models" / "examples" / "robot_pushes_mass.yaml")
    assert main(["export", model, "--fmu", "/dev/null"]) == 0
    assert main(["export", model, "--fmu", "/dev/full"]) == 1
    assert "cedecouple: error: /dev/full: cannot write: No space left on device" in capsys.readouterr().err
    assert main(["export", model, "--fmu", str(tmp_path / "m.fmu"), "-q"]) == 0
    with zipfile.ZipFile(tmp_path / "m.fmu") as fmu:
        assert fmu.testzip() is None
        assert "binaries/linux64/robot_pushes_mass.so" in fmu.namelist()


OSCILLATOR = str(ROOT / "models" / "examples" / "oscillator.yaml")


@pytest.mark.parametrize("args", [["simulate", OSCILLATOR, "--json"], ["simulate", OSCILLATOR, "--csv"],
                                  ["simulate", OSCILLATOR, "--plot"],
                                  ["sweep", OSCILLATOR, "--param", "stiffness=100:200:2", "--force", "--out"]])
def test_an_empty_output_name_is_refused_before_the_run(args, tmp_path, monkeypatch, capsys):
    """'--json ""' was taken as no --json (the run succeeded and wrote nothing), and
    'sweep --out "" --force' ended in a ValueError traceback ('.' has an empty name)."""
    monkeypatch.chdir(tmp_path)
    assert main(args + ["", "--t-end", "0.05"]) == 1
    option = args[-1]
    assert capsys.readouterr().err.strip().endswith(
        f"cedecouple: error: {option} '': an empty file name; give a file name")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("out", [".", "/"])
def test_a_sweep_into_a_folder_is_refused_naming_it(out):
    """sweep(out='.') ended in 'ValueError: PosixPath('.') has an empty name'."""
    from cedecouple.analysis.sweep import sweep
    from cedecouple.errors import OutputFileError
    model = loads(CONSTANT_OUTPUTS, "osc.yaml").compile()
    with pytest.raises(OutputFileError, match=rf"^{re.escape(out)}: is a directory, not a regular file"):
        sweep(model, grid={"spring.c": [100.0, 200.0]}, out=out, force=True)


def test_an_empty_file_name_is_a_file_name_error():
    from cedecouple.errors import FileNameError
    from cedecouple.simulate.result import Result
    run = loads(CONSTANT_OUTPUTS, "osc.yaml").compile().simulate()
    with pytest.raises(FileNameError, match=r"Result.to_csv: path must be a file name, got an empty text ''"):
        run.to_csv("")
    with pytest.raises(FileNameError, match=r"Result.from_csv: path must be a file name, got an empty"):
        Result.from_csv("")


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    """An optimisation's JSON and a sensitivity's JSON of the constant-output oscillator."""
    import cedecouple as cd
    folder = tmp_path_factory.mktemp("saved")
    model = loads(CONSTANT_OUTPUTS, "osc.yaml").compile()
    cd.optimize([model], vary={"spring.c": (50.0, 200.0)}, minimize="peak_twice_mass", max_iter=2,
                progress=False, out=folder / "opt.json")
    model.sensitivities(metrics=["peak_five", "peak_twice_mass"], wrt=["body.m", "spring.c"]) \
        .write(folder / "sens.json")
    return folder


def _edited(folder, name, edit, tmp_path):
    data = json.loads((folder / name).read_text())
    edit(data)
    (tmp_path / name).write_text(json.dumps(data))
    return tmp_path / name


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["history"][0]["design"].clear(),
     "entry 'history[0].design' has no design variable 'spring.c' (the optimum's: spring.c)"),
    (lambda d: d["units"]["design"].update({"spring.c": ["N/m"]}),
     "entry 'units.design.spring.c' must be text, got ['N/m']"),
    (lambda d: d.update(iterations="2"), "entry 'iterations' must be a whole number, got '2'"),
    (lambda d: d["bounds"].update({"spring.c": [50.0]}),
     "entry 'bounds.spring.c' must be a list of two numbers, got [50.0]"),
    (lambda d: d.pop("metrics_initial"),
     "the file has no 'metrics_initial' (a mapping of names to mappings of names to numbers)"),
    (lambda d: d["history"][1].pop("objective"), "entry 'history[1]' has no 'objective' (a number)"),
])
def test_an_edited_optimisation_file_is_a_result_file_error_naming_the_entry(saved, tmp_path, edit,
                                                                               message, capsys):
    """OptimizationResult.read checked only that the top-level keys were there: a design
    that an iterate lacks, a unit that is a list, a count that is text read back, and
    report(), repr() or 'cedecouple plot' ended in a KeyError, AttributeError or TypeError."""
    from cedecouple.analysis.design_report import OptimizationResult
    from cedecouple.errors import ResultFileError
    path = _edited(saved, "opt.json", edit, tmp_path)
    with pytest.raises(ResultFileError) as info:
        OptimizationResult.read(path)
    assert str(info.value) == f"{path}: {message}"
    assert main(["plot", str(path), "-o", str(tmp_path / "o.png")]) == 1
    assert message in capsys.readouterr().err


def test_an_unedited_optimisation_file_reads_back_and_plots(saved, tmp_path):
    from cedecouple.analysis.design_report import OptimizationResult
    back = OptimizationResult.read(saved / "opt.json")
    assert back.to_dict() == json.loads((saved / "opt.json").read_text())
    assert "spring.c" in back.report() and back.plot(tmp_path / "o.png") == tmp_path / "o.png"


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(wrt="body.m"), "entry 'wrt' must be a list of texts, got 'body.m'"),
    (lambda d: d["gradient"]["peak_five"].pop("spring.c"),
     "entry 'gradient' has no d peak_five / d spring.c (a value for each metric and each of 'wrt')"),
    (lambda d: d["units"]["metrics"].update(peak_five=1), "entry 'units.metrics.peak_five' must be text, got 1"),
    (lambda d: d["metrics"].update(peak_five=True), "entry 'metrics.peak_five' must be a number, got True"),
])
def test_an_edited_sensitivity_file_is_a_result_file_error_naming_the_entry(saved, tmp_path, edit, message):
    """'wrt' as one text was read as a list of its letters (then a KeyError), a unit that
    is a number read back and table() raised a TypeError, true was read as 1.0."""
    from cedecouple.analysis.sensitivity_result import Sensitivities
    from cedecouple.errors import ResultFileError
    path = _edited(saved, "sens.json", edit, tmp_path)
    with pytest.raises(ResultFileError) as info:
        Sensitivities.read(path)
    assert str(info.value) == f"{path}: {message}"
    back = Sensitivities.read(saved / "sens.json")
    assert back.gradient["peak_twice_mass"]["body.m"] == pytest.approx(2.0, abs=1e-12)


@pytest.mark.parametrize("entry, value, message", [
    ("units", {"body.s": ["m"]}, "entry 'units.body.s' must be text, got ['m']"),
    ("metrics", {"peak_five": [5]}, "entry 'metrics.peak_five' must be a number, got [5]"),
    ("plot_names", [["five"]], "entry 'plot_names[0]' must be text, got ['five']"),
])
def test_an_edited_result_sidecar_is_a_result_file_error_naming_the_entry(tmp_path, entry, value, message):
    """A unit that is a list in the sidecar read back, and Result.plot() ended in
    'TypeError: unhashable type: list' (a metric that is a list: in summary())."""
    from cedecouple.errors import ResultFileError
    from cedecouple.simulate.result import Result
    run = loads(CONSTANT_OUTPUTS, "osc.yaml").compile().simulate()
    run.to_csv(tmp_path / "run.csv")
    side = tmp_path / "run.csv-metadata.json"
    meta = json.loads(side.read_text())
    meta[entry].update(value) if isinstance(value, dict) else meta.update({entry: value})
    side.write_text(json.dumps(meta))
    with pytest.raises(ResultFileError) as info:
        Result.read(tmp_path / "run.csv")
    assert str(info.value) == f"{side}: {message}"


def test_a_sweep_heat_map_with_a_point_at_infinity_is_drawn_by_index():
    """A 2-D sweep one of whose grid values is inf (its points fail) ended plot() in
    'ValueError: x and y arguments to pcolormesh cannot have non-finite values'; that
    axis is now drawn by the points' indices, labelled with their values."""
    from cedecouple.analysis.sweep import sweep
    model = loads(CONSTANT_OUTPUTS, "osc.yaml").compile()
    res = sweep(model, grid={"spring.c": [math.inf, 100.0, 400.0], "body.m": [1.0, 4.0]},
                metrics=["peak_twice_mass"])
    assert len(res.failed) == 2
    ax = res.plot().axes[0]
    assert [t.get_text() for t in ax.get_yticklabels()] == ["inf", "100", "400"]
    assert ax.get_xscale() == "linear" and ax.get_yscale() == "linear"
    cells = ax.collections[0].get_array().reshape(3, 2)
    assert np.ma.getmaskarray(cells)[0].all() and list(cells[1]) == list(cells[2]) == [2.0, 8.0]


KS_SPRING = """\
name: osc
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: 100 N/m}
  body: {type: Mass, m: 1 kg, s0: 0.1 m}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, body.flange_a]
outputs:
  f: {expr: -wall.flange.f, unit: N}
metrics:
  smooth: {ks_max: f, sharpness: SHARPNESS}
simulation: {t_end: 1 s, dt: 1 ms, rtol: 1e-10, atol: 1e-12}
"""


def test_a_smooth_maximum_too_sharp_to_integrate_is_an_error_naming_it():
    """ks_max with sharpness 1e10 (1/N) on a 10 N force: the spike of exp(rho f) was
    stepped over, the time mean was 0 and the run ended in 'ValueError: math domain
    error' (simulate and sensitivity alike). With sharpness 1 it is
    log((1/T) int exp(f) dt), f = -10 cos(10 t) (the spring pulls the wall), T = 1 s."""
    from scipy.integrate import quad
    from cedecouple.errors import ModelError
    model = loads(KS_SPRING.replace("SHARPNESS", "1e10"), "osc.yaml").compile()
    with pytest.raises(ModelError, match=r"metric 'smooth': with sharpness 1e\+10 its time mean of "
                                         r"exp\(sharpness \* f\) is 0.*give a smaller one.*or use \{max: f\}"):
        model.simulate()
    mean = quad(lambda t: math.exp(-10 * math.cos(10 * t)), 0, 1, limit=200, epsabs=1e-13)[0]
    smooth = loads(KS_SPRING.replace("SHARPNESS", "1"), "osc.yaml").compile().simulate().metrics["smooth"]
    assert smooth == pytest.approx(math.log(mean), abs=1e-6)


NAN_OUTPUT = KS_SPRING.replace("f: {expr: -wall.flange.f, unit: N}", 'root: {expr: "sqrt(body.s) * 1", unit: m^0.5}') \
    .replace("smooth: {ks_max: f, sharpness: SHARPNESS}", "early: {min: root, window: [10 ms, 100 ms]}\n  top: {max: root}")


def test_an_extremum_of_an_output_that_turns_nan_is_taken_where_it_is_finite():
    """sqrt(body.s) is NaN once the mass swings past 0 (t = 0.157 s): a max or min metric
    of it, even over a window where it is finite, ended the run in 'integration failed
    ... Likely cause: a very stiff or discontinuous force', the NaN rate of its located
    extremum integrated. The run goes on (the output warns), the window's minimum is
    sqrt(0.1 cos(1)) at 0.1 s, the run's maximum sqrt(0.1) at t = 0, and d min / d c is
    that of the closed form s = 0.1 cos(sqrt(c / m) t)."""
    from cedecouple.errors import OutputWarning
    model = loads(NAN_OUTPUT, "osc.yaml").compile()
    with pytest.warns(OutputWarning, match=r"output 'root' is not finite \(nan\) first at t = 0.158 s"):
        metrics = model.simulate().metrics
    assert metrics["early"] == pytest.approx(math.sqrt(0.1 * math.cos(1.0)), abs=1e-9)
    assert metrics["top"] == pytest.approx(math.sqrt(0.1), abs=1e-12)
    S = model.sensitivities(metrics=["early"], wrt=["spring.c"])
    x, t, c, m = math.sqrt(0.1 * math.cos(1.0)), 0.1, 100.0, 1.0
    closed = 0.1 * -math.sin(1.0) * t / (2 * math.sqrt(c * m)) / (2 * x)
    assert S.gradient["early"]["spring.c"] == pytest.approx(closed, rel=1e-6)


def test_an_absolute_tolerance_too_loose_to_be_right_is_refused():
    """atol had no upper limit: 'atol: 1' on the oscillator gave a peak wall force of
    7.01 N instead of 10 N (atol 1e10: 1.42 N), on the hydraulic paper model a pull peak
    65 times too large. MAX_ATOL = 1e-3, as MAX_RTOL bounds rtol: at the limit the peak
    is the closed form's 10 N to 2.3 % (1.4 % with rtol at MAX_RTOL)."""
    from cedecouple.simulate.settings import MAX_ATOL
    text = KS_SPRING.replace("SHARPNESS", "1").replace("atol: 1e-12", "atol: 0.01")
    with pytest.raises(YamlError) as info:
        loads(text, "osc.yaml")
    assert (info.value.line, info.value.key) == (13, "simulation.atol")
    assert "atol = 0.01 is above the loosest accepted tolerance MAX_ATOL = 0.001" in str(info.value)
    model = loads(KS_SPRING.replace("SHARPNESS", "1"), "osc.yaml").compile()
    with pytest.raises(ParameterError, match=r"^atol = 1 is above the loosest accepted tolerance MAX_ATOL"):
        model.simulate(atol=1.0)
    peak = model.simulate(atol=MAX_ATOL, rtol=1e-6, metrics={"peak": {"max": "f"}}).metrics["peak"]
    assert peak == pytest.approx(10.0, rel=3e-2)


INITIAL = KS_SPRING.replace("SHARPNESS", "1") + "initial:\n  free: [body.s]\n  equations: [EQUATION]\n"


@pytest.mark.parametrize("equation, message", [
    ("'body.s = spring.c'", "its left side has dimension m (length) and its right side N/m (stiffness, kg/s^2)"),
    ("'der(body.v) = body.s'", "its left side has dimension m/s^2 (acceleration) and its right side m (length)"),
    ("'body.s = time'", "its left side has dimension m (length) and its right side s (time)"),
])
def test_an_initial_equation_of_two_dimensions_is_an_error_at_its_line(equation, message, tmp_path, capsys):
    """'body.s = spring.c' was solved as it stood: the body started 100 m away."""
    path = tmp_path / "osc.yaml"
    path.write_text(INITIAL.replace("EQUATION", equation))
    with pytest.raises(DimensionError, match=re.escape(f"initial equation {equation}: {message}")):
        loads(path.read_text(), "osc.yaml").compile()
    assert main(["validate", str(path)]) == 1
    assert capsys.readouterr().err.startswith(
        f"cedecouple: error: {path}:16: initial.equations: initial equation {equation}: {message}")


def test_an_initial_guess_of_another_dimension_is_an_error_and_a_good_one_is_the_start():
    """A guess was checked when a quantity ('1 kg' for a position), not when an expression
    of parameters ('spring.c'); one of the right dimension is Newton's first iterate, and
    spring.s_rel = 2 cm starts the body at 0.02 m: s = 0.02 cos(10 t)."""
    text = INITIAL.replace("EQUATION", "'spring.s_rel = 0.02'")
    with pytest.raises(DimensionError, match=r"initial guess 'body.s' 'spring.c' has dimension N/m "
                                             r"\(stiffness, kg/s\^2\), expected m \(length\)"):
        loads(text + "  guess: {body.s: spring.c}\n", "osc.yaml").compile()
    model = loads(text + "  guess: {body.s: 2 * spring.s_rel0 + 1e-3}\n", "osc.yaml").compile()
    run = model.simulate(metrics={"end": {"final": "body.s"}})
    assert run["body.s"][0] == pytest.approx(0.02, abs=1e-15)
    assert run.metrics["end"] == pytest.approx(0.02 * math.cos(10.0), abs=1e-9)


DRIVEN = """\
name: driven
inputs:
  F: {start: 2}
components:
  body: {type: Mass, m: 1 kg}
  push: {type: SignalForce}
connections:
  - [push.flange, body.flange_a]
  - [F, push.f]
simulation: {t_end: 0.5 s, dt: 10 ms, rtol: 1e-10, atol: 1e-12}
"""


def test_an_input_table_of_quantities_is_read_in_si_and_a_bad_value_is_named():
    """A table of quantities, (["0 s", "500 ms"], ["1 N", "2 N"]), ended in numpy's
    'ValueError: could not convert string to float'; True was taken as 1 N and NaN ended
    in a failed integration blamed on a stiff force. The quantities are SI (the push
    rising from 1 N to 2 N over 0.5 s moves the 1 kg body t^2/2 + t^3/3 = 1/6 m), the
    others are refused naming the input."""
    model = loads(DRIVEN, "driven.yaml").compile()
    for table in ((["0 s", "500 ms"], ["1 N", "2 N"]), ([0.0, 0.5], [1.0, 2.0])):
        end = model.simulate(inputs={"F": table})["body.s"][-1]
        assert end == pytest.approx(0.5**2 / 2 + 0.5**3 / 3, abs=1e-9)
    for signal, message in [(True, "input 'F': a boolean (True) is not a signal value"),
                            (math.nan, "input 'F': the value nan is not finite"),
                            (([0, 0.5], [[1], 2]), "input 'F': expected a function of time, a number, "
                                                   "a table (times, values) or (times, values, rates) of numbers")]:
        with pytest.raises(ParameterError, match=re.escape(message)):
            model.simulate(inputs={"F": signal})
    with pytest.raises(DimensionError, match=r"input 'F': time '0 N' has dimension .*expected s"):
        model.simulate(inputs={"F": (["0 N", "0.5 s"], [1, 2])})


def test_a_result_table_whose_time_goes_back_is_refused_naming_the_line(tmp_path):
    """Two lines of a result CSV swapped (or a time edited) read back: at() interpolated
    over the out-of-order times (numpy's interp assumes them increasing) and the plots
    drew the run backwards. An event's two sides share one time: that still reads."""
    from cedecouple.errors import ResultFileError
    from cedecouple.simulate.result import Result
    run = loads(CONSTANT_OUTPUTS, "osc.yaml").compile().simulate()
    run.to_csv(tmp_path / "run.csv")
    lines = (tmp_path / "run.csv").read_text().split("\n")
    assert Result.read(tmp_path / "run.csv").at("body.s", 0.0305) == pytest.approx(run.at("body.s", 0.0305), abs=0)
    lines[5], lines[9] = lines[9], lines[5]  # t = 4 ms and 8 ms
    (tmp_path / "run.csv").write_text("\n".join(lines))
    with pytest.raises(ResultFileError, match=re.escape(
            f"{tmp_path / 'run.csv'}: not a result table: its time ('time', the first column) is 0.005 "
            "on line 7, after 0.008: the times of a run are finite and never go back")):
        Result.read(tmp_path / "run.csv")
