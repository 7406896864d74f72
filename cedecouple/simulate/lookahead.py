"""Integrating a segment only up to the crossing the previous run found, bit for bit.

A run integrates each segment to its end (the next time event, or the end of the run)
before it looks at the segment's points; when a crossing lies early in the segment the
rest is thrown away: on the paper models ~1/4 of a run's integration. A run therefore
first integrates ahead to a little past the first crossing the previous run of the same
simulator located in the segment (its ``hints``; sweeps and optimisations repeat nearby
runs). Without a hint, or where no crossing shows there, the segment's integration
stops by itself just past its first crossing (with the indicators as states, the
default: :mod:`cedecouple.simulate.segment_stops`), else the whole segment is integrated.

The look-ahead must give the numbers of the whole integration, not merely close ones. It
integrates over the segment's own output points (the same stop time, hence the same
steps) and stops at the first step past a time t_stop, an input
(:mod:`cedecouple.simulate.stopping`): every output written before is that of the whole
integration, bit for bit, and one integrator serves every look-ahead of the segment,
wherever its crossing moves between runs. A step that cannot be taken before t_stop (or
any other failure of the stopping integration) gives fewer points, still exact; where
they do not show the crossing, the whole segment is integrated as without a hint.

A run with integral metrics integrates their integrands in a second, error-controlled
integration from the same states (:meth:`~cedecouple.simulate.watch.Watch.split`); it is
integrated ahead the same way (the same points and t_stop), and the look-ahead keeps the
points both integrations reached.
"""

from __future__ import annotations

import numpy as np

from ..interrupts import interrupted
from .indicators import SCALE, crossing_stops, n_indicators
from .stats import count_integration
from .stopping import can_stop_quietly, quiet_stderr
from .watch import Watch

__all__ = ["ahead_count", "integrate_ahead", "look_ahead"]

#: output points past the hinted crossing's interval that must be reached, at least
MARGIN = 2
#: the look-ahead is made only where it leaves at least this many points out
MIN_LEFT_OUT = 8


def ahead_count(hints, inner: np.ndarray, t_now: float, t_stop: float) -> int | None:
    """How many of a segment's inner points (times ``inner`` [s], from ``t_now`` to
    ``t_stop``) to integrate ahead: up to :data:`MARGIN` points past the first hinted
    crossing time in the segment; None where there is none or little would be left out."""
    h = next((h for h in hints if t_now < h < t_stop), None)
    if h is None:
        return None
    k = int(np.searchsorted(inner, h, side="right")) + MARGIN
    return k if len(inner) - k >= MIN_LEFT_OUT else None


def integrate_ahead(sim, x, z, pe, segment, k: int, settings, stats, watch: Watch | None,
                    indicator_states: bool):
    """The first n <= k points of ``segment`` (numbers): (states, algebraic states,
    quadratures from the segment's start), one column per point, the numbers of
    :meth:`Simulator.advance` over the whole segment bit for bit; None where no point
    is reached."""
    free, controlled = watch.split() if watch is not None else (None, None)
    m = sim.model
    nx, nz = m.n_states, len(m.alg_names)
    pts = segment.times if segment.end.is_fixed else np.asarray(segment.inner, dtype=float)
    cur, blocks, q0 = segment.start.t, [], 0.0
    if not segment.start.is_fixed:  # the same bridge to the first point as advance
        out = sim.bridge(x, z, pe, cur, float(pts[0]) - cur, settings, stats, watch)
        q = None if watch is None else np.asarray(out[2]) + q0
        blocks.append((np.asarray(out[0]).reshape(nx, 1), np.asarray(out[1]).reshape(nz, 1), q))
        x, z = blocks[-1][0][:, -1], blocks[-1][1][:, -1]
        q0 = None if q is None else q[:, -1]
        cur, pts, k = float(pts[0]), pts[1:], k - 1
    if k < 1 or len(pts) - k < 2:
        return None
    grid, t_stop = pts, float(pts[k])  # the first step past pts[k], one point after the last needed
    states = indicator_states and watch is not None and watch.indicators and n_indicators(m)
    rest = (Watch(False, free.located, ()) if free.located else None) if states else free
    x_in = np.concatenate([np.asarray(x, dtype=float).ravel(), np.zeros(n_indicators(m))]) if states else x
    # the indicator DAE's stops (simulate/indicators.py): t_stop, no crossing watched
    p_in = np.concatenate([pe, crossing_stops(m, (), np.zeros(n_indicators(m) // 2), t_stop=t_stop)]) \
        if states else np.append(pe, t_stop)
    res, n = _ahead(sim, cur, grid, settings, rest, bool(states), x_in, z, p_in, stats)
    if n >= 1 and controlled is not None:  # the integrands' own integration, as far
        res_q, n_q = _ahead(sim, cur, grid, settings, controlled, False, x, z, np.append(pe, t_stop), stats)
        n = min(n, n_q)
    n = min(n, k)
    if n < 1:
        return None
    if stats is not None:
        stats["lookaheads"] = stats.get("lookaheads", 0) + 1
    xf, zf = res["xf"][:, :n], res["zf"][:, :n]
    q = None
    if watch is not None:
        parts = ([xf[nx:] / SCALE] + ([res["qf"][:, :n]] if rest is not None else [])) if states \
            else ([res["qf"][:, :n]] if free is not None else [])
        if controlled is not None:
            parts.append(res_q["qf"][:, :n])
        q = (np.vstack(parts) if len(parts) > 1 else parts[0]) + np.asarray(q0).reshape(-1, 1)
    blocks.append((xf[:nx], zf, q))
    xs = np.hstack([b[0] for b in blocks])
    zs = np.hstack([b[1] for b in blocks])
    qs = np.hstack([b[2] for b in blocks]) if watch is not None else None
    return xs, zs, qs


def _ahead(sim, t0: float, grid, settings, watch: Watch | None, indicator_states: bool, x, z, p, stats):
    """One look-ahead integration from t0 over ``grid`` with the stopping DAE's p (its
    stop time and, with indicator states, its crossing stops): its outputs and how many
    points it reached."""
    F = sim.create_integrator(t0, grid, settings, watch, indicator_states=indicator_states, stopping=True,
                              watched=() if indicator_states else None)
    call = sim.integrator_call(F)
    with quiet_stderr():  # CasADi's message for the NaN that ends it
        res, n = call.until_stopped(x, z, p)
    if stats is not None:
        count_integration(call, stats)
    return res, n


def look_ahead(run, segment):
    """The first points of ``segment`` of a :class:`~cedecouple.simulate.run.Run`,
    integrated ahead to just past the crossing its previous run found there: (states and
    the bracket of a crossing on them, for ``Run.cross``, or None; their conditions, or
    None; was there a hint for the segment?)."""
    k = ahead_count(run.hints, segment.inner, run.now.t, segment.end.t) \
        if run.active() and can_stop_quietly() else None
    ahead = None if k is None else integrate_ahead(
        run.sim, run.x, run.z, np.concatenate([run.p, run.e]), segment, k, run.settings, run.stats,
        run.watch, run.indicator_states)
    if interrupted():  # Ctrl-C inside CasADi stops the look-ahead too
        raise KeyboardInterrupt
    if ahead is None:
        return None, None, k is not None
    bracket, G = run.detect(segment.times[:ahead[0].shape[1]], *ahead)
    return ((*ahead, *bracket) if bracket is not None else None), G, True
