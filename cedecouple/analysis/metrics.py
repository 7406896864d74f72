"""Metrics: named reductions of a simulation's outputs and variables.

A metric is declared as a small mapping (the YAML form)::

    peak_push_force: {max: push_force}                    # largest value (located)
    lowest_gap:      {min: contact.d, window: [0.3, 0.4]} # within a time window [s]
    final_speed:     {final: object.v}                    # value at the last sample
    start_speed:     {initial: object.v}                  # value at the first sample
    detection_time:  {event: sensor.fired}                # time the event fired (NaN if not)
    speed_at_detect: {at_event: sensor.fired, of: object.v}  # value at the event
    speed_at_0_3:    {at_time: 0.3 s, of: object.v}       # value at a given time
    peak_after:      {max: push_force, after: sensor.fired}  # only after the event
    second_impact:   {max: push_force, peak: 2, level: 1.0}  # of the 2nd excursion above 1 N
    smooth_peak:     {ks_max: push_force, sharpness: 0.5} # smooth max (1/N: sharpness)

Names are relative to the system that declares the metric (its prefix). Options for
``max``, ``min``, ``final``, ``initial``, ``ks_max`` and ``ks_min``: ``window: [t0, t1]``
(numbers in s, or quantities such as ``"300 ms"``) and ``after: EVENT``.

Rules (each kind in :mod:`cedecouple.analysis.metric_kinds`, numeric and differentiable alike):

- the reductions run over ``t0 <= t <= t1`` and, with ``after``, ``t >= t_event``; an
  empty span, or an ``after`` event that did not fire, gives NaN;
- ``max``/``min`` are the extremes of the continuous trajectory (located),
  ``final``/``initial`` the value at the end/start of the span (of the continuous
  trajectory, :mod:`cedecouple.analysis.point_kinds`); ``ks_max``/``ks_min`` the
  Kreisselmeier-Steinhauser aggregate as a time mean,
  ``(1/rho) log((1/T) int exp(rho v) dt)`` with ``rho = sharpness`` (default 100, in the
  inverse unit of the quantity); ``integral`` the time integral;
- ``event`` is the event time, NaN if it did not fire; ``at_event`` the value at the event
  (exact, from ``result.event_values``, else interpolated linearly); ``at_time`` the value
  at that time, of the continuous trajectory (NaN outside the result; a result without
  knots, read from a file: the samples, interpolated linearly).

Two separate steps, so that the same :class:`Metric` objects can be evaluated on other
things than a :class:`~cedecouple.simulate.result.Result` (a differentiable simulation):

1. :func:`parse_metric` turns a spec into a :class:`Metric` with flat (dotted) names and
   SI numbers; :func:`check_metric` checks its names against the available variables
   and events; :meth:`Metric.to_spec` gives back the normalised mapping.
2. :func:`evaluate_metric` reduces a Result; the differentiable replay reduces its graph
   with the same rules. Both reductions of each kind sit side by side in the table of
   :mod:`cedecouple.analysis.metric_kinds` (:data:`KINDS`), where a new kind is added.

:func:`resolve_metrics` turns what a caller asks for (the model's metric names or ad-hoc
specs) into checked Metric objects, for sweeps, sensitivities and the optimiser.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Collection, Mapping

import numpy as np


from ..compiler.declarations import metric_spec_unit
from ..errors import MetricWarning, ModelError, SimulationError, suggest, warn
from ..interrupts import interrupted
from ..core.dimensions import describe_dimension
from ..core.quantities import to_si
from ..core.units import UnitError, unit_dimension
from . import continuous_kinds  # noqa: F401  (registers max, min and integral in KINDS)
from . import point_kinds  # noqa: F401  (registers final, initial and at_time)
from .metric_kinds import DEFAULT_SHARPNESS, KINDS, RunNeeds, sample_indices, unmet_needs

__all__ = [
    "MetricError",
    "Metric",
    "KINDS",
    "parse_metric",
    "normalize_spec",
    "sample_indices",
    "parse_metrics",
    "check_metric",
    "check_metric_times",
    "clipped_window",
    "evaluate_metric",
    "evaluate_metrics",
    "resolve_metrics",
    "metric_unit",
    "check_metric_unit",
    "DEFAULT_SHARPNESS",
]


class MetricError(ModelError):
    """A metric spec is malformed or names an unknown variable, output or event."""


_GENERAL = ("doc", "unit")  # keys every metric accepts


def _option_keys() -> list[str]:
    """Every key some kind needs or accepts (besides the kind keys themselves)."""
    keys = [k for kind in KINDS.values() for k in kind.needs + kind.accepts]
    return list(dict.fromkeys(keys + list(_GENERAL)))


@dataclass(frozen=True)
class Metric:
    """One metric, with flat (dotted, prefix included) names and SI numbers.

    kind: a key of :data:`~cedecouple.analysis.metric_kinds.KINDS`. ``of``: the reduced variable or output (None for
    ``event``). ``event``: the event of ``event`` and ``at_event``. ``time``: the time [s]
    of ``at_time``. ``window``: (t0, t1) [s] or None. ``after``: an event name or None.
    ``sharpness``: rho of ``ks_max``/``ks_min`` (None: the default 100). ``peak``,
    ``level``: a ``max``/``min`` over the peak-th excursion above (below) the level only.
    """

    name: str
    kind: str
    of: str | None = None
    event: str | None = None
    time: float | None = None
    window: tuple[float, float] | None = None
    after: str | None = None
    doc: str = ""
    sharpness: float | None = None
    peak: int | None = None
    level: float | None = None

    def to_spec(self) -> dict:
        """The normalised mapping form (names as stored here, SI numbers)."""
        spec: dict[str, Any] = {self.kind: getattr(self, _TARGETS[KINDS[self.kind].target][0])}
        if "of" in KINDS[self.kind].needs:
            spec["of"] = self.of
        if self.window is not None:
            spec["window"] = [self.window[0], self.window[1]]
        if self.after is not None:
            spec["after"] = self.after
        if self.sharpness is not None:
            spec["sharpness"] = self.sharpness
        if self.peak is not None:
            spec["peak"], spec["level"] = self.peak, self.level
        if self.doc:
            spec["doc"] = self.doc
        return spec

    def names(self) -> list[str]:
        """Variables/outputs this metric reads."""
        return [self.of] if self.of else []

    def events(self) -> list[str]:
        """Events this metric reads."""
        return [e for e in (self.event, self.after) if e]


def _name(value, key: str, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise MetricError(f"{where}: '{key}' must name a variable, output or event, got {value!r}")
    v = value.strip()
    if not all(part.isidentifier() for part in v.split(".")):
        raise MetricError(f"{where}: '{key}: {v}' is not a (dotted) name; metrics reduce a "
                          "variable or an output: declare an output for an expression")
    return v


def _number(value) -> float | None:
    """``value`` as a finite float: a number, or text YAML left as text (``1e5``, without
    a decimal point); None for anything else (a boolean, a quantity with a unit)."""
    if isinstance(value, bool):
        return None
    try:
        v = float(value.strip()) if isinstance(value, str) else float(value)
    except (TypeError, ValueError, OverflowError):
        return None
    return v if np.isfinite(v) else None


def _time(value, where: str) -> float:
    try:
        return float(to_si(value, "s", what=where))
    except UnitError as err:
        raise MetricError(str(err)) from None


#: what a kind key names -> (the Metric field it fills, the parser of its value)
_TARGETS = {
    "variable": ("of", lambda value, key, where, prefix: prefix + _name(value, key, where)),
    "event": ("event", lambda value, key, where, prefix: prefix + _name(value, key, where)),
    "time": ("time", lambda value, key, where, prefix: _time(value, where + ": time")),
}


def parse_metric(name: str, spec, prefix: str = "") -> Metric:
    """Turn a spec mapping (or a :class:`Metric` with relative names) into a Metric.

    ``prefix`` (``"effector."``) is prepended to every name the spec refers to, and to
    the metric's own name.
    """
    where = f"metric '{prefix}{name}'"
    if isinstance(spec, Metric):
        return Metric(prefix + name, spec.kind, _pre(prefix, spec.of), _pre(prefix, spec.event),
                      spec.time, spec.window, _pre(prefix, spec.after), spec.doc, spec.sharpness,
                      spec.peak, spec.level)
    kind = _spec_kind(spec, where)
    field_name, parse = _TARGETS[KINDS[kind].target]
    fields: dict[str, Any] = {field_name: parse(spec[kind], kind, where, prefix)}
    if "of" in spec:
        fields["of"] = prefix + _name(spec["of"], "of", where)
    if "window" in spec:
        fields["window"] = _window(spec["window"], where)
    if "after" in spec:
        fields["after"] = prefix + _name(spec["after"], "after", where)
    if "sharpness" in spec:
        rho = _number(spec["sharpness"])
        if rho is None or not rho > 0:
            raise MetricError(f"{where}: sharpness must be a positive number, got {spec['sharpness']!r}")
        fields["sharpness"] = rho
    fields.update(_peak(spec, where))
    doc = spec.get("doc", "") or ""
    if not isinstance(doc, str):
        raise MetricError(f"{where}: doc must be text, got {doc!r:.60}")
    return Metric(prefix + name, kind, doc=doc, **fields)


def _spec_kind(spec, where: str) -> str:
    """The spec's one kind key, its other keys checked against what that kind takes."""
    if not isinstance(spec, Mapping):
        raise MetricError(f"{where}: expected a mapping such as {{max: NAME}}, got {spec!r}. "
                          f"Kinds: {', '.join(KINDS)}")
    options = _option_keys()
    kinds = [k for k in spec if k in KINDS]
    unknown = [k for k in spec if k not in KINDS and k not in options]
    if unknown:
        k = unknown[0]
        raise MetricError(f"{where}: unknown key '{k}'." + suggest(str(k), list(KINDS) + options)
                          + f" Kinds: {', '.join(KINDS)}; options: {', '.join(options)}")
    if len(kinds) != 1:
        what = "no kind" if not kinds else f"several kinds ({', '.join(kinds)})"
        raise MetricError(f"{where}: {what}; give exactly one of {', '.join(KINDS)}")
    kind = kinds[0]
    needs, accepts = KINDS[kind].needs, KINDS[kind].accepts
    for key in spec:
        if key in (kind, *_GENERAL) or key in needs or key in accepts:
            continue
        raise MetricError(f"{where}: '{key}' does not apply to a '{kind}' metric"
                          + (f" (it accepts {', '.join(needs + accepts)})" if needs + accepts else ""))
    for key in needs:
        if key not in spec:
            raise MetricError(f"{where}: a '{kind}' metric needs '{key}', e.g. "
                              f"{{{kind}: ..., {key}: object.v}}")
    return kind


def _peak(spec, where: str) -> dict:
    """``peak`` (a whole number >= 1) and ``level`` (a number, SI), given together."""
    if "peak" not in spec and "level" not in spec:
        return {}
    if "peak" not in spec or "level" not in spec:
        raise MetricError(f"{where}: 'peak' and 'level' go together: {{max: F, peak: 1, level: 5}} "
                          "is the largest value of the first excursion of F above 5")
    k, level = _number(spec["peak"]), _number(spec["level"])
    if k is None or k != int(k) or k < 1:
        raise MetricError(f"{where}: peak must be a whole number >= 1 (1: the first excursion), "
                          f"got {spec['peak']!r}")
    if level is None:
        raise MetricError(f"{where}: level must be a number (in the unit of the variable, SI), "
                          f"got {spec['level']!r}")
    return {"peak": int(k), "level": level}


def _window(w, where: str) -> tuple[float, float]:
    if not isinstance(w, (list, tuple)) or len(w) != 2:
        raise MetricError(f"{where}: window must be [t0, t1] (two times), got {w!r}")
    t0, t1 = _time(w[0], where + ": window"), _time(w[1], where + ": window")
    if not t1 > t0:
        raise MetricError(f"{where}: window [{t0:g}, {t1:g}] s is empty; t1 must exceed t0")
    return (t0, t1)


def normalize_spec(name: str, spec) -> dict:
    """Check a spec and return its normalised mapping (SI numbers, relative names)."""
    return parse_metric(name, spec).to_spec()


def _pre(prefix, name):
    return None if name is None else prefix + name


def parse_metrics(metrics: Mapping[str, Any]) -> dict[str, Metric]:
    """Parse a mapping of metric name -> ``(prefix, spec)`` (``FlatModel.metrics``), or
    name -> spec (no prefix), or name -> Metric."""
    out = {}
    for name, item in metrics.items():
        if isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str):
            prefix, spec = item
            rel = name[len(prefix):] if name.startswith(prefix) else name
            out[name] = parse_metric(rel, spec, prefix)
        elif isinstance(item, Metric) and item.name == name:
            out[name] = item
        else:
            out[name] = parse_metric(name, item)
    return out


def check_metric(metric: Metric, names: Collection[str], events: Collection[str]) -> None:
    """Raise :class:`MetricError` if the metric names an unknown variable or event, or
    needs from the run what the simulator does not provide (``MetricKind.run_needs``)."""
    where = f"metric '{metric.name}'"
    for n in metric.names():
        if n not in names:
            hint = suggest(n, names)
            if n in events:
                hint = f" '{n}' is an event; use {{event: {n}}} or {{at_event: {n}, of: ...}}"
            raise MetricError(f"{where}: no variable or output '{n}'." + hint)
    for e in metric.events():
        if e not in events:
            hint = suggest(e, events) or (f" Events: {', '.join(events)}" if events else
                                          " The model has no events")
            raise MetricError(f"{where}: no event '{e}'." + hint)
    for _, need in unmet_needs([metric]):
        raise MetricError(f"{where} needs {_describe(need)} from the simulation, "
                          "which the simulator does not provide")


def check_metric_times(metric: Metric, t_start: float, t_end: float) -> None:
    """Raise :class:`MetricError` if the metric's window or time lies outside the run
    [t_start, t_end] [s] (its value would be NaN whatever the model does)."""
    where = f"metric '{metric.name}'"
    if metric.window is not None and (metric.window[0] >= t_end or metric.window[1] <= t_start):
        raise MetricError(f"{where}: the window [{metric.window[0]:g}, {metric.window[1]:g}] s "
                          f"lies outside the run ({t_start:g} to {t_end:g} s)")
    if metric.time is not None and not t_start <= metric.time <= t_end:
        raise MetricError(f"{where}: the time {metric.time:g} s lies outside the run "
                          f"({t_start:g} to {t_end:g} s)")


def clipped_window(metric: Metric, t_start: float, t_end: float) -> str:
    """The warning for a window that reaches outside the run [t_start, t_end] [s] (the
    metric is taken over the part inside: NaN if none), or "" if it does not."""
    if metric.window is None:
        return ""
    t0, t1 = metric.window
    if t_start <= t0 and t1 <= t_end:
        return ""
    past = "past the end of the run" if t1 > t_end else "before the start of the run"
    lo, hi = max(t0, t_start), min(t1, t_end)
    inside = (f"it is taken over [{lo:g}, {hi:g}] s only" if lo <= hi else
              "none of it is in the run, so its value is NaN")
    return (f"metric '{metric.name}': its window [{t0:g}, {t1:g}] s reaches {past} "
            f"({t_start:g} to t_end = {t_end:g} s); {inside}. Shorten the window or lengthen "
            "the run")


def evaluate_metric(metric: Metric, result) -> float:
    """The metric's value on a :class:`~cedecouple.simulate.result.Result` (NaN where undefined:
    an event that did not fire, a window without samples); see the kind's
    :meth:`~cedecouple.analysis.metric_kinds.MetricKind.value`. A located kind integrates
    again from the run's knots; where that integration fails the error names the metric.
    On a Result read back (``result.read_back``: no knots) a located kind reduces the
    output samples, which a :class:`~cedecouple.errors.MetricWarning` says."""
    if getattr(result, "read_back", False) and getattr(result, "knots", None) is None:
        _warn_from_samples(metric, result)
    try:
        return KINDS[metric.kind].value(metric, result)
    except RuntimeError as err:  # CasADi's integrator, on a bridge from a knot
        if interrupted():
            raise KeyboardInterrupt from None
        said = str(err).strip().splitlines()[-1][:200]
        raise SimulationError(
            f"metric '{metric.name}': the integration that locates its {metric.kind} failed "
            f"(the run itself succeeded); try a larger max_num_steps or a smaller max_step. "
            f"Integrator said: {said}") from None


def _warn_from_samples(metric: Metric, result) -> None:
    """A MetricWarning where a metric that the run locates or integrates (max, min,
    integral, ks_*) is evaluated on a Result read back, from its output samples."""
    needs = KINDS[metric.kind].run_needs(metric)
    if not (needs.located or needs.quadratures):
        return
    kept = (f"; the run's own value is result.metrics['{metric.name}']"
            if metric.name in getattr(result, "metrics", {}) else "")
    warn(f"metric '{metric.name}' ({metric.kind}) is evaluated on a Result read back from a file "
         "(or unpickled), which has no knots: it reduces the output samples only, not the "
         f"located extremum or the run's integral{kept}. Simulate again for the located value",
         MetricWarning)


def metric_unit(metric: Metric, units: Mapping[str, str]) -> str:
    """The metric's unit from the variables' units (``Result.units``); "" if unknown."""
    return KINDS[metric.kind].unit(metric, units)


def check_metric_unit(metric: Metric, declared: str | None, units: Mapping[str, str]) -> None:
    """A :class:`MetricError` where the metric's declared unit (``FlatModel.metric_units``:
    YAML's ``unit:``, a Python spec's ``"unit"``) has another dimension than the metric
    (where the units of what it reduces are known: ``units``)."""
    want, got = unit_dimension(declared), unit_dimension(metric_unit(metric, units))
    if want is not None and got is not None and tuple(want) != tuple(got):
        raise MetricError(f"metric '{metric.name}': its declared unit is "
                          f"{describe_dimension(want, declared)}, but it has dimension "
                          f"{describe_dimension(got)}")


def evaluate_metrics(result, metrics: Mapping[str, Any]) -> dict[str, float]:
    """Every metric on ``result``: ``metrics`` as for :func:`parse_metrics`
    (``Model.flat.metrics``: name -> ``(prefix, spec)``). Names are checked first."""
    parsed = parse_metrics(metrics)
    names = set(result.values)
    events = set(result.events)
    for m in parsed.values():
        check_metric(m, names, events)
    return {name: evaluate_metric(m, result) for name, m in parsed.items()}


def resolve_metrics(model, metrics=None) -> dict[str, Metric]:
    """Metric names (the model's own; None: all of them) or ad-hoc specs ``{name: spec}``
    -> Metric objects, checked against the model's variables, outputs and events and
    against what a run provides (:func:`check_metric`)."""
    declared = parse_metrics(model.flat.metrics)
    if metrics is None:
        chosen = declared
    else:
        if isinstance(metrics, str):
            metrics = [metrics]
        chosen = {}
        items = metrics.items() if isinstance(metrics, Mapping) else [(m, None) for m in metrics]
        for name, spec in items:
            if isinstance(spec, Metric):
                chosen[name] = spec
            elif spec is None:
                if name not in declared:
                    raise ModelError(f"model '{model.name}' has no metric '{name}'."
                                     + suggest(name, declared)
                                     + (f" Metrics: {', '.join(declared)}" if declared else ""))
                chosen[name] = declared[name]
            else:
                chosen[name] = parse_metric(name, spec)
                unit = metric_spec_unit(name, spec)  # an ad-hoc spec's "unit", as a declared one's
                if unit is not None:
                    check_metric_unit(chosen[name], unit, model.units)
    names = set(model.var_names) | set(model.out_names)
    for metric in chosen.values():
        check_metric(metric, names, model.event_names)
    return chosen


def _describe(need: RunNeeds) -> str:
    parts = [f"the integral of {q}" for q in need.quadratures]
    parts += [f"the located extrema of {v}" for v in need.located]
    return ", ".join(parts) or "the event states"
