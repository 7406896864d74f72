"""Model.check_accuracy and `simulate --check`: a run's metrics against a reference run
with tighter tolerances and a finer grid, checked against the damped oscillator's closed
form."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.analysis.accuracy import MetricAccuracy, reference_settings
from cedecouple.cli.main import main
from cedecouple.errors import ParameterError
from cedecouple.simulate.settings import MAX_OUTPUT_POINTS, MIN_RTOL

OSCILLATOR = Path(__file__).resolve().parents[1] / "models/examples/oscillator.yaml"
A, SIGMA, W0 = 0.01, 1.0, 20.0  # release [m], d / 2m [1/s], sqrt(k / m) [rad/s]
WD = math.sqrt(W0 ** 2 - SIGMA ** 2)


def position(t: float) -> float:
    """The oscillator released from rest at A: x(t) [m]."""
    return A * math.exp(-SIGMA * t) * (math.cos(WD * t) + SIGMA / WD * math.sin(WD * t))


EXACT = {"lowest_position": -A * math.exp(-SIGMA * math.pi / WD), "final_position": position(2.0)}


@pytest.fixture(scope="module")
def oscillator():
    return cd.load(OSCILLATOR).compile()


@pytest.mark.parametrize("rtol", [1e-5, 1e-6, 1e-7, 1e-8])
def test_the_difference_to_the_reference_estimates_the_true_error(oscillator, rtol):
    """The located minimum and the final value against their closed forms: the reported
    difference is the run's true error within a factor 2.5 (ratios 0.89-1.81 measured),
    and the reference is the closer of the two."""
    report = oscillator.check_accuracy(rtol=rtol, atol=rtol / 100)
    for m in report.metrics:
        if m.name in EXACT:
            true_error = abs(m.value - EXACT[m.name])
            assert 0.4 <= true_error / abs(m.difference) <= 2.5, (m.name, true_error, m.difference)
            assert abs(m.reference - EXACT[m.name]) < true_error


def test_the_reference_is_the_run_it_names(oscillator):
    report = oscillator.check_accuracy()
    assert report.run == oscillator.simulation_settings()
    assert report.reference_run["rtol"] == report.run["rtol"] / 100
    assert report.reference_run["dt"] == report.run["dt"] / 4
    reference = oscillator.simulate(**report.reference_run).metrics
    assert {m.name: m.reference for m in report.metrics} == reference
    run = oscillator.simulate()
    assert {m.name: m.value for m in report.metrics} == run.metrics
    again = oscillator.check_accuracy(result=run)
    assert again.metrics == report.metrics and again.worst.name == report.worst.name
    assert report.worst.relative == max(m.relative for m in report.metrics)


def test_reference_grids_and_tolerances():
    base = {"rtol": 1e-8, "atol": 1e-10}
    assert reference_settings({**base, "t_end": 1.0, "n_out": 11})["n_out"] == 41
    assert reference_settings({**base, "t_end": 1.0, "dt": 0.1}, refine=2)["dt"] == 0.05
    grid = reference_settings({**base, "t_eval": [0.0, 0.1, 0.3]})["t_eval"]
    np.testing.assert_allclose(grid, [0, 0.025, 0.05, 0.075, 0.1, 0.15, 0.2, 0.25, 0.3], atol=1e-15)
    tight = reference_settings({"rtol": 1e-13, "atol": 1e-15, "t_end": 1.0})
    assert tight["rtol"] == MIN_RTOL and tight["atol"] == 1e-17 and tight["n_out"] == 2001
    fitted = reference_settings({**base, "t_end": 1.0, "n_out": MAX_OUTPUT_POINTS // 2})
    assert fitted["n_out"] <= MAX_OUTPUT_POINTS and fitted["n_out"] > MAX_OUTPUT_POINTS // 2
    model = cd.load(OSCILLATOR).compile()
    for bad in (1.0, math.nan, math.inf, "x", True):  # nan used to be blamed on rtol
        with pytest.raises(ParameterError, match="factor must be a finite number > 1"):
            model.check_accuracy(factor=bad)
    for bad in (0, 2.5, True):
        with pytest.raises(ParameterError, match="refine must be a whole number >= 1"):
            model.check_accuracy(refine=bad)


def test_relative_differences_of_undefined_and_zero_metrics():
    assert MetricAccuracy("e", math.nan, math.nan).relative == 0.0  # fired in neither run
    assert MetricAccuracy("e", 0.3, math.nan).relative == math.inf  # fired in one only
    assert MetricAccuracy("z", 0.0, 0.0).relative == 0.0
    assert MetricAccuracy("z", 1e-20, 0.0).relative == math.inf
    assert MetricAccuracy("x", 1.5, 2.0).relative == 0.25


def test_simulate_check_prints_and_writes_the_accuracy(oscillator, tmp_path, capsys):
    out = tmp_path / "run.json"
    assert main(["simulate", str(OSCILLATOR), "--check", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "against a reference at rtol 1e-10, atol 1e-12" in text
    assert "worst: energy_left" in text
    saved = json.loads(out.read_text())["accuracy"]
    from cedecouple.cli.common import simulate_args
    from types import SimpleNamespace
    system = cd.load(OSCILLATOR)
    kwargs = simulate_args(system, SimpleNamespace())
    report = oscillator.check_accuracy(**kwargs)
    for m in report.metrics:
        assert saved["metrics"][m.name]["reference"] == m.reference
        assert saved["metrics"][m.name]["relative"] == m.relative


def test_simulate_check_needs_metrics(tmp_path, capsys):
    path = tmp_path / "plain.yaml"
    text = OSCILLATOR.read_text()
    path.write_text(text[:text.index("metrics:")] + text[text.index("simulation:"):])
    assert main(["simulate", str(path), "--check", "-q"]) == 1
    assert "no metrics to check" in capsys.readouterr().err


def lowest_position_by_stiffness() -> float:
    """d/dk of the first trough -A exp(-sigma pi / w_d), w_d = sqrt(k / m - sigma^2) [m / (N/m)]."""
    return EXACT["lowest_position"] * SIGMA * math.pi / WD ** 2 / (2 * 1.0 * WD)


@pytest.mark.parametrize("rtol", [1e-5, 1e-6, 1e-7, 1e-8])
def test_the_gradient_difference_estimates_the_true_gradient_error(oscillator, rtol):
    """d lowest_position / d stiffness against its closed form: the reported difference is
    the true error within a factor 2.5 (0.81-1.81 measured), the reference the closer."""
    report = oscillator.check_accuracy(rtol=rtol, atol=rtol / 100, wrt=["stiffness"])
    g = next(g for g in report.gradients if g.metric == "lowest_position")
    true_error = abs(g.value - lowest_position_by_stiffness())
    assert 0.4 <= true_error / abs(g.value - g.reference) <= 2.5
    assert abs(g.reference - lowest_position_by_stiffness()) < true_error
    # with two directions (in CVODES's error test) the steps differ: the run may be far
    # closer than its estimate (rtol 1e-7: 4e-14 against 1.3e-12), never much further
    report = oscillator.check_accuracy(rtol=rtol, atol=rtol / 100, wrt=["stiffness", "mass"])
    g = next(g for g in report.gradients if (g.metric, g.parameter) == ("lowest_position", "stiffness"))
    assert abs(g.value - lowest_position_by_stiffness()) <= 2.5 * abs(g.value - g.reference)
    # relative to the metric's largest d/d ln p; the values as check_accuracy without wrt
    scale = max(abs(h.reference) * h.magnitude for h in report.gradients if h.metric == "lowest_position")
    assert g.relative == pytest.approx(abs(g.value - g.reference) * 400.0 / scale, rel=1e-12)
    assert [m.reference for m in report.metrics] == pytest.approx(
        [m.reference for m in oscillator.check_accuracy(rtol=rtol, atol=rtol / 100).metrics], rel=1e-9)


def test_sensitivity_check_on_the_command_line(oscillator, tmp_path, capsys):
    out = tmp_path / "grad.json"
    assert main(["sensitivity", str(OSCILLATOR), "--wrt", "stiffness", "--check", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "d lowest_position / d stiffness" in text and "worst gradient:" in text
    saved = json.loads(out.read_text())["accuracy"]["gradients"]["lowest_position"]["stiffness"]
    report = oscillator.check_accuracy(wrt=["stiffness"])
    g = next(g for g in report.gradients if g.metric == "lowest_position")
    assert saved["reference"] == pytest.approx(g.reference, rel=1e-12)


def _unit_column(table: str, names) -> dict[str, str]:
    """metric -> the text of the unit column in an accuracy table's metric rows."""
    rows = {}
    for line in table.splitlines():
        words = line.split()
        if words and words[0] in names and len(words) in (4, 5):
            rows[words[0]] = words[3] if len(words) == 5 else ""
    return rows


def test_the_accuracy_tables_name_each_metric_unit(oscillator, capsys):
    """The unit column of check_accuracy().table(), of `sensitivity --check` and of a
    Result's summary hold the units `simulate --check` prints (they were blank)."""
    from cedecouple.cli.common import metric_units
    from cedecouple.simulate.plotting import format_quantity
    units = metric_units(oscillator, oscillator.units)
    assert units["lowest_position"] == "m" and units["early_peak_speed"] == "m/s"
    assert _unit_column(oscillator.check_accuracy().table(), units) == units
    assert main(["sensitivity", str(OSCILLATOR), "--wrt", "stiffness", "--check"]) == 0
    accuracy = capsys.readouterr().out.split("accuracy of")[1].split("  gradient")[0]
    assert _unit_column(accuracy, units) == units
    run = oscillator.simulate()
    assert run.metric_units == units
    summary = dict(run.summary())
    assert summary["lowest_position"] == format_quantity(run.metrics["lowest_position"], "m")


def test_no_negative_zero_in_the_accuracy_table():
    """As the sensitivity table (docs/analysis.md: 'a zero is printed as 0, never -0');
    `sensitivity --check` printed 'd max_stroke / d dead_time  -0  -0'."""
    from cedecouple.analysis.accuracy import AccuracyReport, GradientAccuracy
    settings = {"rtol": 1e-8, "atol": 1e-10, "n_out": 11}
    report = AccuracyReport("m", settings, settings, (MetricAccuracy("x", -0.0, -0.0),),
                            (GradientAccuracy("x", "p", -0.0, -0.0, 1.0, 0.0),))
    lines = report.table().splitlines()
    metric = next(line.split() for line in lines if line.startswith("  x "))
    gradient = next(line.split() for line in lines if line.startswith("  d x / d p "))
    assert metric[1:3] == ["0", "0"] and gradient[5:7] == ["0", "0"]


def test_a_gradient_of_noise_is_measured_against_what_the_run_resolves():
    """A metric that does not depend on the parameter (the hydraulic stroke on its end-stop
    against the dead time: 3e-23 in the run, 8e-25 in the reference) used to be reported
    39 off, relative to its own largest entry, itself noise; the scale is at least
    |metric| x rtol. A metric that does depend keeps its largest d/d ln p as the scale."""
    from types import SimpleNamespace
    from cedecouple.analysis.accuracy import _gradient_report

    def sens(stroke_grad, force_grad):
        return SimpleNamespace(values={"stroke": 0.02, "force": 50.0},
                               gradient={"stroke": {"T": stroke_grad}, "force": {"T": force_grad}},
                               wrt=["T"], result=SimpleNamespace(parameters={"T": 0.07}), units={})
    run, ref = sens(3.16e-23, 120.0), sens(7.87e-25, 121.0)
    model = SimpleNamespace(name="m", sensitivities=lambda *a, **k: ref)
    report = _gradient_report(model, {}, None, ["T"], run, {"rtol": 1e-8}, {"rtol": 1e-10})
    by_metric = {g.metric: g for g in report.gradients}
    assert by_metric["stroke"].scale == pytest.approx(0.02 * 1e-8)
    assert by_metric["stroke"].relative < 1e-12
    assert by_metric["force"].scale == pytest.approx(121.0 * 0.07)
    assert by_metric["force"].relative == pytest.approx(1.0 / 121.0)


PAPER = Path(__file__).resolve().parents[1] / "models/paper/hydraulic_small_object.yaml"
WRT = ["dead_time", "orifice_radius", "gas_preload"]


def test_the_paper_models_estimates_against_a_much_tighter_finer_run():
    """sensitivity --check on the hydraulic paper model against rtol 1e-12 with output
    every 10 us: each estimate within a factor 3 of its true error (docs/analysis.md:
    0.84-1.2, the detection time 0.35). At 10 us the truth's own gradients of the max
    metrics used to be 3e-6 off (a knot beside the peak, not the located root), so the
    estimates of d peak_gas_pressure looked 4x optimistic against it."""
    model = cd.load(PAPER).compile()
    report = model.check_accuracy(wrt=WRT)
    truth = model.sensitivities(None, WRT, rtol=1e-12, atol=1e-14, dt=1e-5)
    for m in report.metrics:
        true = abs(m.value - truth.values[m.name]) / abs(truth.values[m.name])
        assert true / 3 < m.relative < 3 * true, (m.name, m.relative, true)
    for g in report.gradients:
        true = abs(g.value - truth.gradient[g.metric][g.parameter]) * g.magnitude / g.scale
        if g.relative == 0:  # no dependence at all (the dead time before the detection)
            assert true == 0, (g.metric, g.parameter)
        else:
            assert true / 2 < g.relative < 2 * true, (g.metric, g.parameter, g.relative, true)


def test_a_results_check_runs_at_its_own_settings_and_parameters(oscillator, tmp_path):
    """check_accuracy(result=) of a run saved at other settings and parameters than the
    model's (rtol 1e-6, 41 points over 0.3 s, stiffness 500 N/m) used to compare it with a
    reference at the model's (2 s, dt 1 ms, 400 N/m): the metrics 9.8 and 30 off. Now the
    reference is that of the run's own settings and parameters, as a check of a new run
    at them gives it, bitwise."""
    run = oscillator.simulate(params={"stiffness": "500 N/m"}, t_end=0.3, n_out=41, rtol=1e-6)
    back = cd.Result.read(run.to_csv(tmp_path / "r.csv"))
    fresh = oscillator.check_accuracy(params={"stiffness": 500.0}, t_end=0.3, n_out=41, rtol=1e-6)
    for result in (run, back):
        report = oscillator.check_accuracy(result=result)
        assert report.run == {"t_end": 0.3, "n_out": 41, "rtol": 1e-6, "atol": 1e-10}
        assert report.reference_run["n_out"] == 161 and report.reference_run["rtol"] == 1e-8
        assert report.metrics == fresh.metrics                  # values and references bitwise
        assert report.worst.relative < 1e-4
    # settings and values that agree with the run's are accepted, in any spelling
    again = oscillator.check_accuracy(result=back, params={"stiffness": "0.5 kN/m"}, t_end="0.3",
                                      rtol=1e-6, metrics=["final_position"])
    assert [m.name for m in again.metrics] == ["final_position"]
    assert again.metrics[0] == next(m for m in fresh.metrics if m.name == "final_position")


@pytest.mark.parametrize("given, words", [
    ({"rtol": 1e-8}, r"result= was run with t_end 300 ms, n_out 41, rtol 1e-06, atol 1e-10; the "
                     r"settings given ask for rtol 1e-08"),
    ({"dt": 1e-3}, r"rtol 1e-06, atol 1e-10; the settings given ask for dt 1 ms"),
    ({"params": {"stiffness": 400.0}}, r"result= was run with stiffness = 500 N/m, params= gives "
                                       r"stiffness = 400 N/m"),
    ({"metrics": {"extra": {"final": "body.v"}}}, r"result= has no metric 'extra'"),
])
def test_a_results_check_refuses_settings_and_values_it_was_not_run_with(oscillator, given, words):
    run = oscillator.simulate(params={"stiffness": 500.0}, t_end=0.3, n_out=41, rtol=1e-6)
    with pytest.raises(ParameterError, match=words):
        oscillator.check_accuracy(result=run, **given)


def test_a_check_of_sensitivities_runs_at_their_settings(oscillator):
    """The Sensitivities' run records exact_plan (set by their method) among its settings:
    the check of their gradients runs at the run's settings and parameters without it."""
    S = oscillator.sensitivities(wrt=["stiffness"], params={"stiffness": 500.0}, t_end=0.3, n_out=41)
    assert S.result.settings["exact_plan"] is False
    report = oscillator.check_accuracy(result=S, wrt=["stiffness"])
    fresh = oscillator.check_accuracy(params={"stiffness": 500.0}, t_end=0.3, n_out=41, wrt=["stiffness"])
    assert report.run == fresh.run and report.gradients == fresh.gradients
    with pytest.raises(ParameterError, match=r"no gradient with respect to 'mass' \(its wrt: stiffness\)"):
        oscillator.check_accuracy(result=S, wrt=["mass"])


def test_a_live_result_of_another_model_is_refused(oscillator):
    from conftest import damped_oscillator
    other = damped_oscillator().compile()
    run = other.simulate(t_end=0.3)
    with pytest.raises(ParameterError, match=r"result= was made by model '.*' with fingerprint"):
        oscillator.check_accuracy(result=run)
