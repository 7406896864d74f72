"""The user's compiled model: a :class:`~cedecouple.compiler.compiled.CompiledModel`
with simulation, metrics and analysis on top.

This module sits above the pipeline stages: it imports the simulator and the analysis
functions, and registers itself with :class:`~cedecouple.core.system.System` so that
``System.compile()`` returns a :class:`Model` without the core importing the compiler.
"""

from __future__ import annotations

import threading
from typing import Any, Mapping

import numpy as np

from .compiler.compiled import CompiledModel
from .compiler.flatten import flatten
from .compiler.pipeline import compile_flat
from .core import system as _system
from .core.component import Component
from .errors import (MetricWarning, OutputWarning, ParameterError, PortConnectionError,
                     StartWarning, WellPosednessError, suggest, warn)
from .interrupts import watch
from .simulate.inputs import RateOf
from .simulate.plotting import default_plot_names

__all__ = ["Model"]


class Model(CompiledModel):
    """A compiled system. Build it with :meth:`cedecouple.System.compile`.

    Layout: ``state_names`` (x), ``alg_names`` (z), ``parameter_names`` (p, the free
    parameters with their defaults in ``defaults``), ``event_names`` (e), and
    ``var_names`` (every flattened variable, available in results).

    Thread safety: one Model may be simulated (:meth:`simulate`, :meth:`sensitivities`,
    a thread-pool :meth:`sweep`) from several threads at once, with results bitwise equal
    to the same runs made one after the other. Each run keeps its state to itself; the
    CasADi integrators, which cannot be called from two threads at once, are built once
    per thread (the first run in a new thread costs about 2-3 warm runs of a paper model).
    Threads overlap little (most of a run holds Python's global interpreter lock);
    processes (``sweep(backend="process")``) scale with the cores.
    """

    def __init__(self, **fields):
        super().__init__(**fields)
        self._simulator = None
        self._simulator_lock = threading.Lock()
        self._clipped_warned: set = set()  # (metric, window, run span) warned of (check_metric_windows)
        self._nonfinite_warned: set = set()  # outputs warned of as inf or NaN (_warn_nonfinite)
        self.metrics = self._checked_metrics()
        #: top-level signal inputs (System.input): parameters whose value is set while the
        #: model runs; without a signal they keep their start values (``defaults``)
        self.input_names = [n for n, fp in self.free_params.items() if fp.decl.is_input]
        self.bound_inputs: dict = {}
        self._with_inputs: tuple | None = None
        #: settings of :meth:`simulate` when a call does not give them (t_end, dt or
        #: n_out, rtol, atol, ...): the ``simulation`` section of the YAML file
        self.simulation_defaults: dict[str, Any] = {}

    def with_inputs(self, signals: dict) -> "Model":
        """A copy of this model whose inputs follow ``signals``: ``{name: function of the
        CasADi time symbol, number, table (times [s], values), linear between its points,
        table (times, values, rates), the cubic Hermite spline with those slopes, or
        :func:`~cedecouple.rate_of` another input}``; tables are held outside their range.
        See :mod:`cedecouple.simulate.inputs`."""
        from .simulate.inputs import bind_inputs
        if not isinstance(signals, Mapping):
            raise ParameterError(f"inputs must map input names to signals (a function of time, a "
                                 f"number or a table), got {type(signals).__name__} {signals!r:.60}")
        key = tuple((n, _signal_key(s)) for n, s in signals.items())
        cached = self._with_inputs  # one read: another thread may replace it meanwhile
        if cached is None or cached[0] != key:
            cached = self._with_inputs = (key, bind_inputs(self, signals), signals)
        return cached[1]

    @property
    def simulator(self):
        """The model's :class:`~cedecouple.simulate.simulator.Simulator` (built on first
        use; shared by every thread)."""
        if self._simulator is None:
            from .simulate.simulator import Simulator
            with self._simulator_lock:
                if self._simulator is None:
                    self._simulator = Simulator(self)
        return self._simulator

    def _checked_metrics(self):
        """The declared metrics as Metric objects, their names and declared units (and
        the outputs' declared units) checked now (at compile time) rather than after a
        simulation."""
        if self.flat.output_units:  # a declared output unit checked against its expression
            _ = self.units
        if not self.flat.metrics:
            return {}
        from .analysis.metrics import check_metric, check_metric_unit, parse_metrics
        parsed = parse_metrics(self.flat.metrics)
        names = set(self.var_names) | set(self.out_names)
        for metric in parsed.values():
            check_metric(metric, names, self.event_names)
            if metric.name in self.flat.metric_units:  # the units inferred only if needed
                check_metric_unit(metric, self.flat.metric_units[metric.name], self.units)
        return parsed

    # -- display ----------------------------------------------------------------------
    def summary(self) -> list[tuple[str, str]]:
        """(label, text) rows describing the model: layout, parameters with their values
        and units, metrics, events, default simulation settings."""
        from .simulate.plotting import format_quantity
        rows = [("model", self.name), ("layout", repr(self)[len("Model(") + len(repr(self.name)) + 2:-1])]
        for name in self.parameter_names:
            rows.append((f"parameter {name}", format_quantity(self.defaults[name],
                                                              self.free_params[name].decl.unit)))
        rows += [("metrics", ", ".join(self.flat.metrics) or "none"),
                 ("events", ", ".join(self.event_names) or "none")]
        if self.simulation_defaults:
            rows.append(("simulation", ", ".join(f"{k} = {v:g}" for k, v in self.simulation_defaults.items())))
        return rows

    def _repr_html_(self):
        from .simulate.result import html_table
        return html_table("Model", self.summary())

    # -- simulation -----------------------------------------------------------------
    def sensitivities(self, metrics=None, wrt=None, params=None, t_end=None, **options):
        """Metric values and gradients by forward AD through the simulation and its events.

        metrics: names of the model's metrics (default: all), or ``{name: spec}`` for
        ad-hoc ones such as ``{"x_end": {"final": "mass.s"}}``; wrt: free parameter names
        (default: all); params, t_end and options as in :meth:`simulate`. Returns a
        :class:`~cedecouple.analysis.sensitivity.Sensitivities`.
        """
        from .analysis.sensitivity import sensitivities
        with watch():
            return sensitivities(self, metrics, wrt, params, t_end, **options)

    def export_fmu(self, path, params: dict[str, float] | None = None, experiment: dict | None = None):
        """Write an FMI 2.0 Model Exchange FMU of this model to ``path`` (Linux x86-64; the
        binary is built now with the system's C compiler). params: parameter start values
        (SI), overriding the defaults; experiment: default ``t_end``, ``rtol``, ``dt`` [s]
        (default: ``simulation_defaults``, a YAML file's ``simulation`` section). See
        docs/fmu.md."""
        from .export import export_fmu
        if experiment is None:
            experiment = dict(self.simulation_defaults)
        return export_fmu(self, path, params=params, experiment=experiment)

    def check_accuracy(self, params=None, metrics=None, factor: float = 100.0, refine: int = 4,
                       result=None, wrt=None, **settings):
        """How accurate the metrics of a run with these settings are, and with ``wrt``
        (parameter names) their gradients: the run against a reference run with rtol and
        atol ``factor`` times tighter and every output interval cut in ``refine``
        (:mod:`cedecouple.analysis.accuracy`); ``result``: that run (a Result, or with
        ``wrt`` the Sensitivities), if it is already made. Returns an
        :class:`~cedecouple.analysis.accuracy.AccuracyReport`."""
        from .analysis.accuracy import check_accuracy
        return check_accuracy(self, params, metrics, factor, refine, result, wrt, **settings)

    def sweep(self, grid=None, points=None, metrics=None, **options):
        """Simulate over a grid ``{name: values}`` or a list of points; see
        :func:`cedecouple.analysis.sweep.sweep` (workers, backend, out CSV, resume, progress)."""
        from .analysis.sweep import sweep
        return sweep(self, grid=grid, points=points, metrics=metrics, **options)

    def simulation_settings(self, **given) -> dict[str, Any]:
        """The settings a call to :meth:`simulate` uses: the model's
        ``simulation_defaults`` (a YAML file's ``simulation`` section) updated by the
        ``given`` keyword arguments that are not None (see
        :mod:`cedecouple.simulate.settings`), with the tolerances defaulting to
        ``rtol=1e-8``, ``atol=1e-10``."""
        from .simulate.settings import merge_settings
        settings = merge_settings({"rtol": 1e-8, "atol": 1e-10}, **self.simulation_defaults)
        return merge_settings(settings, **given)

    def checked_settings(self, **given) -> dict[str, Any]:
        """:meth:`simulation_settings` of a run, checked before any work: every option
        known, an end time given, every value in its range (a
        :class:`~cedecouple.errors.ParameterError` naming the setting otherwise), and each
        metric's window and time within the run."""
        from .simulate.settings import as_numbers, check_settings
        _check_setting_names(given, "simulate has no option")
        settings = self.simulation_settings(**given)
        if settings.get("t_end") is None and settings.get("t_eval") is None:
            raise ParameterError(f"model '{self.name}' has no end time: give simulate(t_end=...) "
                                 "(or t_eval), or a simulation: {t_end: ...} section in its file")
        check_settings(has_conditions=bool(self.crossings), **settings)
        settings = as_numbers(settings)
        self._check_metric_times(settings)
        return settings

    def _check_metric_times(self, settings) -> None:
        """Every metric's window and time within the run (else its value would be NaN)."""
        from .analysis.metrics import check_metric_times
        for metric in self.metrics.values():
            check_metric_times(metric, *_run_span(settings))

    def check_metric_windows(self, specs, settings) -> None:
        """For a run with ``settings`` (``t_end`` or ``t_eval``, as :meth:`checked_settings`
        gives them) evaluating ``specs`` (Metric objects, ad-hoc ones too): a
        :class:`~cedecouple.errors.MetricWarning`
        for each window reaching outside the run (clipped to it), once per metric, window
        and run span for this model (not once per point of a sweep or iteration of an
        optimisation). A declared metric's window wholly outside is an error already
        (:meth:`checked_settings`)."""
        from .analysis.metrics import clipped_window
        span = _run_span(settings)
        for metric in specs.values():
            message = clipped_window(metric, *span)
            key = (metric.name, metric.window, span)
            if message and key not in self._clipped_warned:
                self._clipped_warned.add(key)  # a race of two threads warns twice at worst
                warn(message, MetricWarning)

    def simulate(self, params: dict[str, float | str] | None = None, t_end: float | None = None,
                 t_eval=None, rtol: float | None = None, atol: float | None = None,
                 inputs: dict | None = None, metrics=None, **options: Any):
        """Simulate and return a :class:`~cedecouple.simulate.result.Result`.

        params: free parameter values by flattened name, numbers (in the parameter's
        declared unit, SI for the library) or quantities such as ``"10 ms"``; the rest keep
        their defaults. Every setting not given here comes from ``simulation_defaults``
        (for a model loaded from YAML: the file's ``simulation`` section, so the same run
        as ``cedecouple simulate FILE``): t_end [s] with an output grid of ``n_out`` points
        (default 501) or a step ``dt`` [s], or ``t_eval`` (increasing times [s], first one
        the start time; times within 1e-13 s of the previous are one sample); ``rtol``,
        ``atol``: integrator tolerances (1e-8, 1e-10). Options: see
        :data:`cedecouple.simulate.simulator.SIMULATE_OPTIONS`. ``inputs``: signals of the
        model's inputs, as for :meth:`with_inputs` (inputs not given keep their start
        values). ``metrics``: the metrics to evaluate into ``result.metrics``, as for
        :meth:`sensitivities` (names of the model's metrics or ad-hoc specs
        ``{name: spec}``; default: the model's own); the run integrates what they need
        along (located extrema, integrals).
        """
        # the run is of the copy the signals drive, in this frame (not a call of its own
        # simulate), so that every warning points at the caller, with inputs= or without
        model = self.with_inputs(inputs) if inputs else self
        settings = model.checked_settings(t_end=t_end, t_eval=t_eval, rtol=rtol, atol=atol, **options)
        from .analysis.metric_kinds import run_watch
        from .analysis.metrics import evaluate_metric, metric_unit, resolve_metrics
        specs = resolve_metrics(model, metrics) if (metrics is not None or model.flat.metrics) else {}
        span = {"t_end": settings.get("t_end"), "t_eval": settings.get("t_eval")}  # popped below
        given = dict(settings)  # what the Result records: popped below
        with watch():  # Ctrl-C inside CasADi ends in KeyboardInterrupt, never a failed run
            result = model.simulator.run(params, settings.pop("t_end", None),
                                         settings.pop("t_eval", None), settings.pop("rtol"),
                                         settings.pop("atol"), watch=run_watch(specs.values()),
                                         **settings)
        result.record_run(model, given)
        result.units = dict(model.units)
        result.overrides = {k: model.parameter_value(k, v) for k, v in (params or {}).items()}
        result.plot_names = default_plot_names(model.var_names, model.out_names, model.state_names)
        model._warn_start(result)
        model._warn_unstable_rest(result)
        model._warn_nonfinite(result)
        model.check_metric_windows(specs, span)  # after the run: a run that failed says nothing
        result.metrics = {name: evaluate_metric(m, result) for name, m in specs.items()}
        result.metric_units = {name: metric_unit(m, result.units) for name, m in specs.items()}
        return result

    def _warn_nonfinite(self, result) -> None:
        """An OutputWarning for each output of ``result`` that is inf or NaN somewhere,
        with the first time it is: once per output of the model, not on every run of a
        sweep, a sensitivity study or an optimisation's iterates."""
        values = result.values
        outputs = values.outputs() if hasattr(values, "outputs") else {
            n: values[n] for n in self.out_names if n in values}
        for name, v in outputs.items():
            bad = ~np.isfinite(v)
            if bad.any() and name not in self._nonfinite_warned:
                self._nonfinite_warned.add(name)  # a race of two threads warns twice at worst
                i = int(np.argmax(bad))
                warn(f"model '{self.name}': output '{name}' is not finite ({v[i]:g}) first "
                     f"at t = {result.t[i]:.6g} s, on {int(bad.sum())} of its {len(v)} samples: "
                     "a division by zero, or a root or log of a negative number? (said once "
                     "per output of the model)", OutputWarning)

    def _warn_unstable_rest(self, result) -> None:
        """A StartWarning where the start the initial equations made steady is an
        unstable rest (:mod:`cedecouple.simulate.rest`)."""
        message = _unstable_rest_message(self, result)
        if message is not None:
            warn(message, StartWarning)

    def _warn_start(self, result) -> None:
        """Each component's :meth:`~cedecouple.core.component.Component.start_warnings`
        about the first sample of ``result`` (a contact that starts penetrated, a sensor
        past its threshold); with an initialization system (``System.initial``) only
        those that say ``WARNS_ON_SOLVED_START``: the start is solved, so a contact
        compressed at t = 0 is what the declared equilibrium requires."""
        solved = getattr(self, "initialization", None) is not None
        for path, comp in self.flat.leaves.items():
            if type(comp).start_warnings is Component.start_warnings or (solved and not comp.WARNS_ON_SOLVED_START):
                continue

            def value(name, path=path):
                key = f"{path}.{name}"
                if key not in result.values:
                    return float(result.parameters[key])
                first = getattr(result.values, "first", None)  # a run's Samples: that sample alone
                return first(key) if first is not None else float(result.values[key][0])

            for message in comp.start_warnings(value, path):
                warn(message, StartWarning)


def _unstable_rest_message(model, result) -> str | None:
    """The StartWarning for a steady start of ``result`` that is an unstable rest."""
    from .simulate.rest import unstable_rest
    plan = getattr(result, "plan", None)
    first = plan.steps[0] if plan is not None and plan.steps else None
    if first is None or getattr(first, "x0", None) is None:
        return None
    found = unstable_rest(model, float(plan.det[0]), first.x0, first.z0, plan.p, model.no_events(),
                          float(plan.det[-1] - plan.det[0]))
    if found is None:
        return None
    growth, names = found
    return (f"model '{model.name}': the steady start of {', '.join(names)} is an unstable rest (it "
            f"grows away at {growth:.3g} 1/s): Newton's method found another equilibrium than a stable "
            "one; a guess nearer the intended rest (initial: guess, Newton's first iterate) leads it there")


def _run_span(settings) -> tuple[float, float]:
    """(start, end) [s] of a run with checked ``settings``: 0 to t_end, or t_eval's ends."""
    t_eval = settings.get("t_eval")
    if t_eval is None:
        return 0.0, float(settings["t_end"])
    return float(t_eval[0]), float(t_eval[-1])


def _signal_key(spec):
    """What identifies an input signal for :meth:`Model.with_inputs`'s cache: a function
    by its identity, a number or a table by its values (a table changed in place between
    two runs is a new signal, not the model bound to its old values)."""
    if callable(spec):
        return ("function", id(spec))
    if isinstance(spec, RateOf):
        return ("rate_of", spec.of)
    try:
        parts = spec if isinstance(spec, tuple) else (spec,)
        return ("values",) + tuple((a.shape, a.tobytes()) for a in
                                   (np.asarray(part, dtype=float) for part in parts))
    except (TypeError, ValueError):
        return ("object", id(spec))  # not a table: bind_inputs says why


def compile_system(system, **options) -> Model:
    """Flatten and compile a System into a :class:`Model`; options: ``COMPILE_OPTIONS``."""
    try:
        model = compile_flat(flatten(system), model_class=Model, **options)
    except (PortConnectionError, WellPosednessError) as err:
        system.note_exposed_ports(err)
        raise
    defaults = dict(getattr(system, "simulation", None) or {})
    _check_setting_names(defaults, f"system '{system.name}': its simulation settings have no")
    model.simulation_defaults = defaults
    return model


def _check_setting_names(settings: Mapping[str, Any], what: str) -> None:
    """A :class:`~cedecouple.errors.ParameterError` for a name in ``settings`` that
    :meth:`Model.simulate` does not take (``what``: the message's start), with the
    closest names: a typo in ``System.simulation`` (``tend``) failed in the first run
    with a TypeError of the simulator's."""
    from .simulate.simulator import SIMULATE_OPTIONS
    known = ["t_end", "t_eval", "rtol", "atol", *SIMULATE_OPTIONS]
    for key in settings:
        if key not in known:
            raise ParameterError(f"{what} '{key}'." + suggest(key, known) + f" Options: {', '.join(known)}")


_system.register_pipeline(compile=compile_system, flatten=flatten)
