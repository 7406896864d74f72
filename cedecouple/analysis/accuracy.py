"""How accurate a run's metrics are: the same run against a reference run of the same
model with tolerances ``factor`` times tighter and an output grid ``refine`` times finer.

The metrics are located (extrema, events, integrals with their own error control), so
they do not depend on the output grid; the tolerances set their error. The reference's
error is about ``1 / factor`` of the run's, so the difference between the two is an
estimate of the run's own error (its error is not always smaller at tighter tolerances:
on the oscillator's closed form, at rtol 1e-5..1e-8, the estimate is within 1-11 % of the
true error in seven cases of eight, and half of it in the eighth, where the run's error
happened to be small). This is how cedecouple's documented figures are checked.

``print(model.check_accuracy().table())``; on the command line ``simulate --check``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ParameterError
from ..simulate.settings import DEFAULT_N_OUT, MAX_OUTPUT_POINTS, MIN_RTOL, count

__all__ = ["AccuracyReport", "GradientAccuracy", "MetricAccuracy", "check_accuracy", "reference_settings"]


def _relative(v: float, r: float, scale: float) -> float:
    """|v - r| / scale: 0 where both agree or are NaN, inf where one is NaN or scale is 0."""
    if math.isnan(v) and math.isnan(r):
        return 0.0
    if math.isnan(v) or math.isnan(r):
        return math.inf
    if v == r:
        return 0.0
    return abs(v - r) / scale if scale > 0 else math.inf


@dataclass(frozen=True)
class MetricAccuracy:
    """One metric of the run and of the reference run (SI units)."""

    name: str
    value: float
    reference: float

    @property
    def difference(self) -> float:
        """value - reference (NaN where the metric is undefined in both runs)."""
        return self.value - self.reference

    @property
    def relative(self) -> float:
        """|value - reference| / |reference|: 0 where both agree exactly or are undefined
        in both (an event that fires in neither), inf where only one is defined or the
        reference is 0 and the value is not."""
        return _relative(self.value, self.reference, abs(self.reference))


@dataclass(frozen=True)
class GradientAccuracy:
    """One entry d metric / d parameter of the run and of the reference (SI units)."""

    metric: str
    parameter: str
    value: float
    reference: float
    magnitude: float
    """|parameter| (1 where it is 0): the entry's weight, d metric / d ln(parameter)."""
    scale: float
    """The metric's largest reference entry times its magnitude, over the parameters (at
    least |metric| times the run's rtol, what the run resolves)."""

    @property
    def relative(self) -> float:
        """|value - reference| |parameter| / scale: the error at the size at which the
        metric's gradient matters (the benchmarks' measure)."""
        return _relative(self.value * self.magnitude, self.reference * self.magnitude, self.scale)


@dataclass(frozen=True)
class AccuracyReport:
    """The metrics of a run against those of its reference run, and both runs' settings."""

    model: str
    run: dict
    reference_run: dict
    metrics: tuple[MetricAccuracy, ...]
    gradients: tuple[GradientAccuracy, ...] = ()
    units: dict[str, str] = field(default_factory=dict, hash=False)
    """The unit of each metric (SI; "" or absent where unknown)."""

    @property
    def worst(self) -> MetricAccuracy | None:
        """The metric with the largest relative difference (None without metrics)."""
        return max(self.metrics, key=lambda m: m.relative, default=None)

    @property
    def worst_gradient(self) -> GradientAccuracy | None:
        """The gradient entry with the largest relative difference (None without)."""
        return max(self.gradients, key=lambda g: g.relative, default=None)

    def table(self, units: dict[str, str] | None = None) -> str:
        """The metrics (in SI ``units`` by metric name; default: the report's own), their
        references and relative differences, one line each, and the worst."""
        units = self.units if units is None else units
        w = max([len(m.name) for m in self.metrics] + [6])
        uw = max([len(units.get(m.name, "")) for m in self.metrics] + [4])
        lines = [f"accuracy of '{self.model}': {_describe(self.run)}, against a reference at "
                 f"{_describe(self.reference_run)}",
                 f"  {'metric':<{w}}  {'value':>17}  {'reference':>17}  {'unit':<{uw}}  relative difference"]
        for m in self.metrics:
            lines.append(f"  {m.name:<{w}}  {m.value + 0.0:>17.10g}  {m.reference + 0.0:>17.10g}  "
                         f"{units.get(m.name, ''):<{uw}}  {m.relative:.2g}")
        worst = self.worst
        if worst is not None:
            lines.append(f"  worst: {worst.name}, {worst.relative:.2g}")
        return "\n".join(lines + self._gradient_lines())

    def _gradient_lines(self) -> list[str]:
        if not self.gradients:
            return []
        w = max(len(f"d {g.metric} / d {g.parameter}") for g in self.gradients)
        lines = [f"  {'gradient':<{w}}  {'value':>17}  {'reference':>17}  relative difference "
                 "(to the metric's largest d/d ln p)"]
        for g in self.gradients:
            lines.append(f"  {f'd {g.metric} / d {g.parameter}':<{w}}  {g.value + 0.0:>17.10g}  "
                         f"{g.reference + 0.0:>17.10g}  {g.relative:.2g}")  # + 0.0: no -0
        worst = self.worst_gradient
        lines.append(f"  worst gradient: d {worst.metric} / d {worst.parameter}, {worst.relative:.2g}")
        return lines

    def to_dict(self) -> dict:
        """Strict JSON (:func:`~cedecouple.simulate.result.json_safe`: NaN as None,
        infinities as ``"Infinity"``, ``"-Infinity"``): the settings, the metrics' units and, per metric,
        value, reference and differences."""
        from ..simulate.result import json_safe
        metrics = {m.name: {"value": m.value, "reference": m.reference, "difference": m.difference,
                            "relative": m.relative} for m in self.metrics}
        gradients = {m: {g.parameter: {"value": g.value, "reference": g.reference, "relative": g.relative}
                         for g in self.gradients if g.metric == m}
                     for m in dict.fromkeys(g.metric for g in self.gradients)}
        return json_safe({"model": self.model, "run": dict(self.run), "reference_run": dict(self.reference_run),
                          "units": dict(self.units), "metrics": metrics, "gradients": gradients})


def _describe(settings: dict) -> str:
    grid = settings.get("t_eval")
    if grid is not None:
        where = f"{len(grid)} output times"
    elif settings.get("dt") is not None:
        where = f"output every {settings['dt']:g} s"
    else:
        where = f"{settings.get('n_out') or DEFAULT_N_OUT} output points"
    return f"rtol {settings['rtol']:g}, atol {settings['atol']:g}, {where}"


def reference_settings(settings: dict, factor: float = 100.0, refine: int = 4) -> dict:
    """``settings`` (merged, as :meth:`Model.simulation_settings` gives them) with rtol and
    atol divided by ``factor`` (rtol not below MIN_RTOL) and every output interval cut in
    ``refine`` (fewer where that would pass MAX_OUTPUT_POINTS)."""
    ref = dict(settings)
    ref["rtol"] = max(float(settings["rtol"]) / factor, MIN_RTOL)
    ref["atol"] = float(settings["atol"]) / factor
    grid = settings.get("t_eval")
    if grid is not None:
        grid = np.asarray(grid, dtype=float)
        k = _fitting(refine, len(grid))
        ref["t_eval"] = np.concatenate([np.linspace(a, b, k, endpoint=False) for a, b in
                                        zip(grid[:-1], grid[1:])] + [grid[-1:]])
    elif settings.get("dt") is not None:
        n = float(settings["t_end"]) / float(settings["dt"]) + 1
        ref["dt"] = float(settings["dt"]) / _fitting(refine, n)
    else:
        n = int(settings.get("n_out") or DEFAULT_N_OUT)
        ref["n_out"] = (n - 1) * _fitting(refine, n) + 1
    return ref


def _fitting(refine: int, n: float) -> int:
    """The largest k <= refine with (n - 1) k + 1 <= MAX_OUTPUT_POINTS (at least 1)."""
    return max(1, min(int(refine), int((MAX_OUTPUT_POINTS - 1) // max(n - 1, 1))))


def _check_reference(factor, refine) -> None:
    """``factor`` a finite number > 1, ``refine`` a whole number >= 1, else a ParameterError."""
    try:
        good_factor = math.isfinite(float(factor)) and float(factor) > 1 and not isinstance(factor, bool)
    except (TypeError, ValueError):
        good_factor = False
    if not good_factor:
        raise ParameterError(f"check_accuracy: factor must be a finite number > 1, got {factor!r}")
    count("check_accuracy: refine", refine, 1)


def check_accuracy(model, params=None, metrics=None, factor: float = 100.0, refine: int = 4,
                   result=None, wrt=None, **settings) -> AccuracyReport:
    """Run ``model`` (or take ``result``, a run already made: a Result, or with ``wrt`` the
    Sensitivities) and a reference run (:func:`reference_settings`), and compare their
    metrics (the model's own, or ``metrics`` as for :meth:`Model.simulate`) and, with
    ``wrt`` (parameter names), their gradients (:meth:`Model.sensitivities`). The run of
    a ``result`` that knows its settings and parameters (``result.settings``,
    ``result.overrides``) is checked at those: where the caller gives none they are the
    result's, and a setting or parameter value given that is not the result's is a
    ParameterError naming both (:func:`run_of_result`)."""
    _check_reference(factor, refine)
    given = {k: settings.pop(k, None) for k in ("t_end", "t_eval", "rtol", "atol")}
    made = getattr(result, "result", result) if wrt else result  # Sensitivities: its run
    if made is not None:
        _check_result_model(model, made, settings.get("inputs"))
    params, run = run_of_result(model, made, params, {**given, **settings})
    if wrt:  # set by the method of the sensitivities (a saved run of them records it)
        run.pop("exact_plan", None)
    ref = reference_settings(run, factor, refine)
    if wrt:
        return _gradient_report(model, params, metrics, list(wrt), result, run, ref)
    if result is None:
        result = model.simulate(params=params, metrics=metrics, **run)
    reference = model.simulate(params=params, metrics=metrics, **ref)
    rows = tuple(MetricAccuracy(name, float(v), float(r))
                 for name, v, r in _paired(result.metrics, reference.metrics, "result="))
    units = getattr(result, "metric_units", None) or reference.metric_units
    return AccuracyReport(model.name, run, ref, rows, units=dict(units))


def run_of_result(model, result, params, given: dict) -> tuple[dict | None, dict]:
    """``(params, settings)`` of the run to check: ``model``'s settings with the ``given``
    ones (not None) where ``result`` is None or does not know its own (a Result of an
    earlier file, one built by hand); else the result's ``settings`` and ``overrides``,
    which a given setting or parameter value must not contradict (ParameterError naming
    both). ``inputs`` is not a saved setting: it is passed on as given."""
    saved = dict(getattr(result, "settings", None) or {})
    if not saved:
        return params, model.simulation_settings(**given)
    from ..simulate.result import describe_settings
    from ..simulate.settings import merge_settings
    asked = {k: v for k, v in given.items() if v is not None and k != "inputs"}
    merged = merge_settings(saved, **asked)
    if merged.keys() != saved.keys() or not all(_same(merged[k], saved[k]) for k in saved):
        shown = describe_settings({k: v for k, v in merged.items() if not _same(v, saved.get(k))})
        raise ParameterError(
            f"check_accuracy: result= was run with {describe_settings(saved)}; the settings given "
            f"ask for {shown}: leave them out to check the run as it was made, or leave result= "
            "out to check a new run at these settings")
    run = {**saved, **({"inputs": given["inputs"]} if given.get("inputs") is not None else {})}
    return _params_of_result(model, result, params), run


def _params_of_result(model, result, params) -> dict:
    """The result's ``overrides`` updated by ``params``, each of which must be the value
    the result ran with (``result.parameters``, SI; ParameterError naming both)."""
    ran = getattr(result, "parameters", None) or {}
    merged = dict(getattr(result, "overrides", None) or {})
    for name, value in (params or {}).items():
        if name in ran:
            si = model.parameter_value(name, value)
            if not _same(si, ran[name]):
                unit = model.units.get(name, "")
                raise ParameterError(
                    f"check_accuracy: result= was run with {name} = {ran[name]:.17g} {unit}, "
                    f"params= gives {name} = {si:.17g} {unit}: leave it out to check the run as "
                    "it was made, or leave result= out to check a new run with it")
        merged[name] = value
    return merged


def _same(a, b) -> bool:
    """Whether two setting or parameter values are equal: numbers (texts too, as the
    settings read them), arrays element by element (``t_eval``), anything else by ``==``."""
    try:
        x, y = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    except (TypeError, ValueError):
        return a == b
    return x.shape == y.shape and bool(np.all(x == y))


def _paired(values: dict, reference: dict, what: str):
    """``(name, value, reference value)`` of every metric the reference computed; a
    ParameterError naming them if ``values`` (the run checked, given as ``what``) lacks one."""
    missing = [n for n in reference if n not in values]
    if missing:
        raise ParameterError(f"check_accuracy: {what} has no metric {', '.join(map(repr, missing))} "
                             f"(it has {', '.join(map(repr, values)) or 'none'}): give metrics= the "
                             "ones it was run with")
    return [(n, values[n], reference[n]) for n in reference]


def _check_result_model(model, result, inputs) -> None:
    """A ParameterError if the digest of the model that made ``result`` (saved, or of its
    run) is not that of ``model`` (with ``inputs`` bound): its reference run would be of
    another model."""
    saved = getattr(result, "model_digest", None)
    if saved is None:
        return
    from ..compiler.compiled import model_digest
    target = model.with_inputs(inputs) if inputs else model
    if model_digest(target) != saved:
        raise ParameterError(
            f"check_accuracy: result= was made by model '{result.model_name or '?'}' with "
            f"fingerprint {saved[:12]}, not by model '{model.name}' ({model_digest(target)[:12]}): "
            "their equations, initial values or parameter defaults differ (the file edited "
            "since the run? a run with inputs= that are not given here?); give result= a run "
            "of this model, or leave it out to run it")


def _gradient_report(model, params, metrics, wrt, sens, run, ref) -> AccuracyReport:
    if sens is None:
        sens = model.sensitivities(metrics, wrt, params, **run)
    reference = model.sensitivities(metrics, wrt, params, **ref)
    rows = tuple(MetricAccuracy(name, float(v), float(r))
                 for name, v, r in _paired(sens.values, reference.values, "result="))
    missing = [w for w in wrt if w not in sens.wrt]
    if missing:
        raise ParameterError(f"check_accuracy: result= has no gradient with respect to "
                             f"{', '.join(map(repr, missing))} (its wrt: {', '.join(sens.wrt)})")
    mags = {w: abs(float(reference.result.parameters[w])) or 1.0 for w in wrt}  # the same values
    grads = []
    for name in reference.values:
        # the largest d/d ln p, but not below what the run's rtol resolves of the metric
        # (a metric that hardly depends on any parameter: its entries are all noise)
        floor = abs(float(reference.values[name])) * float(run["rtol"])
        scale = max([abs(float(reference.gradient[name][w])) * mags[w] for w in wrt] + [floor])
        grads += [GradientAccuracy(name, w, float(sens.gradient[name][w]), float(reference.gradient[name][w]),
                                   mags[w], scale) for w in wrt]
    return AccuracyReport(model.name, run, ref, rows, tuple(grads), dict(sens.units.get("values", {})))
