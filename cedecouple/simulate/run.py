"""One numeric simulation in progress: its state, its steps, what it records.

:class:`Run` integrates from one :class:`~cedecouple.simulate.plan.TimeRef` to the next
with the public steps of :class:`~cedecouple.simulate.simulator.Simulator`: advance over
a segment up to the next time event, look for a crossing on the segment's detection
points, locate it, apply it (an event fires, a switch restarts, a transition changes modes
and resets states, an invariant stops the run). Each step is recorded in the run's :class:`~cedecouple.simulate.plan.Plan`. A Run
is used by one thread; nothing of it is kept on the shared simulator.
"""

from __future__ import annotations

import time as _time
from dataclasses import replace
from functools import partial
from itertools import compress, repeat

import numpy as np

from ..compiler.conditions import CrossingKind
from ..core.component import Transition
from ..errors import ParameterError, SimulationError
from ..interrupts import interrupted
from .crossings import (Located, active_crossings, before_each, condition_tolerances, crossed_between,
                        find_excursion, first_crossing, first_in_bracket, hidden_crossings, noise_floor,
                        room_past)
from .jumps import also_fired, smooth_first, step_marks
from .failure import bridge_failures
from .knots import Knots
from .lookahead import look_ahead
from .plan import (TIME_MATCH, ActionStep, CrossingStep, Plan, Segment, TimeRef, Trajectory, grid_index,
                   merge_close, points_between, time_event_ends)
from .result import Result, fired_events
from .segment_stops import advance_to_crossing, segment_stops
from .samples import conditions_at, run_samples
from .sides import record_sides
from .stats import RUN_STATS, STAT_KEYS, RunStats
from .watch import Watch

#: the bridges of a root finding carry the condition indicators (first_in_bracket's test)
INDICATORS = Watch(indicators=True)

__all__ = ["Run", "output_grid", "detection_grid", "solver_counts"]


def output_grid(t_eval, t_end, n_out, dt) -> np.ndarray:
    """The output times [s]: ``t_eval``, or ``n_out`` points (or a step ``dt``) to t_end.
    Times within 1e-13 s of the previous one are one output time (:func:`merge_close`)."""
    if t_eval is None:
        if t_end is None or not t_end > 0:
            raise ParameterError("simulate needs t_end > 0 [s] or an output grid t_eval")
        if dt is not None:
            if not dt > 0:
                raise ParameterError(f"dt must be positive, got {dt}")
            n_out = int(round(float(t_end) / float(dt))) + 1
        return np.linspace(0.0, float(t_end), int(n_out))
    grid = np.asarray(t_eval, dtype=float).ravel()
    if grid.size < 2 or np.any(np.diff(grid) <= 0):
        raise ParameterError("t_eval must hold at least two strictly increasing times [s]")
    grid = merge_close(grid)
    if grid.size < 2:
        raise ParameterError("t_eval must span more than 1e-13 s")
    return grid


def detection_grid(grid: np.ndarray, event_dt, watched: bool) -> np.ndarray:
    """The points the run integrates to: the output grid, refined to spacing
    ``event_dt`` [s] when it is given and there are conditions to watch (crossings
    between two points are found without it: :meth:`Run.excursion`)."""
    det = grid
    if event_dt is None:
        return det
    if watched and np.max(np.diff(grid)) > event_dt:
        n_fine = int(np.ceil((grid[-1] - grid[0]) / event_dt)) + 1
        fine = np.linspace(grid[0], grid[-1], n_fine)
        k = np.clip(np.searchsorted(grid, fine), 1, len(grid) - 1)
        gap = np.minimum(np.abs(fine - grid[k - 1]), np.abs(fine - grid[k]))
        det = np.union1d(grid, fine[gap > 1e-9 * (grid[-1] - grid[0])])
    return det


class Run:
    """The state of one simulation: the current time reference ``now``, states ``x``,
    ``z``, event times ``e``, quadratures ``q`` accumulated from the start; the
    :class:`~cedecouple.simulate.plan.Trajectory` on the detection grid, the
    :class:`~cedecouple.simulate.knots.Knots`, the plan ``steps``, solver ``stats`` and
    the variables at each fired event (``event_values``).

    ``watch`` (:class:`~cedecouple.simulate.watch.Watch`): the quadratures integrated
    along; with ``indicators``, an excursion of a condition between two points is found
    and located (:meth:`excursion`), however brief."""

    def __init__(self, sim, p, det, is_out, settings, exact: bool, watch: Watch | None = None,
                 indicator_states: bool = False, solver_stats: bool = False, hints=None):
        m = sim.model
        self.sim, self.model, self.p, self.settings, self.exact = sim, m, p, settings, exact
        self.indicator_states = indicator_states and not exact
        self.is_out, self.watch = is_out, watch or Watch()
        self.hints = tuple(sim.thread_cache("hints").get("last", ()) if hints is None else hints)
        self.e = m.no_events()
        self.x, z0 = m.start_state(m.start_vector(p, sim.call_numeric), p)
        self.z = sim.consistent_z(float(det[0]), self.x, z0, p, self.e)
        if not np.all(np.isfinite(self.x)):
            raise SimulationError(f"initial state of '{m.name}' is not finite: "
                                  + ", ".join(f"{n}={v}" for n, v in zip(m.state_names, self.x)))
        self.traj = Trajectory(det, m.n_states, len(m.alg_names), len(self.e))
        # the solver's counts only when asked for (simulate/stats.py)
        self.stats = RunStats({k: 0 for k in ((*STAT_KEYS, *RUN_STATS) if solver_stats else RUN_STATS)},
                              solver=solver_stats)
        self.steps: list = []
        self.before: dict[int, float] = {}  # crossing step -> duration to its 'before' knot
        self.stop_e: dict[int, np.ndarray] = {}  # segment step ending at a time event -> its e
        self.event_values: dict[str, dict] = {}
        self.now = TimeRef.fixed(det[0])
        self._g_now: tuple | None = None  # (state_key(), the conditions there)
        self.cascade(watched_before=set())  # the transitions that hold at the start
        self.traj.X[0], self.traj.Z[0], self.traj.E[0] = self.x, self.z, self.e
        self.traj.filled[0] = True
        self.q = np.zeros(self.watch.size(len(m.crossings)))
        self.knots = Knots(self.q.size)
        self.knots.add(det[0], self.x, self.z, self.e, self.q, ("start",), False, True)

    # -- the loop -------------------------------------------------------------------------
    def integrate(self) -> None:
        """Integrate to the end of the detection grid."""
        t_final = self.traj.grid[-1]
        while self.now.t < t_final:
            self.step(t_final)
        self.knots.freeze()
        # where this run's crossings are: the next run's guess (simulate/lookahead.py)
        self.sim.thread_cache("hints")["last"] = tuple(st.time for st in self.steps
                                                       if isinstance(st, CrossingStep))

    def step(self, t_final) -> None:
        """Advance to the next time event (or the end), or to the first crossing before it.

        Before a time event that depends on the parameters (bridged), the detection points
        are integrated and checked first: a crossing on them makes that bridge useless."""
        stop = self.next_stop(t_final)
        det, tc = self.traj.grid, self.now.t
        # detection points strictly inside, then the segment's end (which may be a time
        # event that depends on the parameters)
        inner = points_between(det, tc, stop.t)
        segment = Segment(self.now, inner, stop, self.x, self.z)
        ahead, G, hinted = look_ahead(self, segment)
        if ahead is not None:
            self.cross(segment, *ahead)
            return
        # a first run, or a wrong hint: stop past the crossing (where the previous run
        # found none, the segment is integrated to its end without the stops' cost)
        stops = segment_stops(self, segment) if hinted or not self.hints else None
        if stop.is_fixed or not len(inner) or not self.active():
            xs, zs, qs, bracket, G = advance_to_crossing(self, segment, stops, G)
        else:
            head = Segment(self.now, inner[:-1], TimeRef.fixed(inner[-1]), self.x, self.z)
            xs, zs, qs, bracket, G = advance_to_crossing(self, head, stops, G, report=segment)
            if bracket is None:  # the last interval, up to the time event
                tail = Segment(head.end, inner[:0], stop)
                xe, ze, qe = self.advance(tail, xs[:, -1], zs[:, -1], report=segment)
                xs, zs = np.hstack([xs, xe]), np.hstack([zs, ze])
                qs = np.hstack([qs, qe + qs[:, -1:]])
                bracket = self.detect(segment.times, xs, zs, qs, G)[0]
        if bracket is None:
            self.keep(segment, xs, zs, qs)
            self.now = stop
            self.stats["segments"] += 1
        else:
            self.cross(segment, xs, zs, qs, *bracket)

    def detect(self, ts, xs, zs, qs, G_known=None):
        """The first crossing on the points ``ts`` (states xs, zs, quadratures qs from
        now), or hidden between two of them: (bracket for :meth:`cross` or None, the
        conditions at the points or None). ``G_known``: the conditions at the first
        points, already checked (no crossing among them)."""
        active = self.active()
        if not active:
            return None, None
        known = 0 if G_known is None else G_known.shape[1]
        G = conditions_at(self.sim, ts[known:], xs[:, known:], zs[:, known:], self.p, self.e)
        if known:
            G = np.hstack([G_known, G])
        G0 = before_each(self.g_now(), G)  # the conditions before each point
        j = first_crossing(active, G0, G)
        bracket = self.excursion(ts, xs, zs, qs, G0, G, j, first=known)
        if bracket is None and j is not None:
            bracket = (j, *self.interval_start(j, ts, xs, zs, qs), ts[j],
                       crossed_between(active, G0[:, j], G[:, j]), (xs[:, j], zs[:, j]))
        return bracket, G

    def interval_start(self, k: int, ts, xs, zs, qs) -> tuple:
        """(t, x, z, q) where the interval before point k of ``ts`` starts (``qs``: from now)."""
        if k == 0:
            return self.now.t, self.x, self.z, np.zeros_like(self.q)
        return ts[k - 1], xs[:, k - 1], zs[:, k - 1], qs[:, k - 1]

    def next_stop(self, t_final) -> TimeRef:
        """The earliest time event after now and before the end, or the end."""
        lo, hi = self.now.t + 1e-12, t_final - 1e-12
        ahead = [(t, k) for k, t in enumerate(self.time_events(self.e).tolist()) if lo < t < hi]
        if ahead:  # the earliest, the first of equal ones
            t, k = min(ahead)
            return TimeRef.time_event(k, t)
        return TimeRef.fixed(t_final)

    def advance(self, segment: Segment, x=None, z=None, report: Segment | None = None, stops=None):
        """:meth:`Simulator.advance` on numbers from (x, z) (default: the run's states), with
        an error that names the time reached on ``report`` (default: ``segment``)
        integrated from the run's states; (states, algebraic states, quadratures from the
        segment's start); ``stops``: :meth:`Simulator.advance`'s (fewer columns)."""
        pe = self.pe()
        x = self.x if x is None else x
        z = self.z if z is None else z
        try:
            xs, zs, qs = self.sim.advance(x, z, pe, segment, self.settings, self.stats,
                                          watch=self.watch, indicator_states=self.indicator_states,
                                          stops=stops)
        except RuntimeError as err:
            if interrupted():  # Ctrl-C inside CasADi: stop now, do not diagnose a failure
                raise KeyboardInterrupt from None
            rep = report or segment
            raise self.sim.integration_failure(rep.start.t, rep.times, self.x, self.z,
                                               self.p, self.e, self.settings, err) from None
        if stops is not None and interrupted():  # Ctrl-C ended it: not a stop
            raise KeyboardInterrupt
        if not np.isfinite(xs).all():
            bad = np.flatnonzero(~np.all(np.isfinite(xs), axis=0))[0]
            raise SimulationError(f"'{self.model.name}': the state became NaN or infinite near "
                                  f"t = {segment.times[bad]:.6g} s; a quantity left its valid range "
                                  "(negative volume or gap, unbounded force?)")
        return xs, zs, qs

    def keep(self, segment: Segment, xs, zs, qs) -> None:
        """Record a segment without crossing: trajectory, knots, plan step, state."""
        ts = segment.times
        k, on_grid = self.traj.store_many(ts, xs, zs, self.e)
        shown = on_grid & self.is_out[k]
        self.steps.append(segment)
        s, n = len(self.steps) - 1, len(ts)
        if segment.end.kind == "time_event":
            self.stop_e[s] = self.e.copy()
        self.knots.add_block(ts, xs.T, zs.T, self.e, (self.q[:, None] + qs).T,
                             list(zip(repeat("seg"), repeat(s), range(n))), np.ones(n, dtype=bool), shown)
        self.x, self.z = xs[:, -1], zs[:, -1]
        self.q = self.q + qs[:, -1]

    # -- crossings ------------------------------------------------------------------------
    def active(self):
        """The crossings watched with the current discrete variables (kept per ``e``)."""
        key = self.e.tobytes()
        if getattr(self, "_active_key", None) != key:
            self._active, self._active_key = active_crossings(self.model.crossings, self.e), key
        return self._active

    def pe(self) -> np.ndarray:
        """[p; e], the integrators' parameters now (kept for the last e)."""
        key = self.e.tobytes()
        if getattr(self, "_pe", (None,))[0] != key:
            self._pe = (key, np.concatenate([self.p, self.e]))
        return self._pe[1]

    def time_events(self, e) -> np.ndarray:
        """The times [s] of the model's time events with discrete variables ``e`` (they
        depend on p and e only: kept for the last e)."""
        key = e.tobytes()
        if getattr(self, "_time_events", (None,))[0] != key:
            self._time_events = (key, self.sim.call_numeric(self.model.f_time_events, self.p, e).ravel())
        return self._time_events[1]

    def state_key(self, t=None, x=None, z=None, e=None) -> tuple:
        """The run's state now (or the one given) as a key: time [s] and the bytes of x, z, e."""
        t, x, z, e = (self.now.t if t is None else t, self.x if x is None else x,
                      self.z if z is None else z, self.e if e is None else e)
        return float(t), x.tobytes(), z.tobytes(), e.tobytes()

    def g_now(self):
        """The conditions now (evaluated once per state, :meth:`state_key`: the search of
        a crossing leaves its own there, :meth:`apply`)."""
        key = self.state_key()
        if self._g_now is None or self._g_now[0] != key:
            self._g_now = (key, self.sim.conditions(self.now.t, self.x, self.z, self.p, self.e))
        return self._g_now[1]

    def excursion(self, ts, xs, zs, qs, G0, G, j, first: int = 0):
        """A crossing that the points ``ts`` do not show (the condition past zero and back
        between two of them) up to point j: (point k, t_lo, x_lo, z_lo, q_lo, t_hi, seen),
        the bracket (t_lo, t_hi] of its first sign change found by :func:`find_excursion`
        and the crossings seen at t_hi (``G0``, ``G``: the conditions before and at each
        point; the intervals before point ``first`` were looked at already)."""
        if not self.watch.indicators:
            return None
        active = self.active()
        up, down = self.watch.indicator_rows(len(self.model.crossings))
        dq = qs[:down.stop] - before_each(np.zeros(down.stop), qs[:down.stop])  # over each interval
        tolerance = condition_tolerances(self.sim, self.p, self.e, self.settings)
        floor_at = lambda k: noise_floor(tolerance, *self.interval_start(k, ts, xs, zs, qs)[:3],
                                         ts[k], xs[:, k], zs[:, k])
        # the interval of the points' own first crossing (j) too: another condition may
        # cross and come back earlier inside it
        for k in hidden_crossings(active, G0, G, dq[up], dq[down], floor_at, self.stats, first=first, last=j):
            t_a, x_a, z_a, q_a = self.interval_start(k, ts, xs, zs, qs)
            with bridge_failures(self.model.name, float(t_a), float(ts[k]), self.settings):  # CasADi's: ours
                found = find_excursion(self.sim, active, float(t_a), float(ts[k] - t_a), x_a, z_a,
                                       self.pe(), self.settings, self.watch, self.stats)
            if found is not None:
                t_lo, x_lo, z_lo, q_lo, t_hi, seen = found
                if k == j and set(seen) <= set(crossed_between(active, G0[:, k], G[:, k])):
                    return None  # the points' own crossing: located from the points
                return (k, t_lo, x_lo, z_lo, q_a + q_lo, t_hi, seen)
        return None

    def cross(self, segment: Segment, xs, zs, qs, k, t_lo, x_lo, z_lo, q_lo, t_hi, seen, end=None) -> None:
        """Keep the segment up to t_lo (in the interval before point k), then locate and
        apply the first crossing in (t_lo, t_hi] (``seen``: the crossings detected at t_hi;
        ``end``: the states there, where t_hi is point k)."""
        seg = segment.times
        at_point = k > 0 and abs(t_lo - seg[k - 1]) <= TIME_MATCH
        if at_point or t_lo > self.now.t + TIME_MATCH:
            inner = seg[:k - 1] if at_point else seg[:k]
            cut = Segment(self.now, inner, TimeRef.fixed(t_lo), self.x, self.z)
            if self.exact:
                # the replay integrates up to the last point before the crossing (past it,
                # CVODES's sensitivities stall on the discontinuity); CVODES interpolates
                # inner points, so the first pass differs from that by ~1e-10. exact_plan
                # integrates again to be bitwise equal.
                xs, zs, qs = self.advance(cut)
                x_lo, z_lo, q_lo = xs[:, -1], zs[:, -1], qs[:, -1]
            else:
                n = len(inner)
                xs = np.column_stack([xs[:, :n], x_lo])
                zs = np.column_stack([zs[:, :n], z_lo])
                qs = np.column_stack([qs[:, :n], q_lo])
            self.keep(cut, xs, zs, qs)
            self.now = cut.end
        bridge_watch = INDICATORS if self.watch.indicators else None
        beyond = room_past(t_hi, segment.end.t)  # a root on t_hi: the restart past it
        located = self.sim.locate_crossing(self.active(), self.now.t, t_hi, x_lo, z_lo, self.p, self.e,
                                           self.settings, self.stats, seen, bridge_watch, end, beyond)
        if self.watch.indicators:
            # an earlier crossing hidden before the root found, or (not confirmed) the
            # points stepped over what the bridge sees (a graze after a long free flight)
            with bridge_failures(self.model.name, self.now.t, float(t_hi), self.settings):
                located = first_in_bracket(
                    self.sim, self.active(), located, self.now.t, t_hi, x_lo, z_lo, self.pe(),
                    self.settings, self.watch, self.stats, lambda t_end, seen: self.sim.locate_crossing(
                        self.active(), self.now.t, t_end, x_lo, z_lo, self.p, self.e, self.settings, self.stats,
                        seen, beyond=beyond))
        located = smooth_first(self, located, x_lo, z_lo)  # a jump with a smooth root: the root first
        self.apply(located, np.asarray(x_lo, dtype=float), np.asarray(z_lo, dtype=float))

    def apply(self, located: Located, xa, za, jump: tuple | None = None) -> None:
        """Restart just past a located crossing (an event fires first; an invariant
        raises), then the others crossed at the same instant (simulate/jumps.py). ``xa``,
        ``za``: the states where its search started; ``jump``: (knot before, its discrete
        variables, crossings applied) of the first crossing at this instant, for the others."""
        c = located.crossing
        if c.kind is CrossingKind.INVARIANT:
            raise SimulationError(f"{c.owner}: {c.message} at t = {located.time:.9g} s; the "
                                  "simulation stops there")
        step = CrossingStep(c, self.now, located.duration, xa.copy(), za.copy(), self.e.copy())
        if located.g is not None:  # the conditions there, with the discrete variables before
            self._g_now = (self.state_key(located.time, located.x, located.z, step.e0), located.g)
        self.steps.append(step)
        s = len(self.steps) - 1
        before = record_sides(self, step, s, located.near, located.g_start)
        cofired, jump = jump is not None, jump or (before, step.e0, set())
        marks = step_marks(self, step, located, *jump[:2], cofired=cofired)
        if marks:  # its time is a time event's, or it fired with the step before it
            self.steps[s] = replace(step, **marks)
        self.now = TimeRef.crossing(len(self.steps) - 1, located.time)
        self.x, self.z = located.x, located.z
        if c.kind is CrossingKind.EVENT:
            self.e = self.e.copy()
            self.e[c.event_slot] = located.time
            self.event_values[c.name] = self.sim.evaluate(
                np.array([located.time]), self.x[None, :], self.z[None, :], self.p, self.e[None, :])
        elif c.kind is CrossingKind.TRANSITION:
            before = self.watched_transitions()
            self.act(c)
            self.cascade(before)
        else:
            self.stats["switches"] += 1
        self.traj.store(located.time, self.x, self.z, self.e)
        self.knots.add(located.time, self.x, self.z, self.e, self.q, ("after", s),
                       False, True)
        done = jump[2] | {c.index}  # the others crossed at this instant
        nxt = also_fired(self, jump[0], jump[1], done)
        if nxt is not None:
            self.apply(Located(nxt, 0.0, located.time, self.x, self.z), self.x, self.z,
                       (jump[0], jump[1], done))

    # -- transitions ----------------------------------------------------------------------
    def watched_transitions(self) -> set[int]:
        """Indices of the transitions watched with the current discrete variables."""
        return {c.index for c in self.model.crossings
                if c.kind is CrossingKind.TRANSITION and c.watched(self.e)}

    def act(self, c) -> None:
        """Apply transition ``c``'s action to the current state: new modes, reset states,
        algebraic states made consistent again."""
        xn, en = self.model.f_actions[c.action](self.now.t, self.x, self.z, self.p, self.e)
        self.x, self.e = np.asarray(xn, dtype=float).ravel(), np.asarray(en, dtype=float).ravel()
        self.z = self.sim.consistent_z(self.now.t, self.x, self.z, self.p, self.e)
        self.stats["transitions"] += 1

    def cascade(self, watched_before: set[int]) -> None:
        """Event iteration at the current instant: fire, one at a time and in order, the
        transitions that have just become watched and hold already (each recorded as an
        :class:`~cedecouple.simulate.plan.ActionStep`), until none does."""
        fired: list[str] = []
        watched = self.watched_transitions()
        pending = watched - watched_before
        while pending:
            g = self.sim.conditions(self.now.t, self.x, self.z, self.p, self.e)
            c = next((c for c in self.model.crossings
                      if c.index in pending and c.holds(g[c.index])), None)
            if c is None:
                return
            fired.append(c.name)
            if len(fired) > Transition.MAX_CASCADE:
                raise SimulationError(
                    f"'{self.model.name}': transitions chatter at t = {self.now.t:.9g} s "
                    f"({', '.join(fired[-6:])}, ...): more than {Transition.MAX_CASCADE} at "
                    "one instant; check their guards and hysteresis")
            self.steps.append(ActionStep(c, self.now, self.x.copy(), self.z.copy(), self.e.copy()))
            self.act(c)
            now_watched = self.watched_transitions()
            pending = ((pending - {c.index}) & now_watched) | (now_watched - watched)
            watched = now_watched

    # -- the result -----------------------------------------------------------------------
    def result(self, wall: float) -> Result:
        """The output samples and crossing instants, events, statistics and plan (``wall``:
        the start time)."""
        m, traj, out = self.model, self.traj, self.is_out
        if not traj.filled[out].all():  # never hand back samples that were not computed
            missing = traj.grid[out][~traj.filled[out]]
            raise SimulationError(f"internal: output samples at t = {missing[:3]} s were not computed")
        kn = self.knots
        shown = kn.shown_arr
        values = run_samples(self.sim, kn.t[shown], kn.X[shown], self.sample_z(shown), self.p, kn.E[shown])
        stats = self.stats
        stats["wall_time"] = _time.perf_counter() - wall
        stats["integrator"] = self.sim.plugin
        stats["rtol"], stats["atol"] = self.settings.rtol, self.settings.atol
        result = Result(kn.t[shown], values, fired_events(m, self.e), m.all_parameters(self.p), stats,
                        model_name=m.name)
        result.plan = Plan(self.steps, traj.grid, out, self.p, self.settings, traj.X, traj.Z,
                           traj.E, exact=self.exact)
        result.plan.columns = list(compress(kn.refs, shown))
        result.plan.before, result.plan.stop_e = dict(self.before), dict(self.stop_e)
        result.plan.integrands, result.plan.watch = self.watch.integrands, self.watch
        result.plan.indicator_states, result.plan.hints = self.indicator_states, self.hints
        result.knots, result.watch, result.simulator = kn, self.watch, self.sim
        # which columns are output samples (the others: the two sides of a crossing)
        # (a crossing exactly at an output time: its far side is that sample)
        det = traj.grid
        kinds = kn.kind_arr[shown]
        is_sample = (kinds == "seg") | (kinds == "start")
        for i in np.flatnonzero(kinds == "after"):
            pos = grid_index(det, float(result.t[i]))
            is_sample[i] = pos is not None and bool(out[pos])
            if is_sample[i]:  # a segment that ended on that sample, ulps before the root:
                is_sample[:i] &= np.abs(result.t[:i] - det[pos]) > TIME_MATCH  # a side now
        result.is_sample = is_sample
        result.event_values = {k: {n: float(v[0]) for n, v in vals.items()}
                               for k, vals in self.event_values.items()}
        if not stats.solver:
            stats._fill = partial(solver_counts, self.sim, result.plan, self.watch)
        return result

    def sample_z(self, shown) -> np.ndarray:
        """The algebraic states of the knots ``shown``; at the end of a segment up to a time
        event solved again there, with the law switched on at it: the sample's right limit,
        as every variable of an ODE's sample there is (its states are continuous)."""
        kn, Z = self.knots, self.knots.Z[shown]
        if not Z.shape[1] or not self.stop_e:
            return Z
        row = np.cumsum(shown) - 1  # each shown knot's row among the samples
        for k, _ in time_event_ends(self.steps, kn.refs):
            if shown[k]:
                i = row[k]
                Z[i] = np.asarray(self.sim.consistent_z(float(kn.t[k]), kn.X[k], Z[i], self.p, kn.E[k])).ravel()
        return Z


def solver_counts(sim, plan: Plan, watch: Watch) -> dict[str, int]:
    """The solver statistics of the run of ``plan`` (with the quadratures of ``watch``):
    the same run integrated again with the integrators' statistics read."""
    run = Run(sim, plan.p, plan.det, plan.is_out, plan.settings, exact=plan.exact, watch=watch,
              indicator_states=plan.indicator_states, solver_stats=True, hints=plan.hints)
    run.integrate()
    return {k: run.stats[k] for k in STAT_KEYS}
