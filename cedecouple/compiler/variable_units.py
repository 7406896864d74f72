"""Units of a flat model's names: variables, parameters, events and outputs.

Variables and parameters carry their declared units; an output has its declared unit
(``unit:`` in YAML, :attr:`System.output_units`) or the unit inferred from its
expression's dimension. Computed once per compiled model
(:attr:`~cedecouple.compiler.compiled.CompiledModel.units`), for results, plots and the CLI.
"""

from __future__ import annotations

from ..core.expressions import ExpressionError, infer_dimension
from ..core.dimensions import describe_dimension
from ..core.unitformat import unit_text
from ..core.units import DimensionError, unit_dimension

__all__ = ["variable_units", "check_output_unit"]


def variable_units(fm) -> dict[str, str]:
    """The unit of every variable, parameter, event ("s") and output of the flat model
    ``fm``, by flat name; "" where unknown (an output whose dimension cannot be inferred)."""
    units = {n: v.unit for n, v in fm.variables.items()}
    units.update({n: p.decl.unit for n, p in fm.parameters.items()})
    units.update({n: "s" for n in fm.events})
    dims = {n: unit_dimension(u) for n, u in units.items()}
    declared = getattr(fm, "output_units", {})
    for name, (prefix, spec) in fm.outputs.items():
        got = _inferred_dimension(spec, prefix, dims)
        if declared.get(name):
            check_output_unit(f"output '{name}'", declared[name], got)
            units[name] = declared[name]
        else:
            units[name] = "" if got is None else unit_text(got)
        dims[name] = unit_dimension(units[name])
    return units


def _inferred_dimension(spec, prefix: str, dims: dict):
    """The dimension of an output's expression text ``spec`` (names relative to
    ``prefix``), None where it cannot be inferred (an expression of CasADi symbols, a
    name of unknown unit)."""
    if not isinstance(spec, str):
        return None
    local = {"time": unit_dimension("s")}
    local.update({n[len(prefix):]: d for n, d in dims.items() if n.startswith(prefix)})
    try:
        return infer_dimension(spec, local)
    except (DimensionError, ExpressionError):
        return None


def check_output_unit(what: str, unit: str | None, got) -> None:
    """A :class:`DimensionError` (``what``: the message's start) where an output's
    declared unit (``unit:`` in YAML, ``System.output_units``) has another dimension than
    its expression's, ``got`` (None: unknown). The YAML loader checks it where the file
    says it; a unit set in Python used to be taken as it was (an energy labelled N)."""
    expected = unit_dimension(unit)
    if got is not None and expected is not None and tuple(got) != tuple(expected):
        raise DimensionError(f"{what}: the expression has dimension "
                             f"{describe_dimension(got)}, but the declared unit is "
                             f"{describe_dimension(expected, unit)}")
