"""Stage 3: structural analysis of the equations left after alias elimination.

The unknowns are the derivatives of the root states and the root algebraic variables.
A flange velocity that no component defines gets ``v = ds/dt``, with ``ds/dt`` from the
state derivatives or from differentiating a known expression of time (a position
source), or, for a massless node or a flange whose position no equation uses, by making
its position a state. A maximum matching then finds the equations left without an
unknown and the under- and over-determined subsets, reported by component and variable
(:mod:`cedecouple.compiler.diagnostics`). A matching that leaves unknowns without an
equation and as many equations without an unknown (a higher-index model) goes through
:func:`~cedecouple.compiler.indexreduction.reduce_index` first. The result is a
:class:`StructuralState`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from . import diagnostics, structure
from .aliases import KNOWN, AliasForest
from .elimination import ReducedEquations
from .flatten import FlatEquation
from .indexreduction import needs_reduction, reduce_index
from .knowns import Identities, Knowns
from .sxvectors import _index, _split, _vcat
from .variables import VariableTable

__all__ = ["Unknowns", "EquationSystem", "StructuralState", "analyse_structure"]


@dataclass
class Unknowns:
    """The unknowns j = 0..n_unk-1 of the equations: one per root of the alias forest."""

    symbols: list[ca.SX]
    """Symbol of unknown j: der(x) for a root state x, else the root variable itself."""
    variable: list[int]
    """The root variable u behind unknown j."""
    is_derivative: list[bool]
    """Whether unknown j is the derivative of a state (promotion turns a variable into one)."""
    column_of_root: dict[int, int]
    """Root variable u -> its unknown j."""

    def __len__(self) -> int:
        return len(self.symbols)


@dataclass
class EquationSystem:
    """The equations e = 0..n_eq-1 the matching works on."""

    residuals: list[ca.SX]
    """Residual of equation e, in the unknowns, the root states and the knowns."""
    labels: list[FlatEquation]
    """Where equation e came from (owner and label), for messages."""
    origin: list[int]
    """Flat equation number k behind e, or -1 for an equation the compiler wrote
    (v = ds/dt)."""
    incidence: list[set[int]]
    """The unknowns j equation e holds (structurally)."""

    def __len__(self) -> int:
        return len(self.residuals)

    def append(self, residual: ca.SX, label: FlatEquation, incidence: set[int]) -> None:
        """Add an equation written by the compiler."""
        self.residuals.append(residual)
        self.labels.append(label)
        self.origin.append(-1)
        self.incidence.append(incidence)

    def drop(self, drop: set[int]) -> None:
        """Remove the equations in ``drop`` (identities), keeping the order of the rest."""
        keep = [e for e in range(len(self.residuals)) if e not in drop]
        self.residuals = [self.residuals[e] for e in keep]
        self.labels = [self.labels[e] for e in keep]
        self.origin = [self.origin[e] for e in keep]
        self.incidence = [self.incidence[e] for e in keep]


@dataclass
class StructuralState:
    """Unknowns, equations and their matching (after ModelingToolkit's TearingState)."""

    variables: VariableTable
    """The numbered flat variables."""
    forest: AliasForest
    """The eliminated variables as sign * root + offset."""
    flat_equations: list[FlatEquation]
    """Flat equation k (owner, label, residual as written), for messages."""
    is_state: list[bool]
    """Whether variable u is a state: declared, or promoted (a massless node whose
    velocity is needed)."""
    derivatives: dict[int, ca.SX]
    """State u -> the symbol of der(u) (promoted states get a new one)."""
    unknowns: Unknowns
    """The unknowns of the equations."""
    equations: EquationSystem
    """The equations, with the compiler's v = ds/dt added."""
    velocity_member: dict[int, int]
    """Root u of an alias tree that holds a flange velocity -> that velocity variable."""
    alias_loops: dict[int, list[int]] = field(default_factory=dict)
    """Flat equation k contradicting the aliases -> the equations of the loop it closes."""
    optional: set[int] = field(default_factory=set)
    """Unknowns j (flange velocities) no equation needs: computed afterwards by the chain
    rule, not solved for."""
    promoted: list[int] = field(default_factory=list)
    """Root variables made states, in order."""
    derivative_added: set[int] = field(default_factory=set)
    """Unknowns j given an equation v = ds/dt."""
    constrained: list[tuple[int, int, int]] = field(default_factory=list)
    """(promoted root, equation left without unknown, velocity unknown that needed it):
    a velocity needed of a position an equation fixes (index reduction differentiates
    that equation)."""
    constraints: list[int] = field(default_factory=list)
    """Equations e without unknowns that depend on states (a constraint between states:
    index reduction differentiates them; without it they over-determine)."""
    differentiated: dict[int, int] = field(default_factory=dict)
    """Equation e written by index reduction -> the equation it is the time derivative of."""
    dummies: list[int] = field(default_factory=list)
    """Unknowns j that index reduction made dummy derivatives (algebraic, not integrated)."""
    demoted: list[int] = field(default_factory=list)
    """Declared states u that index reduction made algebraic (their derivative is a dummy)."""
    matching: structure.Matching | None = None
    """Maximum matching of equations to unknowns (set by :func:`analyse_structure`)."""
    redundant_candidates: list[int] = field(default_factory=list)
    """Unmatched equations e: redundant if they hold once the rest is solved."""
    states: list[int] = field(default_factory=list)
    """The root state variables u, in the order of the state vector x."""
    state_vector: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    """Symbols of the root states (n_x x 1): the input ``x`` of the model."""

    def root_state_vector(self) -> ca.SX:
        """Symbols of the current root states (promotion may still add some)."""
        return _vcat([self.variables.symbols[u] for u in range(len(self.variables))
                      if self.is_state[u] and u not in self.forest])


def analyse_structure(variables: VariableTable, reduced: ReducedEquations, knowns: Knowns,
                      identities: Identities) -> StructuralState:
    """Unknowns, v = ds/dt where needed, matching, states; raises a
    :class:`~cedecouple.errors.WellPosednessError` or
    :class:`~cedecouple.errors.StructuralSingularityError` naming what is wrong."""
    st = _unknowns(variables, reduced)
    _drop_identities(st, identities)
    _integrate_unused_positions(st, knowns)
    _match(st, knowns)
    differentiated = needs_reduction(st) and reduce_index(st, knowns, identities)
    if st.constraints and not differentiated:
        diagnostics.raise_conflicting(st, st.constraints, _used(st))
    diagnostics.report_structure(st)
    unk = st.unknowns
    st.states = [u for j, u in enumerate(unk.variable) if st.is_state[u] and unk.column_of_root[u] == j]
    st.state_vector = _vcat([variables.symbols[u] for u in st.states])
    return st


def _unknowns(variables: VariableTable, reduced: ReducedEquations) -> StructuralState:
    """Unknown list: der(x) of root states, root algebraics. Build the incidence."""
    forest, flat = reduced.forest, reduced.flat
    is_state = list(variables.declared_state)
    der = dict(variables.derivatives)
    roots = [u for u in range(len(variables)) if u not in forest]
    unknowns = Unknowns([der[u] if is_state[u] else variables.symbols[u] for u in roots], roots,
                        [is_state[u] for u in roots], {u: j for j, u in enumerate(roots)})
    eqs = flat.alive_indices()
    res_vec = _index(flat.residuals, eqs)
    res = _split(res_vec)
    rows = _incidence(res_vec, _vcat(unknowns.symbols), len(res))
    equations = EquationSystem(res, [flat.equations[k] for k in eqs], eqs, rows)
    velocity_member: dict[int, int] = {}
    for w in variables.position_of_velocity:
        r = forest.find(w)[0]
        if r != KNOWN and not is_state[r]:
            velocity_member.setdefault(r, w)
    return StructuralState(variables, forest, flat.equations, is_state, der, unknowns, equations,
                           velocity_member, dict(reduced.loops))


def _incidence(res: ca.SX, unk: ca.SX, n: int) -> list[set[int]]:
    if not n:
        return []
    sp = ca.jacobian_sparsity(res, unk) if unk.numel() else ca.Sparsity(n, 0)
    rows: list[set[int]] = [set() for _ in range(n)]
    r_, c_ = sp.get_triplet()
    for r, c in zip(r_, c_):
        rows[r].add(c)
    return rows


def _used(st: StructuralState) -> set[int]:
    rows = st.equations.incidence
    return set().union(*rows) if rows else set()


def _drop_identities(st: StructuralState, identities: Identities) -> None:
    """Equations with no unknown left: identities are dropped, those of the knowns alone
    over-determine, those of states are kept as constraints (for index reduction)."""
    eqs = st.equations
    empty = [e for e, r in enumerate(eqs.incidence) if not r]
    if empty:
        X = st.root_state_vector()
        bad_eq = identities.nonzero_rows([eqs.residuals[e] for e in empty], X)
        conflicting = [empty[i] for i in bad_eq]
        keep = []
        if conflicting and X.numel():  # depend on the states for all values, not just in form
            J = ca.jacobian(_vcat([eqs.residuals[e] for e in conflicting]), X)
            moving = identities.nonzero_rows([ca.sumsqr(J[i, :]) for i in range(len(conflicting))], X)
            keep = [conflicting[i] for i in moving]
        if len(keep) < len(conflicting):
            diagnostics.raise_conflicting(st, [e for e in conflicting if e not in keep], _used(st))
        eqs.drop(set(empty) - set(keep))
        st.constraints = [e - sum(1 for d in empty if d < e and d not in keep) for e in keep]


def _integrate_unused_positions(st: StructuralState, knowns: Knowns) -> None:
    """Unused unknowns: optional velocities, or positions (whose velocity is used but
    that appear in no equation) made states; any other is an error."""
    used = _used(st)
    unk, variables = st.unknowns, st.variables
    vel_of_pos: dict[int, int] = {}
    for rv, w in st.velocity_member.items():
        j = unk.column_of_root[rv]
        if j not in used:
            continue
        rp = st.forest.find(variables.position_of_velocity[w])[0]
        if rp != KNOWN and not st.is_state[rp]:
            vel_of_pos.setdefault(rp, j)
    bad, integrate = [], []
    for j in range(len(unk)):
        if j in used:
            continue
        u = unk.variable[j]
        if not unk.is_derivative[j] and u in st.velocity_member:
            st.optional.add(j)
        elif not unk.is_derivative[j] and u in vel_of_pos:
            integrate.append(vel_of_pos[u])
        elif unk.is_derivative[j]:
            bad.append(f"state '{variables.names[u]}' has no equation for its derivative")
        else:
            bad.append(f"unknown {diagnostics.variable_label(st, u, why=True)} appears in no equation")
    if bad:
        diagnostics.raise_unused(st, bad)
    for j in integrate:
        if j not in st.derivative_added:
            add_derivative_equation(st, j, knowns)


def _match(st: StructuralState, knowns: Knowns) -> None:
    """Maximum matching; add v = ds/dt where an undefined flange velocity is needed."""
    unk = st.unknowns
    while True:
        rows = st.equations.incidence
        m = structure.match(rows, len(unk))
        free_unk = [j for j in m.unmatched_unknowns if j not in st.optional]
        if not free_unk:
            break
        candidate = {j for j in range(len(unk)) if j not in st.optional and not unk.is_derivative[j]
                     and unk.variable[j] in st.velocity_member and j not in st.derivative_added}
        if not candidate:
            break  # no flange velocity left to define (a model of higher index: reduction)
        cols = structure.columns(rows, len(unk))
        picks, seen = [], set()
        for u0 in free_unk:
            found = structure.reach_from_unknowns(cols, m, [u0], avoid=seen)
            if found is None:
                continue  # shares its alternating tree with an earlier pick: next round
            reach = found[0]
            seen |= reach
            cands = sorted(reach & candidate)
            if cands:
                picks.append(cands[0])
        if not picks:
            break
        for j in picks:
            add_derivative_equation(st, j, knowns)
    st.matching = m
    # unmatched equations may be redundant (consistent duplicates, e.g. two rigidly
    # joined masses); decided after solving the rest
    st.redundant_candidates = list(m.unmatched_equations)


def add_derivative_equation(st: StructuralState, j: int, knowns: Knowns) -> None:
    """Equation v = ds/dt for the flange velocity behind unknown j."""
    variables, forest = st.variables, st.forest
    rv = st.unknowns.variable[j]
    w = st.velocity_member[rv]
    p = variables.position_of_velocity[w]
    rs, ss, _ = forest.find(p)
    dt_off = ca.jacobian(forest.offset(p), knowns.time)
    row = {j}
    if rs == KNOWN:
        d = dt_off
    else:
        if not st.is_state[rs]:
            promote(st, rs, j)
        d = (st.derivatives[rs] if ss == 1.0 else -st.derivatives[rs]) + dt_off
        row.add(st.unknowns.column_of_root[rs])
    res = forest.expression(w, variables.symbols) - d
    st.derivative_added.add(j)
    st.equations.append(res, FlatEquation(res, variables.variables[w].owner or "connection",
                                          f"{variables.names[w]} = d/dt {variables.names[p]}"), row)


def promote(st: StructuralState, r: int, j_vel: int) -> None:
    """Make the algebraic root r a state (massless node whose velocity, unknown j_vel,
    is needed)."""
    unk = st.unknowns
    j_old = unk.column_of_root[r]
    st.is_state[r] = True
    st.derivatives[r] = ca.SX.sym(f"der({st.variables.names[r]})")
    st.promoted.append(r)
    # the old unknown column becomes a known state; its derivative is a new unknown
    unk.symbols[j_old] = st.derivatives[r]
    unk.is_derivative[j_old] = True
    for e, row in enumerate(st.equations.incidence):  # no equation holds the new derivative yet
        if j_old in row:
            row.discard(j_old)
            if not row:
                st.constrained.append((r, e, j_vel))
