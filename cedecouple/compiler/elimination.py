"""Stage 2: alias elimination. Equations ``a = +-b + c`` remove variables before matching.

Every equation of the form ``a = +-b + c`` (or ``a = c``) where ``c`` is known
(parameters, time, event times) ties two variables in the :class:`AliasForest`; the
eliminated variables (and the derivatives of eliminated states) are then substituted
in all equations at once, and the search repeats until no equation is an alias.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from .aliases import KNOWN, AliasForest, AliasOutcome
from .knowns import Identities, Knowns
from .sxvectors import _index, _split, _vcat
from .variables import FlatResiduals, VariableTable

__all__ = ["ReducedEquations", "eliminate_aliases", "AliasCandidate"]

_MAX_ALIAS_ROUNDS = 50


@dataclass
class ReducedEquations:
    """The flat equations after alias elimination."""

    forest: AliasForest
    """Every eliminated variable as sign * root + offset."""
    flat: FlatResiduals
    """The residuals with the eliminated variables substituted; the equations that
    defined an alias (or were implied by others) are no longer alive."""
    loops: dict[int, list[int]]
    """Flat equation k that contradicts the aliases before it -> the equations of the
    loop it closes (for the over-determination message)."""


class AliasCandidate(NamedTuple):
    """An equation ``a = k * b + c`` found by the Jacobian scan (b KNOWN for ``a = c``)."""

    equation: int
    """Flat equation number k."""
    a: int
    """The variable solved for."""
    k: float
    """+1 or -1 (0 when b is KNOWN)."""
    b: int
    """The other variable, or KNOWN."""
    c: ca.SX | None
    """The known part (None: zero)."""


def eliminate_aliases(variables: VariableTable, flat: FlatResiduals,
                      identities: Identities) -> ReducedEquations:
    """Use equations a = +-b + c, a = c to eliminate variables; iterate to a fixed point."""
    reduced = FlatResiduals(flat.equations, flat.residuals, list(flat.alive))
    forest = AliasForest(variables.declared_state, identities.is_zero,
                         follows={u for u, v in enumerate(variables.variables) if v.follows})
    loops: dict[int, list[int]] = {}
    merged, redundant = AliasOutcome.MERGED, AliasOutcome.REDUNDANT
    contradiction = AliasOutcome.CONTRADICTION
    for _round in range(_MAX_ALIAS_ROUNDS):
        candidates = _alias_candidates(variables, reduced, forest)
        if not candidates:
            break
        changed = False
        for equation, a, k, b, c in candidates:
            outcome = forest.relate(a, k, b, c, equation)
            if outcome is merged or outcome is redundant:
                reduced.alive[equation] = False
                changed = True
            elif outcome is contradiction:
                loops[equation] = forest.loop(a, b)
        changed = _known_velocities(variables, forest, identities.knowns) or changed
        if not changed:
            break
        substitute_aliases(variables, reduced, forest, identities.knowns)
    return ReducedEquations(forest, reduced, loops)


def _known_velocities(variables: VariableTable, forest: AliasForest, knowns) -> bool:
    """A flange velocity that no equation defines and whose position is known (a Fixed
    flange, a prescribed position) is known too: the time derivative of that position.
    Recorded in the forest (on the equation that fixed the position), so that a relation
    through it (a brake's v_rel = flange_b.v - flange_a.v) is an alias. True if any."""
    found = False
    for w, p in variables.position_of_velocity.items():
        if p not in forest or forest.find(w)[0] == KNOWN or forest.find(p)[0] != KNOWN:
            continue
        if w in forest and not variables.declared_state[forest.find(w)[0]]:
            continue  # joined to a variable that an equation defines
        rate = ca.jacobian(forest.offset(p), knowns.time)
        forest.relate(w, 0.0, KNOWN, None if rate.is_zero() else rate, forest.equation_of[p])
        found = True
    return found


def _alias_candidates(variables: VariableTable, flat: FlatResiduals,
                      forest: AliasForest) -> list[AliasCandidate]:
    """The alive equations of the form a = +-b + c or a = c (no derivative in them)."""
    idx = flat.alive_indices()
    if not idx or not variables.symbols:
        return []
    V = variables.vector
    Rk = _index(flat.residuals, idx)
    J = ca.jacobian(Rk, V)
    ders = [d for u, d in variables.derivatives.items() if u not in forest]
    has_der = np.zeros(len(idx), dtype=bool)
    if ders:
        has_der[ca.jacobian_sparsity(Rk, _vcat(ders)).get_triplet()[0]] = True
    rows, cols = J.sparsity().get_triplet()
    rows_np = np.asarray(rows, dtype=np.int64)
    count = np.bincount(rows_np, minlength=len(idx))
    # only rows with one or two entries and no derivative can be aliases
    ok_row = (count >= 1) & (count <= 2) & ~has_der
    sel = np.flatnonzero(ok_row[rows_np]).tolist() if rows else []
    entries: dict[int, list] = defaultdict(list)
    if sel:
        for n, e in zip(sel, J.nz[sel].nonzeros()):
            entries[rows[n]].append((cols[n], e))
    unit_rows = []
    for r in sorted(entries):
        coeffs = []
        for c, e in entries[r]:
            if e.is_one():
                coeffs.append((c, 1.0))
            elif e.is_minus_one():
                coeffs.append((c, -1.0))
            else:
                break
        else:
            unit_rows.append((r, coeffs))
    if not unit_rows:
        return []
    R0 = _split(ca.substitute(Rk[[r for r, _ in unit_rows]], V, ca.DM.zeros(V.numel())))
    out = []
    for (r, coeffs), r0 in zip(unit_rows, R0):
        if len(coeffs) == 1:
            (a, ca_), = coeffs
            b, k = KNOWN, 0.0
        else:
            (a, ca_), (b, cb) = coeffs
            k = -cb / ca_
        c0 = None if r0.is_zero() else (-r0 if ca_ == 1.0 else r0)
        out.append(AliasCandidate(idx[r], a, k, b, c0))
    return out


def substitute_aliases(variables: VariableTable, flat: FlatResiduals, forest: AliasForest,
                       knowns: Knowns) -> None:
    """Replace the variables eliminated since the last call (and the derivatives of
    eliminated states) in ``flat.residuals``: one substitution for all."""
    elim = forest.take_pending()
    if not elim:
        return
    old = _index(variables.vector, elim)
    new = forest.values(elim, variables.vector, lambda r: r)
    states = [u for u in elim if variables.declared_state[u]]
    if states:
        der = variables.derivatives
        old = ca.vertcat(old, _vcat([der[u] for u in states]))
        offs = _vcat([forest.offset(u) for u in states])
        d_off = ca.densify(ca.jacobian(offs, knowns.time))
        sign = []
        base = []
        for u in states:
            r, s, _ = forest.find(u)
            sign.append(0.0 if r == KNOWN else s)
            base.append(ca.SX(0) if r == KNOWN else der[r])
        new = ca.vertcat(new, ca.DM(sign) * _vcat(base) + d_off)
    flat.residuals = ca.substitute(flat.residuals, old, ca.densify(new))
