"""Faults found by the audit of the analysis layer (sweeps, optimisation, the sensitivity
command's --check), each against a closed form, a plain run or a round trip."""

from pathlib import Path

import numpy as np

import cedecouple as cd
from cedecouple.analysis.design_space import scaled, unscaled
from cedecouple.analysis.optimize import optimize

ROOT = Path(__file__).resolve().parents[1]
OSCILLATOR = ROOT / "models" / "examples" / "oscillator.yaml"


def test_the_scaled_design_maps_its_ends_onto_the_bounds_exactly():
    # lo + 1 (hi - lo) is 0.9000000000000001 for (0.3, 0.9): past a declared max of 0.9
    for lo, hi in [(0.3, 0.9), (0.03, 0.45), (300.0, 900.0), (500.0, 2e5), (1e-3, 0.37)]:
        lo_, hi_ = np.array([lo]), np.array([hi])
        assert unscaled([1.0], lo_, hi_)[0] == hi and unscaled([0.0], lo_, hi_)[0] == lo
        for u in np.linspace(0, 1, 101):
            x = unscaled([u], lo_, hi_)[0]
            assert lo <= x <= hi
            assert abs(scaled(x, lo_, hi_)[0] - u) <= 1e-12


def test_an_optimum_at_a_bound_that_is_the_parameters_declared_max(tmp_path):
    """The oscillator's lowest point falls with the stiffness (less damping ratio): the
    optimum is the upper bound, 0.9 kN/m, also the parameter's declared max. The
    evaluation at the bound was 900.0000000000001 N/m, refused (a failed IPOPT
    evaluation and a traceback), and the run ended inside, at 899.995 N/m."""
    text = OSCILLATOR.read_text().replace(
        "  stiffness: 400 N/m", "  stiffness: {value: 400 N/m, min: 0.3 kN/m, max: 0.9 kN/m}")
    path = tmp_path / "oscillator.yaml"
    path.write_text(text)
    model = cd.load(path).compile()
    res = optimize(model, vary={"stiffness": ("0.3 kN/m", "0.9 kN/m")}, minimize="lowest_position")
    assert res.success
    assert res.optimum["stiffness"] == 900.0 and res.at_bounds == ["stiffness"]
    plain = model.simulate(params={"stiffness": 900.0}, metrics=["lowest_position"])
    assert res.objective == plain.metrics["lowest_position"]  # bit for bit: the same run


def test_a_later_start_that_does_not_simulate_is_summarised_and_the_others_go_on(tmp_path, monkeypatch):
    """The oscillator's final position over 100..600 N/m (docs/analysis.md, "Several
    starts"), its simulation made to fail above 550 N/m: start 5 begins at 573.4 N/m.
    Its SimulationError ended the whole run (the four starts done were lost, the file
    left "running"); now it is a failed start and the best (start 6, 122.9 N/m by the
    closed form) is still found."""
    import cedecouple.analysis.design_evaluator as evaluator
    from cedecouple.analysis.design_report import OptimizationResult
    from cedecouple.errors import SimulationError
    plain = evaluator.DesignEvaluator.scenario

    def failing_above_550(self, k, x):
        if x[0] > 550:
            raise SimulationError(f"made to fail at stiffness {x[0]:.6g}")
        return plain(self, k, x)

    monkeypatch.setattr(evaluator.DesignEvaluator, "scenario", failing_above_550)
    model = cd.load(OSCILLATOR).compile()
    out = tmp_path / "optimum.json"
    res = optimize(model, vary={"stiffness": (100, 600)}, minimize="final_position", starts=8,
                   max_iter=30, out=out)
    assert res.start == 6 and abs(res.optimum["stiffness"] - 122.894) < 1e-3
    failed = [row for row in res.starts if row["status"].startswith("start failed")]
    assert [row["start"] for row in failed] == [5] and "made to fail at stiffness 573.378" in failed[0]["status"]
    assert not failed[0]["feasible"] and np.isnan(failed[0]["objective"])
    back = OptimizationResult.read(out)  # the file is the final result, and reads back
    assert back.status == res.status and back.optimum == res.optimum and len(back.starts) == 8
    assert "start 5: objective nan, not solved, start failed: SimulationError" in back.report()
