"""Design optimisation with IPOPT or an SQP method and exact gradients from the sensitivities.

This module holds the request (:class:`Scenario`), the scaled problem
(:func:`design_problem`, :class:`DesignProblem`) and its solution (:func:`optimize`).
Design variables are shared by several scenarios (models, each with its own fixed
parameter values). Each is scaled to [0, 1] over its bounds, so a radius in metres and a
pressure in pascals are of the same size to the solver; a variable whose bounds span two
decades or more (a gas preload from 500 Pa to 400 kPa) is scaled logarithmically. The
objective is the worst case over the scenarios (an epigraph variable ``tau`` with
``f_s <= tau``) or a weighted sum; constraints ``metric <= value`` hold in every
scenario. Each function evaluation is one simulation per scenario with forward-AD
sensitivities of the metrics it needs (:func:`cedecouple.analysis.sensitivity.sensitivities`),
cached per design point (IPOPT's objective, constraint and gradient calls at a point
share one evaluation); with ``workers=N`` the scenarios of a point run on N forked
processes kept for the whole optimisation (both in :mod:`.design_evaluator`). IPOPT gets
those exact gradients through a CasADi callback and approximates the Hessian (L-BFGS);
``solver="sqp"`` hands them to CasADi's SQP method instead (``sqpmethod``, the same
L-BFGS, its active-set QP solver ``qrqp``), which takes fewer iterations on problems of
a few design variables whose optimum lies on constraints and bounds.
A max or min metric is the located extremum of the continuous trajectory,
differentiable except where the active peak changes from one local peak to another;
there, bound each peak (``{max: NAME, peak: K, level: L}``, the epigraph form) or use
the smooth ``ks_max`` for an objective. ``ks_max`` lies below the true peak, so a
constraint on it does not bound the peak (docs/analysis.md).
"""
from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import ParameterError
from ..files import check_output
from ..interrupts import interrupted
from .design_evaluator import DesignEvaluator, MetricsCallback, scenario_workers
from .design_request import (check_solver_settings, check_start, constraints, design_bounds,
                             metric_si_unit, parse_constraint, solver_name, start_design,
                             weights_of, worker_count)
from .multistart import best_of_starts, start_designs
from .design_report import OptimizationResult, IterationLog, default_stream, design_point, per_scenario

__all__ = ["Scenario", "optimize", "OptimizationResult", "parse_constraint", "design_problem",
           "DesignProblem"]


@dataclass
class Scenario:
    """A compiled model with its own fixed parameter values and simulation settings."""

    model: object
    params: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    name: str = ""
    metrics: dict | None = None  # ad-hoc metric specs {name: spec}, else the model's own


@dataclass
class DesignProblem:
    """The NLP that :func:`optimize` hands to IPOPT, in the scaled design ``u`` in [0, 1].

    ``nlp``: CasADi's ``{"x", "f", "g"}`` (``x`` is ``u``, with the epigraph variable
    ``tau`` appended for a worst case over several scenarios); ``x0``, ``lbx``, ``ubx``,
    ``lbg``, ``ubg``: its start and bounds. ``evaluator`` maps ``u`` to the metrics of every
    scenario and their gradients in ``u`` (``callback`` is the CasADi function over it,
    kept alive here). ``scale``: the objective's scale (its initial magnitude).
    """

    names: list
    lo: np.ndarray
    hi: np.ndarray
    scenarios: list
    needed: list
    constraints: list
    weights: np.ndarray
    worst_case: bool
    evaluator: DesignEvaluator
    callback: MetricsCallback
    nlp: dict
    x0: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: list
    ubg: list
    scale: float
    start: np.ndarray  # the starting design, unscaled
    metrics_initial: dict
    #: what each constraint's excess is relative to (:func:`constraint_scales`)
    constraint_scales: list = field(default_factory=list)


def design_problem(scenarios, vary: dict[str, tuple[float, float]], minimize: str, subject_to=(),
                   worst_case: bool = True, weights=None, initial: dict | None = None,
                   log: bool = False, scales: list | None = None) -> DesignProblem:
    """The scaled NLP of :func:`optimize` (same arguments), evaluated once at the start;
    ``scales``: the constraints' scales of an earlier start (else this start's)."""
    scenarios = _named_scenarios(scenarios)
    names, lo, hi = design_bounds(vary, scenarios[0].model)
    for sc in scenarios:
        sc.model.check_free_parameters(names)
    cons = constraints(subject_to, lambda name: metric_si_unit(scenarios[0], name))
    if not isinstance(minimize, str):
        raise ParameterError(f"optimize: minimize names one metric, got {type(minimize).__name__} "
                             f"{minimize!r:.60}")
    needed = [minimize] + [c for c, _ in cons if c != minimize]
    ns = len(scenarios)
    weights = weights_of(weights, ns)
    first = scenarios[0]
    defaults = first.model.all_parameters(first.model.parameter_vector(first.params))
    x0 = start_design(first.model, names, defaults, initial or {})
    check_start(names, x0, lo, hi, initial or {}, first.model.units)
    ev = DesignEvaluator(scenarios, names, lo, hi, needed, log)
    u0 = ev.start(x0)  # evaluated at x0 itself, not at unscaled(scaled(x0))
    v0, _ = ev(u0)
    nm = len(needed)
    scale = max(abs(v0[0::nm]).max(), 1e-12)  # objective scale: initial magnitude
    cscales = list(scales) if scales is not None else constraint_scales(cons, v0, needed, ns)
    F = MetricsCallback(ev, len(names), ns * nm)
    u = ca.MX.sym("u", len(names))
    vals = F(u)
    obj_s = [vals[s * nm] / scale for s in range(ns)]
    g, lbg, ubg = [], [], []
    if worst_case and ns > 1:
        tau = ca.MX.sym("tau")
        xvar, f = ca.vertcat(u, tau), tau
        for o in obj_s:
            g.append(o - tau)
        x_init = np.append(u0, max(v0[0::nm]) / scale)
        lbx, ubx = np.append(np.zeros(len(names)), -np.inf), np.append(np.ones(len(names)), np.inf)
    else:
        xvar, f = u, sum(w * o for w, o in zip(weights, obj_s))
        x_init, lbx, ubx = u0, np.zeros(len(names)), np.ones(len(names))
    for s in range(ns):
        for (cname, bound), cs in zip(cons, cscales):
            g.append((vals[s * nm + needed.index(cname)] - bound) / cs)
    lbg, ubg = [-np.inf] * len(g), [0.0] * len(g)
    nlp = {"x": xvar, "f": f, "g": ca.vertcat(*g) if g else ca.MX(0, 1)}
    return DesignProblem(names, lo, hi, scenarios, needed, cons, weights, worst_case, ev, F, nlp,
                         x_init, lbx, ubx, lbg, ubg, scale, x0, per_scenario(v0, scenarios, needed),
                         cscales)


def constraint_scales(cons, v0, needed, ns) -> list[float]:
    """What each constraint's excess over its bound is relative to (in IPOPT's scaled
    constraints, the feasibility and the active test): the bound's magnitude; for a bound
    of 0, the metric's largest magnitude over the scenarios at the start ``v0`` (1 in its
    unit where that is 0 or not a number): relative to 0, a binding ``gap <= 0`` within
    4e-9 m of its bound was neither active nor, by 1e-18 m, feasible."""
    nm, out = len(needed), []
    for name, bound in cons:
        if bound != 0:
            out.append(max(abs(bound), 1e-12))
            continue
        start = np.abs([v0[s * nm + needed.index(name)] for s in range(ns)])
        start = start[np.isfinite(start) & (start > 0)]
        out.append(float(start.max()) if start.size else 1.0)
    return out


def _named_scenarios(scenarios) -> list[Scenario]:
    if isinstance(scenarios, Scenario) or hasattr(scenarios, "sensitivities"):
        scenarios = [scenarios]  # one scenario (or one model) given without a list
    elif not isinstance(scenarios, (list, tuple)):
        raise ParameterError(f"optimize: scenarios must be a list of Scenario or Model objects, "
                             f"got {type(scenarios).__name__} {str(scenarios)[:60]!r}")
    scenarios = [s if isinstance(s, Scenario) else Scenario(s) for s in scenarios]
    if not scenarios:
        raise ParameterError("optimize needs at least one scenario")
    for k, sc in enumerate(scenarios):
        if not hasattr(sc.model, "sensitivities"):
            raise ParameterError(f"optimize: scenario {k} is not a compiled model (got "
                                 f"{type(sc.model).__name__} {str(sc.model)[:60]!r}); give "
                                 "Model objects, e.g. cedecouple.load(path).compile()")
    for k, sc in enumerate(scenarios):
        sc.name = sc.name or f"{sc.model.name}" + (f"[{k}]" if len(scenarios) > 1 else "")
    names = [sc.name for sc in scenarios]
    for k, sc in enumerate(scenarios):  # the metrics are kept by name: one name, one scenario
        if names.count(sc.name) > 1:
            sc.name = f"{sc.name}[{k}]"
    return scenarios


def optimize(scenarios, vary: dict[str, tuple], minimize: str, subject_to=(),
             worst_case: bool = True, weights=None, initial: dict | None = None,
             max_iter: int = 50, tol: float = 1e-6, log: bool | None = None, *,
             progress: bool | None = None, solver_log: bool = False, out=None,
             workers: int = 1, solver_options: dict | None = None, starts=1,
             solver: str = "ipopt") -> OptimizationResult:
    """Minimise ``minimize`` over the design variables ``vary`` ({name: (lo, hi)}, numbers
    in the parameters' units or quantities such as ``"3 mm"``).

    scenarios: Scenario objects (or compiled models) sharing the design variables.
    subject_to: ``[("metric", bound), ...]`` or strings ``"metric <= value"``, in every
    scenario, a bound in the metric's SI unit or a quantity (``"20 mm"``). worst_case
    (default) minimises the largest objective over the scenarios; otherwise the weighted
    sum with ``weights`` (default equal). initial: starting design
    (default: the first scenario's parameter values). progress: print a table of the
    iterations (iteration, objective, worst relative constraint violation, each design
    variable, feasibility) on stderr (default: when it is a terminal); solver_log: show
    the solver's own log (``log`` is its former name). out: a JSON file rewritten after every
    iteration (``status: "running"``, the current and the best feasible design) and at
    the end, so that an interrupted run keeps its best feasible point. workers: simulate
    each design point's scenarios on this many forked processes (default 1: in this
    process; at most one per scenario), kept for the whole run; the result is the same.
    solver: ``"ipopt"`` (default, interior point) or ``"sqp"`` (CasADi's ``sqpmethod``,
    active set; docs/analysis.md); solver_options: its options by name, over the defaults
    (L-BFGS, ``tol``, ``max_iter``, the start kept at the given design).
    starts: solve from this many starting designs (``initial`` and N - 1 spread over the
    design space, the same every run) or from a list of designs, and return the best
    start's result, every start summarised in its ``starts`` (:mod:`.multistart`).
    """
    wall = time.perf_counter()
    workers = worker_count(workers)
    solver = solver_name(solver)
    check_solver_settings(max_iter, tol)
    if out is not None:  # refused now, not from the solver's callback after the first point
        check_output(out)
    scenarios = _named_scenarios(scenarios)
    names, lo, hi = design_bounds(vary, scenarios[0].model)
    designs = start_designs(starts, names, lo, hi, initial)
    stream = default_stream(progress)
    kept = {}  # the constraints' scales of the first start, for every start

    def solve_from(design, best=None, start=None, starts=None) -> OptimizationResult:
        pb = _one_row_at_least(design_problem(scenarios, vary, minimize, subject_to, worst_case, weights,
                                              design, False, kept.get("scales")), solver)
        kept.setdefault("scales", pb.constraint_scales)
        hook = IterationLog(pb, {**_fields(pb, starts), "solver": solver}, out=out, stream=stream,
                            start=start, best=best)
        opts = _OPTIONS[solver](hook, max_iter, tol, solver_log if log is None else log, solver_options)
        nlp = _nlpsol(pb, solver, opts, solver_options)
        sol = _solve(nlp, pb, hook, workers, out, wall)
        return _final_result(nlp, sol, pb, hook, out if start is None else None, wall, (solver, tol))

    with contextlib.ExitStack() as quiet:  # the bounds warned for once, not every iterate
        for model in dict.fromkeys(sc.model for sc in scenarios):
            model.warn_atypical_bounds(names, lo, hi)
            model.warn_unused(names)
            quiet.enter_context(model.quiet_atypical(names))
        if len(designs) == 1:
            return solve_from(designs[0])
        return best_of_starts(solve_from, designs, stream, out)


def _nlpsol(pb: DesignProblem, solver: str, opts: dict, solver_options: dict | None):
    """The solver (``"ipopt"`` or ``"sqp"``) on the problem with the options ``opts``; an
    option it refuses is a ParameterError naming the user's ``solver_options``."""
    try:
        return ca.nlpsol("design", _PLUGINS[solver], pb.nlp, opts)
    except RuntimeError as err:  # an unknown option, or a value of the wrong kind
        lines = str(err).strip().splitlines()  # sqpmethod's ends with its suggestions
        said = next((line for line in lines if "Unknown option" in line), lines[-1])
        said = said.split(": ", 1)[-1][:200] if "Unknown option" in said else said[:200]
        if ".cpp:" in said:  # not CasADi's source file and line
            said = said.rsplit(".cpp:", 1)[-1].split(": ", 1)[-1]
        raise ParameterError(f"optimize: {_SOLVER_NAMES[solver]} refused the solver options "
                             f"{sorted(solver_options or {})}: {said}"
                             + _other_solvers_options(solver, solver_options or {})) from None


def _other_solvers_options(solver: str, solver_options: dict) -> str:
    """The options of ``solver_options`` that ``solver`` does not take and the other
    solver does, named with the ``solver`` that takes them (empty if none)."""
    other = "sqp" if solver == "ipopt" else "ipopt"
    theirs = [n for n, v in sorted(solver_options.items())
              if not _takes(solver, n, v) and _takes(other, n, v)]
    if not theirs:
        return ""
    return (f"; {', '.join(theirs)} {'is an option' if len(theirs) == 1 else 'are options'} "
            f"of {_SOLVER_NAMES[other]}: solver='{other}' takes "
            f"{'it' if len(theirs) == 1 else 'them'}")


def _takes(solver: str, name: str, value) -> bool:
    """Whether ``solver`` accepts the option ``name`` with ``value`` (IPOPT checks it on a
    one-variable problem; sqpmethod by its option list)."""
    if solver == "sqp":
        return name in ca.nlpsol_options("sqpmethod")
    x = ca.SX.sym("x")
    try:
        ca.nlpsol("probe", "ipopt", {"x": x, "f": x ** 2},
                  {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", f"ipopt.{name}": value})
    except RuntimeError:
        return False
    return True


def _one_row_at_least(pb: DesignProblem, solver: str) -> DesignProblem:
    """For sqpmethod, give a problem without constraints one free row (``u[0]``,
    unbounded, never active): CasADi's sqpmethod (3.8) writes past its memory on a
    problem without constraints, and the process aborts ("free(): invalid next size")
    after that solve or a later one. Returns ``pb``."""
    if solver == "sqp" and pb.nlp["g"].numel() == 0:
        pb.nlp = {**pb.nlp, "g": pb.nlp["x"][0]}
        pb.lbg, pb.ubg = [-np.inf], [np.inf]
    return pb


def _fields(pb: DesignProblem, starts: list | None) -> dict:
    """The fields of every checkpoint and of the result that do not change as IPOPT
    iterates; ``starts``: the summaries of the starts finished so far (or None)."""
    return {"initial": dict(zip(pb.names, map(float, pb.start))),
            "bounds": {n: (float(l_), float(h_)) for n, l_, h_ in zip(pb.names, pb.lo, pb.hi)},
            "metrics_initial": pb.metrics_initial, "units": _units(pb), "wall_time": 0.0,
            "starts": starts, "minimize": pb.needed[0]}


def _ipopt_options(hook, max_iter: int, tol: float, solver_log: bool,
                   solver_options: dict | None) -> dict:
    """The nlpsol options: L-BFGS, ``tol``, ``max_iter``, the iteration callback ``hook``,
    the start kept at the given design, then the user's ``solver_options`` over them."""
    opts = {"ipopt.hessian_approximation": "limited-memory", "ipopt.max_iter": int(max_iter),
            "ipopt.tol": tol, "ipopt.print_level": 5 if solver_log else 0, "print_time": False,
            "ipopt.sb": "yes", "iteration_callback": hook,
            # an iterate that did not simulate is NaN, counted (DesignEvaluator.checked), not
            # a CasADi warning per trial point
            "show_eval_warnings": False,
            # start exactly at the given design (IPOPT would push it away from the bounds)
            "ipopt.bound_push": 1e-8, "ipopt.bound_frac": 1e-8}
    opts.update({f"ipopt.{name}": value for name, value in (solver_options or {}).items()})
    return opts


def _sqp_options(hook, max_iter: int, tol: float, solver_log: bool,
                 solver_options: dict | None) -> dict:
    """sqpmethod's options, as :func:`_ipopt_options`: L-BFGS, ``tol`` on the primal and
    the dual infeasibility, ``max_iter``, the callback, quiet unless ``solver_log``; its QP
    solver qrqp does not stop the solve on a QP it fails (the line search decides)."""
    opts = {"hessian_approximation": "limited-memory", "max_iter": int(max_iter), "tol_pr": tol,
            "tol_du": tol, "iteration_callback": hook, "show_eval_warnings": False, "print_time": False,
            "print_header": solver_log, "print_iteration": solver_log, "print_status": solver_log,
            "qpsol": "qrqp", "qpsol_options": {"print_iter": False, "print_header": False,
                                               "print_info": False, "error_on_fail": False}}
    opts.update(solver_options or {})
    return opts


#: CasADi's nlpsol plugin and the options of each ``solver`` of :func:`optimize`
_PLUGINS = {"ipopt": "ipopt", "sqp": "sqpmethod"}
_SOLVER_NAMES = {"ipopt": "IPOPT", "sqp": "sqpmethod"}
_OPTIONS = {"ipopt": _ipopt_options, "sqp": _sqp_options}


def _solve(solver, pb: DesignProblem, hook, workers: int, out, wall: float) -> dict:
    """Run the solver from the start design, the scenarios on ``workers`` processes. Ctrl-C
    (here or in an evaluation) writes the last iteration to ``out`` as ``"interrupted"``
    and raises KeyboardInterrupt; an evaluation's error that the solver passed on (wrapped
    in a RuntimeError) is raised as itself; ``wall``: perf_counter() at the start [s]."""
    try:
        with scenario_workers(pb.evaluator, workers):
            sol = solver(x0=pb.x0, lbx=pb.lbx, ubx=pb.ubx, lbg=pb.lbg, ubg=pb.ubg)
    except KeyboardInterrupt:
        pb.evaluator.interrupted = True
    except RuntimeError:  # sqpmethod passes an evaluation's error on, wrapped
        if not (pb.evaluator.interrupted or interrupted()):
            if pb.evaluator.error is not None:
                raise pb.evaluator.error from None
            raise
    if pb.evaluator.interrupted or interrupted():  # the checkpoint says so, with the best feasible point
        kept = out is not None and hook.last is not None
        if kept:
            hook.result(hook.last, status="interrupted", finished=False,
                        wall_time=time.perf_counter() - wall).write(out)
        raise KeyboardInterrupt(f"the optimisation stopped; {out} holds its last iteration and the "
                                "best feasible point so far" if kept else "the optimisation stopped; "
                                "nothing was kept (--json OUT, optimize(out=...), keeps the best "
                                "feasible point)")
    return sol


def _final_result(solver, sol: dict, pb: DesignProblem, hook, out, wall: float,
                  which: tuple[str, float]) -> OptimizationResult:
    """The result at the solver's final design (also the best feasible point if it is
    feasible and no worse), with its :func:`_status` (``which``: the solver's name and
    ``tol``), written to ``out`` if given; ``wall``: perf_counter() at the start [s]."""
    status = _status(solver, which[0], pb, sol, which[1])
    st = solver.stats()
    u_opt = np.asarray(sol["x"]).ravel()[:len(pb.names)]  # as evaluated: in the cache
    point = design_point(pb, u_opt, iteration=int(st.get("iter_count", 0)), start=hook.start)
    hook.keep_if_best(point, ties=True)
    result = hook.result(point, status=status, finished=True,
                         iterations=int(st.get("iter_count", 0)), wall_time=time.perf_counter() - wall)
    if out is not None:
        result.write(out)
    return result


def _status(nlp, solver: str, pb: DesignProblem, sol: dict, tol: float) -> str:
    """The solver's return status; sqpmethod's Solve_Succeeded where :func:`stationary`
    does not hold is ``"Not_Stationary"`` (not converged)."""
    status = str(nlp.stats().get("return_status", "unknown"))
    if solver == "sqp" and status == "Solve_Succeeded" and not stationary(pb, sol, tol):
        return "Not_Stationary"
    return status


def stationary(pb: DesignProblem, sol: dict, tol: float) -> bool:
    """Whether the scaled problem's first-order conditions hold at the solver's final
    point within ``10 * tol``, with its multipliers of the constraints that are active
    (within 1e-4 of their bound) and of the bounds the design is at (within 1e-6), signs
    checked. sqpmethod reported Solve_Succeeded at points where the objective still fell
    (the oscillator's stiffness 548.6 N/m from 400 N/m): after a failed line search its
    next QP stopped at once on the multipliers carried over, one on a bound the design
    was not at, and its own test of the Lagrangian's gradient was then 0."""
    x, g = pb.nlp["x"], pb.nlp["g"]
    kkt = ca.Function("kkt", [x], [ca.gradient(pb.nlp["f"], x), ca.jacobian(g, x), g])
    z = np.asarray(sol["x"]).ravel()
    grad, jac, gz = (np.asarray(a) for a in kkt(z))  # the evaluator's cache: no simulation
    lam_g = np.asarray(sol["lam_g"]).ravel()
    near = np.asarray(pb.ubg, dtype=float) - gz.ravel() <= 1e-4
    lam_g = np.where(near & (lam_g > 0), lam_g, 0.0)
    r = grad.ravel() + (jac.T @ lam_g if lam_g.size else 0.0)
    at_lo, at_hi = z - pb.lbx <= 1e-6, pb.ubx - z <= 1e-6
    r = np.where(at_lo, np.minimum(r, 0.0), np.where(at_hi, np.maximum(r, 0.0), r))
    return bool(np.all(np.isfinite(r)) and np.max(np.abs(r), initial=0.0) <= 10 * tol)


def _units(pb) -> dict:
    """Units of the design variables and of the metrics (first scenario's model)."""
    from .metrics import metric_unit, resolve_metrics
    model = pb.scenarios[0].model
    specs = resolve_metrics(model, pb.evaluator.metric_specs(pb.scenarios[0]))
    return {"design": {n: model.units.get(n, "") for n in pb.names},
            "metrics": {m: metric_unit(spec, model.units) for m, spec in specs.items()}}
