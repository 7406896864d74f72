"""Stage 5 output: the compiled model with a fixed, named layout (no simulation yet).

A :class:`Model` holds CasADi functions of ``(t, x, z, p, e)``: time [s], differential
states, algebraic states (nonlinear loops), free parameters, and discrete variables:
event times (``1e30`` until the event fires), then modes (changed only by
transitions). Parameters are symbolic inputs, so a new parameter value never recompiles
anything.
"""

from __future__ import annotations

import hashlib
from contextlib import contextmanager
from types import MappingProxyType
from typing import Mapping

import casadi as ca
import numpy as np

from ..core.component import Event
from .conditions import Crossing
from .parameter_use import unused_parameters
from ..core.quantities import to_si
from ..errors import InitializationError, ParameterError, ParameterWarning, suggest, warn

__all__ = ["CompiledModel", "Crossing", "model_digest"]


class CompiledModel:
    """A compiled system: CasADi functions and their layout. The compiler builds it;
    :class:`cedecouple.Model` adds simulation and analysis on top.

    Layout: ``state_names`` (x), ``alg_names`` (z), ``parameter_names`` (p, the free
    parameters with their defaults in ``defaults``), ``discrete_names`` (e: the
    ``event_names``, then the ``mode_names``),
    ``var_names`` (every flattened variable, available in results), and ``crossings``
    (one :class:`~cedecouple.compiler.conditions.Crossing` per row of ``f_cond``).
    """

    def __init__(self, *, name, fm, t, X, Z, P, E, ode, alg, state_names, alg_names,
                 var_names, var_exprs, out_names, out_exprs, conditions, time_events, x0, z0,
                 free_params, dep_params, dep_exprs, events, jit=False, merged=(), promoted=(),
                 crossings=(), start_checks=(), modes=(), actions=(), initialization=None):
        self.name = name
        self.flat = fm
        self.t, self.X, self.Z, self.P, self.E = t, X, Z, P, E
        self.ode_expr, self.alg_expr = ode, alg
        self._store_layout(state_names, alg_names, var_names, out_names, events, modes,
                           free_params, dep_params, merged, promoted, jit, crossings)
        self._build_functions(ode, alg, var_exprs, out_exprs, conditions, actions, time_events,
                              x0, z0, dep_exprs, initialization)
        self.metrics = {}
        #: (state, the kept states it follows, its start parameter) per row of f_start_mismatch
        self.start_checks = [(child, rep, param) for child, rep, param, _ in start_checks]
        #: (p, x0, z0) -> each checked state's start value minus where the joint puts it
        self.f_start_mismatch = ca.Function(
            "start_mismatch", [P, X, Z], [ca.vertcat(*[ca.SX(m) for *_, m in start_checks])
                                          if start_checks else ca.SX(0, 1)], ["p", "x", "z"], ["d"])
        # bound parameters (a mass given as an expression of system parameters) are only
        # known now: check the defaults at compile time rather than at the first simulate
        p0 = np.array([self.defaults[n] for n in self.parameter_names], dtype=float)
        self.check_parameters(p0)
        self._atypical_warned: set = set()
        self._atypical_quiet: set = set()  # names a running study warned for (quiet_atypical)
        self._unused, self._unused_warned = None, set()  # unused_parameters, warn_unused
        self.warn_atypical(self.all_parameters(p0))

    def _store_layout(self, state_names, alg_names, var_names, out_names, events, modes,
                      free_params, dep_params, merged, promoted, jit, crossings) -> None:
        """The names of x, z, the variables, outputs, events, modes and parameters (with
        their defaults, SI), the states merged or promoted by the compiler, and the
        crossings, one per row of ``f_cond``."""
        self.state_names = list(state_names)
        self.alg_names = list(alg_names)
        self.var_names = list(var_names)
        self.out_names = list(out_names)
        self.event_names = [e.name for e in events]
        self.event_directions = [e.direction for e in events]
        #: the discrete modes, after the event times in e (start values in mode_starts)
        self.mode_names = [md.name for md in modes]
        self.mode_starts = [float(md.start) for md in modes]
        self.parameter_names = [p.name for p in free_params]
        self.defaults = {p.name: p.value for p in free_params}
        self.free_params = {p.name: p for p in free_params}
        self.dep_params = {p.name: p for p in dep_params}
        self.merged_states = list(merged)
        self.promoted_states = list(promoted)
        self.jit = jit
        #: one Crossing per row of the conditions vector f_cond (events, invariants, switches)
        self.crossings: list[Crossing] = list(crossings)

    def _build_functions(self, ode, alg, var_exprs, out_exprs, conditions, actions, time_events,
                         x0, z0, dep_exprs, initialization) -> None:
        """The CasADi functions of ``(t, x, z, p, e)`` (JIT-compiled if ``self.jit``), the
        time events of ``(p, e)``, the start values and bound parameters of ``p``, and
        the DAE of the integrators (its p: the parameters, then e)."""
        t, X, Z, P, E = self.t, self.X, self.Z, self.P, self.E
        args = [t, X, Z, P, E]
        names = ["t", "x", "z", "p", "e"]
        jit_opts = {"jit": True, "compiler": "shell", "jit_options": {"flags": ["-O2"]}}
        opts = jit_opts if self.jit else {}
        self.f_ode = ca.Function("ode", args, [ode], names, ["xdot"], opts)
        self.f_alg = ca.Function("alg", args, [alg], names, ["res"])
        self.f_vars = ca.Function("variables", args, [var_exprs], names, ["v"])
        self.f_out = ca.Function("outputs", args, [out_exprs], names, ["y"])
        self.f_cond = ca.Function("conditions", args, [conditions], names, ["g"])
        #: each transition's action (Crossing.action): (t, x, z, p, e) -> (x after, e after)
        self.f_actions = [ca.Function(f"action_{k}", args, [xa, ea], names, ["x_after", "e_after"])
                          for k, (xa, ea) in enumerate(actions)]
        self.f_time_events = ca.Function("time_events", [P, E], [time_events], ["p", "e"], ["te"])
        #: the initialization system (:mod:`~.initialization`) or None (start values only);
        #: with one, f_x0 and f_z0 solve it with a Newton rootfinder (differentiable in p)
        self.initialization = initialization
        #: f_start: p -> [x0; z0; excess], one solve and its check (:meth:`start_state`);
        #: f_start_retries, f_x0_first, f_z0_first: :meth:`StartSolver.functions
        #: <.initialization.StartSolver.functions>` (:meth:`start_vector`)
        if initialization is None:
            self.f_x0 = self.f_x0_first = ca.Function("x0", [P], [x0], ["p"], ["x0"])
            self.f_z0 = self.f_z0_first = ca.Function("z0", [P], [z0], ["p"], ["z0"])
            self.f_start = self.f_start_retries = ca.Function("start", [P], [ca.vertcat(x0, z0, 0)], ["p"],
                                                              ["start"])
        else:
            from .initialization import StartSolver
            self.start_solver = StartSolver(initialization, P)
            self.__dict__.update(self.start_solver.functions())
        self.f_dep = ca.Function("bound_parameters", [P], [dep_exprs], ["p"], ["pb"])
        self.conditions_expr = conditions
        self.dae = {"x": X, "z": Z, "p": ca.vertcat(P, E), "t": t, "ode": ode, "alg": alg}

    # -- layout -------------------------------------------------------------------
    @property
    def units(self) -> Mapping[str, str]:
        """The unit of every variable, output, parameter and event by flat name ("" where
        unknown), inferred once (:func:`~cedecouple.compiler.variable_units.variable_units`);
        a read-only view (``dict(model.units)`` for a copy to change): results, sweeps and
        plots all read the model's own."""
        if getattr(self, "_units", None) is None:
            from .variable_units import variable_units
            self._units = variable_units(self.flat)
        return MappingProxyType(self._units)

    @property
    def n_states(self) -> int:
        return len(self.state_names)

    @property
    def is_dae(self) -> bool:
        return len(self.alg_names) > 0

    def __repr__(self):
        def count(n: int, noun: str) -> str:
            return f"{n} {noun}" + ("" if n == 1 else "s")
        return (f"Model({self.name!r}: {count(self.n_states, 'state')}, {len(self.alg_names)} algebraic, "
                f"{count(len(self.parameter_names), 'parameter')}, {count(len(self.event_names), 'event')})")

    # -- parameters ---------------------------------------------------------------
    def parameter_vector(self, params: dict[str, float] | None = None) -> np.ndarray:
        """Free parameter values (defaults, overridden by ``params``), checked."""
        p = dict(self.defaults)
        if params is not None and not isinstance(params, Mapping):
            raise ParameterError(f"params must map parameter names to values, e.g. "
                                 f"{{'{next(iter(self.parameter_names), 'k')}': 1.0}}, "
                                 f"got {type(params).__name__} {params!r:.60}")
        for key, value in (params or {}).items():
            self.check_free_parameters([key])
            if key in (getattr(self, "bound_inputs", None) or {}):  # its value would be half used
                raise ParameterError(f"input '{key}' follows the signal given for it (inputs=); "
                                     "give its value there, not in params")
            p[key] = self.parameter_value(key, value)
        vec = np.array([p[n] for n in self.parameter_names], dtype=float)
        self.check_parameters(vec)
        if params:
            self.warn_atypical({k: p[k] for k in params})
            self.warn_unused(params)
        return vec

    def warn_atypical(self, values: dict[str, float]) -> None:
        """A :class:`~cedecouple.errors.ParameterWarning` for each value outside its
        parameter's ``typical`` range (once per parameter and value)."""
        for name, value in values.items():
            fp = self.free_params.get(name) or self.dep_params.get(name)
            message = fp.decl.atypical(name, value) if fp is not None and name not in self._atypical_quiet else None
            if message and (name, value) not in self._atypical_warned:
                self._atypical_warned.add((name, value))
                warn(message, ParameterWarning)

    def warn_atypical_points(self, points: list[dict]) -> None:
        """One :class:`~cedecouple.errors.ParameterWarning` per parameter for a study's
        ``points`` outside its ``typical`` range (how many, between which values); the
        points' own runs then do not warn for them one by one."""
        for name in dict.fromkeys(n for point in points for n in point):
            fp = self.free_params.get(name)
            if fp is None:
                continue
            values = [self.parameter_value(name, point[name]) for point in points if name in point]
            message = fp.decl.atypical_points(name, values)
            if message:
                warn(message, ParameterWarning)

    def warn_atypical_bounds(self, names, lo, hi) -> None:
        """A :class:`~cedecouple.errors.ParameterWarning` for each design variable whose
        bounds ``lo``..``hi`` reach outside its parameter's ``typical`` range."""
        for name, a, b in zip(names, lo, hi):
            fp = self.free_params.get(name)
            message = fp.decl.atypical_bounds(name, float(a), float(b)) if fp is not None else None
            if message:
                warn(message, ParameterWarning)

    @property
    def unused_parameters(self) -> tuple[str, ...]:
        """The free parameters nothing of the model depends on (its equations, start,
        events, outputs): setting them changes nothing (:mod:`.parameter_use`)."""
        if self._unused is None:
            self._unused = unused_parameters(self)
        return self._unused

    def warn_unused(self, names) -> None:
        """A :class:`~cedecouple.errors.ParameterWarning` for each of ``names`` that the
        model does not depend on (once per parameter)."""
        for name in names:
            if name in self.unused_parameters and name not in self._unused_warned:
                self._unused_warned.add(name)
                warn(f"model '{self.name}': parameter '{name}' has no effect: no equation, "
                     "start value, event or output of the compiled model depends on it",
                     ParameterWarning)

    @contextmanager
    def quiet_atypical(self, names):
        """The runs' own typical-range warnings off for ``names`` while a study (a sweep,
        an optimisation) that warned once for all its values runs."""
        added = set(names) - self._atypical_quiet
        self._atypical_quiet |= added
        try:
            yield
        finally:
            self._atypical_quiet -= added

    def check_free_parameters(self, names, action: str = "set") -> None:
        """Raise :class:`ParameterError` for the first name that is not a free parameter:
        a bound one (``action`` those it is bound to instead) or an unknown one (with a
        suggestion)."""
        for name in names:
            if not isinstance(name, str):
                raise ParameterError(f"model '{self.name}': a parameter name must be text, got "
                                     f"{name!r:.60}")
            if name in self.free_params:
                continue
            if name in self.dep_params:
                raise ParameterError(
                    f"parameter '{name}' is bound to an expression of other parameters "
                    f"({self.dep_params[name].expr}); {action} those instead")
            raise ParameterError(f"model '{self.name}' has no parameter '{name}'."
                                 + suggest(name, self.parameter_names))

    def parameter_value(self, name: str, value) -> float:
        """``value`` of the parameter ``name`` as a number in its declared unit (SI for the
        library): a number is taken as it is, a quantity text such as ``"10 ms"`` is
        converted after checking its dimension."""
        decl = (self.free_params.get(name) or self.dep_params[name]).decl
        if isinstance(value, str):
            return float(to_si(value, decl.unit, what=f"parameter '{name}'"))
        try:
            if isinstance(value, bool):  # float(True) is 1.0: a slip, not a value
                raise TypeError
            return float(value)
        except OverflowError:  # a 400-digit integer
            raise ParameterError(f"parameter '{name}': {str(value)[:20]}... is not a finite "
                                 "number (the largest is about 1.8e308)") from None
        except (TypeError, ValueError):
            raise ParameterError(f"parameter '{name}': expected a number or a quantity such "
                                 f"as '10 ms', got {value!r:.60}") from None

    def all_parameters(self, pvec) -> dict[str, float]:
        """Every parameter value (free and bound), by flattened name (a new dict each
        time; those of the last vector asked for are kept: a run asks twice)."""
        key = np.asarray(pvec, dtype=float).tobytes()
        last = getattr(self, "_last_parameters", None)
        if last is None or last[0] != key:
            out = dict(zip(self.parameter_names, map(float, pvec)))
            if self.dep_params:
                dep = np.asarray(self.f_dep(pvec)).ravel()
                out.update(zip(self.dep_params, map(float, dep)))
            self._last_parameters = last = (key, out)
        return dict(last[1])

    def check_parameters(self, pvec) -> None:
        """Bounds of every parameter and each component's own cross-checks (the vector
        last found valid is not checked again: repeated runs, a sweep's workers)."""
        key = np.asarray(pvec, dtype=float).tobytes()
        if getattr(self, "_checked_parameters", None) == key:
            return
        values = self.all_parameters(pvec)
        for name, fp in self.free_params.items():
            fp.decl.check(name, values[name])
        for name, fp in self.dep_params.items():
            try:
                fp.decl.check(name, values[name])
            except ParameterError as err:  # say what sets it: the name the user gave
                raise ParameterError(f"{err} ('{name}' = {fp.expr}, from the parameters set)") from None
        for path, comp in self.flat.leaves.items():
            local = {pn: values[f"{path}.{pn}"] for pn in type(comp)._parameters}
            comp.check_parameters(local, path)
        self._checked_parameters = key

    # -- evaluation -----------------------------------------------------------------
    def rhs(self, t: float, x, params: dict | None = None, events=None, z=None) -> np.ndarray:
        """The state derivative at (t, x) for given parameters (tests, baselines)."""
        p = self.parameter_vector(params)
        e = self.no_events() if events is None else np.asarray(events, dtype=float)
        z = np.zeros(len(self.alg_names)) if z is None else z
        return np.asarray(self.f_ode(t, x, z, p, e)).ravel()

    @property
    def discrete_names(self) -> list[str]:
        """The rows of the discrete vector e: the event times, then the modes."""
        return self.event_names + self.mode_names

    def no_events(self) -> np.ndarray:
        """The discrete vector e at the start: no event fired, every mode at its start."""
        return np.concatenate([np.full(len(self.event_names), Event.NOT_FIRED), self.mode_starts])

    def warn_start_mismatch(self, pvec, x0, z0) -> None:
        """Warn when a state merged into another (rigidly joined masses) or demoted by the
        index reduction was given a start value that the joint overrides: it starts where
        the joint puts it from the run's start state ``x0``, ``z0`` (solved by the
        initialization where the model has one), which the message states."""
        if not self.start_checks:
            return
        mismatch = np.asarray(self.f_start_mismatch(pvec, x0, z0)).ravel()
        values = self.all_parameters(pvec)
        solved = set(self.initialization.unknown_names) if self.initialization is not None else set()
        for (child, reps, param), d in zip(self.start_checks, mismatch):
            if not (self._start_given(param, values)
                    and abs(d) > 1e-12 * max(1.0, abs(values[param]))):
                continue
            kept = [r for r in reps if r not in solved]
            named = ", ".join(f"'{r}'" for r in reps)
            if kept:
                advice = f"; set the start of {', '.join(repr(r) for r in kept)} instead"
            else:
                advice = (f": the initialization solves the start of {named}, so {param} has no effect"
                          if reps else f"; {param} has no effect")
            warn(f"'{child}' is joined rigidly to {named or 'the constraint'}, so it starts "
                 f"where the joint puts it ({values[param] - d:g}), not at {param} = "
                 f"{values[param]:g}{advice}", UserWarning)

    def _start_given(self, param: str | None, values: dict) -> bool:
        """Whether the user set the start parameter ``param``: in the component's
        constructor (or its YAML), or to a value other than the class default (a system
        parameter, a run's override)."""
        fp = (self.free_params.get(param) or self.dep_params.get(param)) if param else None
        if fp is None:
            return False
        path, local = param.rsplit(".", 1)
        comp = self.flat.leaves.get(path)
        return (comp is not None and local in comp.values) or values.get(param) != fp.decl.default

    def initial_state(self, params: dict | None = None) -> np.ndarray:
        """The start state x0 (SI) at ``params``."""
        p = self.parameter_vector(params)
        return self.start_state(self.start_vector(p), p)[0]

    def start_vector(self, p: np.ndarray, call=None) -> np.ndarray:
        """[x0; z0; excess] at the parameter vector p (:meth:`start_state` reads it):
        ``f_start``, and ``f_start_retries`` only where its Newton did not converge (the
        same numbers, bit for bit, where it did). ``call(f, p)``: how to evaluate a
        function on numbers (default: an ordinary call)."""
        call = call or _plain_call
        start = np.asarray(call(self.f_start, p), dtype=float).ravel()
        if not start[-1] <= 1.0 and self.f_start_retries is not self.f_start:
            start = np.asarray(call(self.f_start_retries, p), dtype=float).ravel()
        return start

    def start_functions(self, p: np.ndarray, call=None) -> tuple[ca.Function, ca.Function]:
        """(p -> x0, p -> z0) to differentiate at the parameter vector p: from Newton's
        guess alone where that converges (numbers and derivatives bit for bit those with
        the retries, at a tenth of their cost), else with the retries (:meth:`start_vector`)."""
        if self.f_start is self.f_start_retries:
            return self.f_x0, self.f_z0
        start = np.asarray((call or _plain_call)(self.f_start, p), dtype=float).ravel()
        return (self.f_x0_first, self.f_z0_first) if start[-1] <= 1.0 else (self.f_x0, self.f_z0)

    def check_unique_start(self, p: np.ndarray) -> None:
        """:class:`InitializationError` where the start at the parameter vector p is not
        locally unique: it then has no derivative with respect to the parameters."""
        solver = getattr(self, "start_solver", None)  # none without an initialization
        found = solver.undetermined(p) if solver is not None else None
        if found is None:
            return
        free, idle = found
        raise InitializationError(
            f"the start of '{self.name}' is not unique, so it has no derivative with respect to "
            f"the parameters: the initialization leaves {', '.join(free)} undetermined (its "
            f"Jacobian is singular there, in {'; '.join(idle)}), and a run starts where the start "
            f"values put it. Make the start unique: leave {', '.join(free)} out of the released "
            "states (initial: steady / free) or add an initial equation for it")

    def start_state(self, start: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x0 and z0 from ``f_start``'s output ``start`` at the parameter vector ``p``;
        :class:`InitializationError` where the initialization's Newton did not converge."""
        nx, nz = self.n_states, len(self.alg_names)
        if not start[nx + nz] <= 1.0:
            raise InitializationError(f"the initialization of '{self.name}' did not converge: "
                                      + self.start_solver.report(p))
        return start[:nx], start[nx:nx + nz]


def _plain_call(f: ca.Function, p: np.ndarray):
    """An ordinary call of ``f`` on the numbers p (the default of :meth:`CompiledModel.start_vector`)."""
    return f(p)


#: the functions whose serialisation :func:`model_digest` hashes
_DIGESTED = ("f_ode", "f_alg", "f_out", "f_cond", "f_x0", "f_z0", "f_time_events", "f_dep")


def model_digest(model) -> str:
    """The fingerprint of a compiled model (SHA-256, hex): its name, parameter defaults
    and the serialised CasADi functions of its equations and initial values. A sweep's
    file and a saved Result store it; the same YAML file compiled again gives the same."""
    h = hashlib.sha256()
    parts = (model.name, sorted(model.defaults.items()),
             *(getattr(model, f).serialize() for f in _DIGESTED if hasattr(model, f)))
    for part in parts:
        h.update(str(part).encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()
