"""Design optimisation: a known optimum, the gradient IPOPT gets, an infeasible request."""

import copy
import os

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import brentq

import cedecouple as cd
from cedecouple.library import Damper, Fixed, Mass, Spring
from cedecouple.analysis.optimize import Scenario, design_problem, optimize, parse_constraint

from conftest import value_of


M, K, V0 = 1.0, 100.0, 1.0
OPTS = dict(t_end=0.4, n_out=4001, rtol=1e-10, atol=1e-12)
SPECS = {"stroke": {"max": "mass.s"}, "damping": {"final": "damping"}}


@pytest.fixture(scope="module")
def model():
    """A mass launched at V0 from a wall, held by a spring and a damper."""
    s = cd.System("launch")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=K))
    s.add("damper", Damper(d=2.0))
    s.add("mass", Mass(m=M, v0=V0))
    for a, b in [("wall.flange", "spring.flange_a"), ("wall.flange", "damper.flange_a"),
                 ("spring.flange_b", "mass.flange_a"), ("damper.flange_b", "mass.flange_a")]:
        s.connect(a, b)
    s.outputs["damping"] = "damper.d"  # the design variable itself, as an objective
    return s.compile()


def peak_stroke(d):
    """Closed form of the first maximum of the under-damped oscillator launched at V0."""
    w = np.sqrt(K / M)
    z = d / (2 * np.sqrt(K * M))
    r = np.sqrt(1 - z * z)
    return V0 / w * np.exp(-z / r * np.arctan(r / z))


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_smallest_damper_that_meets_a_target_stroke(model, solver):
    target = 0.06
    d_star = brentq(lambda d: peak_stroke(d) - target, 0.1, 19.9, xtol=1e-12)
    res = cd.optimize([cd.Scenario(model, options=OPTS, metrics=SPECS)], vary={"damper.d": (0.5, 15.0)},
                      minimize="damping", subject_to=[f"stroke <= {target}"], log=False, solver=solver)
    assert res.solver == solver and f"{solver} iterations" in res.report()
    # the stroke falls as d grows: the least damping that meets the target is d_star
    assert res.success, res.status
    assert res.optimum["damper.d"] == pytest.approx(d_star, rel=1e-5)
    assert res.metrics["launch"]["stroke"] == pytest.approx(target, rel=1e-6)
    assert [a["constraint"] for a in res.active_constraints] == [f"stroke <= {target:g}"]
    assert res.feasible and not res.violated_constraints
    assert set(res.to_dict()) >= {"optimum", "metrics", "initial", "iterations", "status"}


def test_gradient_handed_to_ipopt_matches_differences(model):
    S = model.sensitivities(metrics=SPECS, wrt=["damper.d"], params={"damper.d": 3.0}, **OPTS)
    h = 1e-5
    rp = model.simulate(params={"damper.d": 3.0 + h}, **OPTS)
    rm = model.simulate(params={"damper.d": 3.0 - h}, **OPTS)
    fd = (value_of(rp, SPECS["stroke"]) - value_of(rm, SPECS["stroke"])) / (2 * h)
    assert S.gradient["stroke"]["damper.d"] == pytest.approx(fd, rel=1e-4)
    dd = 1e-6  # and both agree with the closed form's derivative
    exact = (peak_stroke(3.0 + dd) - peak_stroke(3.0 - dd)) / (2 * dd)
    assert S.gradient["stroke"]["damper.d"] == pytest.approx(exact, rel=1e-3)


def test_infeasible_request_ends_with_a_clear_status(model):
    res = optimize([Scenario(model, options=dict(OPTS, n_out=801), metrics=SPECS)],
                   vary={"damper.d": (0.5, 2.0)}, minimize="damping",
                   subject_to=["stroke <= 0.001"], log=False, max_iter=30)
    assert not res.success
    assert res.status in ("Infeasible_Problem_Detected", "Maximum_Iterations_Exceeded",
                          "Restoration_Failed", "Converged_To_Infeasible_Point",
                          "Search_Direction_Becomes_Too_Small")
    assert "status:" in res.report()


def test_constraint_parsing_and_bad_bounds(model):
    assert parse_constraint("peak_push_force <= 150") == ("peak_push_force", 150.0)
    with pytest.raises(cd.ParameterError, match="METRIC <= VALUE"):
        parse_constraint("a >= 1")
    # a bound with a unit is converted to SI, checked against the metric's unit where known
    assert parse_constraint("max_stroke <= 20mm") == ("max_stroke", pytest.approx(0.02, rel=1e-15))
    assert parse_constraint("peak <= 1.5 kN", lambda name: "N") == ("peak", pytest.approx(1500.0))
    with pytest.raises(cd.ParameterError, match=r"^constraint 'peak <= 20 mm': the bound '20 mm' has "
                       r"dimension m \(length\), expected N \(force.*\) \(the unit of metric 'peak'\)$"):
        parse_constraint("peak <= 20 mm", lambda name: "N")
    with pytest.raises(cd.ParameterError, match=r"'abc' is not a number .*; the bound is a number \(in "
                       r"the metric's SI unit\) or a quantity such as '3 mm'$"):
        parse_constraint("max_stroke <= abc")
    with pytest.raises(cd.ParameterError, match=r"unknown unit 'mmm'.*Did you mean 'mm'"):
        parse_constraint("max_stroke <= 3 mmm")
    with pytest.raises(cd.ParameterError, match="damper.d"):
        optimize([Scenario(model, options=OPTS, metrics=SPECS)], vary={"damper.d": (2.0, 1.0)},
                 minimize="damping", log=False)


@pytest.mark.parametrize("request_, words", [
    (dict(vary={"damper.d": (0.5, float("inf"))}), "the upper bound must be a finite number"),
    (dict(vary={"damper.d": 2.0}), "give its bounds as a pair (lo, hi)"),
    (dict(vary={"damper.d": (0.5, 1.0, 2.0)}), "give its bounds as a pair (lo, hi)"),
    (dict(subject_to=["stroke <= nan"]), "the bound must be a finite number"),
    (dict(subject_to=[("stroke", 0.06, 1.0)]), "give (metric, bound)"),
    (dict(subject_to=["stroke <= 60 N"]), "the bound '60 N' has dimension kg.m/s^2 (force), "
                                          "expected m (length) (the unit of metric 'stroke')"),
    (dict(subject_to=[("stroke", "60 s")]), "the bound '60 s' has dimension s (time)"),
    (dict(initial={"damper.dd": 3.0}), "'damper.dd', which is not a design variable. Did you mean"),
    (dict(weights=[float("nan")], worst_case=False), "weights must be finite, non-negative"),
    (dict(weights=[-1.0], worst_case=False), "weights must be finite, non-negative"),
    (dict(weights=[1.0, 2.0], worst_case=False), "optimize: 2 weights for 1 scenario: give one weight"),
    (dict(max_iter=-1), "max_iter must be a whole number >= 0"),
    (dict(tol=float("nan")), "tol must be a positive finite number"),
    (dict(solver_options={"no_such_option": 1}), "IPOPT refused the solver options ['no_such_option']"),
    (dict(scenarios=["launch.yaml"]), "scenario 0 is not a compiled model"),
])
def test_a_bad_request_is_refused_naming_what_is_wrong(model, request_, words):
    # each used to be a bare TypeError or RuntimeError, a result with status
    # Invalid_Number_Detected, or silently ignored (an initial typo, a third bound)
    args = dict(scenarios=[Scenario(model, options=dict(OPTS, n_out=201), metrics=SPECS)],
                vary={"damper.d": (0.5, 15.0)}, minimize="damping", subject_to=["stroke <= 0.06"],
                log=False, max_iter=3)
    args.update(request_)
    with pytest.raises(cd.ParameterError) as err:
        optimize(**args)
    assert words in str(err.value)


def test_a_constraint_bound_with_a_unit_is_converted_to_si(model):
    """'stroke <= 60 mm' (text or pair) is the constraint 'stroke <= 0.06', the metric's unit
    (m) taken from what it reduces; a declared unit ('unit' in the spec) is used too."""
    specs = dict(SPECS, travel={"max": "mass.s", "unit": "m"})
    sc = Scenario(model, options=dict(OPTS, n_out=201), metrics=specs)
    for given in (["stroke <= 60 mm", ("travel", "6 cm")], [("stroke", 0.06), "travel <= 0.06"]):
        pb = design_problem([sc], {"damper.d": (0.5, 15.0)}, "damping", given)
        assert [(n, pytest.approx(b, rel=1e-15)) for n, b in pb.constraints] == [("stroke", 0.06),
                                                                                  ("travel", 0.06)]
    with pytest.raises(cd.ParameterError, match=r"the bound '1 N' has dimension kg.m/s\^2 \(force\).*metric 'travel'"):
        design_problem([sc], {"damper.d": (0.5, 15.0)}, "damping", ["travel <= 1 N"])


def test_an_initial_quantity_is_read_in_the_parameters_unit(model):
    sc = Scenario(model, options=dict(OPTS, n_out=201), metrics=SPECS)
    res = optimize([sc], vary={"damper.d": (0.5, 15.0)}, minimize="damping", log=False, max_iter=0,
                   initial={"damper.d": "3 N.s/m"})
    assert res.initial["damper.d"] == 3.0


def test_scaled_design_and_the_callback_jacobian_match_finite_differences(model):
    """What IPOPT sees: the scaling of the design to [0, 1] (linear, and logarithmic over
    two decades or more) and the Jacobian of objective and constraints that the callback
    returns, against central differences of the same NLP functions (two scenarios, a
    worst case with its epigraph variable, one constraint per scenario)."""
    smooth = {"stroke": {"ks_max": "mass.s", "sharpness": 500.0}, "v_end": {"final": "mass.v"}}
    options = dict(t_end=0.4, n_out=401, rtol=1e-11, atol=1e-13)
    scenarios = [Scenario(model, params={"mass.m": m}, options=options, metrics=smooth)
                 for m in (1.0, 1.5)]
    pb = design_problem(scenarios, vary={"damper.d": (0.5, 15.0), "spring.c": (10.0, 2000.0)},
                        minimize="stroke", subject_to=["v_end <= 0.05"],
                        initial={"damper.d": 3.0, "spring.c": 150.0})
    ev = pb.evaluator
    assert list(ev.logscale) == [False, True]       # 30x: linear; 200x: logarithmic
    x = np.array([3.0, 150.0])
    u = ev.scaled(x)
    np.testing.assert_allclose(u, [2.5 / 14.5, np.log(15.0) / np.log(200.0)], rtol=1e-14)
    np.testing.assert_allclose(ev.design(u), x, rtol=1e-14)
    du = 1e-6
    np.testing.assert_allclose(ev.dx_du(x), (ev.design(u + du) - ev.design(u - du)) / (2 * du),
                               rtol=1e-8)
    xs = pb.nlp["x"]
    fg = ca.Function("fg", [xs], [ca.vertcat(pb.nlp["f"], pb.nlp["g"])])
    jac = ca.Function("nlp_jacobian", [xs], [ca.jacobian(ca.vertcat(pb.nlp["f"], pb.nlp["g"]), xs)])
    x0 = np.asarray(pb.x0, dtype=float)
    assert x0.size == 3 and fg(x0).numel() == 1 + 2 + 2   # f = tau; 2 epigraph rows, 2 constraints
    ad = np.asarray(jac(x0))
    h = 1e-5
    fd = np.column_stack([(np.asarray(fg(x0 + h * e)) - np.asarray(fg(x0 - h * e))).ravel() / (2 * h)
                          for e in np.eye(x0.size)])
    assert np.abs(ad).max() > 0.1      # the scaled gradients are of order one
    np.testing.assert_allclose(ad, fd, rtol=1e-5, atol=1e-6)



def _pid_log(monkeypatch, path):
    """Record the process id of every scenario evaluation (in this process or a worker)."""
    from cedecouple.analysis import design_evaluator as module
    scenario = module.DesignEvaluator.scenario

    def logged(self, k, x):
        with open(path, "a") as fh:
            fh.write(f"{os.getpid()}\n")
        return scenario(self, k, x)
    monkeypatch.setattr(module.DesignEvaluator, "scenario", logged)


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_scenarios_on_worker_processes_give_the_serial_result_bitwise(model, monkeypatch, tmp_path, solver):
    """workers=2: the same iterates, metrics and optimum as workers=1, to the last bit, and
    the scenarios were simulated in other processes (after the first, serial, point)."""
    scenarios = [Scenario(model, params={"mass.m": m}, options=dict(OPTS, n_out=801), metrics=SPECS)
                 for m in (1.0, 1.3, 1.6)]
    kw = dict(vary={"damper.d": (0.5, 15.0)}, minimize="stroke", subject_to=["damping <= 6"],
              worst_case=False, max_iter=8, progress=False, solver=solver)
    serial = optimize(scenarios, **kw)
    _pid_log(monkeypatch, tmp_path / "pids")
    pooled = optimize(scenarios, workers=2, **kw)
    assert pooled.history == serial.history and len(serial.history) >= 3  # sqp: onto the bound in 2
    assert pooled.optimum == serial.optimum and pooled.metrics == serial.metrics
    assert (pooled.iterations, pooled.evaluations) == (serial.iterations, serial.evaluations)
    pids = [int(p) for p in (tmp_path / "pids").read_text().split()]
    assert pids[:3] == [os.getpid()] * 3                         # the first point: here
    assert len(set(pids[3:]) - {os.getpid()}) == 2                # the rest: on 2 workers
    assert len(pids) == 3 * pooled.evaluations                   # every point simulated once


def test_a_failed_scenario_on_a_worker_is_raised_for_the_solver(model, monkeypatch):
    """An error of one scenario on a worker comes back as the same exception (IPOPT then
    treats the point as failed, as in one process); one that does not pickle as a
    RuntimeError naming it; workers must be a whole number >= 1."""
    from cedecouple.analysis import design_evaluator as module
    scenarios = [Scenario(model, params={"mass.m": m}, options=dict(OPTS, n_out=401), metrics=SPECS)
                 for m in (1.0, 1.5)]
    pb = design_problem(scenarios, vary={"damper.d": (0.5, 15.0)}, minimize="stroke")
    scenario = module.DesignEvaluator.scenario

    class Unpicklable(ValueError):
        def __reduce__(self):
            raise TypeError("no pickling")

    def failing(self, k, x):
        if k == 1 and x[0] > 10:
            raise cd.SimulationError(f"scenario {k} failed at d = {x[0]}")
        if k == 1 and x[0] > 5:
            raise Unpicklable("held a CasADi object")
        return scenario(self, k, x)
    monkeypatch.setattr(module.DesignEvaluator, "scenario", failing)
    with module.scenario_workers(pb.evaluator, 2):
        with pytest.raises(cd.SimulationError, match="scenario 1 failed at d = 12"):
            pb.evaluator(pb.evaluator.scaled([12.0]))
        with pytest.raises(RuntimeError, match="Unpicklable: held a CasADi object"):
            pb.evaluator(pb.evaluator.scaled([7.0]))
        v, _ = pb.evaluator(pb.evaluator.scaled([2.0]))
    assert pb.evaluator.map == pb.evaluator.serial
    expected = [val for vals, _ in pb.evaluator.serial(np.array([2.0])) for val in vals]
    np.testing.assert_array_equal(v, expected)
    for bad in (0, 1.5, True):
        with pytest.raises(cd.ParameterError, match="workers"):
            optimize(scenarios, vary={"damper.d": (0.5, 15.0)}, minimize="stroke", workers=bad, progress=False)


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_solver_options_reach_the_solver(model, solver):
    """solver_options override the defaults: one iteration allowed is one iteration made."""
    kw = dict(vary={"damper.d": (0.5, 15.0)}, minimize="damping", subject_to=["stroke <= 0.06"], progress=False,
              solver=solver)
    sc = [Scenario(model, options=dict(OPTS, n_out=801), metrics=SPECS)]
    res = optimize(sc, solver_options={"max_iter": 1}, **kw)
    assert res.iterations == 1 and res.status == "Maximum_Iterations_Exceeded"
    assert optimize(sc, max_iter=3, **kw).iterations > 1
    with pytest.raises(cd.errors.ParameterError, match="refused the solver options.*no_such_option"):
        optimize(sc, solver_options={"no_such_option": 1}, **kw)


def test_an_unknown_solver_is_refused_with_the_choices(model):
    sc = [Scenario(model, options=dict(OPTS, n_out=801), metrics=SPECS)]
    with pytest.raises(cd.errors.ParameterError,
                       match=r"unknown solver 'sqpp'; choose one of ipopt, sqp\. Did you mean 'sqp'\?$"):
        optimize(sc, vary={"damper.d": (0.5, 15.0)}, minimize="damping", solver="sqpp")


@pytest.mark.parametrize("solver, options, said", [
    ("ipopt", {"lbfgs_memory": 20}, r"IPOPT refused the solver options \['lbfgs_memory'\]: No such "
     r"IPOPT option: lbfgs_memory; lbfgs_memory is an option of sqpmethod: solver='sqp' takes it$"),
    ("sqp", {"mu_strategy": "adaptive", "max_iter": 3}, r"sqpmethod refused the solver options "
     r"\['max_iter', 'mu_strategy'\]: Unknown option: mu_strategy; mu_strategy is an option of "
     r"IPOPT: solver='ipopt' takes it$"),
    ("sqp", {"max_iter_ls": "x"}, r"Illegal type for max_iter_ls: OT_STRING cannot be cast to OT_INT\.$"),
])
def test_the_other_solvers_options_are_named_with_the_solver_that_takes_them(model, solver, options, said):
    """solver_options go to the solver chosen: one of the other solver's is named with the
    solver that takes it (the message named the option only, and IPOPT's carried CasADi's
    source line); an option of the right solver with a wrong value gets no such hint."""
    sc = [Scenario(model, options=dict(OPTS, n_out=801), metrics=SPECS)]
    with pytest.raises(cd.errors.ParameterError, match=said):
        optimize(sc, vary={"damper.d": (0.5, 15.0)}, minimize="damping", solver=solver,
                 solver_options=options, progress=False)


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_a_constraint_bounded_by_zero_is_active_at_the_optimum(solver):
    """``excess <= 0`` (the stroke past 0.1 m): relative to its bound 0 the excess was
    measured in units of 1e-12, so the binding constraint, 1e-9 m short of 0 at the
    optimum, was not listed as active (and 1e-18 m past it would have been infeasible).
    A zero bound is now relative to the metric's magnitude at the start. Closed form: a
    4 kg mass launched at 1 m/s into a spring c strokes 1/sqrt(c/4) m, so the softest
    spring within 0.1 m is c = 400 N/m, with a peak force of 40 N."""
    s = cd.System("launch_spring")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=1000.0))
    s.add("mass", Mass(m=4.0, v0=1.0))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    s.outputs["excess"] = "mass.s - 0.1"
    specs = {"excess": {"max": "excess"}, "peak_force": {"max": "spring.f"}}
    options = dict(t_end=0.5, n_out=501, rtol=1e-10, atol=1e-12)
    res = optimize([Scenario(s.compile(), options=options, metrics=specs)], vary={"spring.c": (10.0, 5000.0)},
                   minimize="peak_force", subject_to=["excess <= 0"], progress=False, solver=solver)
    assert res.success, res.status
    assert res.optimum["spring.c"] == pytest.approx(400.0, rel=1e-6)
    assert res.objective == pytest.approx(40.0, rel=1e-6)
    assert [c["constraint"] for c in res.active_constraints] == ["excess <= 0"]
    assert abs(res.metrics["launch_spring"]["excess"]) < 1e-7 and not res.violated_constraints


def test_at_bounds_is_judged_on_the_scaled_range(model):
    """A design variable is at a bound within 1e-6 of its range: numpy's isclose, with its
    absolute 1e-8, put a 5e-9 kg mass between 1e-9 and 1e-8 kg (log-scaled) or between 0
    and 1e-7 kg at its bound; the least stroke, at the largest damper, is at its bound."""
    sc = [Scenario(model, options=dict(OPTS, t_end=0.1, n_out=101), metrics=SPECS)]
    for bounds in ((1e-9, 1e-8), (0.0, 1e-7)):
        res = optimize(sc, vary={"mass.m": bounds}, minimize="stroke", max_iter=0,
                       initial={"mass.m": 5e-9}, progress=False)
        assert res.optimum == {"mass.m": 5e-9} and res.at_bounds == []
        assert "(at a bound)" not in res.report()
    res = optimize(sc, vary={"damper.d": (0.5, 15.0)}, minimize="stroke", progress=False)
    assert res.optimum["damper.d"] == pytest.approx(15.0, rel=1e-6) and res.at_bounds == ["damper.d"]


def test_scenarios_of_one_name_keep_their_own_metrics(model):
    """The metrics are reported by scenario name: two scenarios named alike (two files
    of one model name on the command line) kept only the last one's; each is now
    numbered, and each holds its own numbers."""
    opts = dict(OPTS, n_out=401)
    sc = [Scenario(model, params={"mass.m": m}, options=opts, metrics=SPECS, name="launch") for m in (1.0, 1.5)]
    res = optimize(sc, vary={"damper.d": (0.5, 15.0)}, minimize="stroke", max_iter=0, progress=False)
    assert list(res.metrics) == ["launch[0]", "launch[1]"] == list(res.metrics_initial)
    for name, m in (("launch[0]", 1.0), ("launch[1]", 1.5)):
        r = model.simulate(params={"mass.m": m, "damper.d": 2.0}, metrics=SPECS, **opts)
        assert res.metrics[name]["stroke"] == pytest.approx(r.metrics["stroke"], rel=1e-12)


def test_the_first_design_evaluated_is_the_start_bit_for_bit(model, monkeypatch):
    """A start whose scaled round trip moves it by an ulp (searched for on these bounds, on
    a linear and a logarithmic scale) is simulated, reported and recorded as given."""
    from cedecouple.analysis.design_evaluator import DesignEvaluator
    from cedecouple.analysis.design_space import scaled, unscaled
    seen = []
    scenario = DesignEvaluator.scenario
    monkeypatch.setattr(DesignEvaluator, "scenario",
                        lambda self, k, x: (seen.append(np.array(x)), scenario(self, k, x))[1])
    for lo, hi in [(0.5, 15.0), (0.05, 15.0)]:
        b = np.array([lo]), np.array([hi])
        x0 = next(float(x) for x in np.linspace(lo * 1.2, hi * 0.9, 500)
                  if unscaled(scaled(np.array([x]), *b), *b)[0] != x)
        seen.clear()
        res = optimize([Scenario(model, options=dict(OPTS, n_out=401), metrics=SPECS)],
                       vary={"damper.d": (lo, hi)}, initial={"damper.d": x0}, minimize="stroke",
                       subject_to=["damping <= 6"], max_iter=1, progress=False)
        assert seen[0][0] == x0, (lo, hi, x0, seen[0][0] - x0)
        assert res.history[0]["design"]["damper.d"] == x0 and res.initial["damper.d"] == x0


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_trial_designs_that_do_not_simulate_are_counted_quietly(model, monkeypatch, capfd, tmp_path, solver):
    """IPOPT's trial designs past d = 4 fail to simulate (made to, here): nothing reaches
    stderr (no traceback, no CasADi warning), IPOPT backtracks to the designs that do,
    and the result counts the failures, names the first and keeps both through its file."""
    from cedecouple.analysis.design_evaluator import DesignEvaluator
    from cedecouple.analysis.design_report import OptimizationResult
    raised = []
    scenario = DesignEvaluator.scenario

    def failing(self, k, x):
        if x[0] > 4.0:
            raised.append(x[0])
            raise cd.errors.SimulationError(f"made to fail at d = {x[0]:g}")
        return scenario(self, k, x)

    monkeypatch.setattr(DesignEvaluator, "scenario", failing)
    capfd.readouterr()
    res = optimize([Scenario(model, options=dict(OPTS, n_out=401), metrics=SPECS)],
                   vary={"damper.d": (0.5, 15.0)}, initial={"damper.d": 3.0}, minimize="stroke",
                   subject_to=["damping <= 6"], max_iter=8, progress=False, out=tmp_path / "o.json",
                   solver=solver)
    out, err = capfd.readouterr()
    assert err == "" and out == ""
    assert len(raised) >= 2 and res.failed_evaluations == len(raised)
    # the first failed design named with its error (it was the error alone: which design?)
    assert res.failure == f"at damper.d = {raised[0]:.6g}: SimulationError: made to fail at d = {raised[0]:g}"
    assert f"{len(raised)} trial designs did not simulate, first {res.failure}" in res.report()
    one = copy.copy(res)
    one.failed_evaluations = 1
    assert "; 1 trial design did not simulate, first at damper.d" in one.report()
    if solver == "ipopt":
        assert 3.0 < res.optimum["damper.d"] <= 4.0 and all(p["design"]["damper.d"] <= 4.0 for p in res.history)
    else:  # sqpmethod takes its last trial step when its line search fails, a design that
        # did not simulate, and stops there: not converged, the best feasible point kept
        assert not res.converged and np.isnan(res.objective) and res.optimum["damper.d"] > 4.0
        assert res.best_feasible["design"]["damper.d"] <= 4.0 and "best feasible point" in res.report()
    back = OptimizationResult.read(tmp_path / "o.json")
    assert (back.failed_evaluations, back.failure) == (res.failed_evaluations, res.failure)
    assert back.solver == solver
