"""Stage 4: block solving. From the matched equations to explicit solutions.

The matched equations are ordered block-lower-triangular; blocks of one BLT level are
solved together. Linear blocks are solved symbolically, nonlinear blocks (and linear
ones larger than ``max_linear_block``) become algebraic states (a semi-explicit index-1
DAE for IDAS). The solutions are then resolved into each other, so that every solved
unknown is an expression of the states, the algebraic states and the knowns: a
:class:`SolvedSystem`. The unmatched equations must then hold (else over-determined).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import casadi as ca

from . import diagnostics, structure
from .knowns import Identities
from .sxvectors import _index, _split, _vcat
from .wellposed import StructuralState

__all__ = ["SolvedSystem", "solve_blocks"]


@dataclass
class SolvedSystem:
    """Every matched unknown, solved explicitly or kept as an algebraic state."""

    solutions: ca.SX
    """The explicitly solved unknowns (n_sol x 1), expressions of the states, the
    algebraic states and the knowns; unknown j is row ``solution_row[j]``."""
    solution_row: dict[int, int]
    """Solved unknown j -> its row in ``solutions``."""
    algebraic: list[int]
    """Unknowns j kept as algebraic states, in the order of the vector z."""
    algebraic_row: dict[int, int]
    """Algebraic unknown j -> its row in z."""
    algebraic_vector: ca.SX
    """Symbols of the algebraic states (n_z x 1): the input ``z`` of the model."""
    algebraic_residuals: ca.SX
    """The equations g(t, x, z, p, e) = 0 that determine z (n_z x 1)."""
    algebraic_start: list
    """Start value (float or SX of the parameters) of each algebraic state."""

    def solved(self, ks: list[int]) -> ca.SX:
        """The values of unknowns ks (algebraic states stand for themselves)."""
        src = ca.vertcat(self.solutions, self.algebraic_vector)
        n = self.solutions.numel()
        return _index(src, [self.solution_row[k] if k in self.solution_row else n + self.algebraic_row[k]
                            for k in ks])


def _levels(st: StructuralState, blocks: list[list[int]]) -> dict[int, list[int]]:
    """BLT level of each block (one more than the deepest block it depends on) -> blocks."""
    unk_of = st.matching.unk_of
    rows = st.equations.incidence
    block_of_unk: dict[int, int] = {}
    levels: dict[int, list[int]] = defaultdict(list)
    level_of: list[int] = []
    for b, block in enumerate(blocks):
        lv = 0
        for e in block:
            for k in rows[e]:
                bb = block_of_unk.get(k)
                if bb is not None:
                    lv = max(lv, level_of[bb] + 1)
        level_of.append(lv)
        levels[lv].append(b)
        for e in block:
            block_of_unk[int(unk_of[e])] = b
    return levels


class _BlockSolver:
    """Solves the BLT blocks level by level, collecting the solutions in order."""

    def __init__(self, st: StructuralState, identities: Identities, max_linear_block: int):
        self.st = st
        self.identities = identities
        self.max_linear_block = max_linear_block
        self.residuals = _vcat(st.equations.residuals)
        self.unknowns = _vcat(st.unknowns.symbols)
        self.order_k: list[int] = []  # solved unknowns, dependencies first
        self.order_x: list[ca.SX] = []  # vectors of their solutions, in terms of earlier unknowns
        self.alg: list[tuple[int, int]] = []  # (unknown, equation) pairs kept as algebraic states

    def solve_scalars(self, eqs: list[int]) -> None:
        """One BLT level of single-equation blocks: independent of each other, solved at once."""
        unk_of = self.st.matching.unk_of
        ks = [int(unk_of[e]) for e in eqs]
        res = _index(self.residuals, eqs)
        U = _index(self.unknowns, ks)
        dg = ca.diag(ca.jacobian(res, U))  # each equation holds only its own unknown of U
        present = set(dg.sparsity().row())
        for i, e in enumerate(eqs):
            if i not in present:
                diagnostics.raise_singular(self.st, [e], [ks[i]])
        dg = ca.densify(dg)
        if self.max_linear_block >= 1:
            nonlin = set(ca.jacobian_sparsity(dg, U).get_triplet()[0])
        else:
            nonlin = set(range(len(eqs)))
        lin = [i for i in range(len(eqs)) if i not in nonlin]
        if lin:
            r_lin, U_lin, d_lin = (res, U, dg) if len(lin) == len(eqs) else (res[lin], U[lin], dg[lin])
            r0 = ca.substitute(r_lin, U_lin, ca.DM.zeros(len(lin)))
            self.order_k.extend(ks[i] for i in lin)
            self.order_x.append(-r0 / d_lin)
        for i in sorted(nonlin):
            self.alg.append((ks[i], eqs[i]))

    def solve_block(self, block: list[int]) -> None:
        """A block of several equations: solved symbolically if linear and small enough."""
        unk_of = self.st.matching.unk_of
        unks = [int(unk_of[e]) for e in block]
        res = _index(self.residuals, block)
        U = _index(self.unknowns, unks)
        J = ca.jacobian(res, U)
        if not ca.depends_on(J, U) and len(unks) <= self.max_linear_block:
            if ca.sprank(J.sparsity()) < len(unks) or self.identities.always_singular(J):
                diagnostics.raise_singular(self.st, block, unks)
            r0 = ca.substitute(res, U, ca.DM.zeros(len(unks)))
            self.order_k.extend(unks)
            self.order_x.append(ca.solve(J, -r0))
        else:
            self.alg.extend(zip(unks, block))


def solve_blocks(st: StructuralState, identities: Identities, max_linear_block: int) -> SolvedSystem:
    """Solve the matched equations of ``st``; check the unmatched ones are redundant."""
    m = st.matching
    matched = [e for e in range(len(st.equations)) if m.unk_of[e] >= 0]
    blocks = structure.blt(st.equations.incidence, m, matched)
    levels = _levels(st, blocks)
    solver = _BlockSolver(st, identities, max_linear_block)
    for lv in sorted(levels):
        scalar = [blocks[b][0] for b in levels[lv] if len(blocks[b]) == 1]
        if scalar:
            solver.solve_scalars(scalar)
        for b in levels[lv]:
            if len(blocks[b]) > 1:
                solver.solve_block(blocks[b])
    unk = st.unknowns
    alg, order_k = solver.alg, solver.order_k
    alg_syms = [unk.symbols[k] for k, _ in alg]
    alg_start = [0.0 if unk.is_derivative[k] else st.variables.variables[unk.variable[k]].start
                 for k, _ in alg]
    alg_res = _index(solver.residuals, [e for _, e in alg])
    red = _index(solver.residuals, st.redundant_candidates)
    # resolve the solutions into each other: explicit in states, algebraic states,
    # parameters, event times and time
    if order_k:
        vdef, ex = ca.substitute_inplace([_index(solver.unknowns, order_k)], [ca.vertcat(*solver.order_x)],
                                         [alg_res, red], False)
        sol_vec = vdef[0]
        alg_res, red = ex
    else:
        sol_vec = ca.SX(0, 1)
    solved = SolvedSystem(
        solutions=sol_vec, solution_row={k: i for i, k in enumerate(order_k)},
        algebraic=[k for k, _ in alg], algebraic_row={k: i for i, (k, _) in enumerate(alg)},
        algebraic_vector=_vcat(alg_syms), algebraic_residuals=alg_res, algebraic_start=alg_start)
    diagnostics.check_redundant(st, identities, _split(red), solved.algebraic_vector)
    return solved
