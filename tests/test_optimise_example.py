"""An optimum is true: re-simulated independently with output every 10 us at tight
tolerance, its constraints hold and its objective is what the optimiser reported.

The optimiser steers on located maxima of the continuous trajectory; the check reads the
largest output sample of a run on a 10 us grid (no located extrema), so it would catch an
optimum that only holds between the samples of the optimiser's grid (the forward-stop
pull peak is a spike shorter than a millisecond). The default-run check optimises one
scenario and samples the fine grid around the peaks; the slow ones re-check
examples/optimise_hydraulic.py and the README's ``cedecouple optimize`` command over
whole runs.
"""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import cedecouple
from cedecouple.analysis.optimize import Scenario, optimize
from cedecouple.cli.main import main as cli
from cedecouple.io.yamlio import simulation_options
from cedecouple.simulate.extrema import located_extremum

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "models" / "paper"
FINE = 1e-5  # s: output step of the independent runs
AGREE = 1e-3  # relative: reported vs fine-grid values
PEAKS = {"peak_push": {"max": "push_force"}, "peak_pull": {"max": "flange_force"}}


def fine_maxima(model, params, t_end, around=None, **options) -> dict[str, float]:
    """Largest samples of push_force, flange_force and the stroke on a run with output
    every 10 us (over the whole run, or only within 1 ms of each time in ``around``, on
    top of a 0.5 ms grid), rtol 1e-11."""
    if around is None:
        t = np.linspace(0.0, t_end, int(round(t_end / FINE)) + 1)
    else:
        fine = [np.arange(max(0.0, c - 1e-3), min(t_end, c + 1e-3), FINE) for c in around]
        t = np.unique(np.concatenate([np.linspace(0.0, t_end, int(round(t_end / 5e-4)) + 1), *fine]))
    r = model.simulate(params=params, t_eval=t, rtol=1e-11, atol=1e-13, metrics={}, **options)
    return {"peak_push": float(np.max(r["push_force"])), "peak_pull": float(np.max(r["flange_force"])),
            "max_stroke": float(np.max(r["stroke"]))}


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_an_optimum_holds_on_a_fine_grid(solver):
    """One scenario (small object, 70 ms, until 0.46 s), the orifice radius as design:
    the least push peak with the pull peak at most 60 N; the constraint is active (by
    either solver)."""
    system = cedecouple.load(PAPER / "hydraulic_small_object.yaml")
    model = system.compile()
    options = simulation_options(system, t_end=0.46, rtol=1e-9, atol=1e-11)
    sc = Scenario(model, {"dead_time": 0.07}, options, name="70ms", metrics=PEAKS)
    res = optimize([sc], vary={"orifice_radius": (0.007, 0.0095)}, minimize="peak_push",
                   subject_to=["peak_pull <= 60"], max_iter=15, progress=False, solver=solver)
    assert res.success, res.report()
    reported = res.metrics["70ms"]
    assert reported["peak_pull"] == pytest.approx(60.0, rel=AGREE)  # active: the check means something
    params = {"dead_time": 0.07, **res.optimum}
    run = model.simulate(params=params, **options)
    times = [located_extremum(run, name).time for name in ("push_force", "flange_force")]
    fine = fine_maxima(model, params, 0.46, around=times)
    assert fine["peak_pull"] <= 60.0 * (1 + AGREE)
    for name in PEAKS:
        assert fine[name] == pytest.approx(reported[name], rel=AGREE), name


def _example():
    spec = importlib.util.spec_from_file_location("optimise_hydraulic", ROOT / "examples" / "optimise_hydraulic.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_the_example_optimum_holds_on_a_fine_grid():
    ex = _example()
    scenarios = ex.scenarios()
    res = ex.solve(scenarios)
    assert res.success, res.report()
    for sc in scenarios:
        t_end = sc.options["t_end"]
        fine = fine_maxima(sc.model, {**sc.params, **res.optimum}, t_end)
        assert fine["peak_pull"] <= ex.PULL_LIMIT * (1 + AGREE), sc.name
        for name in PEAKS:
            assert fine[name] == pytest.approx(res.metrics[sc.name][name], rel=AGREE, abs=1e-3), (sc.name, name)


@pytest.mark.slow
def test_the_readme_optimum_holds_on_a_fine_grid(tmp_path):
    out = tmp_path / "optimum.json"
    command = ["optimize", str(PAPER / "hydraulic_small_object.yaml"), "--each", "dead_time=70ms,10ms",
               "--vary", "orifice_radius=3mm:15mm", "gas_preload=500Pa:200kPa", "--minimize", "peak_push_force",
               "--subject-to", "max_stroke <= 0.02", "--json", str(out)]
    shown = "cedecouple optimize models/paper/hydraulic_small_object.yaml --each dead_time=70ms,10ms"
    assert shown in (ROOT / "README.md").read_text(encoding="utf-8")  # the command the README shows
    assert cli(command) == 0
    res = json.loads(out.read_text())
    model = cedecouple.load(PAPER / "hydraulic_small_object.yaml").compile()
    for dt in (0.07, 0.01):
        scenario = next(name for name in res["metrics"] if f"dead_time={dt * 1e3:.0f}ms" in name)
        fine = fine_maxima(model, {"dead_time": dt, **res["optimum"]}, 0.55)
        reported = res["metrics"][scenario]
        assert fine["max_stroke"] <= 0.02 * (1 + AGREE)
        assert fine["max_stroke"] == pytest.approx(reported["max_stroke"], rel=AGREE)
        assert fine["peak_push"] == pytest.approx(reported["peak_push_force"], rel=AGREE)
