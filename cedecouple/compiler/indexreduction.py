"""Stage 3b: index reduction (Pantelides' algorithm and dummy derivatives).

Runs only when the matching of :mod:`~cedecouple.compiler.wellposed` leaves unknowns
without an equation *and* as many equations without an unknown: a constraint between
variables that are differentiated (a source with its own states driving a mass, two
bodies joined rigidly through a constraint element). Index-1 models never get here.

1. Equations that repeat another one exactly (two rigidly joined masses each saying
   der(s) = v) are set aside: they stay redundant candidates, checked after solving.
2. Pantelides (:class:`~cedecouple.compiler.pantelides.DerivativeGraph`): an equation that
   cannot be matched is differentiated with its alternating tree, and the unknowns of the
   tree get one more derivative level, until every equation is matched.
3. The differentiated equations are written symbolically: d/dt r = dr/dt + sum over the
   variables v of r of dr/dv der(v) (parameters, event times and modes are constant). An
   equation holding a non-differentiable operation (min, max, abs, sign, if_else, a
   comparison) of the variables or the time is refused, naming it.
4. Dummy derivatives (Mattsson and Soderlind 1993): for the differentiated equations of
   the highest order, as many of their highest derivatives are chosen as there are such
   equations, with a Jacobian block that is nonsingular (rank on a random sample point);
   then one order lower, among the chosen ones with one derivative less, and so on. The
   chosen derivatives become algebraic unknowns ("dummy derivatives"): a state whose
   derivative is chosen is no longer a state (it is *demoted*, and determined by the
   constraint). Preferred as dummies: second derivatives, then derivatives of variables
   that are not declared states, then derivatives of states, the later-declared first;
   ``State(prefer=True)`` states (sources) are kept as long as possible.
5. The structural record is rebuilt (all equations, the new unknowns, the states left)
   and matched again; block solving is unchanged.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from . import diagnostics, structure
from .flatten import FlatEquation
from .knowns import Identities, Knowns
from .pantelides import DerivativeGraph, PantelidesFailure, transversal
from .sxvectors import _vcat

__all__ = ["needs_reduction", "reduce_index", "NON_SMOOTH"]

#: CasADi operations that make an equation non-differentiable where their argument
#: (for if_else: the condition) depends on a variable or the time, with their names
NON_SMOOTH = {ca.OP_IF_ELSE_ZERO: "if_else", ca.OP_FMIN: "fmin", ca.OP_FMAX: "fmax",
              ca.OP_FABS: "fabs", ca.OP_SIGN: "sign", ca.OP_FLOOR: "floor", ca.OP_CEIL: "ceil",
              ca.OP_FMOD: "fmod", ca.OP_REMAINDER: "remainder", ca.OP_COPYSIGN: "copysign",
              ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!="}
_CONDITION_ONLY = {ca.OP_IF_ELSE_ZERO}


def needs_reduction(st) -> bool:
    """Unknowns left without an equation and equations left without an unknown."""
    m = st.matching
    return any(j not in st.optional for j in m.unmatched_unknowns) and bool(m.unmatched_equations)


def reduce_index(st, knowns: Knowns, identities: Identities) -> bool:
    """Differentiate and choose dummy derivatives in ``st`` (a
    :class:`~cedecouple.compiler.wellposed.StructuralState`), in place. False (``st``
    untouched) when the unmatched equations are not as many as the unknowns left over:
    then the system is under- or over-determined, not of higher index."""
    m, eqs = st.matching, st.equations
    missing = [j for j in m.unmatched_unknowns if j not in st.optional]
    repeats = _repeated(st, identities, m.unmatched_equations)
    start = [e for e in m.unmatched_equations if e not in repeats]
    if len(start) != len(missing):
        return False
    graph, symbols = _graph(st)
    try:
        for e in start:
            graph.extend(e)
    except PantelidesFailure as failure:
        diagnostics.raise_index_failure(st, failure.equations)
    residuals = list(eqs.residuals)
    _differentiate(st, graph, symbols, residuals, knowns)
    dummies = _dummy_derivatives(st, graph, symbols, residuals, identities)
    _rebuild(st, graph, symbols, residuals, dummies)
    return True


def _repeated(st, identities: Identities, unmatched: list[int]) -> set[int]:
    """Unmatched equations that say exactly what another equation with the same unknowns
    says (+- the same residual, on two random samples of every symbol): redundant, not
    constraints."""
    eqs = st.equations
    by_row: dict[frozenset, list[int]] = {}
    for e, row in enumerate(eqs.incidence):
        by_row.setdefault(frozenset(row), []).append(e)
    repeats: set[int] = set()
    for group in {frozenset(eqs.incidence[e]) for e in unmatched}:
        members = by_row[group]
        if len(members) < 2:
            continue
        values = _samples(identities, [eqs.residuals[e] for e in members])
        at = {e: i for i, e in enumerate(members)}
        for e in (e for e in unmatched if e in at):
            same = np.all(np.isclose(values, values[at[e]], rtol=1e-9, atol=1e-12), axis=1)
            same |= np.all(np.isclose(values, -values[at[e]], rtol=1e-9, atol=1e-12), axis=1)
            same[[at[f] for f in repeats if f in at] + [at[e]]] = False
            if same.any():
                repeats.add(e)
    return repeats


def _samples(identities: Identities, exprs: list) -> np.ndarray:
    """The expressions at two random samples of all their symbols (n x 2)."""
    vec = _vcat(exprs)
    syms = ca.symvar(vec)
    f = ca.Function("repeat_check", [_vcat(syms)], [vec])
    return np.hstack([np.array(f(identities.rng.uniform(0.5, 2.0, len(syms)))) for _ in range(2)])


def _graph(st) -> tuple[DerivativeGraph, list[ca.SX]]:
    """Columns: the unknowns j (same numbers), then level 0 of every state; the full
    incidence of the equations over them; the matching as the assignment."""
    unk, variables = st.unknowns, st.variables
    base = list(unk.variable)
    level = [1 if d else 0 for d in unk.is_derivative]
    symbols = list(unk.symbols)
    lower = []
    for j, u in enumerate(unk.variable):
        if unk.is_derivative[j]:
            base.append(u)
            level.append(0)
            symbols.append(variables.symbols[u])
            lower.append((len(base) - 1, j))
    n_unk = len(unk)
    rows = [set(r) for r in st.equations.incidence]
    if lower:
        states = _vcat([symbols[c] for c, _ in lower])
        sp = ca.jacobian_sparsity(_vcat(st.equations.residuals), states)
        for r, c in zip(*sp.get_triplet()):
            rows[r].add(n_unk + c)
    assign = {int(j): int(e) for j, e in enumerate(st.matching.eq_of) if e >= 0}
    graph = DerivativeGraph(base, level, rows, assign)
    for c, j in lower:
        graph.link(c, j)
    return graph, symbols


def _column_symbol(st, graph: DerivativeGraph, c: int) -> ca.SX:
    name = st.variables.names[graph.base[c]]
    return ca.SX.sym("der(" * graph.level[c] + name + ")" * graph.level[c])


def _differentiate(st, graph: DerivativeGraph, symbols: list, residuals: list, knowns: Knowns) -> None:
    """Symbols of the new columns, residuals of the new (differentiated) equations."""
    while len(symbols) < len(graph.base):
        symbols.append(_column_symbol(st, graph, len(symbols)))
    t = knowns.time
    inputs = [p.symbol for p in knowns.free_parameters if p.decl.is_input]
    for e in range(len(residuals), len(graph.rows)):
        f = graph.parent[e]
        cols = sorted(graph.rows[f])
        r = residuals[f]
        V = _vcat([symbols[c] for c in cols])
        bad = non_smooth(r, ca.vertcat(V, t))
        bad += [f"the input '{u.name()}'" for u in inputs if ca.depends_on(r, u)]
        if bad:
            diagnostics.raise_not_differentiable(st, graph.ancestor(f), _label(st, graph, f), bad)
        d = ca.jacobian(r, t) + ca.jtimes(r, V, _vcat([symbols[graph.next[c]] for c in cols]))
        residuals.append(d)


def _label(st, graph: DerivativeGraph, e: int) -> FlatEquation:
    """The label of equation e (a derivative: d/dt of its ancestor's, as often)."""
    k = graph.depth(e)
    lab = st.equations.labels[graph.ancestor(e)]
    return lab if k == 0 else FlatEquation(None, lab.owner, "d/dt " * k + f"({lab.label})")


def non_smooth(expr: ca.SX, V: ca.SX) -> list[str]:
    """Names of the non-differentiable operations in ``expr`` whose argument depends on
    the symbols ``V`` (an if_else: its condition)."""
    syms = ca.symvar(expr)
    if not syms:
        return []
    inside = {s.element_hash() for s in ca.symvar(V)}
    f = ca.Function("smoothness", [_vcat(syms)], [expr])
    depends: dict[int, bool] = {}
    found: list[str] = []
    for k in range(f.n_instructions()):
        op, args, out = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            depends[out[0]] = syms[args[1]].element_hash() in inside
        elif op == ca.OP_CONST:
            depends[out[0]] = False
        elif op != ca.OP_OUTPUT:
            arg_dep = [depends.get(a, False) for a in args if a >= 0]
            relevant = arg_dep[:1] if op in _CONDITION_ONLY else arg_dep
            if op in NON_SMOOTH and any(relevant) and NON_SMOOTH[op] not in found:
                found.append(NON_SMOOTH[op])
            depends[out[0]] = any(arg_dep)
    return found


def _preference(st, graph: DerivativeGraph):
    """Sort key of a column: the first are made dummy derivatives first."""
    variables = st.variables

    def key(c: int):
        u = graph.base[c]
        v = variables.variables[u]
        if graph.level[c] >= 2:
            return (0, -u)
        if not variables.declared_state[u]:
            return (1, -u)
        if v.follows:
            return (2, -u)
        return (4 if v.prefer else 3, -u)
    return key


def _dummy_derivatives(st, graph: DerivativeGraph, symbols: list, residuals: list,
                       identities: Identities) -> set[int]:
    """Mattsson and Soderlind's selection, order by order (see the module docstring)."""
    key = _preference(st, graph)
    eqs = [e for e in range(len(graph.rows)) if graph.child[e] < 0 and graph.parent[e] >= 0]
    allowed = {c for e in eqs for c in graph.highest(e) if graph.level[c] >= 1}
    dummies: set[int] = set()
    while eqs:
        cols = sorted({c for e in eqs for c in graph.rows[e]} & allowed, key=key)
        chosen = _independent(identities, [residuals[e] for e in eqs], [symbols[c] for c in cols])
        if len(chosen) < len(eqs):
            diagnostics.raise_no_dummies(st, [_label(st, graph, e) for e in eqs],
                                         [str(symbols[c]) for c in cols])
        picked = [cols[i] for i in chosen]
        dummies.update(picked)
        eqs = [graph.parent[e] for e in eqs if graph.parent[e] >= 0 and graph.parent[graph.parent[e]] >= 0]
        allowed = {p for p in (graph.previous(c) for c in picked) if p >= 0 and graph.level[p] >= 1}
    return dummies


def _independent(identities: Identities, rows: list, cols: list) -> list[int]:
    """The first columns (in the given order) that make a nonsingular Jacobian block, as
    many as rows: the structural greedy choice (augmenting paths), checked on a random
    sample point (sparse LU); where the sample finds it singular, the numeric greedy
    choice (Gram-Schmidt, dense)."""
    J = ca.jacobian(_vcat(rows), _vcat(cols))
    r_idx, c_idx = J.sparsity().get_triplet()
    chosen = transversal(len(rows), list(zip(r_idx, c_idx)), len(cols))
    syms = ca.symvar(J)
    f = ca.Function("dummy_jacobian", [_vcat(syms)], [J])
    for _ in range(3):  # a sample where the Jacobian is finite; else its pattern
        values = np.array(ca.DM(f(identities.rng.uniform(0.5, 2.0, len(syms)))).nonzeros())
        if np.all(np.isfinite(values)):
            break
    else:
        values = np.ones(len(r_idx))
    Jn = sp.csc_matrix((values, (r_idx, c_idx)), shape=(len(rows), len(cols)))
    if len(chosen) == len(rows) and _nonsingular(Jn[:, chosen]):
        return chosen
    return _numeric_greedy(Jn.toarray(), len(rows))


def _nonsingular(block) -> bool:
    try:
        lu = splu(sp.csc_matrix(block))
    except RuntimeError:  # exactly singular
        return False
    d = np.abs(lu.U.diagonal())
    return bool(d.min() > 1e-10 * max(d.max(), 1e-300))


def _numeric_greedy(Jn: np.ndarray, n_rows: int) -> list[int]:
    """Gram-Schmidt on the columns in order: a column is taken if it is not (to 1e-9 of
    its norm) in the span of those taken before."""
    basis = np.zeros((Jn.shape[0], n_rows))
    chosen: list[int] = []
    for i in range(Jn.shape[1]):
        v = Jn[:, i]
        norm = np.linalg.norm(v)
        if norm == 0.0:
            continue
        Q = basis[:, :len(chosen)]
        for _ in range(2):  # twice is enough (Kahan)
            v = v - Q @ (Q.T @ v)
        if np.linalg.norm(v) > 1e-9 * norm:
            basis[:, len(chosen)] = v / np.linalg.norm(v)
            chosen.append(i)
            if len(chosen) == n_rows:
                break
    return chosen


def _rebuild(st, graph: DerivativeGraph, symbols: list, residuals: list, dummies: set[int]) -> None:
    """The structural record after the reduction: unknowns, equations, states, matching.

    A base variable with derivative levels 0..top, of which the top ``n`` are dummy
    derivatives, keeps ``top - n`` levels as states: 1 (it is a state), 0 (algebraic);
    more would make a derivative a new state, which is refused."""
    unk = st.unknowns
    n_unk = len(unk)
    top: dict[int, int] = {}
    n_dummy: dict[int, int] = {}
    for c, u in enumerate(graph.base):
        top[u] = max(top.get(u, 0), graph.level[c])
        n_dummy[u] = n_dummy.get(u, 0) + (c in dummies)
    state_levels = {u: top[u] - n_dummy[u] for u in top}
    for u, sl in state_levels.items():
        if sl >= 2:
            diagnostics.raise_new_state(st, u)
    was_state = list(unk.is_derivative)
    index: dict[int, int] = {}  # column -> its unknown in the rebuilt record
    for c, (u, lev) in enumerate(zip(graph.base, graph.level)):
        j0 = unk.column_of_root[u]
        if lev < state_levels[u]:
            continue  # a state
        if c < n_unk:
            index[c] = c
        elif lev == 1 and not was_state[j0] and state_levels[u] == 1:
            _promote(st, u, j0, symbols[c])
            index[c] = j0
        elif lev == 0:
            index[c] = _demote(st, u, symbols[c])
        else:
            index[c] = _add_unknown(unk, symbols[c], u, True)
    st.dummies = sorted(index[c] for c in dummies)
    eqs = st.equations
    for e in range(len(eqs), len(residuals)):
        eqs.append(residuals[e], _label(st, graph, e), set())
        st.differentiated[e] = graph.parent[e]
    _rematch(st)


def _add_unknown(unk, symbol: ca.SX, u: int, is_derivative: bool) -> int:
    unk.symbols.append(symbol)
    unk.variable.append(u)
    unk.is_derivative.append(is_derivative)
    return len(unk.symbols) - 1


def _promote(st, u: int, j: int, derivative: ca.SX) -> None:
    """An algebraic root whose derivative is not a dummy: a state (its column j now
    stands for its derivative)."""
    st.is_state[u] = True
    st.derivatives[u] = derivative
    st.unknowns.symbols[j] = derivative
    st.unknowns.is_derivative[j] = True
    st.promoted.append(u)


def _demote(st, u: int, symbol: ca.SX) -> int:
    """A state whose derivative is a dummy: an algebraic unknown again (its new column)."""
    st.is_state[u] = False
    if u in st.promoted:
        st.promoted.remove(u)
    else:
        st.demoted.append(u)
    j = _add_unknown(st.unknowns, symbol, u, False)
    st.unknowns.column_of_root[u] = j
    return j


def _rematch(st) -> None:
    """Incidence over the new unknowns and a new maximum matching."""
    eqs, unk = st.equations, st.unknowns
    sp = ca.jacobian_sparsity(_vcat(eqs.residuals), _vcat(unk.symbols))
    rows: list[set[int]] = [set() for _ in range(len(eqs))]
    for r, c in zip(*sp.get_triplet()):
        rows[r].add(c)
    eqs.incidence = rows
    st.matching = structure.match(rows, len(unk))
    st.redundant_candidates = list(st.matching.unmatched_equations)
