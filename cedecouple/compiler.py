"""Stages 3-5: check well-posedness, simplify and generate CasADi functions.

Input: a :class:`~cedecouple.flatten.FlatModel`. Output: a :class:`~cedecouple.model.Model`.

1. Bound parameters are substituted by expressions of the free ones.
2. Alias elimination: every equation of the form ``a = +-b + c`` (or ``a = c``) where
   ``c`` is known (parameters, time, event times) is used to eliminate a variable. States
   tied rigidly together (two masses connected directly) merge into one state; a state
   tied to a known expression stops being a state.
3. Structural matching. A flange velocity that no component defines gets ``v = ds/dt``,
   with ``ds/dt`` from the state derivatives or from differentiating a known expression
   of time (a position source), or, for a massless node, by making its position a state.
   Under- and over-determined subsets are reported by component and variable.
4. Block-lower-triangular ordering; linear blocks are solved symbolically, nonlinear
   blocks become algebraic states (a semi-explicit index-1 DAE for IDAS).
"""

from __future__ import annotations

from collections import defaultdict

import casadi as ca
import numpy as np

from . import structure
from .errors import ModelError, StructuralSingularityError, WellPosednessError
from .flatten import FlatModel, flatten
from .model import Model

__all__ = ["compile_system", "compile_flat", "COMPILE_OPTIONS"]

KNOWN = -1
#: Options accepted by System.compile, with their meaning.
COMPILE_OPTIONS = {
    "max_linear_block": "largest linear block solved symbolically (larger ones become algebraic states)",
    "jit": "compile the right-hand side with CasADi's just-in-time C compiler (needs a C compiler)",
}


def compile_system(system, **options) -> Model:
    """Flatten and compile a System; see :func:`compile_flat`."""
    return compile_flat(flatten(system), **options)


def _lin(a, ka, b, kb, c):
    """a + ka*b + kb*c for optional (None = zero) SX terms and unit coefficients."""
    out = a
    for coef, term in ((ka, b), (kb, c)):
        if term is None or coef == 0.0:
            continue
        t = term if coef == 1.0 else -term
        out = t if out is None else out + t
    return out


def _sample_fn(args, expr):
    return ca.Function("sample", args, [expr])


class _Compiler:
    def __init__(self, fm: FlatModel, max_linear_block: int = 24, jit: bool = False):
        self.fm = fm
        self.max_linear_block = max_linear_block
        self.jit = jit
        self.t = fm.time
        self.rng = np.random.default_rng(12345)

    # ---------------------------------------------------------------- parameters
    def parameters(self):
        fm = self.fm
        self.free = [p for p in fm.parameters.values() if p.is_free]
        self.P = ca.vertcat(*[p.symbol for p in self.free]) if self.free else ca.SX(0, 1)
        dep = [p for p in fm.parameters.values() if not p.is_free]
        dep_syms, dep_exprs = [], []
        for p in dep:
            e = p.expr
            if dep_syms:
                e = ca.substitute(e, ca.vertcat(*dep_syms), ca.densify(ca.vertcat(*dep_exprs)))
            dep_syms.append(p.symbol)
            dep_exprs.append(e)
        # a later dependent parameter may be referred to by an earlier one: iterate
        for _ in range(len(dep)):
            if not dep_syms:
                break
            D = ca.vertcat(*dep_syms)
            E = ca.vertcat(*dep_exprs)
            if not ca.depends_on(E, D):
                break
            E = ca.substitute(E, D, E)
            dep_exprs = ca.vertsplit(E)
        else:
            if dep_syms and ca.depends_on(ca.vertcat(*dep_exprs), ca.vertcat(*dep_syms)):
                names = ", ".join(p.name for p in dep)
                raise ModelError(f"parameters bound in a cycle: {names}")
        self.dep = dep
        self.dep_syms = dep_syms
        self.dep_exprs = dep_exprs
        events = list(fm.events.values())
        self.events = events
        self.E = ca.vertcat(*[e.symbol for e in events]) if events else ca.SX(0, 1)
        self.known_args = ca.vertcat(self.P, self.E, self.t)

    def free_params(self, expr):
        """Replace bound parameters by expressions of the free ones."""
        if self.dep_syms and isinstance(expr, ca.SX):
            return ca.substitute(expr, ca.vertcat(*self.dep_syms), ca.densify(ca.vertcat(*self.dep_exprs)))
        return expr

    # ---------------------------------------------------------------- aliases
    def setup_variables(self):
        fm = self.fm
        self.names = list(fm.variables)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.vars = [fm.variables[n] for n in self.names]
        self.sym = [v.symbol for v in self.vars]
        self.der = {i: v.der for i, v in enumerate(self.vars) if v.is_state}
        self.is_state = [v.is_state for v in self.vars]
        self.parent: dict[int, tuple[int, float, ca.SX]] = {}
        eqs = [e.residual for e in fm.equations]
        R = self.free_params(ca.vertcat(*eqs)) if eqs else ca.SX(0, 1)
        self.R = ca.vertsplit(R) if eqs else []
        self.eq_info = list(fm.equations)
        self.alive = [True] * len(self.R)

    def find(self, u: int):
        """(root, sign, offset): variable u = sign * root + offset (root KNOWN: u = offset).

        The offset is None when it is zero, to keep alias chains free of arithmetic."""
        s, o = 1.0, None
        while u in self.parent:
            p, sp, op = self.parent[u]
            if op is not None:
                term = op if s == 1.0 else -op
                o = term if o is None else o + term
            s = s * sp
            u = p
            if u == KNOWN:
                break
        return u, s, o

    @staticmethod
    def _off(o):
        return ca.SX(0) if o is None else o

    def _rank(self, r):
        if r == KNOWN:
            return (0, 0)
        return (1 if self.is_state[r] else 2, r)

    def _is_zero(self, expr) -> bool:
        expr = ca.SX(expr)
        if expr.is_zero():
            return True
        if not ca.depends_on(expr, self.known_args):
            return abs(float(ca.DM(ca.evalf(expr)))) < 1e-12
        f = _sample_fn([self.P, self.E, self.t], expr)
        for _ in range(3):
            p = self.rng.uniform(0.5, 2.0, self.P.numel())
            e = self.rng.uniform(0.5, 2.0, self.E.numel())
            val = float(f(p, e, self.rng.uniform(0.1, 1.0)))
            if abs(val) > 1e-9:
                return False
        return True

    def eliminate_aliases(self):
        """Use equations a = +-b + c, a = c to eliminate variables; iterate to a fixed point."""
        for _round in range(6):
            idx = [k for k in range(len(self.R)) if self.alive[k]]
            if not idx:
                return
            V = ca.vertcat(*self.sym)
            Rk = ca.vertcat(*[self.R[k] for k in idx])
            ders = ca.vertcat(*self.der.values()) if self.der else ca.SX(0, 1)
            J = ca.jacobian(Rk, V)
            Jd_sp = ca.jacobian_sparsity(Rk, ders) if self.der else None
            has_der = set()
            if Jd_sp is not None:
                rows_d, _ = Jd_sp.get_triplet()
                has_der = set(rows_d)
            sp = J.sparsity()
            rows, cols = sp.get_triplet()
            nz = J.nonzeros()
            entries: dict[int, list] = defaultdict(list)
            for r, c, e in zip(rows, cols, nz):
                entries[r].append((c, e))
            cand = []
            for r in range(len(idx)):
                if r in has_der:
                    continue
                ent = entries.get(r, [])
                if not 1 <= len(ent) <= 2:
                    continue
                ok = True
                coeffs = []
                for c, e in ent:
                    if not e.is_constant():
                        ok = False
                        break
                    val = float(ca.DM(e))
                    if val not in (1.0, -1.0):
                        ok = False
                        break
                    coeffs.append((c, val))
                if ok:
                    cand.append((r, coeffs))
            if not cand:
                return
            R0 = ca.substitute(ca.vertcat(*[Rk[r] for r, _ in cand]), V, ca.DM.zeros(V.numel()))
            R0 = ca.vertsplit(R0)
            changed = False
            for (r, coeffs), r0 in zip(cand, R0):
                k = idx[r]
                if len(coeffs) == 1:
                    (a, ca_), = coeffs
                    b, k_coef = KNOWN, 0.0
                else:
                    (a, ca_), (b, cb) = coeffs
                    k_coef = -cb / ca_
                c0 = None if ca.SX(r0).is_zero() else (-r0 if ca_ == 1.0 else r0)
                # a = k_coef * b + c0
                ra, sa, oa = self.find(a)
                if b == KNOWN:
                    rb, sb, ob = KNOWN, 1.0, None
                else:
                    rb, sb, ob = self.find(b)
                # sa*ra + oa = k*(sb*rb + ob) + c0
                rest = _lin(oa, -k_coef, ob, -1.0, c0)  # oa - k*ob - c0
                if ra == rb:
                    if (ra == KNOWN or sa == k_coef * sb) and (rest is None or self._is_zero(rest)):
                        self.alive[k] = False  # redundant: implied by earlier aliases
                        changed = True
                    continue
                if self._rank(ra) <= self._rank(rb):
                    # rb becomes a child of ra: rb = (sa*ra + rest) / (k*sb)
                    f = k_coef * sb
                    self.parent[rb] = (ra, sa * f, None if rest is None else (rest if f == 1.0 else -rest))
                else:
                    # ra becomes a child of rb: ra = (k*sb*rb - rest) / sa
                    neg = None if rest is None else (-rest if sa == 1.0 else rest)
                    self.parent[ra] = (rb, 0.0 if rb == KNOWN else k_coef * sb * sa, neg)
                self.alive[k] = False
                changed = True
            if not changed:
                return
            self.substitute_aliases()

    def alias_expr(self, u: int):
        r, s, o = self.find(u)
        if r == KNOWN:
            return self._off(o)
        e = self.sym[r] if s == 1.0 else -self.sym[r]
        return e if o is None else e + o

    def substitute_aliases(self):
        elim = [u for u in range(len(self.sym)) if u in self.parent]
        if not elim:
            return
        old = [self.sym[u] for u in elim]
        new = [self.alias_expr(u) for u in elim]
        for u in elim:
            if self.is_state[u]:
                r, s, o = self.find(u)
                d = None if o is None else ca.jacobian(o, self.t)
                old.append(self.der[u])
                if r == KNOWN:
                    new.append(self._off(d))
                else:
                    e = self.der[r] if s == 1.0 else -self.der[r]
                    new.append(e if d is None else e + d)
        idx = [k for k in range(len(self.R)) if self.alive[k]]
        if not idx:
            return
        Rk = ca.substitute(ca.vertcat(*[self.R[k] for k in idx]), ca.vertcat(*old), ca.densify(ca.vertcat(*new)))
        for k, r in zip(idx, ca.vertsplit(Rk)):
            self.R[k] = r

    # ---------------------------------------------------------------- structure
    def unknowns(self):
        """Unknown list: der(x) of root states, root algebraics. Build the incidence."""
        self.roots = [u for u in range(len(self.sym)) if u not in self.parent]
        self.unk_syms: list[ca.SX] = []
        self.unk_var: list[int] = []  # variable index behind each unknown
        self.unk_is_der: list[bool] = []
        for u in self.roots:
            self.unk_syms.append(self.der[u] if self.is_state[u] else self.sym[u])
            self.unk_var.append(u)
            self.unk_is_der.append(self.is_state[u])
        self.eqs = [k for k in range(len(self.R)) if self.alive[k]]
        self.res = [self.R[k] for k in self.eqs]
        self.labels = [self.eq_info[k] for k in self.eqs]
        self.rows = self._incidence(self.res, self.unk_syms)
        self.promoted: list[int] = []

    def _incidence(self, res, unk_syms) -> list[set[int]]:
        if not res:
            return []
        sp = ca.jacobian_sparsity(ca.vertcat(*res), ca.vertcat(*unk_syms)) if unk_syms \
            else ca.Sparsity(len(res), 0)
        rows: list[set[int]] = [set() for _ in res]
        r_, c_ = sp.get_triplet()
        for r, c in zip(r_, c_):
            rows[r].add(c)
        return rows

    def var_label(self, u: int) -> str:
        """A variable and its aliases, for messages."""
        name = self.names[u]
        members = [self.names[v] for v in range(len(self.sym)) if v != u and v in self.parent
                   and self.find(v)[0] == u]
        if members:
            shown = ", ".join(members[:4]) + (", ..." if len(members) > 4 else "")
            return f"'{name}' (= {shown})"
        return f"'{name}'"

    def unk_label(self, j: int) -> str:
        u = self.unk_var[j]
        if self.unk_is_der[j]:
            return f"der({self.names[u]})"
        return self.var_label(u)

    def check_and_match(self):
        n_unk = len(self.unk_syms)
        used = set()
        for r in self.rows:
            used |= r
        self.optional: set[int] = set()
        unused = [j for j in range(n_unk) if j not in used]
        bad = []
        for j in unused:
            u = self.unk_var[j]
            if self.vars[u].derivative_of and not self.unk_is_der[j]:
                self.optional.add(j)
            elif self.unk_is_der[j]:
                bad.append(f"state '{self.names[u]}' has no equation for its derivative")
            else:
                bad.append(f"unknown {self.var_label(u)} appears in no equation")
        if bad:
            raise WellPosednessError("the system is not well posed: " + "; ".join(bad)
                                     + self._count_text())
        # add v = ds/dt where an undefined flange velocity is needed
        for _ in range(len(self.sym) + 1):
            m = structure.match(self.rows, len(self.unk_syms))
            free_unk = [j for j in m.unmatched_unknowns if j not in self.optional]
            if not free_unk:
                break
            under_u, _ = structure.underdetermined(self.rows, len(self.unk_syms), m)
            cands = [j for j in sorted(under_u) if j not in self.optional and not self.unk_is_der[j]
                     and self.vars[self.unk_var[j]].derivative_of and j not in self.d_added]
            if not cands:
                break
            self.add_derivative_equation(cands[0])
        self.matching = m
        self.report_structure(m)

    def add_derivative_equation(self, j: int):
        """Equation v = ds/dt for the flange velocity behind unknown j."""
        u = self.unk_var[j]
        s_index = self.index[self.vars[u].derivative_of]
        rs, ss, os_ = self.find(s_index)
        dt_off = ca.jacobian(self._off(os_), self.t)
        if rs == KNOWN:
            d = dt_off
        else:
            if not self.is_state[rs]:
                self.promote(rs)
            d = ss * self.der[rs] + dt_off
        res = self.sym[u] - d
        self.d_added.add(j)
        self.res.append(res)
        from .flatten import FlatEquation
        self.labels.append(FlatEquation(res, self.vars[u].owner or "connection",
                                        f"{self.names[u]} = d/dt {self.names[s_index]}"))
        self.eqs.append(-1)
        self.rows.append(self._incidence([res], self.unk_syms)[0])

    def promote(self, r: int):
        """Make the algebraic root r a state (massless node whose velocity is needed)."""
        j_old = self.roots.index(r)
        self.is_state[r] = True
        self.der[r] = ca.SX.sym(f"der({self.names[r]})")
        self.promoted.append(r)
        # the old unknown column becomes a known state; its derivative is a new unknown
        self.unk_syms[j_old] = self.der[r]
        self.unk_is_der[j_old] = True
        self.rows = self._incidence(self.res, self.unk_syms)

    def _count_text(self) -> str:
        n_eq = len(self.res)
        n_unk = len(self.unk_syms) - len(getattr(self, "optional", ()))
        return f" ({n_eq} equations for {n_unk} unknowns after alias elimination)"

    def _group(self, items: list[str]) -> str:
        return "; ".join(items[:12]) + (f"; ... ({len(items) - 12} more)" if len(items) > 12 else "")

    def report_structure(self, m):
        free_unk = [j for j in m.unmatched_unknowns if j not in self.optional]
        free_eq = m.unmatched_equations
        if free_eq:
            # maybe redundant (consistent duplicates, e.g. two rigidly joined masses); decided
            # after solving the rest
            self.redundant_candidates = list(free_eq)
        else:
            self.redundant_candidates = []
        if free_unk:
            under_u, under_e = structure.underdetermined(self.rows, len(self.unk_syms), m)
            under_u -= self.optional
            unk = [self.unk_label(j) for j in sorted(under_u)]
            eqs = [self.labels[e].describe() for e in sorted(under_e)]
            cls = StructuralSingularityError if len(self.res) >= len(self.unk_syms) - len(self.optional) \
                else WellPosednessError
            what = "structurally singular" if cls is StructuralSingularityError else "under-determined"
            raise cls(f"the system is {what}{self._count_text()}: "
                      f"{len(free_unk)} more equation(s) needed to determine the unknowns "
                      f"{self._group(unk)}" + (f". Equations involved: {self._group(eqs)}" if eqs else "")
                      + ". Is a port left unconnected, or a source or mass missing?")

    # ---------------------------------------------------------------- solving
    def solve(self):
        m = self.matching
        matched = [e for e in range(len(self.res)) if m.unk_of[e] >= 0]
        blocks = structure.blt(self.rows, m, matched)
        solved: dict[int, ca.SX] = {}  # unknown index -> expression
        alg_syms, alg_res, alg_start = [], [], []
        for block in blocks:
            unks = [int(m.unk_of[e]) for e in block]
            ext = set()
            for e in block:
                ext |= self.rows[e]
            ext -= set(unks)
            res = ca.vertcat(*[self.res[e] for e in block])
            if ext:
                ks = sorted(ext)
                res = ca.substitute(res, ca.vertcat(*[self.unk_syms[k] for k in ks]),
                                    ca.densify(ca.vertcat(*[solved[k] for k in ks])))
            U = ca.vertcat(*[self.unk_syms[k] for k in unks])
            J = ca.jacobian(res, U)
            if not ca.depends_on(J, U) and len(unks) <= self.max_linear_block:
                r0 = ca.substitute(res, U, ca.DM.zeros(len(unks)))
                if len(unks) == 1:
                    if J.is_zero():
                        self._singular(block, unks)
                    sol = [-r0 / J]
                else:
                    if ca.sprank(J.sparsity()) < len(unks):
                        self._singular(block, unks)
                    sol = ca.vertsplit(ca.solve(J, -r0))
                for k, s in zip(unks, sol):
                    solved[k] = s
            else:
                for k, e in zip(unks, block):
                    solved[k] = self.unk_syms[k]
                    alg_syms.append(self.unk_syms[k])
                    u = self.unk_var[k]
                    st = 0.0 if self.unk_is_der[k] else self.vars[u].start
                    alg_start.append(st)
                alg_res.extend(ca.vertsplit(res))
        self.solved = solved
        self.alg_syms, self.alg_res, self.alg_start = alg_syms, alg_res, alg_start
        self.Zalg = ca.vertcat(*alg_syms) if alg_syms else ca.SX(0, 1)
        self.check_redundant()

    def _singular(self, block, unks):
        eqs = "; ".join(self.labels[e].describe() for e in block)
        unk = ", ".join(self.unk_label(k) for k in unks)
        raise StructuralSingularityError(f"the equations {eqs} cannot be solved for {unk}: "
                                         "the unknown cancels out")

    def _known_expr(self, expr):
        """Substitute every solved unknown into expr."""
        ks = list(self.solved)
        if not ks:
            return expr
        return ca.substitute(expr, ca.vertcat(*[self.unk_syms[k] for k in ks]),
                             ca.densify(ca.vertcat(*[self.solved[k] for k in ks])))

    def check_redundant(self):
        bad = []
        for e in self.redundant_candidates:
            val = self._known_expr(self.res[e])
            if not self._is_zero_full(val):
                bad.append(e)
        if bad:
            m = self.matching
            eqs, unks = structure.overdetermined(self.rows, len(self.unk_syms), m, bad)
            eq_text = [self.labels[e].describe() for e in sorted(eqs)]
            unk_text = [self.unk_label(j) for j in sorted(unks)]
            raise WellPosednessError(
                f"the system is over-determined{self._count_text()}: {len(bad)} equation(s) too "
                f"many. These equations over-determine their unknowns: {self._group(eq_text)}"
                + (f"; unknowns involved: {self._group(unk_text)}" if unk_text else
                   "; they involve no unknown at all")
                + ". Is a variable given twice, or a position imposed on two sides?")

    def _is_zero_full(self, expr) -> bool:
        expr = ca.SX(expr)
        if expr.is_zero():
            return True
        args = [self.P, self.E, ca.SX(self.t), self.X, self.Zalg]
        f = ca.Function("chk", args, [expr], {"allow_free": True})
        if f.has_free():
            return False
        for _ in range(3):
            vals = [self.rng.uniform(0.5, 2.0, a.numel()) for a in args]
            vals[2] = self.rng.uniform(0.1, 1.0)
            if abs(float(f(*vals))) > 1e-9:
                return False
        return True

    # ---------------------------------------------------------------- generate
    def states(self):
        self.state_vars = [u for u in self.roots if self.is_state[u]]
        self.X = ca.vertcat(*[self.sym[u] for u in self.state_vars]) if self.state_vars else ca.SX(0, 1)

    def build(self) -> Model:
        fm = self.fm
        j_of = {self.unk_var[j]: j for j in range(len(self.unk_syms))}
        ode = [self.solved[j_of[u]] for u in self.state_vars]
        Zalg = ca.vertcat(*self.alg_syms) if self.alg_syms else ca.SX(0, 1)
        ode_v = ca.vertcat(*ode) if ode else ca.SX(0, 1)
        alg_v = ca.vertcat(*self.alg_res) if self.alg_res else ca.SX(0, 1)
        # every flat variable
        root_vals = {}
        for j, u in enumerate(self.unk_var):
            if self.is_state[u]:
                root_vals[u] = self.sym[u]
            elif j in self.optional:
                root_vals[u] = None
            else:
                root_vals[u] = self.solved[j]
        # optional flange velocities: ds/dt by the chain rule
        for j in self.optional:
            u = self.unk_var[j]
            s_index = self.index[self.vars[u].derivative_of]
            rs, ss, os_ = self.find(s_index)
            d = ca.jacobian(self._off(os_), self.t)
            if rs != KNOWN:
                s_expr = root_vals.get(rs)
                if s_expr is None:
                    s_expr = self.sym[rs]
                if self.is_state[rs]:
                    d = d + ss * ode_v[self.state_vars.index(rs)]
                else:
                    d = d + ss * (ca.jtimes(s_expr, self.X, ode_v) + ca.jacobian(s_expr, self.t))
            root_vals[u] = d
        root_syms = [self.sym[u] for u in root_vals if not self.is_state[u]]
        root_exprs = [root_vals[u] for u in root_vals if not self.is_state[u]]
        all_exprs = []
        for u in range(len(self.sym)):
            r, s, o = self.find(u)
            if r == KNOWN:
                all_exprs.append(self._off(o))
            else:
                e = self.sym[r] if self.is_state[r] else root_vals[r]
                e = e if s == 1.0 else -e
                all_exprs.append(e if o is None else e + o)
        allv = ca.densify(ca.vertcat(*all_exprs))
        if root_syms:  # optional velocities may refer to other roots
            allv = ca.substitute(allv, ca.vertcat(*root_syms), ca.densify(ca.vertcat(*root_exprs)))
        # outputs declared on the system (expressions of flat variable symbols)
        out_names = list(fm.outputs)
        done: dict = {}
        outs = []
        for n in out_names:
            expr = self.free_params(self.output_expr(n, fm.outputs[n], done))
            done[n] = expr
            outs.append(expr)
        if outs:
            outs = ca.substitute(ca.vertcat(*outs), ca.vertcat(*self.sym), allv)
        cond = [self.free_params(e.condition) for e in self.events]
        cond += [self.free_params(expr) for _, _, expr in fm.invariants]
        cond += [self.free_params(expr) for _, expr, _ in fm.switches]
        cond_v = ca.substitute(ca.vertcat(*cond), ca.vertcat(*self.sym), allv) if cond else ca.SX(0, 1)
        tev = [self.free_params(te) for _, te in fm.time_events]
        tev_v = ca.substitute(ca.vertcat(*tev), ca.vertcat(*self.sym), allv) if tev else ca.SX(0, 1)
        if tev and ca.depends_on(tev_v, ca.vertcat(self.X, Zalg, self.t)):
            raise ModelError("a time event depends on a variable; it may depend only on "
                             "parameters and event times")
        x0 = [self.free_params(ca.SX(self.vars[u].start)) for u in self.state_vars]
        z0 = [self.free_params(ca.SX(s)) for s in self.alg_start]
        return Model(
            name=fm.name, fm=fm, t=self.t, X=self.X, Z=Zalg, P=self.P, E=self.E,
            ode=ode_v, alg=alg_v,
            state_names=[self.names[u] for u in self.state_vars],
            alg_names=[str(s) for s in self.alg_syms],
            var_names=self.names, var_exprs=allv,
            out_names=out_names, out_exprs=outs if out_names else ca.SX(0, 1),
            conditions=cond_v, time_events=tev_v,
            x0=ca.vertcat(*x0) if x0 else ca.SX(0, 1), z0=ca.vertcat(*z0) if z0 else ca.SX(0, 1),
            free_params=self.free, dep_params=self.dep,
            dep_exprs=ca.vertcat(*self.dep_exprs) if self.dep_exprs else ca.SX(0, 1),
            events=self.events, jit=self.jit,
            merged=[self.names[u] for u in range(len(self.sym)) if self.is_state[u]
                    and u in self.parent],
            promoted=[self.names[u] for u in self.promoted],
            invariants=[(owner, message) for owner, message, _ in fm.invariants],
            switches=[(name, direction) for name, _, direction in fm.switches],
        )

    def output_expr(self, name, spec, done=None):
        """An output: ``(prefix, spec)`` with spec an SX expression of flat symbols, or
        text naming variables, parameters and earlier outputs relative to the prefix."""
        prefix, spec = spec if isinstance(spec, tuple) else ("", spec)
        if not isinstance(spec, str):
            return ca.SX(spec)
        from .expressions import parse_expression
        if not hasattr(self, "_name_table"):
            table = {n: v.symbol for n, v in self.fm.variables.items()}
            table.update({n: p.symbol for n, p in self.fm.parameters.items()})
            table.update({e.name: e.symbol for e in self.events})
            self._name_table = table
        table = dict(self._name_table)
        table.update(done or {})
        names = {"time": self.t}
        if prefix:
            names.update({n[len(prefix):]: v for n, v in table.items() if n.startswith(prefix)})
        else:
            names.update(table)
        return parse_expression(spec, names, what=f"output '{name}'")

    def run(self) -> Model:
        self.parameters()
        self.setup_variables()
        self.eliminate_aliases()
        self.substitute_aliases()
        self.unknowns()
        self.d_added: set[int] = set()
        self.check_and_match()
        self.states()
        self.solve()
        return self.build()


def compile_flat(fm: FlatModel, **options) -> Model:
    """Compile a flat model into a :class:`Model`. Options: see ``COMPILE_OPTIONS``."""
    for key in options:
        if key not in COMPILE_OPTIONS:
            from .errors import suggest
            raise ModelError(f"unknown compile option '{key}'." + suggest(key, COMPILE_OPTIONS)
                             + f" Options: {', '.join(COMPILE_OPTIONS)}")
    return _Compiler(fm, **options).run()
