"""Units of a flat model's names: variables, parameters, events and outputs.

Variables and parameters carry their declared units; an output has its declared unit
(``unit:`` in YAML, :attr:`System.output_units`) or the unit inferred from its
expression's dimension. Computed once per compiled model
(:attr:`~cedecouple.compiler.compiled.CompiledModel.units`), for results, plots and the CLI.
"""

from __future__ import annotations

from ..core.expressions import ExpressionError, infer_dimension
from ..core.units import DimensionError, unit_dimension, unit_text

__all__ = ["variable_units"]


def variable_units(fm) -> dict[str, str]:
    """The unit of every variable, parameter, event ("s") and output of the flat model
    ``fm``, by flat name; "" where unknown (an output whose dimension cannot be inferred)."""
    units = {n: v.unit for n, v in fm.variables.items()}
    units.update({n: p.decl.unit for n, p in fm.parameters.items()})
    units.update({n: "s" for n in fm.events})
    dims = {n: unit_dimension(u) for n, u in units.items()}
    declared = getattr(fm, "output_units", {})
    for name, (prefix, spec) in fm.outputs.items():
        if declared.get(name):
            units[name] = declared[name]
        elif isinstance(spec, str):
            local = {"time": unit_dimension("s")}
            local.update({n[len(prefix):]: d for n, d in dims.items() if n.startswith(prefix)})
            try:
                units[name] = unit_text(infer_dimension(spec, local))
            except (DimensionError, ExpressionError):
                units[name] = ""
        else:
            units[name] = ""
        dims[name] = unit_dimension(units[name])
    return units
