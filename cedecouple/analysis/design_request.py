"""The checks of an optimisation request (:func:`cedecouple.analysis.optimize.optimize`),
made before IPOPT sees it, each naming what is wrong: design bounds that are finite pairs,
constraints ``METRIC <= VALUE`` with a finite bound (a number in SI or a quantity of the
metric's dimension), weights, the starting design (a
name that is not a design variable is an error, not ignored) and the solver settings."""

from __future__ import annotations

import numpy as np

from ..core.quantities import parse_quantity, to_si
from ..core.unitformat import format_quantity
from ..core.units import DimensionError, UnitError
from ..errors import ParameterError, suggest
from ..simulate.settings import count

__all__ = ["parse_constraint", "constraint_bound", "metric_si_unit", "bound_number",
           "design_bounds", "constraints", "weights_of", "start_design", "check_start",
           "check_solver_settings", "worker_count"]


def parse_constraint(text: str, unit_of=None) -> tuple[str, float]:
    """``"METRIC <= VALUE"`` -> (metric, value in SI): VALUE a number (in the metric's SI
    unit) or a quantity such as ``3 mm``; ``unit_of(metric)``, where given, is the
    metric's SI unit (``""`` if unknown), against which a quantity's dimension is checked."""
    if "<=" not in text:
        raise ParameterError(f"constraint '{text}': write \"METRIC <= VALUE\"")
    name, _, value = text.partition("<=")
    return name.strip(), constraint_bound(name.strip(), value.strip(), unit_of)


def constraint_bound(name: str, value, unit_of=None) -> float:
    """The bound of the constraint on metric ``name``: a number as it is (SI), a quantity
    text converted to SI, refused where its dimension is not that of the metric's unit
    ``unit_of(name)`` (called only for a quantity with a unit; "" where unknown)."""
    try:
        return float(value)  # a plain number, SI (a NaN or an infinity: refused by constraints)
    except ValueError:
        pass
    try:
        number, unit = parse_quantity(value)
    except UnitError as err:
        raise ParameterError(f"constraint '{name} <= {value}': {str(err).rstrip('.')}; the bound "
                             "is a number (in the metric's SI unit) or a quantity such as "
                             "'3 mm'") from None
    if unit is None:
        return number
    try:
        return to_si(value, (unit_of(name) if unit_of is not None else "") or None,
                     f"constraint '{name} <= {value}': the bound")
    except DimensionError as err:
        raise ParameterError(f"{err} (the unit of metric '{name}')") from None


def metric_si_unit(scenario, name: str) -> str:
    """The SI unit of the metric ``name`` of a scenario (its ad-hoc spec in
    ``scenario.metrics``, else its model's metric): the declared one, else that of what it
    reduces; "" if unknown. A name the model lacks is resolve_metrics' ModelError."""
    from ..compiler.declarations import metric_spec_unit
    from .metrics import metric_unit, resolve_metrics
    model = scenario.model
    spec = None if scenario.metrics is None else scenario.metrics.get(name)
    metric = resolve_metrics(model, [name] if spec is None else {name: spec})[name]
    declared = model.flat.metric_units.get(name) if spec is None else metric_spec_unit(name, spec)
    return declared or metric_unit(metric, model.units)


def bound_number(model, name, value, what: str = "a bound") -> float:
    """A bound: a number, or a quantity text converted to the parameter's unit."""
    if isinstance(value, str) and model is not None:
        model.check_free_parameters([name])
        return model.parameter_value(name, value)
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        v = float("nan")
    if not np.isfinite(v):
        raise ParameterError(f"design variable '{name}': {what} must be a finite number or a "
                             f"quantity such as '3 mm', got {value!r}")
    return v


def design_bounds(vary, model=None) -> tuple[list[str], np.ndarray, np.ndarray]:
    if not hasattr(vary, "items"):
        raise ParameterError(f"optimize: vary maps each design variable to its bounds, "
                             f"{{name: (lo, hi)}}, got {type(vary).__name__} {vary!r:.60}")
    names = list(vary)
    if not names:
        raise ParameterError("optimize needs at least one design variable (vary={name: (lo, hi)})")
    for n in names:
        if isinstance(vary[n], str) or np.ndim(vary[n]) != 1 or len(vary[n]) != 2:
            raise ParameterError(f"design variable '{n}': give its bounds as a pair (lo, hi), "
                                 f"got {vary[n]!r}")
    lo = np.array([bound_number(model, n, vary[n][0], "the lower bound") for n in names])
    hi = np.array([bound_number(model, n, vary[n][1], "the upper bound") for n in names])
    if np.any(hi <= lo):
        bad = names[int(np.flatnonzero(hi <= lo)[0])]
        raise ParameterError(f"design variable '{bad}': the upper bound must exceed the lower one")
    return names, lo, hi


def constraints(subject_to, unit_of=None) -> list[tuple[str, float]]:
    """``[(metric, bound), ...]`` from pairs or ``"METRIC <= VALUE"`` texts (one text
    alone is one constraint), every bound a finite number in SI (a quantity such as
    ``"3 mm"`` converted, checked against ``unit_of(metric)``: see :func:`parse_constraint`)."""
    cons = []
    for c in [subject_to] if isinstance(subject_to, str) else subject_to:
        if isinstance(c, str):
            name, bound = parse_constraint(c, unit_of)
        else:
            if np.ndim(c) != 1 or len(c) != 2:
                raise ParameterError(f"constraint {c!r}: give (metric, bound) or \"METRIC <= VALUE\"")
            if isinstance(c[1], str):
                name, bound = c[0], constraint_bound(c[0], c[1].strip(), unit_of)
            else:
                try:
                    name, bound = c[0], float(c[1])
                except (TypeError, ValueError, OverflowError):
                    raise ParameterError(f"constraint {c!r}: the bound must be a number") from None
        if not np.isfinite(bound):
            raise ParameterError(f"constraint '{name} <= {bound}': the bound must be a finite number")
        cons.append((name, bound))
    return cons


def weights_of(weights, ns: int) -> np.ndarray:
    """The weights of a weighted sum over ``ns`` scenarios (default equal): finite,
    non-negative and not all zero (a negative one would maximise its scenario)."""
    if weights is None:
        return np.ones(ns) / ns
    try:
        w = np.asarray(weights, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"optimize: weights must be numbers, got {weights!r}") from None
    if w.size != ns:
        raise ParameterError(f"optimize: {w.size} weight{'s' * (w.size != 1)} for {ns} "
                             f"scenario{'s' * (ns != 1)}: give one weight per scenario")
    if not np.isfinite(w).all() or (w < 0).any() or not w.sum() > 0:
        raise ParameterError(f"optimize: weights must be finite, non-negative and not all zero, "
                             f"got {list(map(float, w))}")
    return w


def start_design(model, names, defaults, initial) -> np.ndarray:
    """The starting design: ``initial`` values (numbers or quantities) over the model's;
    a name in ``initial`` that is not a design variable is an error, not ignored."""
    for key in initial:
        if key not in names:
            raise ParameterError(f"initial value for '{key}', which is not a design variable."
                                 + suggest(key, names) + f" Design variables: {', '.join(names)}")
    return np.array([bound_number(model, n, initial[n], "the initial value") if n in initial
                     else float(defaults[n]) for n in names])


def check_start(names, x0, lo, hi, initial, units=None) -> None:
    """The starting design must lie within the bounds (else the report would be false);
    ``units``: each design variable's unit, for the message."""
    outside = np.flatnonzero((x0 < lo) | (x0 > hi))
    if outside.size:
        k = int(outside[0])
        unit = (units or {}).get(names[k], "")
        source = "given" if names[k] in initial else "the model's value"
        milli = (f"; a bare number is in {unit}: did you mean bounds of {format_quantity(lo[k] * 1e-3, unit)} "
                 f"to {format_quantity(hi[k] * 1e-3, unit)}?" if unit and lo[k] * 1e-3 <= x0[k] <= hi[k] * 1e-3
                 else "")
        raise ParameterError(f"design variable '{names[k]}': the initial value "
                             f"{format_quantity(x0[k], unit)} ({source}) lies outside its bounds "
                             f"{format_quantity(lo[k], unit)} to {format_quantity(hi[k], unit)}"
                             + (milli or "; widen the bounds or start inside them (initial=..., or "
                                "--set on the command line)"))


def check_solver_settings(max_iter, tol) -> None:
    """max_iter a whole number >= 0 and tol a positive finite number (IPOPT's own error
    would be a bare RuntimeError, and a NaN tol would be accepted)."""
    count("optimize: max_iter", max_iter, 0)
    try:
        ok = np.isfinite(float(tol)) and float(tol) > 0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ParameterError(f"optimize: tol must be a positive finite number, got {tol!r}")


#: the solvers of :func:`~cedecouple.analysis.optimize.optimize`
SOLVERS = ("ipopt", "sqp")


def solver_name(solver) -> str:
    """``solver`` checked: one of :data:`SOLVERS` (case and surrounding blanks ignored)."""
    name = solver.strip().lower() if isinstance(solver, str) else solver
    if name not in SOLVERS:
        raise ParameterError(f"optimize: unknown solver {solver!r}; choose one of "
                             f"{', '.join(SOLVERS)}." + suggest(str(solver), list(SOLVERS)))
    return name


def worker_count(workers) -> int:
    return count("optimize: workers", workers, 1)
