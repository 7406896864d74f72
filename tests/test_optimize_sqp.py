"""The SQP solver (optimize(solver="sqp"), CasADi's sqpmethod) against IPOPT and closed
forms: several scenarios (the worst case's epigraph variable, a weighted sum), a problem
without constraints, a false convergence, Ctrl-C and other errors in an evaluation."""

import json
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq, minimize_scalar

import cedecouple as cd
from cedecouple.analysis import optimize as module
from cedecouple.analysis.optimize import Scenario, optimize

from test_multistart import OSC, TIGHT, final_position
from test_optimize import OPTS, SPECS, K, V0

SOLVERS = ["ipopt", "sqp"]
MASSES = (1.0, 1.5)  # kg: the heavier mass strokes further


@pytest.fixture(scope="module")
def launch():
    from test_optimize import model
    return model.__wrapped__()


@pytest.fixture(scope="module")
def oscillator():
    return cd.load(OSC).compile()


def peak_stroke(d, m):
    """The first maximum of the mass m launched at V0 on the spring K and the damper d."""
    z = d / (2 * np.sqrt(K * m))
    r = np.sqrt(1 - z * z)
    return V0 * np.sqrt(m / K) * np.exp(-z / r * np.arctan(r / z))


def _scenarios(model):
    return [Scenario(model, {"mass.m": m}, dict(OPTS, n_out=801), name=f"m={m}", metrics=SPECS) for m in MASSES]


@pytest.mark.parametrize("solver", SOLVERS)
def test_the_worst_case_and_the_weighted_sum_over_two_masses(launch, solver):
    """The least damping whose stroke is at most 70 mm for both masses is the heavier
    one's (worst case of a common objective); the least worst or weighted stroke with the
    damping at most 6 N s/m lies on that bound (the epigraph row of m = 1.5 kg active)."""
    kw = dict(vary={"damper.d": (0.5, 15.0)}, progress=False, solver=solver)
    res = optimize(_scenarios(launch), minimize="damping", subject_to=["stroke <= 0.07"], **kw)
    d_star = brentq(lambda d: peak_stroke(d, MASSES[1]) - 0.07, 0.5, 15.0, xtol=1e-13)
    assert res.success, res.report()
    assert res.optimum["damper.d"] == pytest.approx(d_star, rel=1e-5)
    assert [c["scenario"] for c in res.active_constraints] == ["m=1.5"]
    for worst_case in (True, False):
        res = optimize(_scenarios(launch), minimize="stroke", subject_to=["damping <= 6"],
                       worst_case=worst_case, weights=None if worst_case else [1.0, 3.0], **kw)
        assert res.success, res.report()
        assert res.optimum["damper.d"] == pytest.approx(6.0, rel=1e-6)
        expected = (peak_stroke(6.0, MASSES[1]) if worst_case else
                    peak_stroke(6.0, MASSES[0]) + 3 * peak_stroke(6.0, MASSES[1]))
        assert res.objective == pytest.approx(expected, rel=1e-6)


def test_a_problem_without_constraints_gets_one_free_row_for_sqp(oscillator, monkeypatch):
    """sqpmethod (CasADi 3.8) wrote past its memory on a problem without constraints: the
    test process aborted ("free(): invalid next size") after a solve. It gets one free
    row (never active) and ends at the closed form's local minima; IPOPT gets none."""
    seen, real = [], ca.nlpsol

    def recording(name, plugin, nlp, opts):
        seen.append((plugin, nlp["g"].numel()))
        return real(name, plugin, nlp, opts)
    monkeypatch.setattr(module.ca, "nlpsol", recording)
    kw = dict(vary={"stiffness": (100.0, 600.0)}, minimize="final_position", progress=False)
    for k0 in (130.0, 550.0, 130.0, 550.0):
        res = optimize([Scenario(oscillator, options=TIGHT)], initial={"stiffness": k0}, solver="sqp", **kw)
        k = minimize_scalar(final_position, bounds=(0.9 * k0, 1.1 * k0), method="bounded",
                            options={"xatol": 1e-9}).x
        assert res.converged and res.optimum["stiffness"] == pytest.approx(k, rel=1e-5), res.report()
    optimize([Scenario(oscillator, options=TIGHT)], max_iter=2, **kw)
    assert seen == [("sqpmethod", 1)] * 4 + [("ipopt", 0)]


def test_a_false_convergence_of_sqp_is_not_reported_converged(oscillator):
    """From 400 N/m sqpmethod said Solve_Succeeded at 548.6 N/m, where the final position
    still falls with the stiffness (closed form): after a failed line search its QP stopped
    on multipliers carried over. The result says Not_Stationary, not converged."""
    res = optimize([Scenario(oscillator, options=TIGHT)], vary={"stiffness": (100.0, 600.0)},
                   minimize="final_position", progress=False, solver="sqp")
    k = res.optimum["stiffness"]
    slope = (final_position(1.001 * k) - final_position(0.999 * k)) / (0.002 * k)
    assert abs(slope) * 500.0 / abs(res.objective) > 1.0  # far from stationary in the scaled problem
    assert res.status == "Not_Stationary" and not res.converged and not res.success
    assert "Not_Stationary (not converged, feasible)" in res.report()


@pytest.mark.parametrize("solver", SOLVERS)
def test_ctrl_c_in_an_evaluation_is_an_interrupt_and_nothing_is_simulated_after_it(launch, solver, tmp_path):
    """Ctrl-C in the 5th simulation: sqpmethod passed it on as a RuntimeError ("Error in
    Function::call for 'design' [Sqpmethod]"), no 'interrupted' checkpoint; now it is a
    KeyboardInterrupt, and no design is simulated after it (a line search went on)."""
    real, calls = launch.sensitivities, [0]

    def interrupt_fifth(*args, **kw):
        calls[0] += 1
        if calls[0] == 5:
            raise KeyboardInterrupt
        return real(*args, **kw)
    out = tmp_path / "o.json"
    model = launch
    try:
        model.sensitivities = interrupt_fifth
        with pytest.raises(KeyboardInterrupt, match="holds its last iteration"):
            optimize([Scenario(model, options=OPTS, metrics=SPECS)], vary={"damper.d": (0.5, 15.0)},
                     minimize="damping", subject_to=["stroke <= 0.06"], out=out, progress=False, solver=solver)
    finally:
        del model.sensitivities
    assert calls[0] == 5
    assert json.loads(out.read_text())["status"] == "interrupted"


def test_another_error_in_an_sqp_evaluation_is_raised_as_itself(launch, monkeypatch):
    """A ModelError at a trial design came out of sqpmethod as a RuntimeError naming
    CasADi's Function::call; now as the ModelError."""
    from cedecouple.analysis import design_evaluator
    plain = design_evaluator.DesignEvaluator.scenario

    def refusing(self, k, x):
        if x[0] > 4.0:
            raise cd.errors.ModelError(f"refused d = {x[0]:.6g}")
        return plain(self, k, x)
    monkeypatch.setattr(design_evaluator.DesignEvaluator, "scenario", refusing)
    with pytest.raises(cd.errors.ModelError, match="refused d = "):
        optimize([Scenario(launch, options=OPTS, metrics=SPECS)], vary={"damper.d": (0.5, 15.0)},
                 minimize="damping", subject_to=["stroke <= 0.06"], progress=False, solver="sqp")


def test_an_unknown_sqp_option_is_named(launch):
    """sqpmethod's error ends with its list of suggestions: the message said only 'Use
    print_options() to get a full list of options.'"""
    with pytest.raises(cd.errors.ParameterError, match=r"sqpmethod refused the solver options "
                       r"\['max_iter_lss'\]: Unknown option: max_iter_lss"):
        optimize([Scenario(launch, options=OPTS, metrics=SPECS)], vary={"damper.d": (0.5, 15.0)},
                 minimize="damping", solver="sqp", solver_options={"max_iter_lss": 5})


def test_sqp_starts_keep_the_best_and_the_file_reads_back_and_plots(oscillator, tmp_path):
    """starts=[550, 130] N/m with sqp: the softer start's local minimum (closed form) is
    the deeper and chosen; the result file reads back equal and plots both starts."""
    from cedecouple.analysis.design_report import OptimizationResult
    out = tmp_path / "o.json"
    res = optimize([Scenario(oscillator, options=TIGHT)], vary={"stiffness": (100.0, 600.0)},
                   minimize="final_position", progress=False, solver="sqp", out=out,
                   starts=[{"stiffness": 550.0}, {"stiffness": 130.0}])
    k_best = minimize_scalar(final_position, bounds=(105, 150), method="bounded", options={"xatol": 1e-9}).x
    assert res.start == 2 and res.optimum["stiffness"] == pytest.approx(k_best, rel=1e-5)
    assert [row["status"] for row in res.starts] == ["Solve_Succeeded"] * 2
    back = OptimizationResult.read(out)
    assert back.solver == "sqp" and back.optimum == res.optimum and back.report() == res.report()
    labels = [line.get_label() for line in back.plot().axes[0].get_lines()]
    assert len([label for label in labels if not label.startswith("_")]) == 2  # one line per start
