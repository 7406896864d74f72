"""The table of metric kinds: each kind's spec keys and its two reductions side by side.

A metric kind (``max``, ``final``, ``event``, ...) is one :class:`MetricKind` subclass
registered in :data:`KINDS`. It says which keys a spec of that kind takes and how to reduce
a run, twice, with the same rules:

* :meth:`MetricKind.value`: the number, on a :class:`~cedecouple.simulate.result.Result`;
* :meth:`MetricKind.expression`: the same number as a CasADi MX expression of the free
  parameters, on the differentiable replay of that run
  (:class:`~cedecouple.analysis.sensitivity.Graph`), so that forward AD gives its gradient.

The symbolic form may read choices from the numeric run (the active sample of a max) and
numeric constants that must not be baked into a cached graph (the shift of a
Kreisselmeier-Steinhauser sum): :meth:`MetricKind.structure` names the first (part of the
gradient cache key), :meth:`MetricKind.constants` gives the second (inputs of the graph).

Adding a kind: subclass :class:`MetricKind` (or :class:`SampledKind` for a reduction over
the selected output samples), set ``name``, ``target``, ``needs``, ``accepts``, implement
``value`` and ``expression`` (and ``constants``/``structure`` if the expression depends
on the run), and decorate it with :func:`register`. Parsing, checking, units, the YAML
loader, sweeps, sensitivities and the optimiser take it from the table.

What a run must provide: the sampled kinds read only the output samples, the event kinds
also ``Result.events``/``Result.event_values``. A kind that needs more from the simulator
(an integral as a CasADi quadrature, an extremum located between samples) declares it in
:meth:`MetricKind.run_needs` (a :class:`RunNeeds`). Providing it takes three steps: the
simulator records it in the Result (``value`` reads it there), the replay exposes it as an
expression (an accessor next to :func:`_trajectory`, which ``expression`` calls), and
:data:`PROVIDED` says it is available. Until then :func:`unmet_needs` reports such a
metric and :func:`~cedecouple.analysis.metrics.check_metric` refuses it by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

__all__ = ["MetricKind", "SampledKind", "RunNeeds", "KINDS", "register", "sample_indices",
           "DEFAULT_SHARPNESS", "metric_expression", "metric_constants", "metric_structure",
           "unmet_needs", "run_watch"]

DEFAULT_SHARPNESS = 100.0


@dataclass(frozen=True)
class RunNeeds:
    """What a metric reads from a run besides the output samples.

    event_values: the exact state at each event (``Result.event_values``; the replay's
    ``Graph.at_event``). quadratures: integrands (expression text in the model's names)
    the simulator must integrate along the run, for integral metrics. located: variables
    whose extrema the simulator must locate between samples. Empty: the samples suffice.
    """

    event_values: bool = False
    quadratures: tuple[str, ...] = ()
    located: tuple[str, ...] = ()

    def __or__(self, other: "RunNeeds") -> "RunNeeds":
        return RunNeeds(self.event_values or other.event_values,
                        tuple(dict.fromkeys(self.quadratures + other.quadratures)),
                        tuple(dict.fromkeys(self.located + other.located)))


SAMPLES_ONLY = RunNeeds()
#: what the simulator provides: a run with a plan, its events and event states, the
#: integral of any variable and the located extrema of any variable ("*")
PROVIDED = RunNeeds(event_values=True, quadratures=("*",), located=("*",))


class MetricKind:
    """One metric kind. Class attributes: ``name`` (the spec key), ``target`` (what the
    kind key names: ``"variable"``, ``"event"`` or ``"time"``), ``needs`` (keys a spec must
    have, besides the kind), ``accepts`` (optional keys), ``doc`` (one line)."""

    name: str = ""
    target: str = "variable"
    needs: tuple[str, ...] = ()
    accepts: tuple[str, ...] = ()
    doc: str = ""

    def run_needs(self, metric) -> RunNeeds:
        """What the run must provide for this metric (see :class:`RunNeeds`)."""
        return SAMPLES_ONLY

    def unit(self, metric, units: dict[str, str]) -> str:
        """The metric's unit, from the units of the variables (``Result.units``)."""
        return units.get(metric.of or "", "")

    def value(self, metric, result) -> float:
        """The metric on a Result (NaN where undefined)."""
        raise NotImplementedError

    def expression(self, metric, result, graph, shifts: list | None = None):
        """The metric as an MX expression of ``graph.P`` (NaN constant where undefined).

        ``result`` is the numeric run the graph replays; ``shifts``: a list to which
        symbols for the run's numeric constants are appended (see :meth:`constants`)."""
        raise NotImplementedError

    def constants(self, metric, result) -> list[float]:
        """Values of the symbols :meth:`expression` appends to ``shifts``, in order."""
        return []

    def structure(self, metric, result) -> tuple:
        """What :meth:`expression` takes from the run, as a hashable (a cache key)."""
        return (self.name, metric.of, metric.event, metric.time, metric.sharpness)


KINDS: dict[str, MetricKind] = {}


def register(cls: type[MetricKind]) -> type[MetricKind]:
    """Class decorator: add one instance of ``cls`` to :data:`KINDS` under ``cls.name``."""
    if not cls.name or cls.name in KINDS:
        raise ValueError(f"metric kind {cls.name!r}: missing or registered twice")
    KINDS[cls.name] = cls()
    return cls


# ---------------------------------------------------------------------------- the replay
# The only places where the kinds read the differentiable replay (Graph).

def _trajectory(graph, name: str):
    """Row of ``name`` over the output samples (1 x n MX)."""
    return graph.trajectory(name)


def _event_time(graph, index: int):
    return graph.final_e[index]


def _at_event(graph, index: int, name: str):
    return graph.at_event(index, name)


def _value_at(graph, ref: tuple, tau, name: str, at: float | None = None, left: bool = False):
    return graph.value_at(ref, tau, name, at, left)


def _integral_to(graph, ref: tuple, tau, name: str, at: float | None = None):
    return graph.integral_to(ref, tau, name, at)


def _window_integral(graph, F, parts, shift, integrand, edges=(None, None), log_scales=None):
    """(integral, window length) of exp(rho (s y) - shift) over the stretches ``parts``
    (knot reference, tau_a, knot reference, tau_b), ``integrand`` = (y, s, rho), ``F`` its
    stretch integrator (:mod:`cedecouple.simulate.smoothmax`); ``edges``: the window's
    start and end [s] as fixed times (None: moving with its knot, an ``after`` event's);
    ``log_scales``: {stretch
    index: log S} of the stretches whose value took the fallback (their integrand divided
    by S)."""
    return graph.window_integral(F, parts, shift, integrand, edges, log_scales)


# ---------------------------------------------------------------------------- sampled kinds

def sampled(result, name: str) -> np.ndarray:
    """``name`` at the output samples only (a Result also holds both sides of every
    crossing; the replay's trajectories are over the samples)."""
    values = np.asarray(result[name], dtype=float)
    on = getattr(result, "is_sample", None)
    return values if on is None else values[on]


def sample_indices(metric, result) -> np.ndarray:
    """Indices, among the output samples, of those a reduction runs over (window, after
    an event)."""
    t = sampled(result, "t")
    mask = np.ones(t.shape, dtype=bool)
    if metric.window is not None:
        mask &= (t >= metric.window[0]) & (t <= metric.window[1])
    if metric.after is not None:
        te = result.events.get(metric.after)
        mask &= (t >= te) if te is not None else np.zeros_like(mask)
    return np.flatnonzero(mask)


class SampledKind(MetricKind):
    """A reduction over the output samples with ``t0 <= t <= t1`` (``window``) and
    ``t >= t_event`` (``after``); NaN without a selected sample."""

    accepts = ("window", "after")

    def reduce(self, metric, samples: np.ndarray, result) -> float:
        """The number from the selected sample values."""
        raise NotImplementedError

    def reduce_symbolic(self, metric, row, idx: np.ndarray, samples: np.ndarray, shifts):
        """The MX expression from the variable's row and the selected indices."""
        raise NotImplementedError

    def value(self, metric, result) -> float:
        idx = sample_indices(metric, result)
        if idx.size == 0:
            return math.nan
        return self.reduce(metric, sampled(result, metric.of)[idx], result)

    def expression(self, metric, result, graph, shifts=None):
        idx = sample_indices(metric, result)
        if idx.size == 0:
            return ca.MX(np.nan)
        samples = sampled(result, metric.of)[idx]
        return self.reduce_symbolic(metric, _trajectory(graph, metric.of), idx, samples, shifts)

    def selected(self, metric, result, idx: np.ndarray) -> tuple:
        """The samples the expression reads, for :meth:`structure`."""
        return tuple(idx.tolist())

    def structure(self, metric, result) -> tuple:
        idx = sample_indices(metric, result)
        if idx.size == 0:
            return super().structure(metric, result) + ("empty",)
        return super().structure(metric, result) + self.selected(metric, result, idx)


class OneSampleKind(SampledKind):
    """A reduction that picks one selected sample (its gradient is that sample's)."""

    def pick(self, samples: np.ndarray) -> int:
        """Position of the chosen sample within the selected ones."""
        raise NotImplementedError

    def reduce(self, metric, samples, result):
        return float(samples[self.pick(samples)])

    def reduce_symbolic(self, metric, row, idx, samples, shifts):
        return row[int(idx[self.pick(samples)])]

    def selected(self, metric, result, idx):
        samples = sampled(result, metric.of)[idx]
        return (int(idx[self.pick(samples)]),)


class Final(OneSampleKind):
    """The last selected sample (a Result without knots; registered with the exact
    value at the span's end: :mod:`cedecouple.analysis.point_kinds`)."""

    name, doc = "final", "last selected sample"

    def pick(self, samples):
        return len(samples) - 1


class Initial(OneSampleKind):
    """The first selected sample (a Result without knots; see :class:`Final`)."""

    name, doc = "initial", "first selected sample"

    def pick(self, samples):
        return 0


# ---------------------------------------------------------------------------- events, times

def _fired_time(result, event: str) -> float:
    value = result.events[event]
    return math.nan if value is None else float(value)


class EventKind(MetricKind):
    target = "event"

    def structure(self, metric, result):
        return super().structure(metric, result) + (result.events[metric.event] is None,)

    def expression(self, metric, result, graph, shifts=None):
        if result.events[metric.event] is None:
            return ca.MX(np.nan)
        return self.at_fired(metric, graph, graph.model.event_names.index(metric.event))

    def at_fired(self, metric, graph, index: int):
        raise NotImplementedError


@register
class EventTime(EventKind):
    """The time [s] the event fired (NaN if it did not); its gradient is the
    implicit-function derivative of the located time."""

    name, doc = "event", "time the event fired"

    def unit(self, metric, units):
        return "s"

    def value(self, metric, result):
        return _fired_time(result, metric.event)

    def at_fired(self, metric, graph, index):
        return _event_time(graph, index)


@register
class AtEvent(EventKind):
    """The value at the event: exact (the state just after the event) where the run
    recorded it, else interpolated linearly."""

    name, doc = "at_event", "value at the event"
    needs = ("of",)

    def run_needs(self, metric):
        return RunNeeds(event_values=True)

    def value(self, metric, result):
        te = _fired_time(result, metric.event)
        if math.isnan(te):
            return math.nan
        exact = (getattr(result, "event_values", None) or {}).get(metric.event)
        if exact and metric.of in exact:
            return float(exact[metric.of])
        return float(np.interp(te, sampled(result, "t"), sampled(result, metric.of)))

    def at_fired(self, metric, graph, index):
        return _at_event(graph, index, metric.of)


class AtTime(MetricKind):
    """The value interpolated linearly at a fixed time (NaN outside the result): a
    Result without knots (see :class:`Final`)."""

    name, target, doc = "at_time", "time", "value at a time"
    needs = ("of",)

    @staticmethod
    def _inside(metric, t) -> bool:
        return t[0] - 1e-12 <= metric.time <= t[-1] + 1e-12

    def value(self, metric, result):
        t = sampled(result, "t")
        if not self._inside(metric, t):
            return math.nan
        return float(np.interp(metric.time, t, sampled(result, metric.of)))

    def expression(self, metric, result, graph, shifts=None):
        t = sampled(result, "t")
        if not self._inside(metric, t):
            return ca.MX(np.nan)
        k = int(np.clip(np.searchsorted(t, metric.time) - 1, 0, len(t) - 2))
        w = (metric.time - t[k]) / (t[k + 1] - t[k])
        row = _trajectory(graph, metric.of)
        return (1 - w) * row[k] + w * row[k + 1]


# ---------------------------------------------------------------------------- entry points
# the kinds that read the continuous trajectory (max, min, integral) are registered by
# cedecouple.analysis.continuous_kinds, which cedecouple.analysis.metrics imports

def metric_expression(graph, result, metric, shifts: list | None = None):
    """``metric`` as an MX expression of ``graph.P`` (see :meth:`MetricKind.expression`)."""
    return KINDS[metric.kind].expression(metric, result, graph, shifts)


def metric_constants(result, metric) -> list[float]:
    """The numeric constants :func:`metric_expression` turns into symbols."""
    return KINDS[metric.kind].constants(metric, result)


def metric_structure(result, metric) -> tuple:
    """What :func:`metric_expression` builds from the run, as a hashable."""
    return KINDS[metric.kind].structure(metric, result)


def unmet_needs(metrics, provided: RunNeeds = PROVIDED) -> list[tuple[str, RunNeeds]]:
    """Metrics (name, needs) whose :meth:`MetricKind.run_needs` the run cannot provide."""
    out = []
    for metric in metrics:
        need = KINDS[metric.kind].run_needs(metric)
        lacking = (need.event_values and not provided.event_values
                   or "*" not in provided.quadratures and not set(need.quadratures) <= set(provided.quadratures)
                   or "*" not in provided.located and not set(need.located) <= set(provided.located))
        if lacking:
            out.append((metric.name, need))
    return out


def run_watch(metrics):
    """What a run must integrate along for ``metrics`` (a
    :class:`~cedecouple.simulate.watch.Watch`: located variables, integrands)."""
    from ..simulate.watch import Watch
    need = RunNeeds()
    for metric in metrics:
        need = need | KINDS[metric.kind].run_needs(metric)
    return Watch(False, need.located, need.quadratures)
