"""The metric kinds that read the run's continuous trajectory, not only its samples.

``max`` and ``min`` are the located extrema of the trajectory
(:func:`cedecouple.simulate.extrema.located_extremum`), ``integral`` the time integral
from the run's quadratures (:mod:`cedecouple.simulate.watch`), ``ks_max`` and ``ks_min``
the Kreisselmeier-Steinhauser aggregates as time integrals over the window
(:mod:`cedecouple.simulate.smoothmax`). They are registered in the
table of :mod:`cedecouple.analysis.metric_kinds` like every kind; each says in
:meth:`~cedecouple.analysis.metric_kinds.MetricKind.run_needs` what the run integrates
along for it, and reads the replay through the accessors ``_value_at`` and
``_integral_to`` (``Graph.value_at``, ``Graph.integral_to``). The duration from the knot
where the point is reached is a constant of the graph (``constants``), the knot itself
part of its structure.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import ModelError
from .metric_kinds import (DEFAULT_SHARPNESS, MetricKind, OneSampleKind, RunNeeds, SampledKind,
                           _integral_to, _value_at, _window_integral, register, sample_indices,
                           sampled)

__all__ = ["metric_window", "ExtremumKind", "Max", "Min", "Integral", "KsMax", "KsMin"]


def metric_window(metric, result) -> tuple[float, float] | None:
    """The time span [s] a metric reduces over: the run, cut to ``window`` and to after
    the ``after`` event; None where it is empty (or the event did not fire)."""
    t = np.asarray(result.t, dtype=float)
    t0, t1 = float(t[0]), float(t[-1])
    if metric.window is not None:
        t0, t1 = max(t0, metric.window[0]), min(t1, metric.window[1])
    if metric.after is not None:
        te = result.events.get(metric.after)
        if te is None:
            return None
        t0 = max(t0, float(te))
    return (t0, t1) if t0 <= t1 else None


def moves_with_event(metric, result, t: float) -> bool:
    """Is the time ``t`` [s] of the metric's span (an edge, a point) the ``after`` event's,
    which moves with it? Every other edge is a fixed time (a number of ``window``, the
    run's ends), even where it falls on a knot that moves (a time event's, a crossing's)."""
    return metric.after is not None and result.events.get(metric.after) == t


def _located(metric, result, sense: float):
    """The located extremum (:func:`~cedecouple.simulate.extrema.located_extremum`) of
    the metric's variable over its window, kept on the result; None without a window."""
    from ..simulate.extrema import located_extremum
    window = peak_window(metric, result, sense)
    if window is None:
        return None
    cache = result.__dict__.setdefault("located", {})
    key = (metric.of, sense, window)
    if key not in cache:
        cache[key] = located_extremum(result, metric.of, sense, window)
    return cache[key]


def _kink(metric, result, sense: float, found):
    """:func:`~cedecouple.simulate.extrema.kink_rates` of the located extremum ``found``,
    kept on the result (None: not at a kink)."""
    from ..simulate.extrema import kink_rates
    if not found.tau > 0 or ExtremumKind._edge(metric, result, found) is not None:
        return None  # a knot, a window's edge: not an interior extremum
    cache = result.__dict__.setdefault("kinks", {})
    key = (metric.of, sense, found.knot, found.tau)
    if key not in cache:
        cache[key] = kink_rates(result, metric.of, sense, found)
    return cache[key]


def _kink_terms(found, kink) -> list[float]:
    """The constants of a max at a kink: the two points' taus [s], the extremum, the
    values there, and the weights w_l = r_r / (r_r - r_l), w_r = 1 - w_l of the one-sided
    rates r: y* = y(t_k(p), p) on either side, so dy*/dp = w_l dy_l/dp + w_r dy_r/dp."""
    eps, (yl, rl), (yr, rr) = kink
    wl = rr / (rr - rl)
    return [found.tau - eps, found.tau + eps, found.value, yl, yr, wl, 1.0 - wl]


def peak_window(metric, result, sense: float):
    """The metric's window, or with ``peak``/``level`` the span of its peak-th excursion
    beyond the level inside it (:func:`~cedecouple.simulate.excursions.excursions`); None
    where it is empty or there are fewer excursions."""
    window = metric_window(metric, result)
    if window is None or getattr(metric, "peak", None) is None:
        return window
    from ..simulate.excursions import excursions
    cache = result.__dict__.setdefault("excursions", {})
    key = (metric.of, sense, metric.level, window)
    if key not in cache:
        cache[key] = excursions(result, metric.of, sense, metric.level, window)
    runs = cache[key]
    return runs[metric.peak - 1] if len(runs) >= metric.peak else None


class ExtremumKind(OneSampleKind):
    """The extremum of the continuous trajectory over the window: the largest
    (``sense`` +1) or smallest (-1) of the values at the run's knots (output samples,
    both sides of every event and switch, segment ends), at the window's edges and at
    the located interior extrema (:mod:`cedecouple.simulate.extrema`). Differentiated
    at that point (envelope theorem: the parameter derivative of the variable there; at a
    kink of the variable, where dy/dt jumps through zero, from its one-sided values,
    :func:`_kink_terms`), so not differentiable where the active extremum jumps from one
    peak to another.
    A result without knots (read from a file) falls back to the samples."""

    sense = 1.0
    accepts = ("window", "after", "peak", "level")

    def run_needs(self, metric):
        return RunNeeds(located=(metric.of,))

    @staticmethod
    def _has_knots(result) -> bool:
        return getattr(result, "knots", None) is not None

    def pick(self, samples):
        return int(np.argmax(self.sense * samples))

    def _sample_peak(self, metric, result):
        """Without knots, with ``peak``: the index of the extreme sample of the peak-th
        run of samples beyond the level (None: fewer runs)."""
        from ..simulate.excursions import level_runs
        idx = sample_indices(metric, result)
        if idx.size == 0:
            return None
        t, v = sampled(result, "t")[idx], self.sense * sampled(result, metric.of)[idx]
        runs = level_runs(t, v, self.sense * metric.level, float(t[0]), float(t[-1]))
        if len(runs) < metric.peak:
            return None
        a, b = runs[metric.peak - 1]
        inside = np.flatnonzero((t > a) & (t < b) | ((t == a) & (a == t[0])) | ((t == b) & (b == t[-1])))
        return int(idx[inside[np.argmax(v[inside])]])

    def value(self, metric, result):
        if not self._has_knots(result):
            if metric.peak is not None:
                k = self._sample_peak(metric, result)
                return math.nan if k is None else float(sampled(result, metric.of)[k])
            return super().value(metric, result)
        found = _located(metric, result, self.sense)
        return math.nan if found is None else found.value

    def expression(self, metric, result, graph, shifts=None):
        if not self._has_knots(result):
            if metric.peak is not None:
                k = self._sample_peak(metric, result)
                return ca.MX(np.nan) if k is None else graph.trajectory(metric.of)[k]
            return super().expression(metric, result, graph, shifts)
        found = _located(metric, result, self.sense)
        if found is None:
            return ca.MX(np.nan)
        ref = result.knots.refs[found.knot]
        kink = _kink(metric, result, self.sense, found)
        if kink is not None:  # y* + w_l (y(tau_l) - y_l) + w_r (y(tau_r) - y_r): its value y*
            c = _kink_terms(found, kink)
            if shifts is not None:
                c = [ca.MX.sym(f"kink{len(shifts)}_{i}") for i in range(len(c))]
                shifts.extend(c)
            t_l, t_r, y0, y_l, y_r, w_l, w_r = c
            return y0 + w_l * (_value_at(graph, ref, t_l, metric.of) - y_l) + \
                w_r * (_value_at(graph, ref, t_r, metric.of) - y_r)
        tau = found.tau
        if shifts is not None and tau != 0:
            tau = ca.MX.sym(f"tau{len(shifts)}")
            shifts.append(tau)
        return _value_at(graph, ref, tau, metric.of, self._edge(metric, result, found), found.tau < 0)

    @staticmethod
    def _edge(metric, result, found) -> float | None:
        """The window's edge [s] where the extremum is (a point at that fixed time, not
        moving with the knot it is on or past: a crossing's, a time event's), unless it is
        the ``after`` event's; None elsewhere (an interior extremum, whose time does not
        count, or a one-sided value at a crossing inside the window, which moves with it)."""
        if metric.window is None:
            return None
        edge = next((float(e) for e in metric.window if abs(found.time - e) <= 1e-13), None)
        return None if edge is None or moves_with_event(metric, result, edge) else edge

    def constants(self, metric, result):
        if not self._has_knots(result):
            return []
        found = _located(metric, result, self.sense)
        if found is None or found.tau == 0:
            return []
        kink = _kink(metric, result, self.sense, found)
        return [found.tau] if kink is None else _kink_terms(found, kink)

    def structure(self, metric, result):
        if not self._has_knots(result):
            extra = () if metric.peak is None else (metric.peak, metric.level,
                                                    self._sample_peak(metric, result))
            return super().structure(metric, result) + extra
        found = _located(metric, result, self.sense)
        where = None if found is None else (result.knots.refs[found.knot], float(np.sign(found.tau)),
                                            self._edge(metric, result, found),
                                            _kink(metric, result, self.sense, found) is not None)
        return MetricKind.structure(self, metric, result) + (metric.window, metric.after, where,
                                                             metric.peak, metric.level)


@register
class Max(ExtremumKind):
    name, doc = "max", "largest value of the continuous trajectory (located)"


@register
class Min(ExtremumKind):
    name, doc = "min", "smallest value of the continuous trajectory (located)"
    sense = -1.0


@register
class Integral(MetricKind):
    """The time integral over the window, from the run's quadratures (integrated along
    with the states, on their steps; :mod:`cedecouple.simulate.watch`). Its gradient is
    the replay's quadrature sensitivity; NaN for an empty window."""

    name, doc = "integral", "time integral over the run or the window"
    accepts = ("window", "after")

    def run_needs(self, metric):
        return RunNeeds(quadratures=(metric.of,))

    #: units whose product with the second has a name of its own
    NAMED = {"W": "J", "J/s": "J", "Pa.m^3/s": "J", "m/s": "m", "m^3/s": "m^3"}

    def unit(self, metric, units):
        u = units.get(metric.of or "", "")
        if u in self.NAMED:
            return self.NAMED[u]
        return f"{u}.s" if u and u != "1" else "s"

    def _ends(self, metric, result):
        from ..simulate.trajectory_points import point_integral
        window = metric_window(metric, result)
        if window is None:
            return None
        return [point_integral(result, metric.of, t) for t in window]

    def value(self, metric, result):
        if getattr(result, "knots", None) is None:  # a run without states, a result read back
            return self._sample_integral(metric, result)
        ends = self._ends(metric, result)
        return math.nan if ends is None else ends[1][0] - ends[0][0]

    @staticmethod
    def _sample_integral(metric, result) -> float:
        """Without knots (nothing integrated along): the trapezoidal integral of the
        selected samples, as ``ks_max`` takes their mean; NaN without a sample."""
        idx = sample_indices(metric, result)
        if idx.size == 0:
            return math.nan
        t, v = sampled(result, "t")[idx], sampled(result, metric.of)[idx]
        return float(0.5 * np.sum(np.diff(t) * (v[1:] + v[:-1])))

    def expression(self, metric, result, graph, shifts=None):
        ends = self._ends(metric, result)
        if ends is None:
            return ca.MX(np.nan)
        parts = []
        for edge, (_, knot, tau) in zip(metric_window(metric, result), ends):
            at = None if moves_with_event(metric, result, edge) else float(edge)  # a fixed time
            if shifts is not None and tau != 0:
                tau = ca.MX.sym(f"tau{len(shifts)}")
                shifts.append(tau)
            parts.append(_integral_to(graph, result.knots.refs[knot], tau, metric.of, at))
        return parts[1] - parts[0]

    def constants(self, metric, result):
        ends = self._ends(metric, result) if getattr(result, "knots", None) is not None else None
        return [] if ends is None else [tau for _, _, tau in ends if tau != 0]

    def structure(self, metric, result):
        ends = self._ends(metric, result) if getattr(result, "knots", None) is not None else None
        window = metric_window(metric, result) if ends is not None else None
        where = None if ends is None else tuple((result.knots.refs[k], tau == 0, moves_with_event(
            metric, result, edge)) for (_, k, tau), edge in zip(ends, window))
        return super().structure(metric, result) + (metric.window, metric.after, where)


@register
class KsMax(SampledKind):
    """Kreisselmeier-Steinhauser aggregate over the window [t0, t1], a smooth maximum:
    ``(1/rho) log((1/T) int exp(rho y) dt)``, T = t1 - t0, rho = ``sharpness`` (default
    100, inverse unit of the quantity). A time mean, so it does not depend on the output
    grid: the integral is error-controlled, cut at the run's crossings and time events
    (:mod:`cedecouple.simulate.smoothmax`). The shift (the located maximum, less a margin)
    cancels mathematically, so it is a constant of the graph and its gradient needs no
    derivative of it. A result without knots (read from a file) takes the trapezoidal
    time mean of its samples."""

    name, doc = "ks_max", "smooth maximum (1/rho) log((1/T) int exp(rho v) dt)"
    accepts = ("window", "after", "sharpness")
    sign = 1.0

    def run_needs(self, metric):
        return RunNeeds(located=(metric.of,))

    def _plan(self, metric, result):
        """(stretches, rho c, rho) over the metric's window; None where it is empty (kept
        on the result: value, structure, constants and expression all ask for it)."""
        cache = result.__dict__.setdefault("ks_plans", {})
        key = (metric.of, self.sign, metric.sharpness, metric.window, metric.after)
        if key not in cache:
            cache[key] = self._make_plan(metric, result)
        return cache[key]

    def _make_plan(self, metric, result):
        from ..simulate.smoothmax import MARGIN, stretches
        window = metric_window(metric, result)
        if window is None or not window[1] > window[0]:
            return None
        parts = stretches(result, *window)
        if not parts:
            return None
        found = _located(metric, result, self.sign)
        rho = float(metric.sharpness or DEFAULT_SHARPNESS)
        return parts, rho * self.sign * found.value - MARGIN, rho

    def _log_scales(self, metric, result, fresh=False):
        """{stretch index: log S} of the stretches whose value took the fallback
        (:func:`~cedecouple.simulate.smoothmax.stretch_rescue`), filled by :meth:`value`
        (``fresh``: an empty one for it; else the value is computed first if it was not)."""
        cache = result.__dict__.setdefault("ks_log_scales", {})
        key = (metric.of, self.sign, metric.sharpness, metric.window, metric.after)
        if fresh:
            cache[key] = {}
        elif key not in cache:
            self.value(metric, result)
        return cache[key]

    def _integrator(self, metric, result, rho):
        from ..simulate.smoothmax import exp_integrator
        return exp_integrator(result.simulator, metric.of, self.sign, rho, result.plan.settings)

    def value(self, metric, result):
        if getattr(result, "knots", None) is None:
            return self._sample_mean(metric, result)
        plan = self._plan(metric, result)
        if plan is None:
            return math.nan
        from ..simulate.smoothmax import exp_integrand, stretch_rescue, window_integral
        parts, shift, rho = plan
        kn, sim, p, settings = result.knots, result.simulator, result.plan.p, result.plan.settings
        g = exp_integrand(sim, metric.of, self.sign, rho)
        log_scales = self._log_scales(metric, result, fresh=True)
        integral, span = window_integral(
            self._integrator(metric, result, rho), parts,
            lambda k: (float(kn.t[k]), kn.X[k], kn.Z[k], kn.E[k]),
            lambda x, z, e, t, tau: sim.bridge(x, z, np.concatenate([p, e]), float(t), float(tau),
                                               settings), p, shift,
            ends_before=lambda k: kn.refs[k][0] == "before",
            integrand=lambda *args: float(np.asarray(g(*args)).ravel()[0]),
            log_scales=log_scales, rescue=stretch_rescue(sim, metric.of, self.sign, rho, settings))
        if not float(integral) > 0:  # the spike of exp(rho v) at the extremum stepped over
            raise ModelError(
                f"metric '{metric.name}': with sharpness {rho:g} its time mean of exp(sharpness * "
                f"{metric.of}) is {float(integral):g}, rounded away around the {self.name[3:]}imum: "
                f"the sharpness is too large for {metric.of}; give a smaller one (it is in the "
                f"inverse unit of {metric.of}), or use {{{self.name[3:]}: {metric.of}}}")
        return self.sign * (shift + math.log(float(integral) / span)) / rho

    def expression(self, metric, result, graph, shifts=None):
        if getattr(result, "knots", None) is None:
            return self._sample_mean(metric, result, graph.trajectory(metric.of), shifts)
        plan = self._plan(metric, result)
        if plan is None:
            return ca.MX(np.nan)
        parts, shift, rho = plan

        def symbol(v, always=False):
            if shifts is None or (v == 0 and not always):
                return v
            shifts.append(ca.MX.sym(f"ks{len(shifts)}"))
            return shifts[-1]
        window = metric_window(metric, result)  # its edges are fixed times, on a knot too
        edges = tuple(None if moves_with_event(metric, result, edge) else edge for edge in window)
        if edges[1] is not None and parts[-1][3] < 0:  # an end on a time event: just before it
            edges = (edges[0], edges[1] + parts[-1][3])
        shift = symbol(shift, always=True)
        parts = [(a, symbol(ta), b, symbol(tb)) for a, ta, b, tb in parts]
        refs = result.knots.refs
        parts = [(refs[a], ta, refs[b], tb) for a, ta, b, tb in parts]
        log_scales = {k: symbol(v) for k, v in sorted(self._log_scales(metric, result).items())}
        integral, span = _window_integral(graph, self._integrator(metric, result, rho), parts, shift,
                                          (metric.of, self.sign, rho), edges, log_scales)
        return self.sign * (shift + ca.log(integral / span)) / rho

    def constants(self, metric, result):
        if getattr(result, "knots", None) is None:
            idx, _, v = self._sampled(metric, result)
            return [float(np.max(self.sign * v))] if idx.size > 1 else []
        plan = self._plan(metric, result)
        if plan is None:
            return []
        parts, shift, _ = plan
        return [shift] + [v for a, ta, b, tb in parts for v in (ta, tb) if v != 0] + [
            v for _, v in sorted(self._log_scales(metric, result).items())]

    def structure(self, metric, result):
        base = MetricKind.structure(self, metric, result) + (metric.window, metric.after)
        if getattr(result, "knots", None) is None:
            return base + ("samples",) + super().structure(metric, result)
        plan = self._plan(metric, result)
        refs = result.knots.refs
        window = metric_window(metric, result) if plan is not None else ()
        return base + (None if plan is None else tuple(
            (refs[a], ta == 0, refs[b], tb == 0) for a, ta, b, tb in plan[0]),
            tuple(moves_with_event(metric, result, edge) for edge in window),
            () if plan is None else tuple(sorted(self._log_scales(metric, result))))

    # a result without knots: the trapezoidal time mean of the selected samples
    def _sampled(self, metric, result):
        idx = sample_indices(metric, result)
        return idx, sampled(result, "t")[idx], sampled(result, metric.of)[idx]

    def _sample_mean(self, metric, result, row=None, shifts=None):
        """The aggregate of the samples (``row``: their MX row, else numbers)."""
        idx, t, v = self._sampled(metric, result)
        if idx.size == 0:
            return math.nan if row is None else ca.MX(np.nan)
        if idx.size == 1:
            return float(v[0]) if row is None else row[int(idx[0])]
        rho, s = float(metric.sharpness or DEFAULT_SHARPNESS), self.sign
        ref = float(np.max(s * v))
        if row is not None:
            v = ca.reshape(row[idx.tolist()], 1, idx.size)
            if shifts is not None:
                shifts.append(ca.MX.sym(f"shift{len(shifts)}"))
                ref = shifts[-1]
        w = np.zeros(idx.size)  # trapezoid weights / T
        w[1:] += 0.5 * np.diff(t)
        w[:-1] += 0.5 * np.diff(t)
        w /= t[-1] - t[0]
        if row is None:
            return float(s * (ref + np.log(np.dot(w, np.exp(rho * (s * v - ref)))) / rho))
        return s * (ref + ca.log(ca.mtimes(ca.exp(rho * (s * v - ref)), ca.DM(w))) / rho)


@register
class KsMin(KsMax):
    name, doc = "ks_min", "smooth minimum, -ks_max of -v"
    sign = -1.0
