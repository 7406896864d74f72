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
from .indicators import crossing_stops
from .stopping import can_stop_quietly
from .watch import Watch

__all__ = ["ahead_count", "integrate_ahead", "look_ahead"]

#: output points past the hinted crossing's interval that must be reached, at least
MARGIN = 2
#: the look-ahead is made only where it leaves at least this many points out
MIN_LEFT_OUT = 8


#: a hint within this fraction of the segment's first interval past its start is the
#: crossing the segment starts on, as another kind of run located it (ahead_count)
SAME_CROSSING = 1e-3


def ahead_count(hints, inner: np.ndarray, t_now: float, t_stop: float) -> int | None:
    """How many of a segment's inner points (times ``inner`` [s], from ``t_now`` to
    ``t_stop``) to integrate ahead: up to :data:`MARGIN` points past the first hinted
    crossing time in the segment; None where there is none or little would be left out.
    A hint within :data:`SAME_CROSSING` of the first interval past t_now is the crossing
    just located, as a run of other steps put it (quadrature indicators after indicator
    states: 1e-10 s later), not one to come: the next hint counts. (A crossing that does
    come that soon shows on the points integrated to the next hint all the same.)"""
    near = t_now + SAME_CROSSING * ((inner[0] if len(inner) else t_stop) - t_now)
    h = next((h for h in hints if near < h < t_stop), None)
    if h is None:
        return None
    k = int(inner.searchsorted(h, side="right")) + MARGIN
    return k if len(inner) - k >= MIN_LEFT_OUT else None


def integrate_ahead(sim, x, z, pe, segment, k: int, settings, stats, watch: Watch | None,
                    indicator_states: bool):
    """The first n <= k points of ``segment`` (numbers): (states, algebraic states,
    quadratures from the segment's start), one column per point, the numbers of
    :meth:`Simulator.advance` over the whole segment bit for bit; None where no point
    past the start's bridge is reached, or that bridge fails (the whole segment then
    reports it)."""
    bridged = int(not segment.start.is_fixed)
    pts = segment.times if segment.end.is_fixed else np.asarray(segment.inner, dtype=float)
    if k - bridged < 1 or len(pts) - k < 2:
        return None
    try:  # stopped at the first step past pts[k], one point after the last needed
        out = sim.advance(x, z, pe, segment, settings, stats, watch=watch, indicator_states=indicator_states,
                          stops=crossing_stops(sim.model, t_stop=float(pts[k])))
    except RuntimeError:
        return None
    n = min(out[0].shape[1], k)
    if n <= bridged:
        return None
    if stats is not None:
        stats["lookaheads"] = stats.get("lookaheads", 0) + 1
    return out[0][:, :n], out[1][:, :n], (out[2][:, :n] if watch is not None else None)


def look_ahead(run, segment):
    """The first points of ``segment`` of a :class:`~cedecouple.simulate.run.Run`,
    integrated ahead to just past the crossing its previous run found there: (states and
    the bracket of a crossing on them, for ``Run.cross``, or None; their conditions, or
    None; was there a hint for the segment?)."""
    k = ahead_count(run.hints, segment.inner, run.now.t, segment.end.t) \
        if run.active() and can_stop_quietly() else None
    ahead = None if k is None else integrate_ahead(
        run.sim, run.x, run.z, run.pe(), segment, k, run.settings, run.stats,
        run.watch, run.indicator_states)
    if interrupted():  # Ctrl-C inside CasADi stops the look-ahead too
        raise KeyboardInterrupt
    if ahead is None:
        return None, None, k is not None
    bracket, G = run.detect(segment.times[:ahead[0].shape[1]], *ahead)
    return ((*ahead, *bracket) if bracket is not None else None), G, True
