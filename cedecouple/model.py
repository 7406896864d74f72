"""The user's compiled model: a :class:`~cedecouple.compiler.compiled.CompiledModel`
with simulation, metrics and analysis on top.

This module sits above the pipeline stages: it imports the simulator and the analysis
functions, and registers itself with :class:`~cedecouple.core.system.System` so that
``System.compile()`` returns a :class:`Model` without the core importing the compiler.
"""

from __future__ import annotations

from typing import Any

from .compiler.compiled import CompiledModel
from .compiler.flatten import flatten
from .compiler.pipeline import compile_flat
from .core import system as _system
from .errors import ParameterError, suggest

__all__ = ["Model"]


class Model(CompiledModel):
    """A compiled system. Build it with :meth:`cedecouple.System.compile`.

    Layout: ``state_names`` (x), ``alg_names`` (z), ``parameter_names`` (p, the free
    parameters with their defaults in ``defaults``), ``event_names`` (e), and
    ``var_names`` (every flattened variable, available in results).
    """

    def __init__(self, **fields):
        super().__init__(**fields)
        self._simulator = None
        self.metrics = self._checked_metrics()
        #: top-level signal inputs (System.input): parameters whose value is set while the
        #: model runs; without a signal they keep their start values (``defaults``)
        self.input_names = [n for n, fp in self.free_params.items() if fp.decl.is_input]
        self.bound_inputs: dict = {}
        self._with_inputs: tuple | None = None

    def with_inputs(self, signals: dict) -> "Model":
        """A copy of this model whose inputs follow ``signals``: ``{name: function of the
        CasADi time symbol, number, or table (times [s], values)}``; tables are linear
        between their points and held outside them. See :mod:`cedecouple.simulate.inputs`."""
        from .simulate.inputs import bind_inputs
        key = tuple((n, id(s)) for n, s in signals.items())
        if self._with_inputs is None or self._with_inputs[0] != key:
            self._with_inputs = (key, bind_inputs(self, signals), signals)
        return self._with_inputs[1]

    def _checked_metrics(self):
        """The declared metrics as Metric objects, their names checked now (at compile
        time) rather than after a simulation."""
        if not self.flat.metrics:
            return {}
        from .analysis.metrics import check_metric, parse_metrics
        parsed = parse_metrics(self.flat.metrics)
        names = set(self.var_names) | set(self.out_names)
        for metric in parsed.values():
            check_metric(metric, names, self.event_names)
        return parsed

    # -- simulation -----------------------------------------------------------------
    def sensitivities(self, metrics=None, wrt=None, params=None, t_end=None, **options):
        """Metric values and gradients by forward AD through the simulation and its events.

        metrics: names of the model's metrics (default: all), or ``{name: spec}`` for
        ad-hoc ones such as ``{"x_end": {"final": "mass.s"}}``; wrt: free parameter names
        (default: all); params, t_end and options as in :meth:`simulate`. Returns a
        :class:`~cedecouple.analysis.sensitivity.Sensitivities`.
        """
        from .analysis.sensitivity import sensitivities
        return sensitivities(self, metrics, wrt, params, t_end, **options)

    def sweep(self, grid=None, points=None, metrics=None, **options):
        """Simulate over a grid ``{name: values}`` or a list of points; see
        :func:`cedecouple.analysis.sweep.sweep` (workers, backend, out CSV, resume, progress)."""
        from .analysis.sweep import sweep
        return sweep(self, grid=grid, points=points, metrics=metrics, **options)

    def simulate(self, params: dict[str, float] | None = None, t_end: float | None = None,
                 t_eval=None, rtol: float = 1e-8, atol: float = 1e-10, inputs: dict | None = None,
                 **options: Any):
        """Simulate and return a :class:`~cedecouple.simulate.result.Result`.

        params: free parameter values by flattened name (SI); the rest keep defaults.
        t_end [s] with an output grid of ``n_out`` points (default 501), or ``t_eval``
        (increasing times [s], first one the start time). ``rtol``, ``atol``: integrator
        tolerances. ``inputs``: signals of the model's inputs, as for :meth:`with_inputs`
        (inputs not given keep their start values). Options: see
        :data:`cedecouple.simulate.simulator.SIMULATE_OPTIONS`.
        """
        if inputs:
            return self.with_inputs(inputs).simulate(params, t_end, t_eval, rtol, atol, **options)
        from .simulate.simulator import SIMULATE_OPTIONS, Simulator
        for key in options:
            if key not in SIMULATE_OPTIONS:
                raise ParameterError(f"simulate has no option '{key}'." + suggest(key, SIMULATE_OPTIONS)
                                     + f" Options: t_end, t_eval, rtol, atol, {', '.join(SIMULATE_OPTIONS)}")
        if self._simulator is None:
            self._simulator = Simulator(self)
        result = self._simulator.run(params, t_end, t_eval, rtol, atol, **options)
        result.units = dict(self.units)
        if self.flat.metrics:
            from .analysis.metrics import evaluate_metrics
            result.metrics = evaluate_metrics(result, self.flat.metrics)
        return result


def compile_system(system, **options) -> Model:
    """Flatten and compile a System into a :class:`Model`; options: ``COMPILE_OPTIONS``."""
    return compile_flat(flatten(system), model_class=Model, **options)


_system.register_pipeline(compile=compile_system, flatten=flatten)
