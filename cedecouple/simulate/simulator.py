"""Stage 6: simulate a compiled model with CasADi's integrators.

CVODES integrates ODE models, IDAS semi-explicit DAE models. Integration is split at
every time event (times known in advance, such as the drive's phase changes), so no step
straddles a kink. State events (sensor triggers), invariants and switches are detected
between any two output points, however briefly a condition changes sign, by indicator
integrals (:mod:`cedecouple.simulate.watch`; states of the integrator by default,
:mod:`cedecouple.simulate.indicators`), and located on a time-scaled copy of the
integrator (:mod:`cedecouple.simulate.crossings`); integration then restarts from the exact event
state with the event's time known to the equations. Invariants (a gas volume that must
stay positive) are located the same way and end the simulation with a
:class:`~cedecouple.errors.SimulationError`.

:class:`Simulator` holds what does not change between runs and offers the steps a run
is made of (build an integrator, advance over a :class:`~cedecouple.simulate.plan.Segment`,
locate a crossing, evaluate the variables); one run's state lives in a
:class:`~cedecouple.simulate.run.Run`, and the sensitivity replay calls the same steps
on CasADi symbols.
"""

from __future__ import annotations

import threading
import time as _time
from collections import OrderedDict

import casadi as ca
import numpy as np

from ..errors import ParameterError, SimulationError
from .algebraic import consistent_z
from .buffers import Evaluator, IntegratorCall
from .crossings import Located, locate_crossing
from .failure import bridge_failures, integration_failure
from .hoist import HoistedIntegrator, hoisted_dae
from .indicators import indicator_dae, integrate_points, n_indicator_states, n_indicators, state_tolerances
from .plan import IntegratorSettings, Plan, Segment, spans
from .result import Result
from .run import Run, detection_grid, output_grid
from .static import run_static
from .settings import DEFAULT_N_OUT
from .stats import count_integration
from .stopping import STOPPING_OPTIONS, stopping_dae
from .watch import Watch, quadrature_expression

__all__ = ["Simulator", "SIMULATE_OPTIONS", "Plan"]

#: Keyword options of Model.simulate beyond params, t_end, t_eval, rtol, atol.
SIMULATE_OPTIONS = {
    "n_out": "number of output points when t_eval is not given (default 501)",
    "dt": "output step [s] when t_eval is not given (instead of n_out)",
    "event_dt": "largest spacing [s] of extra points on which state events are also "
                "checked (default: none; crossings are found between any two points by the "
                "integrator's own steps, see cedecouple.simulate.watch)",
    "max_step": "largest integrator step [s], of every integration (default: unlimited)",
    "max_num_steps": "largest number of integrator steps between two output points (default 100000)",
    "exact_plan": "integrate again up to each located crossing, so that the run and its "
                  "differentiable replay are bitwise equal (default False; "
                  "Model.sensitivities sets it)",
    "indicator_states": "carry the condition indicators as states of the grid integrator "
                        "(default True): ~1 us less per integrator step than as quadratures "
                        "(10-25 % faster on the paper models); False: quadratures, whose "
                        "steps are exactly those of the model alone (results differ within "
                        "the integration error, ~1e-6); exact_plan always uses quadratures "
                        "(see cedecouple.simulate.indicators)",
}

# CasADi builds integrators (derivatives, code) one at a time in this process: building
# is rare (cached per thread), calling is what runs concurrently
_BUILD_LOCK = threading.RLock()
#: functions kept by :meth:`Simulator.shared_function`; the least recently used go first
#: beyond this (a study whose t_end moves builds new ones every run, ~0.6 MB each)
MAX_SHARED_FUNCTIONS = 256
#: at most this many buffered evaluators per thread (:meth:`Simulator.call_numeric`): each
#: holds its function (and so keeps it alive) and work memory of its size; a run with a new
#: number of samples (t_end or n_out moving) adds a few mapped functions
MAX_EVALUATORS = 256
#: CasADi types: integrator inputs of these are called symbolically (the replay)
_SYMBOLIC = (ca.MX, ca.SX, ca.DM)


class Simulator:
    """Integrates one Model; keeps its integrators so repeated runs do not rebuild them.

    Thread-safe: the CasADi functions shared by all threads are only evaluated (each
    call checks out its own work memory); the integrators, whose work memory cannot be
    shared, are built per thread (:meth:`thread_cache`), and each run keeps its state in
    a :class:`~cedecouple.simulate.run.Run` of its own.

    ``dae_function`` (t, x, z, [p; e]) and ``bridge_function`` (tau, x, z, [p; e; t0; T],
    the same DAE in scaled time tau in [0, 1] over a duration T) are what the
    integrators are built from (by :meth:`integrator`, with the parameter-only
    subexpressions hoisted out); a benchmark may replace them before the first run.
    """

    #: hoist the parameter-only subexpressions out of the integrators' DAE (an experiment
    #: may set it False before the first run)
    hoist = True

    def __init__(self, model):
        self.model = model
        self.plugin = "idas" if model.is_dae else "cvodes"
        m = model
        tau, t0, T = ca.SX.sym("tau"), ca.SX.sym("t0"), ca.SX.sym("T")
        t_of_tau = t0 + tau * T
        ode = ca.substitute(m.ode_expr, m.t, t_of_tau)
        alg = ca.substitute(m.alg_expr, m.t, t_of_tau)
        u = ca.SX(0, 1)
        empty = ca.SX(0, 1)
        self.dae_function = ca.Function("dae", [m.t, m.X, m.Z, ca.vertcat(m.P, m.E), u],
                                        [m.ode_expr, m.alg_expr, empty, empty],
                                        ca.dyn_in(), ca.dyn_out())
        self.bridge_function = ca.Function("bridge_dae", [tau, m.X, m.Z, ca.vertcat(m.P, m.E, t0, T), u],
                                           [T * ode, alg, empty, empty], ca.dyn_in(), ca.dyn_out())
        self._local = threading.local()
        # functions built on first use, evaluated by every thread, least recently used first
        self._shared: OrderedDict = OrderedDict()
        self._t_of_tau = (tau, t0, T, t_of_tau)

    def dae_functions(self, watch: Watch | None):
        """(dae, bridge_dae) with the quadratures of ``watch`` (None: the plain ones)."""
        if watch is None or watch.empty:
            return self.dae_function, self.bridge_function

        def build():
            m = self.model
            tau, t0, T, t_of_tau = self._t_of_tau
            q = quadrature_expression(m, watch)
            ode, alg = self.dae_function(m.t, m.X, m.Z, ca.vertcat(m.P, m.E), ca.SX(0, 1))[:2]
            u, empty = ca.SX(0, 1), ca.SX(0, 1)
            dae = ca.Function("dae_q", [m.t, m.X, m.Z, ca.vertcat(m.P, m.E), u], [ode, alg, q, empty],
                              ca.dyn_in(), ca.dyn_out())
            sub = lambda ex: ca.substitute(ex, m.t, t_of_tau)
            bridge = ca.Function("bridge_dae_q", [tau, m.X, m.Z, ca.vertcat(m.P, m.E, t0, T), u],
                                 [T * sub(ode), sub(alg), T * sub(q), empty], ca.dyn_in(), ca.dyn_out())
            return dae, bridge
        return self.shared_function(("dae", watch), build)

    # -- what is kept between runs ------------------------------------------------------
    def thread_cache(self, name: str) -> dict:
        """A dict of the calling thread's own, for objects that hold CasADi integrators
        (integrators, graphs calling them): such objects must not be called from two
        threads at once. It lives as long as the thread and this simulator."""
        return self._local.__dict__.setdefault(name, {})

    def shared_function(self, key, build) -> ca.Function:
        """The function ``build()`` made once for all threads (integrator-free functions
        only: CasADi evaluates those concurrently, each call with its own memory); at most
        MAX_SHARED_FUNCTIONS are kept, the least recently used evicted first (a study whose
        t_end moves builds new ones every run, an optimisation one per metric structure)."""
        f = self._shared.get(key)
        if f is not None:
            try:  # the most recently used now (each OrderedDict call is atomic)
                self._shared.move_to_end(key)
            except KeyError:  # evicted meanwhile by another thread: f is still good
                pass
            return f
        with _BUILD_LOCK:
            f = self._shared.get(key)
            if f is None:
                while len(self._shared) >= MAX_SHARED_FUNCTIONS:
                    self._shared.popitem(last=False)
                f = self._shared[key] = build()
        return f

    # -- integrators ----------------------------------------------------------------------
    def create_integrator(self, t0: float, grid, settings: IntegratorSettings,
                          watch: Watch | None = None, indicator_states: bool = False,
                          stopping: bool = False, watched: tuple | None = None) -> ca.Function:
        """The integrator from the fixed time t0 [s] to the fixed times ``grid`` [s], with
        the quadratures of ``watch`` (built once per thread and (t0, grid, settings, watch));
        ``indicator_states``: the condition indicators as states after the model's own
        (:mod:`cedecouple.simulate.indicators`; ``watch`` then names the other quadratures).
        ``stopping``: its p ends with a time t_stop [s], and it stops at the first step past
        t_stop, the steps before bit for bit those without (:mod:`cedecouple.simulate.stopping`).
        With indicator states ``watched`` says so instead: None, no stops; a tuple (perhaps
        empty), p ends with the stops of :func:`~cedecouple.simulate.indicators.crossing_stops`
        and these indicator rows are watched (:func:`~cedecouple.simulate.indicators.indicator_dae`)."""
        cache = self.thread_cache("grid_integrators")
        key = (float(t0), self._grid_key(grid), settings, watch, indicator_states,
               stopping and not indicator_states, watched)
        f = cache.get(key)
        if f is None:
            if len(cache) > 256:
                cache.clear()
            dae, options = self.dae_functions(watch)[0], settings.options(watch)
            if indicator_states:
                dae = indicator_dae(self, watch, watched)
                options = state_tolerances(options, self.model.n_states, n_indicator_states(self.model))
                if watched is not None:  # it stops (simulate/segment_stops.py, simulate/lookahead.py)
                    options = dict(options, **STOPPING_OPTIONS)
            elif stopping:  # a look-ahead integration (simulate/lookahead.py)
                dae = self.shared_function(("stopping", id(dae)), lambda: (dae, stopping_dae(dae)))[1]
                options = dict(options, **STOPPING_OPTIONS)
            f = cache[key] = self.integrator("segment", dae, t0, grid, options)
        return f

    def _grid_key(self, grid) -> bytes:
        """The times ``grid`` [s] rounded to 1e-15 s, as bytes (grids that differ by less
        share an integrator): rounded once per grid and thread, not on every call."""
        grid = np.asarray(grid, dtype=float)
        rounded = self.thread_cache("grid_keys")
        key = rounded.get(grid.tobytes())
        if key is None:
            if len(rounded) > 256:
                rounded.clear()
            key = rounded[grid.tobytes()] = np.round(grid, 15).tobytes()
        return key

    def create_bridge(self, settings: IntegratorSettings, watch: Watch | None = None,
                      n_points: int = 1) -> ca.Function:
        """The integrator from t0 over a duration T (both inputs), in scaled time
        tau in [0, 1], to the ``n_points`` points tau = k / n_points (built once per
        thread, settings, watch and n_points)."""
        cache = self.thread_cache("bridges")
        key = (settings, watch, n_points)
        f = cache.get(key)
        if f is None:
            grid = [k / n_points for k in range(1, n_points + 1)]
            f = cache[key] = self.integrator("bridge", self.dae_functions(watch)[1], 0.0, grid,
                                             settings.scaled_options(settings.bridge_span, watch))
        return f

    def integrator(self, name: str, dae: ca.Function, t0: float, grid, options: dict,
                   n_hoist: int | None = None) -> ca.Function:
        """``ca.integrator(name, plugin, dae, t0, grid, options)`` for a DAE whose p starts
        with [P; E]: what depends on P and E alone (or on the first ``n_hoist`` entries of
        p, all constant within a call) is computed once per call, not in every evaluation
        (unless ``hoist`` is False; :mod:`cedecouple.simulate.hoist`). It is called with
        the DAE's own p, numbers or symbols."""
        n = self.model.P.numel() + self.model.E.numel() if n_hoist is None else int(n_hoist)
        key = ("hoisted", id(dae), n)  # the entry holds dae: its id is not reused meanwhile
        dae_h, extender = self.shared_function(key, lambda: (dae, *hoisted_dae(dae, n)))[1:] \
            if self.hoist else (dae, None)
        with _BUILD_LOCK:
            F = ca.integrator(name, self.plugin, dae_h, float(t0), [float(v) for v in grid], options)
        return F if extender is None else HoistedIntegrator(F, extender, n)

    def bridge(self, x, z, pe, t0, T, settings: IntegratorSettings, stats=None,
               watch: Watch | None = None, n_points: int = 1):
        """States after a duration T [s] from (t0, x, z); numbers or CasADi MX. With a
        ``watch``: (states, algebraic states, quadratures from t0); ``n_points`` > 1:
        at the n_points times t0 + k T / n_points, one column each."""
        free, controlled = watch.split() if watch is not None else (None, None)
        if isinstance(pe, np.ndarray) and isinstance(t0, float) and isinstance(T, float):
            pp = np.concatenate([pe, [t0, T]])
            F = self.create_bridge(settings, free, n_points)
            if controlled is None and isinstance(F, ca.Function) and not isinstance(x, _SYMBOLIC) \
                    and not isinstance(z, _SYMBOLIC):  # numbers, one integration: its buffer at once
                c = self.integrator_call(F)
                r = c(x, z, pp)
                if stats is not None:
                    count_integration(c, stats)
                return (r["xf"], r["zf"]) if watch is None else (r["xf"], r["zf"], r["qf"])
        else:
            pp = ca.vertcat(pe, t0, T)
        return self._integrate(lambda w: self.create_bridge(settings, w, n_points), x, z, pp,
                               watch, free, controlled, stats)

    def _integrate(self, make, x, z, p, watch, free, controlled, stats):
        """Call the integrator ``make(free)`` (states and free quadratures) and, for the
        integrands, ``make(controlled)`` from the same start (see :meth:`Watch.split`)."""
        call = self._caller(x, z, p)
        F = make(free)
        r = call(F)
        if stats is not None:
            count_integration(r.get("stats", F), stats)
        if watch is None:
            return r["xf"], r["zf"]
        q = r["qf"]
        if controlled is not None:
            F2 = make(controlled)
            r2 = call(F2)
            q2 = r2["qf"]
            if stats is not None:
                count_integration(r2.get("stats", F2), stats)
            q = (ca.vertcat(q, q2) if isinstance(q, ca.MX) else np.vstack([q, q2])) if free is not None else q2
        return r["xf"], r["zf"], q

    def _caller(self, x, z, p):
        """F -> F's outputs from (x, z, p): through a buffer for numbers, else an ordinary call."""
        if isinstance(x, _SYMBOLIC) or isinstance(z, _SYMBOLIC) or isinstance(p, _SYMBOLIC):
            return lambda F: F(x0=x, z0=z, p=p)

        def call(F):
            if not isinstance(F, ca.Function):  # a stand-in (tests): called as a function
                return F(x0=x, z0=z, p=p)
            c = self.integrator_call(F)
            res = c(x, z, p)
            res["stats"] = c
            return res
        return call

    def integrator_call(self, F: ca.Function) -> IntegratorCall:
        calls = self.thread_cache("integrator_calls")  # the calling thread's, one per F
        c = calls.get(id(F))
        if c is None or c.F is not F:
            if len(calls) > 512:  # as the integrators' own caches: bounded
                calls.clear()
            c = calls[id(F)] = IntegratorCall(F)
        return c

    def advance(self, x, z, pe, segment: Segment, settings: IntegratorSettings, stats=None,
                t_start=None, t_end=None, watch: Watch | None = None, indicator_states=False,
                stops=None):
        """Integrate over ``segment`` from (x, z) with ``pe`` = [p; e]; the states and
        algebraic states at ``segment.times``, one column each (with a ``watch``, also
        its quadratures from the segment's start).

        A start or end that is not fixed (a time event that depends on the parameters, a
        crossing) is bridged by the time-scaled integrator; fixed points go through one grid
        integrator. ``t_start``, ``t_end``: the ends' values (default: the run's numbers; the
        replay passes MX and gets MX back). ``indicator_states`` (numbers only): the grid
        integrator carries the condition indicators as states (simulate/indicators.py).
        ``stops`` (numbers only; :func:`~cedecouple.simulate.indicators.crossing_stops`,
        without indicator states its t_stop alone) may end the grid integration early, as
        may a failure of it then: fewer columns, the first ones of the whole integration."""
        t_a = segment.start.t if t_start is None else t_start
        t_b = segment.end.t if t_end is None else t_end
        b_fixed = segment.end.is_fixed
        cols: list = []  # (x, z, q) blocks; q from the segment's start
        q0 = 0.0
        if b_fixed and t_end is None:
            pts = segment.times  # the inner points, then the end
        else:
            inner = np.asarray(segment.inner, dtype=float)
            pts = np.append(inner, float(t_b)) if b_fixed else inner
        cur = t_a

        def push(out):  # a block (x, z[, q]); its last states
            nonlocal q0
            q = None
            if watch is not None:
                q = out[2]
                if isinstance(q, ca.MX):
                    q = q + ca.repmat(q0, 1, q.shape[1]) if isinstance(q0, ca.MX) else q
                else:
                    q = np.asarray(q) + np.asarray(q0).reshape(-1, 1)
                q0 = q[:, -1]
            cols.append((out[0], out[1], q))
            return out[0][:, -1], out[1][:, -1]
        if len(pts) and not segment.start.is_fixed:
            x, z = push(self.bridge(x, z, pe, cur, float(pts[0]) - cur, settings, stats, watch))
            cur, pts = float(pts[0]), pts[1:]
        states = bool(indicator_states and watch is not None and watch.indicators and n_indicators(self.model))
        if len(pts) and (states or stops is not None):
            out = integrate_points(self, cur, pts, x, z, pe, settings, watch, stats, states, stops)
            if out[0].shape[1] < len(pts):  # stopped early: no end bridge
                if out[0].shape[1]:
                    push(out)
                return self._joined(cols, watch) if cols else out
            x, z = push(out)
            cur = float(pts[-1])
        elif len(pts):
            free, controlled = watch.split() if watch is not None else (None, None)
            x, z = push(self._integrate(lambda w: self.create_integrator(cur, pts, settings, w), x, z, pe,
                                        watch, free, controlled, stats))
            cur = float(pts[-1])
        if not b_fixed:
            push(self.bridge(x, z, pe, cur, segment.to_end(cur, t_b), settings, stats, watch))
        return self._joined(cols, watch)

    def _joined(self, cols, watch):
        """The blocks of :meth:`advance` side by side (numbers or MX)."""
        if isinstance(cols[0][0], ca.MX):
            xs, zs = ca.horzcat(*[c[0] for c in cols]), ca.horzcat(*[c[1] for c in cols])
            return (xs, zs) if watch is None else (xs, zs, ca.horzcat(*[c[2] for c in cols]))
        def join(k, n):  # part k of every block, n rows
            if len(cols) == 1:
                return np.asarray(cols[0][k]).reshape(n, -1)
            return np.hstack([np.asarray(c[k]).reshape(n, -1) for c in cols])
        nx, nz = self.model.n_states, len(self.model.alg_names)
        xs = join(0, nx)
        zs = join(1, nz) if nz else np.zeros((0, xs.shape[1]))
        if watch is None:
            return xs, zs
        nq = watch.size(len(self.model.crossings))
        return xs, zs, (join(2, nq) if nq else np.zeros((0, xs.shape[1])))

    # -- crossings ------------------------------------------------------------------------
    def conditions(self, t, x, z, p, e) -> np.ndarray:
        """Every condition (rows: ``model.crossings``) at one point."""
        return self.call_numeric(self.model.f_cond, t, x, z, p, e).ravel()

    def condition_rates(self, t, x, z, p, e) -> np.ndarray:
        """Time derivatives of the conditions along the trajectory: dg/dx f + dg/dt.

        The end state of a bridge over T moves with dx/dT = f, so this is dg/dT exactly
        for an ODE (for a DAE the algebraic states' own rates are left out, which only
        slows the iteration down; the bracket keeps it safe)."""
        def build():
            m = self.model
            g = m.conditions_expr
            rate = ca.mtimes(ca.jacobian(g, m.X), m.ode_expr) + ca.jacobian(g, m.t)
            return ca.Function("condition_rates", [m.t, m.X, m.Z, m.P, m.E], [rate])
        return self.call_numeric(self.shared_function("condition_rates", build), t, x, z, p, e).ravel()

    def locate_crossing(self, active, t_a: float, t_b, x, z, p, e, settings: IntegratorSettings,
                        stats: dict, seen=(), watch: Watch | None = None, end=None,
                        beyond: float = 0.0) -> Located:
        """The earliest of the ``active`` crossings in (t_a, t_b] [s] from (x, z) at t_a, with p and
        e; ``seen``, ``end``: the crossings and states the detection saw at t_b; ``watch``: the
        quadratures of Newton's last bridge; ``beyond`` [s]: how far past t_b the restart
        may lie (:func:`crossings.locate_crossing`)."""
        pe = np.concatenate([p, e])
        with bridge_failures(self.model.name, t_a, float(t_b), settings):  # CasADi's: ours
            return locate_crossing(
                active, t_a, t_b - t_a, x, z,
                bridge=lambda T, w=None: self.bridge(x, z, pe, t_a, T, settings, watch=w), watch=watch,
                conditions=lambda t, xt, zt: self.conditions(t, xt, zt, p, e),
                rates=lambda t, xt, zt: self.condition_rates(t, xt, zt, p, e), stats=stats, seen=seen,
                end=end, beyond=beyond)

    # -- numeric evaluation -------------------------------------------------------------
    def mapped(self, f, n: int) -> ca.Function:
        """``f.map(n)``, built once per (function name, n): ``f``'s name must identify it
        among the simulator's functions."""
        return self.shared_function(("map", f.name(), n), lambda: f.map(n))

    def call_numeric(self, f, *args) -> np.ndarray:
        """The first output of ``f`` as a numpy array, through ``Function.buffer`` where
        its inputs and output are dense (:class:`~cedecouple.simulate.buffers.Evaluator`,
        kept per function and per thread, at most MAX_EVALUATORS); anything else through an
        ordinary call."""
        cache = self.thread_cache("buffers")
        ev = cache.get(id(f))
        if ev is None or ev.f is not f:
            cache.pop(id(f), None)
            while len(cache) >= MAX_EVALUATORS:  # the oldest first
                cache.pop(next(iter(cache)))
            ev = cache[id(f)] = Evaluator(f)
        return ev(*args)

    def evaluate(self, t, X, Z, p, E) -> dict[str, np.ndarray]:
        """Every variable and output on the samples (rows of X, Z, E at times t)."""
        m = self.model
        n = len(t)
        P = np.repeat(p[:, None], n, axis=1)
        V = self.call_numeric(self.mapped(m.f_vars, n), t[None, :], X.T, Z.T, P, E.T)
        values = dict(zip(m.var_names, V))
        if m.out_names:
            Y = self.call_numeric(self.mapped(m.f_out, n), t[None, :], X.T, Z.T, P, E.T)
            values.update(zip(m.out_names, Y))
        return values

    def consistent_z(self, t0, x, z_guess, p, e):
        """Algebraic states that satisfy the algebraic equations at (t0, x)
        (:func:`cedecouple.simulate.algebraic.consistent_z`)."""
        return consistent_z(self, t0, x, z_guess, p, e)

    # -- one run --------------------------------------------------------------------------
    def run(self, params, t_end, t_eval, rtol, atol, n_out=DEFAULT_N_OUT, event_dt=None, max_step=None,
            max_num_steps=100000, exact_plan=False, dt=None, watch: Watch | None = None,
            indicator_states=True) -> Result:
        """One simulation (arguments as :meth:`cedecouple.Model.simulate`); the result
        carries its :class:`~cedecouple.simulate.plan.Plan` in ``result.plan``. ``watch``:
        the variables whose extrema are located and whose integrals are metrics (the
        condition indicators are added whenever the model has conditions)."""
        m = self.model
        wall = _time.perf_counter()
        grid = output_grid(t_eval, t_end, n_out, dt)
        if not (rtol > 0 and atol > 0):
            raise ParameterError(f"tolerances must be positive, got rtol={rtol}, atol={atol}")
        p = m.parameter_vector(params)
        det = detection_grid(grid, event_dt, bool(m.crossings))
        settings = IntegratorSettings(float(rtol), float(atol), max_step, max_num_steps,
                                      *(spans(det) if max_step else ()))
        if m.n_states == 0:
            return run_static(self, grid, p, rtol, atol, wall)
        w = watch or Watch()
        w = Watch(bool(m.crossings), w.located, w.integrands)
        is_out = np.ones(len(det), dtype=bool) if det is grid else np.isin(det, grid)
        run = Run(self, p, det, is_out, settings, exact=bool(exact_plan), watch=w,
                  indicator_states=bool(indicator_states) and not exact_plan)
        m.warn_start_mismatch(p, run.x, run.z)  # where the joined bodies really start
        run.integrate()
        return run.result(wall)

    def rerun(self, result, watch: Watch) -> Result:
        """The run of ``result`` again (same parameters, points and settings), with the
        quadratures of ``watch`` as well: the same steps and knots, for a metric that
        needs what the first run did not integrate along."""
        plan, old = result.plan, result.watch
        w = Watch(old.indicators, tuple(dict.fromkeys(old.located + watch.located)),
                  tuple(dict.fromkeys(old.integrands + watch.integrands)))
        run = Run(self, plan.p, plan.det, plan.is_out, plan.settings, exact=plan.exact, watch=w,
                  indicator_states=plan.indicator_states)
        run.integrate()
        return run.result(_time.perf_counter())

    def integration_failure(self, t0, seg, x, z, p, e, settings, err) -> SimulationError:
        """The error for an integration that failed on the points ``seg`` after t0
        (:func:`cedecouple.simulate.failure.integration_failure`)."""
        return integration_failure(self, t0, seg, x, z, p, e, settings, err)
