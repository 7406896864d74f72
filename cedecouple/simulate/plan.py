"""What one simulation integrated, as typed steps, so that it can be replayed.

A run (:class:`~cedecouple.simulate.simulator.Simulator`) integrates from one
:class:`TimeRef` to the next. It records a :class:`Plan`: a list of steps, each either a
:class:`Segment` (integration between two time references over fixed detection points,
no crossing inside) or a :class:`CrossingStep` (a located event or switch: the bridge
integrator run for a duration T from the point before it). The sensitivity replay
(:mod:`cedecouple.analysis.sensitivity`) rebuilds the same steps as a CasADi graph of the
parameters; the time references say which times are numbers and which are expressions
of the parameters (a time event, a crossing located earlier).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..compiler.conditions import Crossing

__all__ = ["EVENT_SIDE_FRACTION", "TimeRef", "Segment", "CrossingStep", "ActionStep", "Plan", "IntegratorSettings", "Trajectory",
           "grid_index", "grid_positions", "merge_close", "points_between", "same_time", "time_event_ends"]

#: two times at most this far apart [s] are the same detection point: the point nearest
#: a restart, if within it, is that restart's sample (:func:`grid_index`); every other
#: point is integrated to (:func:`points_between`): one rule for both
TIME_MATCH = 1e-13

#: a smooth root at most this long [s] after its bridge's start lies on that start
#: (:meth:`Plan.root_at_start`)
ROOT_AT_START = 1e-12


def same_time(a, b):
    """Whether the times ``a`` and ``b`` [s] (arrays too) are one detection point."""
    return np.abs(np.asarray(a) - np.asarray(b)) <= TIME_MATCH


def grid_positions(grid: np.ndarray, ts) -> tuple[np.ndarray, np.ndarray]:
    """For each time of ``ts`` [s]: the position of the nearest point of the sorted
    ``grid`` and whether it is the same time (:func:`same_time`)."""
    ts = np.asarray(ts, dtype=float)
    k = np.searchsorted(grid, ts)
    lo, hi = np.maximum(k - 1, 0), np.minimum(k, len(grid) - 1)
    k = np.where(np.abs(grid[lo] - ts) <= np.abs(grid[hi] - ts), lo, hi)
    return k, same_time(grid[k], ts)


def grid_index(grid: np.ndarray, t: float) -> int | None:
    """Position of time ``t`` [s] in the sorted ``grid`` (the same time: :func:`same_time`),
    or None: :func:`grid_positions` of one time, in scalar arithmetic (a run asks this
    ~30 times; numpy's per-call cost on scalars was ~0.3 ms of a paper run)."""
    k, d = _nearest(grid, float(t))
    return k if d <= TIME_MATCH else None


def _nearest(grid: np.ndarray, t: float) -> tuple[int, float]:
    """(the position of the point of the sorted ``grid`` nearest the time t [s], its
    distance [s]): :func:`grid_positions`' choice, in scalar arithmetic."""
    k, n = int(grid.searchsorted(t)), len(grid)
    lo, hi = max(k - 1, 0), min(k, n - 1)
    d_lo, d_hi = abs(float(grid[lo]) - t), abs(float(grid[hi]) - t)
    return (lo, d_lo) if d_lo <= d_hi else (hi, d_hi)


def points_between(grid: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """The points of the sorted ``grid`` after ``t0`` and before ``t1`` [s] but for each
    end's own sample (its :func:`grid_index`): a point is either integrated to or the
    sample of the end it is the same time as, never neither."""
    i, j = int(grid.searchsorted(t0, "right")), int(grid.searchsorted(t1))
    k0, k1 = grid_index(grid, t0), grid_index(grid, t1)
    i = i if k0 is None else max(i, k0 + 1)
    j = j if k1 is None else min(j, k1)
    return grid[i:max(i, j)]


def merge_close(grid: np.ndarray) -> np.ndarray:
    """The increasing times ``grid`` [s] without those within TIME_MATCH of the previous
    one kept: one sample at the first of them (the last time stays the end). A grid
    joined from two, such as ``np.unique`` of a ``linspace`` and an ``arange``, holds
    times a few ulps apart, which one detection point cannot tell apart."""
    if np.min(np.diff(grid)) > TIME_MATCH:
        return grid
    keep = np.ones(len(grid), dtype=bool)
    last = grid[0]
    for i in range(1, len(grid)):
        keep[i] = grid[i] - last > TIME_MATCH
        if keep[i]:
            last = grid[i]
    if not keep[-1]:  # the end of the run stays the requested end
        keep[np.flatnonzero(keep)[-1]], keep[-1] = False, True
    return grid[keep]


#: an integration to a time event t_e ends |t_e| times this before it (4 to 8 ulps of t_e;
#: a power of two, so that the replay's graph computes the same gap from its symbolic t_e,
#: whichever run it was built for): its last step evaluates the laws just before t_e, not
#: those switched on at t_e (a Step's), which would cost it a cascade of rejected steps and
#: put the new law into its end state
EVENT_SIDE_FRACTION = 2.0 ** -50


@dataclass(frozen=True)
class TimeRef:
    """A time at which an integration starts or stops, and what it depends on.

    ``kind``: ``"fixed"`` (a number: the start, an output or detection point, the end),
    ``"time_event"`` (the model's time event ``index``, an expression of p and e), or
    ``"crossing"`` (the located time of plan step ``index``). ``t``: its value [s] in
    the run. Only fixed times are integrated to directly; the others are bridged by the
    time-scaled integrator, so the replay can differentiate them.
    """

    kind: str
    t: float
    index: int | None = None

    @classmethod
    def fixed(cls, t: float) -> TimeRef:
        return cls("fixed", float(t))

    @classmethod
    def time_event(cls, index: int, t: float) -> TimeRef:
        return cls("time_event", float(t), int(index))

    @classmethod
    def crossing(cls, step: int, t: float) -> TimeRef:
        return cls("crossing", float(t), int(step))

    @property
    def is_fixed(self) -> bool:
        return self.kind == "fixed"

    def approach(self, start: float) -> float:
        """How far [s] before this time an integration from ``start`` [s] to it ends: at a
        time event |t_e| :data:`EVENT_SIDE_FRACTION` (where the span allows), so that no
        step sees the law that starts there (``t >= t_e``); else 0."""
        if self.kind != "time_event":
            return 0.0
        gap = abs(self.t) * EVENT_SIDE_FRACTION
        return gap if self.t - float(start) > 2 * gap else 0.0

    def key(self) -> tuple:
        """The reference without its run-dependent value (a fixed time keeps its value)."""
        return ("fixed", self.t) if self.is_fixed else (self.kind, self.index)


@dataclass(frozen=True, eq=False)
class Segment:
    """Integration from ``start`` over the fixed detection times ``inner`` [s] (strictly
    between the two ends) to ``end``; no crossing inside. Its states are stored at
    :attr:`times`; ``x0``, ``z0``: the run's states at ``start`` (the tangent replay
    integrates its sensitivities from there)."""

    start: TimeRef
    inner: np.ndarray
    end: TimeRef
    x0: np.ndarray | None = None
    z0: np.ndarray | None = None

    @cached_property
    def times(self) -> np.ndarray:
        """Every point the segment stops at: the inner times, then the end [s]."""
        return np.concatenate((self.inner, (self.end.t,)))

    def end_gap(self) -> float:
        """How far [s] before its end the segment's integration ends
        (:meth:`TimeRef.approach` from its last point before the end)."""
        return self.end.approach(self.times[-2] if len(self.times) > 1 else self.start.t)

    def to_end(self, cur, t_end):
        """The duration [s] of the bridge from ``cur`` (its last point before the end) to
        the end ``t_end`` (numbers, or MX in the replay): to a time event, up to |t_end|
        :data:`EVENT_SIDE_FRACTION` before it (:meth:`end_gap`; the replay's graph
        computes the gap from its own symbolic t_end, to the bits of the run's)."""
        if self.end_gap():
            return t_end - cur - abs(t_end) * EVENT_SIDE_FRACTION
        return t_end - cur

    def key(self) -> tuple:
        return ("segment", self.start.key(), tuple(self.inner), self.end.key())


def time_event_ends(steps, refs) -> list[tuple[int, Segment]]:
    """(knot, segment) of each knot of ``refs`` (a run's knot references, ``("seg", step,
    point)`` for a segment's points) that ends a segment of ``steps`` up to a time event:
    its state is the one :meth:`TimeRef.approach` before the event."""
    ends = {("seg", s, len(st.inner)): st for s, st in enumerate(steps)
            if isinstance(st, Segment) and st.end.kind == "time_event"}
    return [(k, ends[ref]) for k, ref in enumerate(map(tuple, refs)) if ref in ends]


@dataclass(frozen=True, eq=False)
class CrossingStep:
    """A located crossing (an event or a switch; an invariant ends the run instead).

    The bridge integrator ran from ``start`` for ``duration`` T [s] to just past the
    root; ``x0``, ``z0``, ``e0`` are the numeric states and event times at ``start``
    (the replay evaluates the crossing's constants there). ``time_event``: the index of
    the time event whose jump fired it (its condition jumped across zero there,
    :mod:`cedecouple.simulate.jumps`), else None: its time is then that time event's,
    not a smooth root. ``cofired``: None for a crossing located on its own; for one
    fired at the instant of the crossing step before it (``start``, duration 0),
    ``"jump"`` where its condition jumped across zero there (its time is that step's)
    and ``"root"`` where it has a smooth root at the same instant."""

    crossing: Crossing
    start: TimeRef
    duration: float
    x0: np.ndarray
    z0: np.ndarray
    e0: np.ndarray
    time_event: int | None = None
    cofired: str | None = None

    @property
    def time(self) -> float:
        """The located time [s] (the restart time after the crossing)."""
        return self.start.t + self.duration

    def key(self, grid: np.ndarray) -> tuple:
        """Kind, condition, start, the detection point it landed on (if any) and the
        time event that fired it (if any)."""
        return (self.crossing.kind.value, self.crossing.index, self.start.key(),
                grid_index(grid, float(self.start.t) + float(self.duration)), self.time_event,
                self.cofired)

    def time_event_ref(self) -> TimeRef | None:
        """The time event that fired it, as a time reference (None: a smooth root)."""
        return None if self.time_event is None else TimeRef.time_event(self.time_event, self.time)


@dataclass(frozen=True, eq=False)
class ActionStep:
    """A transition fired without being located: it held already when it became
    watched at time ``at`` (at t = 0, or right after another transition changed a mode
    there). Its action is applied to the states ``x0``, ``z0`` and discrete variables
    ``e0`` it found."""

    crossing: Crossing
    at: TimeRef
    x0: np.ndarray
    z0: np.ndarray
    e0: np.ndarray

    def key(self) -> tuple:
        return ("action", self.crossing.index, self.at.key())


@dataclass(frozen=True)
class IntegratorSettings:
    """What the CasADi integrators are built with (hashable: a cache key)."""

    rtol: float
    atol: float
    max_step: float | None = None   #: largest step [s]; None: unlimited
    max_num_steps: int = 100000     #: largest number of steps between two output points
    #: with a max_step: the longest time [s] a bridge covers (the largest spacing of the
    #: run's points) and a stretch of a ks metric (the run's length); None without one
    bridge_span: float | None = None
    stretch_span: float | None = None

    def scaled_options(self, span: float | None, watch=None) -> dict:
        """:meth:`options` of an integrator in scaled time tau in [0, 1] over a duration
        of at most ``span`` [s] (a bridge, a stretch): max_step [s] there is max_step /
        span of tau, so no step is longer than max_step [s] (and where max_step >= span,
        no limit); without a span, none."""
        o = self.options(watch)
        o.pop("max_step_size", None)
        if self.max_step and span and self.max_step < span:
            o["max_step_size"] = float(self.max_step) / float(span)
        return o

    def options(self, watch=None) -> dict:
        """The CVODES/IDAS options. Forward sensitivities are not part of the error
        test: across a contact switch they can be large while the states are smooth,
        and including them stalls the step size (CV_TOO_MUCH_WORK); their accuracy is
        checked against finite differences. Quadratures (``watch``) are not part of it
        either: the steps are the states' own (:mod:`cedecouple.simulate.watch`). A NaN
        at a trial state (a step attempt past where a law is defined) is a recoverable
        failure that CVODES retries with a smaller step, without CasADi's warning line; a
        failed integration is explained by :mod:`cedecouple.simulate.failure`.

        CVODES's and IDAS's own messages are off: they come from integrations whose end
        the run handles itself (a whole segment that fails past its first crossing, where
        the run goes on from the crossing; a bridge, whose "t" is its scaled time in [0,
        1]), and a failure is raised with its cause and CVODES's return flag. These are
        the options of an integrator in the run's own time; one in scaled time takes
        :meth:`scaled_options`."""
        o = {"abstol": self.atol, "reltol": self.rtol, "max_num_steps": int(self.max_num_steps),
             "fsens_err_con": False, "show_eval_warnings": False, "disable_internal_warnings": True}
        if watch is not None and not watch.empty:
            # integrands are integrated to the tolerances, on their own; indicators and
            # variations leave the states' steps as they are (cedecouple.simulate.watch)
            o["quad_err_con"] = bool(watch.integrands)
        if self.max_step:
            o["max_step_size"] = float(self.max_step)
        return o


def spans(det) -> tuple[float, float]:
    """(the largest spacing, the length) [s] of a run's points ``det`` [s]: the longest a
    bridge and a ks stretch cover (:attr:`IntegratorSettings.bridge_span`)."""
    det = np.asarray(det, dtype=float)
    length = float(det[-1] - det[0]) if len(det) > 1 else 0.0
    return (float(np.diff(det).max()) if len(det) > 1 else 0.0), length


class Trajectory:
    """States ``X``, algebraic states ``Z`` and event times ``E`` (one row per point of
    the detection grid ``grid``), filled in as a run proceeds; ``filled`` marks the rows
    computed."""

    def __init__(self, grid: np.ndarray, nx: int, nz: int, ne: int):
        n = len(grid)
        self.grid = grid
        self.X, self.Z, self.E = np.zeros((n, nx)), np.zeros((n, nz)), np.zeros((n, ne))
        self.filled = np.zeros(n, dtype=bool)

    def store(self, t: float, x, z, e) -> None:
        """The state at time ``t`` [s], if ``t`` is a detection point."""
        pos = grid_index(self.grid, t)
        if pos is not None:
            self.X[pos], self.Z[pos], self.E[pos] = x, z, e
            self.filled[pos] = True

    def store_many(self, ts, xs, zs, e) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`store` for the columns of xs, zs at the times ts (vectorised): (each
        time's position on the grid, whether it is a detection point). Where the times
        but the last are the grid's own points one after another (a segment's inner
        points, :func:`points_between`), they are stored as one slice and the last one
        placed by :func:`grid_index`'s arithmetic: the positions of :func:`grid_positions`."""
        grid, m = self.grid, len(ts) - 1
        i = int(grid.searchsorted(ts[0])) if m > 0 else 0
        if not (i + m <= len(grid) and (grid[i:i + m] == ts[:m]).all()):
            kc, ok = grid_positions(grid, ts)
            pos = kc[ok]
            self.X[pos], self.Z[pos], self.E[pos] = xs[:, ok].T, zs[:, ok].T, e
            self.filled[pos] = True
            return kc, ok
        self.X[i:i + m], self.Z[i:i + m], self.E[i:i + m] = xs[:, :m].T, zs[:, :m].T, e
        self.filled[i:i + m] = True
        k_end, d_end = _nearest(grid, float(ts[m]))
        if d_end <= TIME_MATCH:
            self.X[k_end], self.Z[k_end], self.E[k_end] = xs[:, m], zs[:, m], e
            self.filled[k_end] = True
        kc, ok = np.arange(i, i + m + 1), np.ones(m + 1, dtype=bool)
        kc[m], ok[m] = k_end, d_end <= TIME_MATCH
        return kc, ok


@dataclass(eq=False)
class Plan:
    """What one run integrated, for its differentiable replay.

    ``steps``: :class:`Segment`, :class:`CrossingStep` and :class:`ActionStep` in order; ``det``: the
    detection grid [s] (the output grid refined to ``event_dt``); ``is_out``: which
    detection points are output samples; ``p``: the free parameter values;
    ``settings``: the integrators' :class:`IntegratorSettings`; ``XS``, ``ZS``, ``ES``:
    the run's states, algebraic states and event times on ``det``; ``exact``: the run
    integrated exactly what the replay integrates (``simulate(..., exact_plan=True)``).
    """

    steps: list = field(default_factory=list)
    det: np.ndarray = field(default_factory=lambda: np.zeros(0))
    is_out: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    p: np.ndarray = field(default_factory=lambda: np.zeros(0))
    settings: IntegratorSettings | None = None
    XS: np.ndarray | None = None
    ZS: np.ndarray | None = None
    ES: np.ndarray | None = None
    exact: bool = True
    #: the knots the Result shows, in order (:mod:`cedecouple.simulate.knots`)
    columns: list = field(default_factory=list)
    #: crossing step -> duration [s] from its start to the knot just before its root
    before: dict = field(default_factory=dict)
    #: segment step that ends at a time event -> the discrete variables it ran with
    stop_e: dict = field(default_factory=dict)
    #: the variables the run integrated along (integral metrics), and all its quadratures
    integrands: tuple = ()
    watch: object = None
    #: the grid integrators carried the condition indicators as states (a plain run's
    #: option, :mod:`cedecouple.simulate.indicators`)
    indicator_states: bool = False
    #: the crossing times [s] the run integrated ahead to (:mod:`cedecouple.simulate.lookahead`)
    hints: tuple = ()

    @property
    def segments(self) -> list[Segment]:
        return [s for s in self.steps if isinstance(s, Segment)]

    @property
    def crossing_steps(self) -> list[CrossingStep]:
        return [s for s in self.steps if isinstance(s, CrossingStep)]

    def root_at_start(self, s: int) -> float | None:
        """For crossing step ``s``, a smooth root located on its own whose bridge starts on
        it (within :data:`ROOT_AT_START`: a detection point within ulps before the root):
        the duration [s] to the knot before it, else None. Its bridge lies past the root,
        where its rate in T is the one after the switch; the sensitivities take the one
        before (a bridge to that knot), as a bridge from an earlier start does."""
        st, b = self.steps[s], self.before.get(s)
        if st.time_event is not None or st.cofired is not None or b is None:
            return None
        return float(b) if b <= ROOT_AT_START and st.duration > 0.0 else None

    def signature(self) -> tuple:
        """The plan's structure without its numeric values: runs with equal signatures
        are replayed by the same graph (``cedecouple.analysis.sensitivity`` caches it)."""
        sig = [self.settings, hash((self.det.tobytes(), self.is_out.tobytes())), tuple(self.columns)]
        for st in self.steps:
            sig.append(st.key(self.det) if isinstance(st, CrossingStep) else st.key())
        return tuple(sig)
