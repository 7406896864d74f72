"""Ending a segment's integration just past its first crossing, without a hint.

A run integrates each segment up to its next time event and then looks for a crossing
on the segment's points; what lies past the first crossing is thrown away. A repeated run
integrates only to just past where its previous run found the crossing
(:mod:`cedecouple.simulate.lookahead`); a first run, or one whose crossings moved, had
to integrate the whole segment. With the condition indicators as states
(:mod:`cedecouple.simulate.indicators`) the integration itself can tell that a crossing
has happened, from the indicator of the side the condition crosses to, or, for a
crossing that must leave that side first (a bounce off an end-stop), from the condition
being back across (:func:`~cedecouple.simulate.indicators.crossed`); a clock state
counts the time since, and the integration stops :data:`STOP_SPACINGS` point spacings
past the first crossing. The points written before the stop are the whole
integration's, bit for bit, so the run's numbers do not depend on where, or whether, it
stopped.

A stop whose points show no crossing is integrated again, once, and then, if its points
do not show the crossing either, to the segment's end. The clock counts a trial step
across the crossing whole (the crossing's time within it is not known), so a step longer
than its limit ends the integration before the point past the crossing: the free flight
of a body onto a stop crosses its touch in steps of many point spacings. The integration
again (:func:`later_stops`) raises the limit by
:data:`~cedecouple.simulate.indicators.PAST_STEPS` of the step the integrator was taking
where it wrote its last point; a stop a few points further, by time, would be ended by the
same trial step (the steps are the same, bit for bit). A NaN of the model's own at a trial
state also ends a stopping integration, and a failure does: those repeat and end in the
integration to the segment's end.

An integration to the segment's end that fails is looked at as a stopped one is
(:func:`advance_whole`): a crossing on the points it reached first ends the segment
there, and the failure, which lay past it, is not reported. Whether a run fails thus
does not depend on its stops or hints either: a failure it reports lies before the
first crossing of its segment.
"""

from __future__ import annotations

import numpy as np

from ..errors import SimulationError
from .crossings import condition_tolerances
from .indicators import PAST_STEPS, SCALE, crossing_stops, last_stop, n_indicators
from .plan import Segment
from .stopping import can_stop_quietly

__all__ = ["STOP_SPACINGS", "STOP_FLOOR", "segment_stops", "advance_to_crossing", "advance_whole",
           "later_stops"]

#: a segment's integration stops this many (largest) point spacings past its first
#: crossing, by the crossing clock (:func:`~cedecouple.simulate.indicators.indicator_dae`)
STOP_SPACINGS = 1.5
#: a crossing is watched where its indicator passes this many times its condition's
#: tolerance times the point spacing (ten times the excursion test's noise floor)
STOP_FLOOR = 10.0


def segment_stops(run, segment: Segment):
    """The stops that end the integration of ``segment`` of a
    :class:`~cedecouple.simulate.run.Run` just past its first crossing
    (:func:`~cedecouple.simulate.indicators.crossing_stops`), or None where the run does
    not stop there: without indicator states or conditions to watch, or where the stop's
    message could not be kept from the terminal."""
    if not (run.indicator_states and run.watch.indicators and n_indicators(run.model)
            and run.active() and len(segment.times) > 1 and can_stop_quietly()):
        return None
    times = segment.times
    spacing = max(float(times[0]) - run.now.t, float(np.diff(times).max()) if len(times) > 1 else 0.0)
    tolerance = condition_tolerances(run.sim, run.p, run.e, run.settings)
    eps = tolerance(run.now.t, run.x, run.z)
    g = run.g_now()
    on_zero = np.abs(g) <= STOP_FLOOR * eps  # just restarted on a crossing, say
    rates = run.sim.condition_rates(run.now.t, run.x, run.z, run.p, run.e) if on_zero.any() else 0.0
    # leaving a side: off it within a spacing at that rate (a ball just bounced), so that
    # the side's indicator gathers at most |g| spacing / 2 first, half its threshold; a
    # contact resting on its stop, its depth relaxing slowly, is not leaving it
    leaving = np.where(on_zero & (np.abs(g) <= np.abs(rates) * spacing), rates, np.nan)
    return crossing_stops(run.model, run.active(), g, STOP_FLOOR * eps * spacing,
                          STOP_SPACINGS * spacing, leaving=leaving)


def advance_to_crossing(run, segment: Segment, stops, G_known=None, report: Segment | None = None):
    """``run.advance`` over ``segment``, stopped just past its first crossing by ``stops``
    (:func:`segment_stops`, or None): (states, algebraic states, quadratures at the points
    reached, the crossing's bracket for ``run.cross`` or None, the conditions there).
    Where the points reached show no crossing, the segment is integrated again once with
    the clock's limit raised (:func:`later_stops`), and then, if need be, to its end
    (:func:`advance_whole`). Counts ``stops_past_crossing`` and
    ``stops_without_crossing`` (an integration that failed is stopped too)."""
    if stops is not None:
        xs, zs, qs = run.advance(segment, report=report, stops=stops)
        n, bracket, G = _detect_first(run, segment, xs, zs, qs, G_known)
        if bracket is not None or n == len(segment.times):
            run.stats["stops_past_crossing"] += int(n < len(segment.times))
            return xs, zs, qs, bracket, G
        run.stats["stops_without_crossing"] += 1
        later = later_stops(run, segment, stops)
        if later is not None:
            xs, zs, qs = run.advance(segment, report=report, stops=later)
            n, bracket, G = _detect_first(run, segment, xs, zs, qs, G)
            if bracket is not None or n == len(segment.times):
                return xs, zs, qs, bracket, G
        G_known = G
    return advance_whole(run, segment, G_known, report)


def later_stops(run, segment: Segment, stops):
    """The stops for integrating ``segment`` again where ``stops`` ended it before the
    point past its crossing: the clock's limit raised by
    :data:`~cedecouple.simulate.indicators.PAST_STEPS` of the integration's step there
    (:func:`~cedecouple.simulate.indicators.last_stop`; the clock counts a trial step
    across the crossing whole, and one longer than the limit ended it); or None where
    the step is not known, or the raised limit reaches the segment's end (integrated
    whole, at no more cost)."""
    where = last_stop(run.sim)
    if where is None:
        return None
    t_reached, step = where
    t_past = float(stops[-2]) / SCALE + PAST_STEPS * step
    if t_reached + t_past >= float(segment.times[-1]):
        return None
    later = np.array(stops, dtype=float)
    later[-2] = SCALE * t_past
    return later


def advance_whole(run, segment: Segment, G_known=None, report: Segment | None = None):
    """``run.advance`` over the whole of ``segment`` and ``run.detect`` on its points, as
    :func:`advance_to_crossing` returns them. Where that integration fails, the points it
    reached before are looked at first, as a stopped integration's or a look-ahead's
    would be: a crossing on them ends the segment there (what failed lay past it, where
    the segment's equations no longer hold), and only otherwise is the failure raised."""
    try:
        xs, zs, qs = run.advance(segment, report=report)
    except SimulationError as failure:
        if not run.active():  # no crossing to look for
            raise
        try:  # the same steps, ended by the failure (or sooner, by a NaN of the model's at a
            # trial state, as every stopping integration is) instead of raising it
            reached = run.advance(segment, report=report, stops=crossing_stops(run.model))
        except SimulationError:  # the bridge to its first point failed
            raise failure from None
        n, bracket, G = _detect_first(run, segment, *reached, G_known)
        if bracket is None:
            raise failure from None
        return (*reached, bracket, G)
    return (xs, zs, qs, *run.detect(segment.times, xs, zs, qs, G_known))


def _detect_first(run, segment: Segment, xs, zs, qs, G_known):
    """(how many points of ``segment`` the states xs reach, ``run.detect`` on them)."""
    n = xs.shape[1]
    if G_known is not None and G_known.shape[1] > n:  # a look-ahead reached further
        G_known = G_known[:, :n]
    bracket, G = run.detect(segment.times[:n], xs, zs, qs, G_known) if n else (None, G_known)
    return n, bracket, G
