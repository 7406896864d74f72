"""The condition indicators as extra states of the grid integrator (the default).

The indicators (:mod:`cedecouple.simulate.watch`: the integrals of max(0, g) and
max(0, -g) of every condition) could be CVODES quadratures. A quadrature costs one
more function call per integrator step, and CasADi times every call it makes inside an
integrator with two CPU-clock reads (system calls, ~0.4 us each on the benchmark
machine): ~1 us per step, 25-30 % of the paper models' runs. As states of the ODE,
dq/dt = SCALE * [max(0, g); max(0, -g)], the indicators are evaluated with the
right-hand side at no extra call.

Scaled by :data:`SCALE`, their contribution to the error test's weighted RMS norm is
below rounding; the norm averages over all states, so the tolerances are tightened by
sqrt(n / (n + k)) (:func:`state_tolerances`; k counts the indicators and the crossing
clock) to keep the states' own error test that of the user's tolerances. The steps are
then no longer bitwise those of a run without indicators: the results differ from a run
with quadrature indicators within the integration error (up to ~6e-7 relative on the
small-object paper models' metrics, 1.8e-5 on the 0.04 N pull peak of the fixed
obstacle, against an rtol 1e-12 reference as close as before). ``simulate(...,
indicator_states=False)`` takes quadratures; so does every run with ``exact_plan``
(which its differentiable replay, integrating the model's DAE alone, must reproduce
bitwise). The bridges (segment ends at parameter-dependent times, probes) keep
quadratures too: they are short. :func:`condition_tolerance` gives the conditions'
tolerances that set the noise floor of the excursion test
(:func:`~cedecouple.simulate.crossings.noise_floor`).

As states, the indicators also let the integration see a crossing while it integrates.
One more state, the crossing clock, counts SCALE times the time since the first watched
row crossed (:func:`crossed`); its rate is NaN where the clock passes a limit, or past a
time (the stops of :mod:`cedecouple.simulate.stopping`), which
:mod:`cedecouple.simulate.segment_stops` uses to end a segment just past its first
crossing. The stops never change a number: where they do not fire they add 0, the
clock's rate is read through a function the Jacobian does not see, and nothing reads the
clock but its own stop (the Jacobian's pattern gains its diagonal entry alone).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .stats import count_integration
from .stopping import quiet_stderr
from .watch import Watch, quadrature_expression

__all__ = ["SCALE", "PAST_STEPS", "indicator_dae", "crossed", "clock_runs", "crossing_stops", "watched_rows",
           "integrate_points", "last_stop", "state_tolerances", "n_indicators", "n_indicator_states", "condition_tolerance"]

#: factor of the indicator states' rates: their local errors stay ~1e-30 of the states'
SCALE = 1e-30
#: an integration stopped again past a point by this many of the steps it was taking there
#: (where a trial step that long ended it before that point)
PAST_STEPS = 2.0


def n_indicators(model) -> int:
    """Number of indicator rows: two per condition (one crossing per condition)."""
    return 2 * len(model.crossings)


def n_indicator_states(model) -> int:
    """Number of extra states of the indicator DAE: the indicator rows and the crossing
    clock (:func:`indicator_dae`); none without conditions."""
    k = n_indicators(model)
    return k + 1 if k else 0


def indicator_dae(sim, watch_rest, watched: tuple | None = None) -> ca.Function:
    """The DAE (t, [x; q; clock], z, [p; e], u) -> (ode with the indicator rates and the
    clock's appended, alg, the quadratures of ``watch_rest`` (variations, no
    indicators), -), shared by every thread; with ``watched`` (a tuple, perhaps empty)
    its p is [p; e; w; kinds; T; t_stop] (:func:`crossing_stops`).

    Then the clock (SCALE times the time [s] since the first watched row crossed,
    :func:`crossed`) also ends a stopping integration (:mod:`cedecouple.simulate.stopping`):
    its rate is NaN where it passes T, or past t_stop [s]. Its rate is read through a
    function the Jacobian does not see, and nothing else reads the clock: whatever the
    rows, w, T and t_stop, what is written before the stop is the integration's without
    stops, bit for bit; a row watched costs a few operations per evaluation."""
    def build():
        m = sim.model
        k = n_indicators(m)
        q, clock = ca.SX.sym("indicators", k), ca.SX.sym("clock")
        w, kinds, T, t_stop = (ca.SX.sym("thresholds", k), ca.SX.sym("kinds", k), ca.SX.sym("T"),
                               ca.SX.sym("t_stop"))
        ode, alg = sim.dae_function(m.t, m.X, m.Z, ca.vertcat(m.P, m.E), ca.SX(0, 1))[:2]
        g = m.conditions_expr
        side = ca.vertcat(g, -g)  # each indicator's side of its condition
        rates, tick, p = SCALE * ca.fmax(0, side), ca.SX(0), ca.vertcat(m.P, m.E)
        if watched is not None:
            on = clock_runs(q, side, w, clock, watched)
            tick = SCALE * _NOT_DIFFERENTIATED(ca.if_else(on, 1.0, 0.0)) \
                + ca.if_else(clock > T, np.nan, 0.0) + ca.if_else(m.t > t_stop, np.nan, 0.0)
            p = ca.vertcat(p, w, kinds, T, t_stop)
        quad = quadrature_expression(m, watch_rest) if watch_rest is not None else ca.SX(0, 1)
        return ca.Function("dae_ind", [m.t, ca.vertcat(m.X, q, clock), m.Z, p, ca.SX(0, 1)],
                           [ca.vertcat(ode, rates, tick), alg, quad, ca.SX(0, 1)], ca.dyn_in(), ca.dyn_out())
    return sim.shared_function(("dae_ind", watch_rest, watched), build)


def _identity_not_differentiated() -> ca.Function:
    """The identity, its input and output not differentiable: an expression passed
    through it adds nothing to a Jacobian's pattern (a call of it is one SX operation)."""
    x = ca.SX.sym("x")
    return ca.Function("not_differentiated", [x], [x], {"is_diff_in": [False], "is_diff_out": [False],
                                                        "never_inline": True})


_NOT_DIFFERENTIATED = _identity_not_differentiated()


def crossed(q: ca.SX, side: ca.SX, w: ca.SX, leaves: bool) -> ca.SX:
    """Has the condition crossed to this side (q = SCALE * the integral of max(0,
    side) over the segment): has q passed the threshold w? For a row that must leave
    its side first (``leaves``: a bounce off an end-stop, watched from the surface), has
    it been on the side (q above w) and is it off it now (side at or below zero)? The
    first holds from the crossing on, through a brief contact that has ended; the second
    only while the condition is across (the clock runs on past it: :func:`clock_runs`).
    Neither reads how long ago it crossed, which a trial step across a contact, or a
    contact already ending, can make q and side overstate."""
    if leaves:
        return ca.logic_and(q > w, side <= 0)
    return q > w


def clock_runs(q: ca.SX, side: ca.SX, w: ca.SX, clock: ca.SX, watched: tuple) -> ca.SX:
    """Does the crossing clock run: has one of the ``watched`` rows (row, leaves) crossed
    (:func:`crossed`), or, where a row that must leave its side first has left it (its
    q past w), has the clock started already? A bounce's condition back on the stop only
    briefly (a contact of 0.1 ms, shorter than the clock's limit) and off it again
    crossed once, when it came back: the clock runs on from there, where it used to
    pause with the contact and the segment ran on to its end. Rows that cross to their
    side need no such memory (their q does not fall), and without a row of the other
    kind the clock runs only while one has crossed (a trial state's clock increment,
    an indicator's error: a friction limit's indicator can swing far off, is no crossing)."""
    on, left = ca.SX(0), ca.SX(0)
    for r, leaves in watched:
        on = ca.logic_or(on, crossed(q[r], side[r], w[r], leaves))
        left = ca.logic_or(left, q[r] > w[r]) if leaves else left
    return ca.logic_or(on, ca.logic_and(left, clock > 0))


def crossing_stops(model, active=(), g_now=None, floor=None, t_past: float = np.inf,
                   t_stop: float = np.inf, leaving=None) -> np.ndarray:
    """The entries [w; kinds; T; t_stop] that :func:`indicator_dae` appends to p (without
    ``active`` crossings, or with t_past inf, no row watched: a look-ahead's t_stop alone).
    Each ``active`` crossing is watched from the conditions ``g_now`` at the segment's
    start: one upwards from below zero on the upper side's row (:func:`crossed`); one of
    direction +1 from at or above zero, which must go below zero first, on the lower
    side's row, for coming back (kinds 1); the same downwards; but one that sits on zero
    and is ``leaving`` the side it crosses to (a ball just bounced off the floor: its rate
    [unit of g / s] there, NaN elsewhere) is watched on that side's row, whose indicator
    has gathered nothing yet. ``floor`` [unit of g times s]: the indicators' thresholds
    (default 0); rows not watched: inf. An integration with them stops at the first step
    past t_stop [s], or t_past [s] after the first watched row crossed (T = SCALE t_past)."""
    n = int(model.conditions_expr.numel())
    w, kinds = np.full(2 * n, np.inf), np.zeros(2 * n)
    if not active or not np.isfinite(t_past):  # no row watched
        return np.concatenate([w, kinds, [np.inf, t_stop]])
    # the values per condition as floats (the loop reads them one at a time)
    g = np.asarray(g_now, dtype=float).ravel().tolist()
    f = (SCALE * (np.zeros(n) if floor is None else np.asarray(floor, dtype=float).ravel())).tolist()
    rate = [np.nan] * n if leaving is None else np.asarray(leaving, dtype=float).ravel().tolist()
    for cr in active:
        i = cr.index
        if cr.direction >= 0:  # upwards: past the upper side, or back from the lower one
            row, kind = (i, 0.0) if g[i] < 0 or rate[i] < 0 else (n + i, 1.0)
            if g[i] < 0 or cr.direction > 0:
                w[row], kinds[row] = f[i], kind
        if cr.direction <= 0:
            row, kind = (n + i, 0.0) if g[i] > 0 or rate[i] > 0 else (i, 1.0)
            if g[i] > 0 or cr.direction < 0:
                w[row], kinds[row] = f[i], kind
    return np.concatenate([w, kinds, [SCALE * t_past, t_stop]])


def watched_rows(stops) -> tuple[tuple[int, bool], ...]:
    """The indicator rows that ``stops`` (:func:`crossing_stops`) watch: (row, for its
    condition leaving the row's side rather than crossing to it), each."""
    k = (len(stops) - 2) // 2
    return tuple((int(r), bool(stops[k + r] > 0.5)) for r in np.flatnonzero(np.isfinite(stops[:k])))


def state_tolerances(options: dict, n_states: int, n_extra: int) -> dict:
    """``options`` with rtol and atol scaled by sqrt(n / (n + k)): the weighted RMS
    norm over n states and k negligible indicators is that over the n states alone."""
    f = float(np.sqrt(n_states / (n_states + n_extra)))
    return dict(options, reltol=options["reltol"] * f, abstol=options["abstol"] * f)


def condition_tolerance(sim, t, x, z, p, e, rtol: float, atol: float) -> np.ndarray:
    """How far each condition may be off where the states are off by their tolerances
    (atol + rtol |x| each, as the integrator's error test takes them): |dg/dx| (atol +
    rtol |x|) + |dg/dz| (atol + rtol |z|) at one point [unit of g]; the states'
    tolerances computed in the function itself (the same operations as on arrays)."""
    def build():
        m = sim.model
        g = m.conditions_expr
        r, a = ca.SX.sym("rtol"), ca.SX.sym("atol")
        eps = ca.mtimes(ca.fabs(ca.jacobian(g, m.X)), a + r * ca.fabs(m.X))
        if m.Z.numel():
            eps = eps + ca.mtimes(ca.fabs(ca.jacobian(g, m.Z)), a + r * ca.fabs(m.Z))
        return ca.Function("condition_tolerance", [m.t, m.X, m.Z, m.P, m.E, r, a], [eps])
    f = sim.shared_function("condition_tolerance", build)
    return sim.call_numeric(f, t, x, z, p, e, float(rtol), float(atol)).ravel()


def integrate_points(sim, t0, pts, x, z, pe, settings, watch, stats, indicator_states: bool, stops=None):
    """The grid integration of ``sim`` over the points ``pts`` [s] from t0 (numbers):
    (states, algebraic states[, every quadrature of ``watch``]) at the points reached;
    ``indicator_states``: the condition indicators as states (their integrals come first
    among the quadratures). ``stops`` (:func:`crossing_stops`; without indicator states
    only its t_stop is read) may end it early, and so may a failure: fewer columns, the
    first ones of the whole integration, bit for bit. A run's integrands are integrated
    on their own, error-controlled (:meth:`~cedecouple.simulate.watch.Watch.split`), as
    far as the states got."""
    m = sim.model
    nx, k = m.n_states, n_indicators(m) if indicator_states else 0
    n_extra = n_indicator_states(m) if indicator_states else 0
    free, controlled = watch.split() if watch is not None else (None, None)
    first = (Watch(False, free.located, ()) if free.located else None) if indicator_states else free
    watched = watched_rows(stops) if stops is not None and indicator_states else None
    F = sim.create_integrator(t0, pts, settings, first, indicator_states=indicator_states,
                              stopping=stops is not None and not indicator_states, watched=watched)
    p = pe if stops is None else np.concatenate([pe, stops if indicator_states else stops[-1:]])
    res, n = _call(sim, F, np.concatenate([np.asarray(x, dtype=float).ravel(), np.zeros(n_extra)]), z, p, stats,
                   stops is not None)
    # where a segment's stop ended it early (its counts read only there: ~20 us)
    reached = _step_at_stop(sim, F) if watched and n < len(pts) else None
    if watched is not None:
        sim.thread_cache("stops")["last"] = reached
    parts = ([res["xf"][nx:nx + k] / SCALE] if k else []) + ([res["qf"]] if first is not None else [])
    if controlled is not None:  # the integrands, error-controlled, on their own
        q_c, n = _integrands_to(sim, t0, pts, n, x, z, pe, settings, controlled, stats,
                                np.inf if stops is None else float(stops[-1]),
                                None if reached is None else reached[1])
        parts.append(q_c)
    xs, zs = res["xf"][:nx, :n], res["zf"][:, :n]
    if watch is None:
        return xs, zs
    if len(parts) == 1:  # the indicators alone (arrays of this call's own)
        return xs, zs, parts[0][:, :n]
    return xs, zs, np.vstack([q[:, :n] for q in parts]) if parts else np.zeros((0, n))


def last_stop(sim) -> tuple[float, float] | None:
    """Where the calling thread's last stopping grid integration of :func:`integrate_points`
    that watched rows ended, if it ended early: (the time its integrator had reached at
    the last point written [s], its step there [s]), or None (it reached every point, or
    its integrator gave no counts)."""
    return sim.thread_cache("stops").get("last")


def _step_at_stop(sim, F) -> tuple[float, float] | None:
    """(time [s], step [s]) of the integrator F's last call where it wrote its last
    point (its counts: ~20 us to read), or None."""
    try:
        st = sim.integrator_call(F).stats()
        t, h = float(st["tcur"]), max(float(st["hcur"]), float(st["hlast"]))
    except (RuntimeError, KeyError, TypeError):
        return None
    return (t, h) if np.isfinite(t) and np.isfinite(h) and h > 0 else None


def _integrands_to(sim, t0, pts, n, x, z, pe, settings, controlled, stats, t_stop, step=None):
    """The integrands' own integration over ``pts`` from t0, as far as the states' (their
    n points): (its quadratures, how many points both reached). Where a look-ahead's
    t_stop [s] ended the states, it stops there too. Where a segment's stop ended them
    (t_stop inf), it stops past their last point by :data:`PAST_STEPS` of their ``step``
    there [s] (else at their first point not reached), and, where a trial step of its own
    (its steps are not the states') ended it before that point, it is integrated again,
    once, past that point by :data:`PAST_STEPS` of its own step: the point past the
    crossing must not be lost."""
    if n == 0:
        return np.zeros((controlled.size(0), 0)), 0
    t_q = None if n == len(pts) else t_stop if np.isfinite(t_stop) else float(pts[n])
    if t_q is not None and not np.isfinite(t_stop) and step is not None:
        t_q = max(t_q, float(pts[n - 1]) + PAST_STEPS * step)
    F = sim.create_integrator(t0, pts, settings, controlled, stopping=t_q is not None)
    res, n_q = _call(sim, F, x, z, pe if t_q is None else np.append(pe, t_q), stats, t_q is not None)
    own = _step_at_stop(sim, F) if n_q < n and not np.isfinite(t_stop) else None
    if own is not None:
        t_q = max(t_q, float(pts[n - 1])) + PAST_STEPS * own[1]
        res, n_q = _call(sim, F, x, z, np.append(pe, t_q), stats, True)
    return res["qf"], min(n, n_q)


def _call(sim, F, x, z, p, stats, stopping: bool):
    """F's outputs from (x, z, p) and how many output times it reached (a stopping call:
    ended by its stop or a failure, CasADi's message kept off the terminal)."""
    call = sim.integrator_call(F)
    if stopping:
        with quiet_stderr():
            res, n = call.until_stopped(x, z, p)
    else:
        res = call(x, z, p)
        n = res["xf"].shape[1]
    if stats is not None:
        count_integration(call, stats)
    return res, n
