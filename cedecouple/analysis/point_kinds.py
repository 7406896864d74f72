"""``final``, ``initial`` and ``at_time``: a variable's value at one time of the run's
continuous trajectory, not at an output sample.

``final`` is the value at the end of the metric's span (the run, cut by ``window`` and
``after``), ``initial`` at its start (after an event: just past it), ``at_time`` at its
time. The point is a knot of the run (an output sample, the side past a crossing) or a
duration tau past one, reached by a bridge from it
(:func:`~cedecouple.simulate.trajectory_points.point_value`), like a located extremum.
They used to be the last / first output sample in the span and the linear interpolation
between samples, which moved with the output grid: the gripper velocity just after the
hydraulic model's sensor event, 0.169 m/s, was read 5 ms later (0.267 m/s) on a 5 ms
grid. Its derivative is that of the variable at that fixed time (or, at an event's knot,
moving with the event). A Result without knots (read from a file) keeps the samples'
reductions of :mod:`cedecouple.analysis.metric_kinds`.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .continuous_kinds import metric_window, moves_with_event
from .metric_kinds import AtTime, Final, Initial, MetricKind, _value_at, register

__all__ = ["PointKind", "FinalValue", "InitialValue", "ValueAtTime"]


class PointKind(MetricKind):
    """A variable's value at the time :meth:`when` gives, between the run's knots; the
    sample reductions of the base class where the result has no knots."""

    def when(self, metric, result) -> float | None:
        """The time [s] of the point; None where the metric is undefined."""
        raise NotImplementedError

    @staticmethod
    def _has_knots(result) -> bool:
        return getattr(result, "knots", None) is not None

    def _point(self, metric, result):
        """(value, knot, tau, time) of the point, kept on the result; None if undefined."""
        t = self.when(metric, result)
        if t is None:
            return None
        cache = result.__dict__.setdefault("points", {})
        key = (metric.of, t)
        if key not in cache:
            from ..simulate.trajectory_points import point_value
            cache[key] = point_value(result, metric.of, t) + (t,)
        return cache[key]

    def value(self, metric, result):
        if not self._has_knots(result):
            return super().value(metric, result)
        found = self._point(metric, result)
        return math.nan if found is None else found[0]

    def expression(self, metric, result, graph, shifts=None):
        if not self._has_knots(result):
            return super().expression(metric, result, graph, shifts)
        found = self._point(metric, result)
        if found is None:
            return ca.MX(np.nan)
        _, knot, tau, t = found
        at = None if moves_with_event(metric, result, t) else t  # a fixed time, on a knot too
        if shifts is not None and tau != 0:
            tau = ca.MX.sym(f"tau{len(shifts)}")
            shifts.append(tau)
        return _value_at(graph, result.knots.refs[knot], tau, metric.of, at)

    def constants(self, metric, result):
        if not self._has_knots(result):
            return super().constants(metric, result)
        found = self._point(metric, result)
        return [] if found is None or found[2] == 0 else [found[2]]

    def structure(self, metric, result):
        if not self._has_knots(result):
            return super().structure(metric, result)
        found = self._point(metric, result)
        where = None if found is None else (result.knots.refs[found[1]], found[2] == 0, found[3],
                                             moves_with_event(metric, result, found[3]))
        return MetricKind.structure(self, metric, result) + (metric.window, metric.after, where)


class _SpanEnd(PointKind):
    """The value at one end of the metric's span: ``end`` 0 its start, 1 its end."""

    end = 1

    def when(self, metric, result):
        span = metric_window(metric, result)
        return None if span is None else span[self.end]


@register
class FinalValue(_SpanEnd, Final):
    name, doc, end = "final", "value at the end of the span", 1


@register
class InitialValue(_SpanEnd, Initial):
    name, doc, end = "initial", "value at the start of the span (just past an 'after' event)", 0


@register
class ValueAtTime(PointKind, AtTime):
    name, doc = "at_time", "value at a time"

    def when(self, metric, result):
        t = np.asarray(result.t, dtype=float)
        return float(metric.time) if self._inside(metric, t) else None
