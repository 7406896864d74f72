"""What every (sub)system declares besides its components, collected under flat names
for the :class:`~cedecouple.compiler.flatten.FlatModel`: outputs, metrics and their
declared units (SI-coherent: :func:`si_unit`), and the initialization."""

from __future__ import annotations

from typing import Mapping

from ..core.system import System
from ..errors import ModelError, suggest

__all__ = ["collect_outputs", "collect_initial", "si_unit", "metric_spec_unit"]


def collect_initial(sys: System, prefix: str, fm) -> None:
    """The ``System.initial`` declarations of every (sub)system under flat names."""
    for cname, comp in sys.components.items():
        if isinstance(comp, System):
            collect_initial(comp, prefix + cname + ".", fm)
    decl = getattr(sys, "initialization", None) or {}
    for path in decl.get("steady", []):
        fm.initial["steady"].append(prefix if path == "all" else prefix + path + ".")
    fm.initial["equations"].extend((prefix, text) for text in decl.get("equations", []))
    fm.initial["free"].extend(prefix + name for name in decl.get("free", []))
    # the system above a subsystem overrides the subsystem's guesses (collected after them)
    fm.initial["guess"].update({prefix + name: (prefix, v) for name, v in decl.get("guess", {}).items()})


def si_unit(kind: str, name: str, unit: str) -> str:
    """The declared unit of an output or a metric (``kind``), which must be SI-coherent:
    the value is computed in SI, and a unit with another factor (mm for a length in m)
    would label it wrongly."""
    from ..core.units import UnitError, parse_unit
    try:
        u = parse_unit(unit)
    except UnitError as err:
        raise ModelError(f"{kind} '{name}': {err}") from None
    if u.factor != 1.0:
        raise ModelError(f"{kind} '{name}': unit '{unit}' is {u.factor:g} {u.si_text}, but "
                         f"{'an' if kind[0] in 'aeiou' else 'a'} {kind} "
                         f"is computed in SI units: declare it in {u.si_text} (tables and plots "
                         "print its values with prefixes)")
    return unit


def collect_outputs(sys: System, prefix: str, fm) -> None:
    """Outputs and metrics of every (sub)system, as (prefix, spec) under dotted names.

    A subsystem's output refers to names relative to that subsystem; the prefix lets the
    compiler resolve them."""
    for cname, comp in sys.components.items():
        if isinstance(comp, System):
            collect_outputs(comp, prefix + cname + ".", fm)
    _check_declared_names(sys, prefix)
    for name, spec in sys.outputs.items():
        fm.outputs[prefix + name] = (prefix, spec)
        if sys.output_units.get(name):
            fm.output_units[prefix + name] = si_unit("output", prefix + name, sys.output_units[name])
        if getattr(sys, "output_docs", {}).get(name):
            fm.output_docs[prefix + name] = sys.output_docs[name]
    for name, spec in sys.metrics.items():
        fm.metrics[prefix + name] = (prefix, spec)
        unit = metric_spec_unit(prefix + name, spec, sys.metric_units.get(name))
        if unit is not None:
            fm.metric_units[prefix + name] = unit


def _check_declared_names(sys: System, prefix: str) -> None:
    """A unit or a doc given for an output or a metric the system does not have (a typo,
    ``output_units["pushforce"]``) is a ModelError naming it, not a declaration ignored."""
    for table, kind, known in (("output_units", "output", sys.outputs),
                               ("output_docs", "output", sys.outputs),
                               ("metric_units", "metric", sys.metrics)):
        for name in getattr(sys, table, {}):
            if name not in known:
                listed = f" Its {kind}s: {', '.join(known)}" if known else f" It has no {kind}s"
                raise ModelError(f"system '{prefix.rstrip('.') or sys.name}': {table}['{name}'] "
                                 f"is given, but there is no {kind} '{name}'." + suggest(name, known)
                                 + listed + f"; declare it in {kind}s['{name}'] or correct the name")


def metric_spec_unit(name: str, spec, declared: str | None = None) -> str | None:
    """A metric's declared unit, SI-coherent (:func:`si_unit`): ``declared`` (a YAML
    file's ``unit:``, kept apart from the spec), else the spec's ``"unit"`` (a spec given
    in Python, ``{"max": "f", "unit": "N"}``); None if it declares none."""
    if declared is None and isinstance(spec, Mapping):
        declared = spec.get("unit")
    return None if declared is None else si_unit("metric", name, str(declared))
