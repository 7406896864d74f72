"""Differentiable simulation: one run rebuilt as a CasADi graph of the parameters.

A numeric run (:mod:`cedecouple.simulate.simulator`) records its *plan*: the segments it
integrated, the time events that split them and the state events it located. This module
replays the plan symbolically, with the free parameters ``p`` as an MX symbol:

* a segment between fixed times calls the same CVODES/IDAS integrator on the fixed grid;
* a segment that starts or ends at a time that depends on ``p`` (a time event such as
  ``t_trigger + dead_time``, or a state event) is bridged by the time-scaled integrator,
  whose duration is an input;
* a state event's time is ``t* = T - g(T; p) / g_T`` where ``T`` is the located root,
  ``g`` the event condition after integrating over ``T`` and ``g_T`` its numeric
  derivative in ``T``. At the root ``g = 0``, so the value is the located time and the
  derivative ``dt*/dp = -(dg/dp) / g_T`` is the implicit-function-theorem derivative
  of the event time: sensitivities pass through the event.

* a transition's action (new modes, reset states) is applied to the symbolic state at
  its time: x+ = h(t*, x-, p, e), and the next segment starts at t*, so the
  sensitivities jump by dh/dx dx-/dp + dh/dp + (dh/dt + dh/dx f- - f+) dt*/dp, the
  classical jump condition, without being written out.

CasADi's algorithmic differentiation then runs through the integrators (their forward
sensitivity equations) and through the event times. The graph is exact for the plan it
came from; a parameter change that moves an event to another output interval needs a
new plan (a new numeric run), which :meth:`Model.sensitivities` does automatically.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..core.unitformat import unit_quotient
from ..errors import ParameterError, SimulationError
from ..simulate.jumps import coinciding, time_event_near
from ..simulate.plan import ActionStep, CrossingStep, Plan, Segment, TimeRef, grid_index
from ..simulate.stopping import quiet_stderr
from ..simulate.watch import Watch
from .consistent import consistent_z_expression, run_z_after
from .metric_kinds import metric_constants, metric_expression, metric_structure, run_watch
from .metrics import Metric, metric_unit, resolve_metrics
from .graph import Graph
from .plan_walk import walk_plan
from .sensitivity_result import Sensitivities
from .simultaneous import check_together, refuse_without_rate
from .tangent_metrics import tangent_gradient

__all__ = ["Graph", "build_graph", "Sensitivities", "sensitivities"]


def _condition_fns(sim, settings, i):
    """G(T, x0, z0, p, e, t0) = condition i after bridging over T, and its T-derivative
    (they call an integrator: kept per thread)."""
    cache = sim.thread_cache("condition_functions")
    key = (settings, i)
    if key not in cache:
        m = sim.model
        T = ca.MX.sym("T")
        x0 = ca.MX.sym("x0", m.n_states)
        z0 = ca.MX.sym("z0", len(m.alg_names))
        P = ca.MX.sym("p", len(m.parameter_names))
        E = ca.MX.sym("e", len(m.discrete_names))
        t0 = ca.MX.sym("t0")
        xb, zb = sim.bridge(x0, z0, ca.vertcat(P, E), t0, T, settings)
        g = m.f_cond(t0 + T, xb, zb, P, E)[i]
        G = ca.Function("G", [T, x0, z0, P, E, t0], [g])
        GT = ca.Function("GT", [T, x0, z0, P, E, t0], [ca.jacobian(g, T)])
        cache[key] = (G, GT)
    return cache[key]


def plan_constants(model, plan) -> np.ndarray:
    """The plan's numeric constants, in the order the graph's ``K`` takes them: for each
    crossing its duration T from the search start, the slope g_T and the residual g(T),
    from the numeric run's own state (see the module docstring), and the shortfall [s]
    of the knot before it (run to run a different bridge of the root finding). A
    crossing fired by a time event's jump has 1 and the time event's distance from the
    search start [s] instead of the slope and the residual (:meth:`_Replay.duration`), one
    whose condition jumped at the instant of the step before it 1 and 0."""
    sim = model.simulator
    out = []
    for s, st in enumerate(plan.steps):
        if not isinstance(st, CrossingStep):
            continue
        shortfall = float(st.duration) - float(plan.before[s])
        if st.time_event is not None:
            te = float(np.asarray(model.f_time_events(plan.p, st.e0)).ravel()[st.time_event])
            out.extend([float(st.duration), 1.0, te - float(st.start.t), shortfall])
            continue
        if st.cofired == "jump":
            out.extend([float(st.duration), 1.0, 0.0, shortfall])
            continue
        G, GT = _condition_fns(sim, plan.settings, st.crossing.index)
        nominal = (st.duration, st.x0, st.z0, plan.p, st.e0, st.start.t)
        slope = float(GT(*nominal))
        if slope == 0.0 and st.cofired == "root":
            refuse_without_rate(st, plan.steps[st.start.index])
        if slope == 0.0:
            raise SimulationError(f"{st.crossing.kind.value} '{st.crossing.name}' is tangential at "
                                  f"t = {st.time:.9g} s: its time is not differentiable")
        out.extend([float(st.duration), slope, float(G(*nominal)), shortfall])
    return np.array(out, dtype=float)


class _Replay:
    """A plan's steps on CasADi MX: the states, event times and crossing times as
    expressions of the free parameters ``P`` and the plan's constants ``K``."""

    def __init__(self, model, plan, P, K, integrands=()):
        self.model, self.plan, self.P, self.K = model, plan, P, K
        self.sim = model.simulator
        self.watch = Watch(False, (), tuple(integrands)) if integrands else None
        self.E = [ca.MX(v) for v in model.no_events()]
        self.x, self.z = model.f_x0(P), model.f_z0(P)
        if len(model.alg_names) and plan.ZS is not None:  # f_z0 may be only a guess: the run's z, solved
            self.z = consistent_z_expression(model, float(plan.det[0]), self.x, plan.ZS[0], P, self.e())
        self.q = ca.MX.zeros(len(integrands), 1)
        self.knots: dict[tuple, tuple] = {}  # knot reference -> (t, x, z, e, q)
        self.last = ("start",)  # the latest knot (an action at its instant updates it)
        self.knots[self.last] = (ca.MX(float(plan.det[0])), self.x, self.z, self.e(), self.q)
        self.starts: dict[int, tuple] = {}  # crossing step -> (t, x, z, e, q, T) at its start
        self.samples: dict[int, tuple] = {0: (self.x, self.z, self.e())}  # detection point ->
        self.events: dict[int, tuple] = {}  # event slot -> (time, x, z, e) just after it
        self.crossing_times: dict[int, ca.MX] = {}  # plan step -> located time
        self.n_crossings = 0
        self.shortfalls: dict[int, ca.MX] = {}  # crossing step -> its before knot's shortfall (in K)
        self.together: list[tuple] = []  # (step, its duration, the previous one's time): cofired roots

    def e(self) -> ca.MX:
        return ca.vertcat(*self.E) if self.E else ca.MX(0, 1)

    def time(self, ref: TimeRef):
        """A time reference as a number (fixed) or an expression of P."""
        if ref.is_fixed:
            return float(ref.t)
        if ref.kind == "time_event":
            return self.model.f_time_events(self.P, self.e())[ref.index]
        return self.crossing_times[ref.index]

    def record(self, t_num: float, x, z) -> None:
        pos = grid_index(self.plan.det, t_num)
        if pos is not None:
            self.samples[pos] = (x, z, self.e())

    def segment(self, step_no: int, seg: Segment) -> None:
        t_b = self.time(seg.end)
        out = self.sim.advance(self.x, self.z, ca.vertcat(self.P, self.e()), seg,
                               self.plan.settings, t_start=self.time(seg.start), t_end=t_b,
                               watch=self.watch)
        xs, zs = out[0], out[1]
        qs = out[2] if self.watch is not None else ca.MX(0, xs.shape[1])
        n = len(seg.inner) + 1
        for k, t in enumerate(seg.times):
            self.record(float(t), xs[:, k], zs[:, k])
            tk = t_b if k == n - 1 else ca.MX(float(t))
            self.last = ("seg", step_no, k)
            self.knots[self.last] = (tk, xs[:, k], zs[:, k], self.e(), self.q + qs[:, k])
        self.x, self.z, self.q = xs[:, n - 1], zs[:, n - 1], self.q + qs[:, n - 1]

    def duration(self, st: CrossingStep, t_a, k_T, k_slope, k_g):
        """The duration from the search start ``t_a`` to the crossing ``st`` (K entries
        k_T, k_slope, k_g: :func:`plan_constants`). A smooth root: ``T - (g(T) - g_nom) /
        g_T``, whose value is the located one exactly (strictly past the crossing) and
        whose derivative is the implicit-function one. A crossing fired by a time event's
        jump: ``T + (t_e - t_a) - (t_e - t_a)_nom``, the located value with the time
        event's derivative (dt* = dt_e). One whose condition jumped at the instant of the
        step before it: ``T`` (0), that step's time."""
        if st.time_event is not None:
            return k_T + ((self.time(st.time_event_ref()) - t_a) - k_g)
        if st.cofired == "jump":
            return k_T
        G, _ = _condition_fns(self.sim, self.plan.settings, st.crossing.index)
        return k_T - (G(k_T, self.x, self.z, self.P, self.e(), t_a) - k_g) / k_slope

    def crossing(self, step_no: int, st: CrossingStep) -> None:
        """A located crossing at ``t* = t_a + T`` (:meth:`duration`): the states just past
        it, the event time it sets, its action."""
        t_a = self.time(st.start)
        c = 4 * self.n_crossings
        self.n_crossings += 1
        self.shortfalls[step_no] = self.K[c + 3]
        T = self.duration(st, t_a, self.K[c], self.K[c + 1], self.K[c + 2])
        self.starts[step_no] = (t_a, self.x, self.z, self.e(), self.q, T)
        if st.cofired == "root" and st.time_event is None:  # checked: _replay_gradient
            self.together.append((step_no, T, t_a))
        out = self.bridge_past(t_a, T, self.K[c], self.plan.root_at_start(step_no))
        self.x, self.z = out[0], out[1]
        if self.watch is not None:
            self.q = self.q + out[2]
        t_cross = self.crossing_times[step_no] = t_a + T
        slot = st.crossing.event_slot
        if slot is not None:
            self.E[slot] = t_cross
            self.events[slot] = (t_cross, self.x, self.z, self.e())
        if st.crossing.action is not None:
            self.act(st.crossing, t_cross, run_z_after(self.plan, step_no))
        self.record(float(st.start.t) + float(st.duration), self.x, self.z)
        self.last = ("after", step_no)
        self.knots[self.last] = (t_cross, self.x, self.z, self.e(), self.q)

    def bridge_past(self, t_a, T, T_num, on_root: float | None):
        """The bridge from the state at ``t_a`` over ``T`` (value ``T_num`` [s]) to just
        past a root. ``on_root``: the duration [s] to the knot before a root on the
        bridge's start (:meth:`Plan.root_at_start`): the bridge over T_num plus the change
        over T - T_num of that knot's bridge, whose rates in T are before the switch."""
        pe, settings = ca.vertcat(self.P, self.e()), self.plan.settings
        bridge = lambda d: self.sim.bridge(self.x, self.z, pe, t_a, d, settings, watch=self.watch)  # noqa: E731
        if on_root is None:
            return bridge(T)
        full, moved, still = bridge(T_num), bridge(on_root + (T - T_num)), bridge(on_root)
        return [f + (m - s) for f, m, s in zip(full, moved, still)]

    def knot(self, ref: tuple):
        """A knot's (t, x, z, e, q); the side before a crossing is integrated when first
        asked for (to the same distance short of the located time as in the run)."""
        hit = self.knots.get(ref)
        if hit is None and ref[0] == "before":
            s = ref[1]
            t_a, x, z, e, q, T = self.starts[s]
            shortfall = self.shortfalls[s]
            out = self.sim.bridge(x, z, ca.vertcat(self.P, e), t_a, T - shortfall,
                                  self.plan.settings, watch=self.watch)
            qb = out[2] if self.watch is not None else ca.MX(0, 1)
            hit = self.knots[ref] = (t_a + T - shortfall, out[0], out[1], e, q + qb)
        if hit is None:
            raise SimulationError(f"internal: the replay has no knot {ref}")
        return hit

    def act(self, crossing, t, z_guess) -> None:
        """A transition's action on the symbolic state at time ``t`` (a number or the
        crossing's time as an expression of P): the states after a reset are the reset
        expressions of the states before it, so the sensitivities jump with them; the
        next segment starts at ``t``, which adds the change of the rate times dt/dp. The
        algebraic states are solved again at the new state (from ``z_guess``: the run's)."""
        x_new, e_new = self.model.f_actions[crossing.action](t, self.x, self.z, self.P, self.e())
        self.x = x_new
        self.E = ca.vertsplit(e_new)
        if z_guess is not None:
            self.z = consistent_z_expression(self.model, t, self.x, z_guess, self.P, self.e())

    def action(self, step_no: int, st: ActionStep) -> None:
        """A transition that held where it became watched: its action, where it stands."""
        self.act(st.crossing, self.time(st.at), run_z_after(self.plan, step_no))
        self.record(float(st.at.t), self.x, self.z)
        t, _, _, _, q = self.knots[self.last]  # the run keeps the state after the actions
        self.knots[self.last] = (t, self.x, self.z, self.e(), q)


def build_graph(model, plan, integrands=None) -> Graph:
    """Replay ``plan`` (from ``result.plan``) as a differentiable graph of the parameters,
    with the integrals of ``integrands`` (variable names; default: those of the run)."""
    if integrands is None:
        integrands = getattr(plan, "integrands", ())
    if not isinstance(plan, Plan):
        raise SimulationError("build_graph needs a plan from model.simulate() (result.plan)")
    if not plan.exact:
        raise SimulationError("build_graph needs the plan of a run made with "
                              "simulate(..., exact_plan=True), whose trajectory the replay "
                              "reproduces exactly")
    P = ca.MX.sym("p", len(model.parameter_names))
    k_values = plan_constants(model, plan)
    K = ca.MX.sym("k", len(k_values))
    replay = walk_plan(plan, _Replay(model, plan, P, K, integrands))
    out_pos = np.flatnonzero(plan.is_out)
    rec = replay.samples
    missing = [int(k) for k in out_pos if int(k) not in rec]
    if missing:
        raise SimulationError(f"internal: the plan does not cover output sample {missing[0]}")
    n_out = len(out_pos)
    X = ca.horzcat(*[rec[int(k)][0] for k in out_pos])
    Z = ca.horzcat(*[rec[int(k)][1] for k in out_pos]) if model.alg_names else ca.MX(0, n_out)
    E = ca.horzcat(*[rec[int(k)][2] for k in out_pos]) if replay.E else ca.MX(0, n_out)
    return Graph(model, P, plan.det[out_pos], X, Z, E, replay.events, replay.e(), K, k_values,
                 replay=replay)


# ---------------------------------------------------------------------------- API

def wrt_names(model, wrt) -> list[str]:
    """``wrt`` (a name, names, or None: every free parameter) as a list of free parameter
    names; a :class:`ParameterError` names an unknown, a bound or a repeated one."""
    bound = getattr(model, "bound_inputs", None) or {}  # inputs that follow a signal
    names = list([n for n in model.parameter_names if n not in bound] if wrt is None
                 else ([wrt] if isinstance(wrt, str) else wrt))
    model.check_free_parameters(names, action="differentiate with respect to")
    for n in names:
        if n in bound:
            raise ParameterError(f"wrt: input '{n}' follows the signal given for it (inputs=), so "
                                 "nothing depends on its value; leave it out of wrt")
    repeated = next((n for i, n in enumerate(names) if n in names[:i]), None)
    if repeated is not None:
        raise ParameterError(f"wrt: '{repeated}' is given twice; give each parameter once")
    if wrt is not None:  # named, not every parameter: a zero column is worth a word
        model.warn_unused(names)
    return names


def sensitivities(model, metrics=None, wrt=None, params=None, t_end=None, method="tangents",
                  **sim_options) -> Sensitivities:
    """Metrics and their exact gradients by forward sensitivities through the simulation.

    One numeric run fixes the plan (segments, events, active samples of max/min). With
    ``method="tangents"`` (the default) the plan's steps are integrated again with the
    sensitivity equations, one direction per parameter in ``wrt``, and the event-time
    corrections are chained numerically (:mod:`cedecouple.analysis.tangents`); with
    ``method="replay"`` the run is rebuilt as a CasADi graph (:func:`build_graph`) and
    differentiated by CasADi's forward AD. Both differentiate the same steps.
    """
    import time as _time
    wall = _time.perf_counter()
    if isinstance(metrics, dict) and metrics and all(isinstance(v, Metric) for v in metrics.values()):
        specs = dict(metrics)  # already resolved (a sweep's)
    else:
        specs = resolve_metrics(model, metrics)
    if not specs:
        from ..errors import ModelError
        raise ModelError(f"model '{model.name}' declares no metrics; pass metrics={{name: spec}}")
    if method not in ("tangents", "replay"):
        raise ParameterError(f"sensitivities: method must be 'tangents' or 'replay', got {method!r}")
    if sim_options.get("inputs"):  # the gradients as the run: of the model the signals drive
        model = model.with_inputs(sim_options.pop("inputs"))
    wrt = wrt_names(model, wrt)
    result = model.simulate(params=params, t_end=t_end, exact_plan=method == "replay",
                            metrics=specs, **sim_options)
    model.check_unique_start(model.parameter_vector(params))
    check_differentiable_plan(model, result)
    check_distinct_time_events(model, result.plan, wrt)
    names = list(specs)
    values = [result.metrics[n] for n in names]
    gradient_of = tangent_gradient if method == "tangents" else _replay_gradient
    Jv = gradient_of(model, result, [specs[n] for n in names], wrt)
    gradient = {n: {p: float(Jv[i, j]) if np.isfinite(values[i]) else float("nan")
                    for j, p in enumerate(wrt)} for i, n in enumerate(names)}
    return Sensitivities(dict(zip(names, values)), gradient, wrt, result, _time.perf_counter() - wall,
                         units=_units(specs, wrt, result.units))


def check_differentiable_plan(model, result) -> None:
    """Raise SimulationError where the run's steps have no derivative that the
    sensitivities can chain: a model without states (no plan), or a crossing located at
    a time event whose condition does not jump across zero there (the run marks those it
    does, :mod:`cedecouple.simulate.jumps`; their time is the time event's). A
    continuous condition that reaches zero at a time event, or a threshold at an edge of
    the jump, has two different one-sided derivatives of its time (d t / d threshold is
    1 / rate on one side, 0 on the other)."""
    plan = result.plan
    if plan is None:
        raise SimulationError(f"model '{model.name}' has no states: its sensitivities are not "
                              "computed (only a model integrated in time has a plan to differentiate)")
    if model.f_time_events.numel_out(0) == 0:
        return
    for st in plan.steps:
        if not isinstance(st, CrossingStep) or st.time_event is not None:
            continue
        te = np.asarray(model.f_time_events(plan.p, st.e0), dtype=float).ravel()
        k = time_event_near(te, st.time)
        if k is not None:
            raise SimulationError(
                f"{st.crossing.kind.value} '{st.crossing.name}' fires at t = {st.time:.12g} s, at "
                f"the time event t = {te[k]:.12g} s, but its condition does not jump across zero "
                "there (it reaches zero at the time event, where its rate changes, or its "
                "threshold lies at an edge of the jump): its time has two different one-sided "
                "derivatives. Move the threshold or the time event apart")


def check_distinct_time_events(model, plan, wrt) -> None:
    """Raise SimulationError where the run stopped at a time event (a segment's end, or
    the jump that fired a crossing) that coincides with another one which moves
    differently with the parameters ``wrt`` or the event times: the run stops there once,
    under one of them, so the states' sensitivities would take the whole change of the
    rates (or the jump) as moving with that one. Two Steps at the same start time, each
    moving with its own start time, are such a pair."""
    stops = [(st.end.index, float(st.end.t), plan.stop_e[s]) for s, st in enumerate(plan.steps)
             if isinstance(st, Segment) and s in plan.stop_e]
    stops += [(st.time_event, float(st.time), st.e0) for st in plan.steps
              if isinstance(st, CrossingStep) and st.time_event is not None]
    cols = [model.parameter_names.index(n) for n in wrt]
    for k, t, e in stops:
        same = coinciding(np.asarray(model.f_time_events(plan.p, e), dtype=float).ravel(), k)
        if len(same) < 2:
            continue
        J = _time_event_jacobian(model)(plan.p, e)
        J = np.hstack([np.asarray(J[0])[:, cols], np.asarray(J[1])])[same]
        if not np.allclose(J, J[:1], rtol=1e-9, atol=1e-12):
            raise SimulationError(
                f"model '{model.name}': the time events {', '.join(str(int(i)) for i in same)} "
                f"(in the model's order) coincide at t = {t:.12g} s but move differently with the "
                "parameters: the run stops there once, so their sensitivities cannot be told "
                "apart. Move them apart (a different start time) or differentiate with respect to "
                "parameters that move them alike")


def _time_event_jacobian(model) -> ca.Function:
    """(p, e) -> (d t_e / d p, d t_e / d e) of the model's time events, built once."""
    def build():
        te = model.f_time_events
        P, E = ca.MX.sym("p", te.size1_in(0)), ca.MX.sym("e", te.size1_in(1))
        out = te(P, E)
        return ca.Function("time_event_jacobian", [P, E], [ca.jacobian(out, P), ca.jacobian(out, E)])
    return model.simulator.shared_function(("time_event_jacobian",), build)


def _units(specs, wrt, units) -> dict:
    """The units of the metric values, the parameters and each gradient."""
    values = {n: metric_unit(spec, units) for n, spec in specs.items()}
    params = {p: units.get(p, "") for p in wrt}
    return {"values": values, "parameters": params,
            "gradient": {n: {p: unit_quotient(values[n], params[p]) for p in wrt} for n in specs}}


def _forward_jacobian(model, names, all_dirs, one_dir, inputs) -> np.ndarray:
    """The replay's forward derivative, all directions in one sensitivity integration, or
    one at a time where that fails (CVODES can stall on the combined sensitivity system
    right after a contact switch, CV_TOO_MUCH_WORK, where each direction alone integrates
    fine); a :class:`SimulationError` where that fails too. CasADi's dump of the failing
    integrator's inputs (~200 lines) is kept off the terminal."""
    with quiet_stderr():
        try:
            return np.asarray(all_dirs(*inputs))
        except RuntimeError:
            pass
        try:
            return np.column_stack([np.asarray(f(*inputs)).ravel() for f in one_dir])
        except RuntimeError as err:
            said = str(err).strip().splitlines()[-1][:200]
    raise SimulationError(
        f"'{model.name}': the replay's sensitivity integration failed for the metrics "
        f"{', '.join(names)} (the integrator said: {said}); method='tangents' (the default) "
        "integrates the sensitivities with their own error control, and a smooth maximum's "
        "stretch with a fallback where that stalls (docs/analysis.md)" + _dae_hint(model))


def _dae_hint(model) -> str:
    """For a DAE: why the replay can fail at a small atol where the tangents pass."""
    if not model.is_dae:
        return ""
    return ("; on a DAE the replay shares the run's IDAS options, which keep the algebraic "
            "states and their sensitivities in the error test: at atol <= 1e-11 that can stall "
            "(IDA_TOO_MUCH_WORK, or IDACalcIC's IDA_LINESEARCH_FAIL at a start); the tangents "
            "leave them out of it (docs/reliability.md, \"Tight tolerances\")")


def _replay_gradient(model, result, specs, wrt) -> np.ndarray:
    """d metrics / d wrt by CasADi's forward AD of the replayed run (:func:`build_graph`),
    the graph and its derivative cached per plan structure."""
    names = [s.name for s in specs]
    structure = tuple(metric_structure(result, s) for s in specs)
    key = (result.plan.signature(), tuple(wrt), tuple(names), structure)
    cache = model.simulator.thread_cache("gradients")  # the graphs call integrators
    k_values = plan_constants(model, result.plan)
    c_values = np.array([c for s in specs for c in metric_constants(result, s)], dtype=float)
    fns = cache.get(key)
    if fns is None:
        # the graph and its forward derivative, built once per plan structure: runs whose
        # crossings fall in the same output intervals reuse them with their own constants
        graph = build_graph(model, result.plan, run_watch(specs).integrands)
        consts: list[ca.MX] = []
        # the metrics, then the durations and start times of the roots fired with the
        # step before them (whether they move apart: check_together)
        together = graph.replay.together
        F = ca.vertcat(*[metric_expression(graph, result, s, consts) for s in specs],
                       *[v for _, T, t_a in together for v in (T, t_a)])
        C = ca.vertcat(*consts) if consts else ca.MX(0, 1)
        seeds = np.zeros((len(model.parameter_names), len(wrt)))
        for j, p in enumerate(wrt):
            seeds[model.parameter_names.index(p), j] = 1.0
        args = [graph.P, graph.K, C]
        all_dirs = ca.Function("metric_gradients", args, [ca.jtimes(F, graph.P, ca.DM(seeds), False)])
        one_dir = [ca.Function(f"metric_gradient_{j}", args,
                               [ca.jtimes(F, graph.P, ca.DM(seeds[:, j]), False)]) for j in range(len(wrt))]
        fns = cache[key] = (all_dirs, one_dir, [s for s, _, _ in together])
        if len(cache) > 32:
            cache.pop(next(iter(cache)))
    all_dirs, one_dir, together = fns
    inputs = (result.plan.p, k_values, c_values)
    rows = len(names) + 2 * len(together)
    J = _forward_jacobian(model, names, all_dirs, one_dir, inputs).reshape(rows, len(wrt))
    scale = np.array([abs(float(result.plan.p[model.parameter_names.index(p)])) or 1.0 for p in wrt])
    for k, s in enumerate(together):  # as the tangents check them, per scaled direction
        dT, dt_a = J[len(names) + 2 * k] * scale, J[len(names) + 2 * k + 1] * scale
        check_together(result.plan, result.plan.steps[s], -dT, 1.0, dt_a, wrt)
    return J[:len(names)]
