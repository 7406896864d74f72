"""The numbered variables and residual equations of a flat model, as the stages see them.

A :class:`VariableTable` numbers the flat variables (index ``u``) once; the later
stages refer to variables by that index. :class:`FlatResiduals` holds every flat
equation's residual in one SX vector (bound parameters already replaced by the free
ones) and which of them the alias elimination has used up. Both are built by
:func:`number_model`; :func:`check_symbols` checks that the equations use no symbol
from elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca

from ..errors import ModelError
from .flatten import FlatEquation, FlatModel, FlatVariable
from .knowns import Knowns
from .sxvectors import _foreign, _vcat

__all__ = ["VariableTable", "FlatResiduals", "number_model", "check_symbols", "group"]


@dataclass
class VariableTable:
    """The flat variables numbered 0..n_var-1 (their order in the flat model)."""

    names: list[str]
    """Dotted name of variable u."""
    index: dict[str, int]
    """Dotted name -> u."""
    variables: list[FlatVariable]
    """The flat variable u (unit, start value, owner, declared state or not)."""
    symbols: list[ca.SX]
    """The SX symbol of variable u."""
    vector: ca.SX
    """All variable symbols as one column (n_var x 1), in index order."""
    declared_state: list[bool]
    """Whether variable u is declared a state (the structural stage may add states)."""
    derivatives: dict[int, ca.SX]
    """State u -> the symbol of der(u)."""
    position_of_velocity: dict[int, int]
    """Flange velocity u -> the position variable it is the time derivative of."""

    def __len__(self) -> int:
        return len(self.names)


@dataclass
class FlatResiduals:
    """The residual equations ``residual = 0`` of the flat model, rewritten in place as
    variables are eliminated."""

    equations: list[FlatEquation]
    """Flat equation k: the component (or connection) that wrote it, and its label."""
    residuals: ca.SX
    """Residual of every flat equation k (n_eq x 1, dense), bound parameters replaced by
    free ones; eliminated variables are substituted as the alias stage proceeds."""
    alive: list[bool]
    """False for an equation used up (it defined an alias, or an earlier alias implies it)."""

    def alive_indices(self) -> list[int]:
        """The flat indices k of the equations still in use."""
        return [k for k in range(len(self.alive)) if self.alive[k]]


def number_model(fm: FlatModel, knowns: Knowns) -> tuple[VariableTable, FlatResiduals]:
    """Number the variables of ``fm`` and collect its residuals in one vector."""
    names = list(fm.variables)
    index = {n: i for i, n in enumerate(names)}
    variables = [fm.variables[n] for n in names]
    symbols = [v.symbol for v in variables]
    table = VariableTable(
        names=names, index=index, variables=variables, symbols=symbols, vector=_vcat(symbols),
        declared_state=[v.is_state for v in variables],
        derivatives={i: v.der for i, v in enumerate(variables) if v.is_state},
        position_of_velocity={i: index[v.derivative_of] for i, v in enumerate(variables)
                              if v.derivative_of and v.derivative_of in index})
    equations = list(fm.equations)
    residuals = ca.densify(knowns.in_free_parameters(_vcat([e.residual for e in equations])))
    return table, FlatResiduals(equations, residuals, [True] * residuals.numel())


def group(items: list[str], total: int | None = None) -> str:
    """Items of a message joined by '; ', at most 12 shown, then how many more."""
    total = len(items) if total is None else total
    shown = items[:12]
    return "; ".join(shown) + (f"; ... ({total - len(shown)} more)" if total > len(shown) else "")


def check_symbols(variables: VariableTable, flat: FlatResiduals, knowns: Knowns) -> None:
    """Every symbol of every equation must belong to the flat model; raises
    :class:`ModelError` naming each foreign symbol and the equation that holds it."""
    Rv = flat.residuals
    foreign = _foreign(Rv, [variables.vector, _vcat(list(variables.derivatives.values())),
                            knowns.parameters, knowns.event_times, knowns.time])
    if not foreign:
        return
    rows, cols = ca.jacobian_sparsity(Rv, _vcat(foreign)).get_triplet()
    where = {}
    for r, c in zip(rows, cols):
        where.setdefault(c, r)
    items = [f"'{foreign[c].name()}' in {flat.equations[r].describe()}" for c, r in sorted(where.items())]
    hint = ""
    if any(foreign[c].name() in variables.index for c in where):
        hint = (" (a symbol with a variable's name but created elsewhere; use the symbols of the "
                "scope passed to equations())")
    raise ModelError("equations use symbols that are not variables, parameters, event times "
                     "or the time of the model: " + group(items) + hint
                     + ". Write component equations with the symbols of the scope `x` passed to "
                     "equations(), and parameter values as expressions of system parameters")
