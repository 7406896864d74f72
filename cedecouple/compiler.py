"""Stages 3-5: check well-posedness, simplify and generate CasADi functions.

Input: a :class:`~cedecouple.flatten.FlatModel`. Output: a :class:`~cedecouple.model.Model`.

1. Bound parameters are substituted by expressions of the free ones. Every symbol in an
   equation must be a variable, a derivative, a free parameter, an event time or the time.
2. Alias elimination: every equation of the form ``a = +-b + c`` (or ``a = c``) where
   ``c`` is known (parameters, time, event times) is used to eliminate a variable. States
   tied rigidly together (two masses connected directly) merge into one state; a state
   tied to a known expression stops being a state.
3. Structural matching. A flange velocity that no component defines gets ``v = ds/dt``,
   with ``ds/dt`` from the state derivatives or from differentiating a known expression
   of time (a position source), or, for a massless node or a flange whose position no
   equation uses, by making its position a state. Equations left without an unknown,
   under- and over-determined subsets are reported by component and variable.
4. Block-lower-triangular ordering; linear blocks are solved symbolically, nonlinear
   blocks become algebraic states (a semi-explicit index-1 DAE for IDAS).

Cost: every stage works on whole vectors of equations (one CasADi call for the Jacobian,
the substitution or the solution of all equations of a BLT level), so compile time grows
about linearly with the number of equations.
"""

from __future__ import annotations

from collections import defaultdict

import casadi as ca
import numpy as np

from . import structure
from .errors import ModelError, StructuralSingularityError, WellPosednessError, suggest
from .flatten import FlatEquation, FlatModel, flatten, gc_paused
from .model import Model

__all__ = ["compile_system", "compile_flat", "COMPILE_OPTIONS"]

KNOWN = -1
_ZERO = ca.SX(0)  # shared constant (SX values are immutable)
_MAX_ALIAS_ROUNDS = 50

#: Options accepted by System.compile, with their meaning.
COMPILE_OPTIONS = {
    "max_linear_block": "largest linear block solved symbolically (larger ones become algebraic states)",
    "jit": "compile the right-hand side with CasADi's just-in-time C compiler (needs a C compiler)",
}


def compile_system(system, **options) -> Model:
    """Flatten and compile a System; see :func:`compile_flat`."""
    return compile_flat(flatten(system), **options)


def _vcat(items) -> ca.SX:
    """vertcat of a list of SX (an empty column for an empty list)."""
    return ca.vertcat(*items) if len(items) else ca.SX(0, 1)


def _split(vec: ca.SX) -> list:
    return ca.vertsplit(vec) if vec.numel() else []


def _lin(a, ka, b, kb, c):
    """a + ka*b + kb*c for optional (None = zero) SX terms and unit coefficients."""
    out = a
    for coef, term in ((ka, b), (kb, c)):
        if term is None or coef == 0.0:
            continue
        t = term if coef == 1.0 else -term
        out = t if out is None else out + t
    return out


def _foreign(expr: ca.SX, args: list) -> list:
    """The symbols of ``expr`` that are none of the symbols in ``args`` (one Function call)."""
    if not expr.numel():
        return []
    f = ca.Function("free_check", args, [expr], {"allow_free": True})
    if not f.has_free():
        return []
    known = {s.element_hash() for a in args for s in (ca.symvar(a) if a.numel() else [])}
    return [s for s in ca.symvar(expr) if s.element_hash() not in known]


def _index(vec: ca.SX, idx: list) -> ca.SX:
    """vec[idx] as a column (an empty column for no indices)."""
    if not idx:
        return ca.SX(0, 1)
    if len(idx) == vec.numel() and idx == list(range(len(idx))):
        return vec
    return vec[idx]


class _Compiler:
    def __init__(self, fm: FlatModel, max_linear_block: int = 24, jit: bool = False):
        if isinstance(max_linear_block, bool) or not isinstance(max_linear_block, (int, np.integer)) \
                or max_linear_block < 0:
            raise ModelError(f"compile option max_linear_block must be a non-negative integer, "
                             f"got {max_linear_block!r}")
        if not isinstance(jit, bool):
            raise ModelError(f"compile option jit must be True or False, got {jit!r}")
        self.fm = fm
        self.max_linear_block = int(max_linear_block)
        self.jit = jit
        self.t = fm.time
        self.rng = np.random.default_rng(12345)
        self._members_cache = None

    # ---------------------------------------------------------------- parameters
    def parameters(self):
        fm = self.fm
        self.free = [p for p in fm.parameters.values() if p.is_free]
        self.P = _vcat([p.symbol for p in self.free])
        dep = [p for p in fm.parameters.values() if not p.is_free]
        dep_syms, dep_exprs = [], []
        for p in dep:
            e = p.expr
            if dep_syms:
                e = ca.substitute(e, _vcat(dep_syms), ca.densify(_vcat(dep_exprs)))
            dep_syms.append(p.symbol)
            dep_exprs.append(e)
        # a later dependent parameter may be referred to by an earlier one: iterate
        for _ in range(len(dep)):
            if not dep_syms:
                break
            D = _vcat(dep_syms)
            E = _vcat(dep_exprs)
            if not ca.depends_on(E, D):
                break
            E = ca.substitute(E, D, E)
            dep_exprs = ca.vertsplit(E)
        else:
            if dep_syms and ca.depends_on(_vcat(dep_exprs), _vcat(dep_syms)):
                names = ", ".join(p.name for p in dep)
                raise ModelError(f"parameters bound in a cycle: {names}")
        self.dep = dep
        self.dep_syms = dep_syms
        self.dep_exprs = dep_exprs
        self._dep_D = _vcat(dep_syms)
        self._dep_E = ca.densify(_vcat(dep_exprs))
        events = list(fm.events.values())
        self.events = events
        self.E = _vcat([e.symbol for e in events])
        self.known_args = ca.vertcat(self.P, self.E, self.t)

    def free_params(self, expr):
        """Replace bound parameters by expressions of the free ones."""
        if self.dep_syms and isinstance(expr, ca.SX):
            return ca.substitute(expr, self._dep_D, self._dep_E)
        return expr

    # ---------------------------------------------------------------- variables
    def setup_variables(self):
        fm = self.fm
        self.names = list(fm.variables)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.vars = [fm.variables[n] for n in self.names]
        self.sym = [v.symbol for v in self.vars]
        self.V = _vcat(self.sym)
        self.der = {i: v.der for i, v in enumerate(self.vars) if v.is_state}
        self.is_state = [v.is_state for v in self.vars]
        self.parent: dict[int, tuple[int, float, ca.SX | None]] = {}
        self._pending: list[int] = []  # eliminated, not yet substituted into the equations
        self.alias_eq: dict[int, int] = {}  # eliminated variable -> the equation that did it
        self.link: dict[int, int] = {}  # eliminated variable -> its first parent (for messages)
        self.known_via: dict[int, int] = {}  # made known by an alias of this known variable
        # velocity variable -> index of the position it is the derivative of
        self.deriv_pos = {i: self.index[v.derivative_of] for i, v in enumerate(self.vars)
                          if v.derivative_of and v.derivative_of in self.index}
        self.eq_info = list(fm.equations)
        self.Rv = ca.densify(self.free_params(_vcat([e.residual for e in self.eq_info])))
        self.check_symbols(self.Rv)
        self.alive = [True] * self.Rv.numel()

    def check_symbols(self, Rv):
        """Every symbol of every equation must belong to the flat model."""
        foreign = _foreign(Rv, [self.V, _vcat(list(self.der.values())), self.P, self.E, self.t])
        if not foreign:
            return
        rows, cols = ca.jacobian_sparsity(Rv, _vcat(foreign)).get_triplet()
        where = {}
        for r, c in zip(rows, cols):
            where.setdefault(c, r)
        items = [f"'{foreign[c].name()}' in {self.eq_info[r].describe()}" for c, r in sorted(where.items())]
        hint = ""
        if any(foreign[c].name() in self.index for c in where):
            hint = (" (a symbol with a variable's name but created elsewhere; use the symbols of the "
                    "scope passed to equations())")
        raise ModelError("equations use symbols that are not variables, parameters, event times "
                         "or the time of the model: " + self._group(items) + hint
                         + ". Write component equations with the symbols of the scope `x` passed to "
                         "equations(), and parameter values as expressions of system parameters")

    # ---------------------------------------------------------------- aliases
    def find(self, u: int):
        """(root, sign, offset): variable u = sign * root + offset (root KNOWN: u = offset).

        The offset is None when it is zero, to keep alias chains free of arithmetic. The
        path is compressed: the next query of u takes one step."""
        parent = self.parent
        if u not in parent:
            return u, 1.0, None
        r, s, o = parent[u]
        if r not in parent:  # KNOWN is never a key
            return r, s, o
        s, o, r = 1.0, None, u
        while r in parent:
            p, sp, op = parent[r]
            if op is not None:
                term = op if s == 1.0 else -op
                o = term if o is None else o + term
            s *= sp
            r = p
        parent[u] = (r, s, o)
        return r, s, o

    @staticmethod
    def _off(o):
        return _ZERO if o is None else o

    def _rank(self, r):
        if r == KNOWN:
            return (0, 0)
        return (1 if self.is_state[r] else 2, r)

    def _is_zero(self, expr) -> bool:
        """Is an expression of parameters, time and event times zero for all values?"""
        expr = ca.SX(expr)
        if expr.is_zero():
            return True
        if not ca.depends_on(expr, self.known_args):
            return abs(float(ca.DM(ca.evalf(expr)))) < 1e-12
        f = ca.Function("sample", [self.P, self.E, self.t], [expr], {"allow_free": True})
        if f.has_free():
            return False
        for _ in range(3):
            p = self.rng.uniform(0.5, 2.0, self.P.numel())
            e = self.rng.uniform(0.5, 2.0, self.E.numel())
            val = float(f(p, e, self.rng.uniform(0.1, 1.0)))
            if not abs(val) <= 1e-9:
                return False
        return True

    def eliminate_aliases(self):
        """Use equations a = +-b + c, a = c to eliminate variables; iterate to a fixed point."""
        for _round in range(_MAX_ALIAS_ROUNDS):
            idx = [k for k in range(len(self.alive)) if self.alive[k]]
            if not idx or not self.sym:
                return
            Rk = _index(self.Rv, idx)
            J = ca.jacobian(Rk, self.V)
            ders = [d for u, d in self.der.items() if u not in self.parent]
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
            cand = []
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
                    cand.append((r, coeffs))
            if not cand:
                return
            R0 = _split(ca.substitute(Rk[[r for r, _ in cand]], self.V, ca.DM.zeros(self.V.numel())))
            changed = False
            for (r, coeffs), r0 in zip(cand, R0):
                k = idx[r]
                if len(coeffs) == 1:
                    (a, ca_), = coeffs
                    b, k_coef = KNOWN, 0.0
                else:
                    (a, ca_), (b, cb) = coeffs
                    k_coef = -cb / ca_
                c0 = None if r0.is_zero() else (-r0 if ca_ == 1.0 else r0)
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
                    self._pending.append(rb)
                    self.alias_eq[rb] = k
                    self.link[rb] = ra
                    if ra == KNOWN:
                        self.known_via[rb] = a
                else:
                    # ra becomes a child of rb: ra = (k*sb*rb - rest) / sa
                    neg = None if rest is None else (-rest if sa == 1.0 else rest)
                    self.parent[ra] = (rb, 0.0 if rb == KNOWN else k_coef * sb * sa, neg)
                    self._pending.append(ra)
                    self.alias_eq[ra] = k
                    self.link[ra] = rb
                    if rb == KNOWN and b != KNOWN:
                        self.known_via[ra] = b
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

    def _alias_vectors(self, us: list[int], values: ca.SX, pos_of_root) -> ca.SX:
        """sign * root value + offset for each variable in ``us``, as one vector.

        ``values`` holds the value of every root at ``pos_of_root(root)``."""
        vals = ca.vertcat(values, _ZERO)
        zero = vals.numel() - 1
        ridx, sign, off_rows, off_vals = [], [], [], []
        for i, u in enumerate(us):
            r, s, o = self.find(u)
            if r == KNOWN:
                ridx.append(zero)
                sign.append(0.0)
            else:
                ridx.append(pos_of_root(r))
                sign.append(s)
            if o is not None:
                off_rows.append(i)
                off_vals.append(o)
        if not us:
            return ca.SX(0, 1)
        out = ca.DM(sign) * vals[ridx]
        if off_rows:
            out = out + ca.SX(ca.Sparsity.triplet(len(us), 1, off_rows, [0] * len(off_rows)),
                              _vcat(off_vals))
        return ca.densify(out)

    def substitute_aliases(self):
        """Replace the variables eliminated since the last call (and the derivatives of
        eliminated states) in the equations: one substitution for all."""
        elim, self._pending = self._pending, []
        if not elim:
            return
        old = _index(self.V, elim)
        new = self._alias_vectors(elim, self.V, lambda r: r)
        states = [u for u in elim if self.is_state[u]]
        if states:
            old = ca.vertcat(old, _vcat([self.der[u] for u in states]))
            offs = _vcat([self._off(self.find(u)[2]) for u in states])
            d_off = ca.densify(ca.jacobian(offs, self.t))
            sign = []
            base = []
            for u in states:
                r, s, _ = self.find(u)
                sign.append(0.0 if r == KNOWN else s)
                base.append(_ZERO if r == KNOWN else self.der[r])
            new = ca.vertcat(new, ca.DM(sign) * _vcat(base) + d_off)
        self.Rv = ca.substitute(self.Rv, old, ca.densify(new))

    # ---------------------------------------------------------------- structure
    def unknowns(self):
        """Unknown list: der(x) of root states, root algebraics. Build the incidence."""
        self.roots = [u for u in range(len(self.sym)) if u not in self.parent]
        self.col_of = {u: j for j, u in enumerate(self.roots)}
        self.unk_syms: list[ca.SX] = []
        self.unk_var: list[int] = []  # variable index behind each unknown
        self.unk_is_der: list[bool] = []
        for u in self.roots:
            self.unk_syms.append(self.der[u] if self.is_state[u] else self.sym[u])
            self.unk_var.append(u)
            self.unk_is_der.append(self.is_state[u])
        self.eqs = [k for k in range(len(self.alive)) if self.alive[k]]
        res_vec = _index(self.Rv, self.eqs)
        self.res = _split(res_vec)
        self.labels = [self.eq_info[k] for k in self.eqs]
        self.rows = self._incidence(res_vec, _vcat(self.unk_syms), len(self.res))
        self.promoted: list[int] = []
        # (promoted root, equation left without unknown, velocity unknown that needed it)
        self.constrained: list[tuple[int, int, int]] = []
        # velocity roots: the root of an alias set holding a flange velocity -> that member
        self.vel_member: dict[int, int] = {}
        for w in self.deriv_pos:
            r = self.find(w)[0]
            if r != KNOWN and not self.is_state[r]:
                self.vel_member.setdefault(r, w)

    @staticmethod
    def _incidence(res: ca.SX, unk: ca.SX, n: int) -> list[set[int]]:
        if not n:
            return []
        sp = ca.jacobian_sparsity(res, unk) if unk.numel() else ca.Sparsity(n, 0)
        rows: list[set[int]] = [set() for _ in range(n)]
        r_, c_ = sp.get_triplet()
        for r, c in zip(r_, c_):
            rows[r].add(c)
        return rows

    def _members(self) -> dict[int, list[int]]:
        if self._members_cache is None:
            m: dict[int, list[int]] = defaultdict(list)
            for v in range(len(self.sym)):
                if v in self.parent:
                    m[self.find(v)[0]].append(v)
            self._members_cache = m
        return self._members_cache

    def var_label(self, u: int, why: bool = False) -> str:
        """A variable and its aliases, for messages; ``why`` adds the alias equations."""
        name = self.names[u]
        members = self._members().get(u, [])
        if not members:
            return f"'{name}'"
        shown = ", ".join(self.names[v] for v in members[:4]) + (", ..." if len(members) > 4 else "")
        if not why:
            return f"'{name}' (= {shown})"
        eqs = []
        for v in members:
            k = self.alias_eq.get(v)
            if k is not None and self.eq_info[k].describe() not in eqs:
                eqs.append(self.eq_info[k].describe())
        by = f" by {'; '.join(eqs[:3])}" + ("; ..." if len(eqs) > 3 else "") if eqs else ""
        return f"'{name}' (tied to {shown}{by})"

    def unk_label(self, j: int) -> str:
        u = self.unk_var[j]
        if self.unk_is_der[j]:
            return f"der({self.names[u]})"
        return self.var_label(u)

    def _state_vector(self) -> ca.SX:
        return _vcat([self.sym[u] for u in range(len(self.sym))
                      if self.is_state[u] and u not in self.parent])

    def _fixed_by(self, u: int) -> str | None:
        """The equation that first made the alias set of u known (a source or a fixed point)."""
        seen = set()
        while u in self.link and u not in seen:
            seen.add(u)
            if self.link[u] == KNOWN:
                if u in self.known_via:
                    u = self.known_via[u]
                    continue
                return self.eq_info[self.alias_eq[u]].describe()
            u = self.link[u]
        return None

    def _known_text(self, e: int) -> str:
        """For an equation without unknowns: what fixed each of its variables."""
        k = self.eqs[e]
        if k < 0:
            return ""
        res = self.eq_info[k].residual
        parts = []
        for s in (ca.symvar(res) if isinstance(res, ca.SX) else []):
            u = self.index.get(s.name())
            if u is None or u not in self.parent:
                continue
            r, sg, o = self.find(u)
            if r == KNOWN:
                by = self._fixed_by(u)
                value = str(self._off(o))
                if len(value) <= 30:
                    parts.append(f"{self.names[u]} = {value}" + (f", by '{by}'" if by else ""))
                else:
                    parts.append(f"{self.names[u]} fixed by '{by}'" if by else
                                 f"{self.names[u]} = {value}")
            elif self.is_state[r]:
                parts.append(f"{self.names[u]} moves with the state {self.names[r]}")
        return f" [{'; '.join(parts[:4])}]" if parts else ""

    def check_and_match(self):
        n_unk = len(self.unk_syms)
        used = set().union(*self.rows) if self.rows else set()
        self.optional: set[int] = set()
        # equations with no unknown left: identities are dropped, the others over-determine
        empty = [e for e, r in enumerate(self.rows) if not r]
        if empty:
            bad_eq = self._nonzero_rows([self.res[e] for e in empty], self._state_vector())
            conflicting = [empty[i] for i in bad_eq]
            if conflicting:
                self._raise_conflicting(conflicting, used)
            self._drop_rows(set(empty))
        # positions whose velocity is used but that appear in no equation become states
        vel_of_pos: dict[int, int] = {}
        for rv, w in self.vel_member.items():
            j = self.col_of[rv]
            if j not in used:
                continue
            rp = self.find(self.deriv_pos[w])[0]
            if rp != KNOWN and not self.is_state[rp]:
                vel_of_pos.setdefault(rp, j)
        bad, integrate = [], []
        for j in range(n_unk):
            if j in used:
                continue
            u = self.unk_var[j]
            if not self.unk_is_der[j] and u in self.vel_member:
                self.optional.add(j)
            elif not self.unk_is_der[j] and u in vel_of_pos:
                integrate.append(vel_of_pos[u])
            elif self.unk_is_der[j]:
                bad.append(f"state '{self.names[u]}' has no equation for its derivative")
            else:
                bad.append(f"unknown {self.var_label(u, why=True)} appears in no equation")
        if bad:
            n_unk_needed = n_unk - len(self.optional)
            what = "under-determined" if len(self.res) < n_unk_needed else "not well posed"
            raise WellPosednessError(f"the system is {what}{self._count_text()}: "
                                     + self._group(bad))
        for j in integrate:
            if j not in self.d_added:
                self.add_derivative_equation(j)
        if self.constrained:
            self._raise_constrained()
        # add v = ds/dt where an undefined flange velocity is needed
        while True:
            m = structure.match(self.rows, len(self.unk_syms))
            free_unk = [j for j in m.unmatched_unknowns if j not in self.optional]
            if not free_unk:
                break
            cols = structure.columns(self.rows, len(self.unk_syms))
            picks, seen = [], set()
            for u0 in free_unk:
                reach, _ = structure.reach_from_unknowns(cols, m, [u0])
                if reach & seen:
                    continue  # shares its alternating tree with an earlier pick: next round
                seen |= reach
                cands = [j for j in sorted(reach) if j not in self.optional and not self.unk_is_der[j]
                         and self.unk_var[j] in self.vel_member and j not in self.d_added]
                if cands:
                    picks.append(cands[0])
            if not picks:
                break
            for j in picks:
                self.add_derivative_equation(j)
            if self.constrained:
                self._raise_constrained()
        self.matching = m
        self.report_structure(m)

    def _drop_rows(self, drop: set[int]):
        keep = [e for e in range(len(self.res)) if e not in drop]
        self.res = [self.res[e] for e in keep]
        self.labels = [self.labels[e] for e in keep]
        self.eqs = [self.eqs[e] for e in keep]
        self.rows = [self.rows[e] for e in keep]

    def _raise_conflicting(self, conflicting: list[int], used: set[int]):
        eq_text = [self.labels[e].describe() + self._known_text(e) for e in conflicting]
        unused = [self.unk_label(j) for j in range(len(self.unk_syms)) if j not in used
                  and not (not self.unk_is_der[j] and self.unk_var[j] in self.vel_member)]
        more = ""
        if unused:
            more = (f"; and these unknowns appear in no equation, so nothing determines them: "
                    f"{self._group(unused)}")
        raise WellPosednessError(
            f"the system is over-determined{self._count_text()}: {len(conflicting)} equation(s) "
            f"involve no unknown and do not hold for all parameter values: "
            f"{self._group(eq_text)}{more}. Is a variable given twice, or a position imposed "
            "on two sides (two fixed points or sources on one node)?")

    def _raise_constrained(self):
        r, e, j = self.constrained[0]
        users = [self.labels[k].describe() for k, row in enumerate(self.rows)
                 if j in row and self.eqs[k] >= 0]
        raise StructuralSingularityError(
            f"the velocity of '{self.names[r]}' is needed"
            + (f" (by {self._group(users)})" if users else "")
            + f", but its position is fixed by the equation {self.labels[e].describe()}: "
            "the velocity would be the time derivative of that equation, and cedecouple does "
            "not differentiate equations (index reduction). Give the node a mass, or connect "
            "a component that defines its velocity")

    def add_derivative_equation(self, j: int):
        """Equation v = ds/dt for the flange velocity behind unknown j."""
        rv = self.unk_var[j]
        w = self.vel_member[rv]
        p = self.deriv_pos[w]
        rs, ss, os_ = self.find(p)
        dt_off = ca.jacobian(self._off(os_), self.t)
        row = {j}
        if rs == KNOWN:
            d = dt_off
        else:
            if not self.is_state[rs]:
                self.promote(rs, j)
            d = (self.der[rs] if ss == 1.0 else -self.der[rs]) + dt_off
            row.add(self.col_of[rs])
        res = self.alias_expr(w) - d
        self.d_added.add(j)
        self.res.append(res)
        self.labels.append(FlatEquation(res, self.vars[w].owner or "connection",
                                        f"{self.names[w]} = d/dt {self.names[p]}"))
        self.eqs.append(-1)
        self.rows.append(row)

    def promote(self, r: int, j_vel: int):
        """Make the algebraic root r a state (massless node whose velocity, unknown j_vel,
        is needed)."""
        j_old = self.col_of[r]
        self.is_state[r] = True
        self.der[r] = ca.SX.sym(f"der({self.names[r]})")
        self.promoted.append(r)
        # the old unknown column becomes a known state; its derivative is a new unknown
        self.unk_syms[j_old] = self.der[r]
        self.unk_is_der[j_old] = True
        for e, row in enumerate(self.rows):  # no equation holds the new derivative symbol yet
            if j_old in row:
                row.discard(j_old)
                if not row:
                    self.constrained.append((r, e, j_vel))

    def _count_text(self) -> str:
        n_eq = len(self.res)
        n_unk = len(self.unk_syms) - len(getattr(self, "optional", ()))
        return f" ({n_eq} equations for {n_unk} unknowns after alias elimination)"

    @staticmethod
    def _group(items: list[str], total: int | None = None) -> str:
        total = len(items) if total is None else total
        shown = items[:12]
        return "; ".join(shown) + (f"; ... ({total - len(shown)} more)" if total > len(shown) else "")

    def report_structure(self, m):
        free_unk = [j for j in m.unmatched_unknowns if j not in self.optional]
        # unmatched equations may be redundant (consistent duplicates, e.g. two rigidly
        # joined masses); decided after solving the rest
        self.redundant_candidates = list(m.unmatched_equations)
        if free_unk:
            under_u, under_e = structure.underdetermined(self.rows, len(self.unk_syms), m)
            under_u -= self.optional
            su, se = sorted(under_u), sorted(under_e)
            unk = [self.unk_label(j) for j in su[:12]]
            eqs = [self.labels[e].describe() for e in se[:12]]
            n_needed = len(self.unk_syms) - len(self.optional)
            cls = StructuralSingularityError if len(self.res) >= n_needed else WellPosednessError
            what = "structurally singular" if cls is StructuralSingularityError else "under-determined"
            promoted = ""
            if self.promoted:
                promoted = (". Positions made states because their velocity is needed: "
                            + ", ".join(f"'{self.names[r]}'" for r in self.promoted[:6]))
            raise cls(f"the system is {what}{self._count_text()}: "
                      f"{len(free_unk)} more equation(s) needed to determine the unknowns "
                      f"{self._group(unk, len(su))}"
                      + (f". Equations involved: {self._group(eqs, len(se))}" if eqs else "")
                      + promoted
                      + ". Is a port left unconnected, or a source or mass missing?")

    # ---------------------------------------------------------------- solving
    def solve(self):
        m = self.matching
        unk_of = m.unk_of
        matched = [e for e in range(len(self.res)) if unk_of[e] >= 0]
        blocks = structure.blt(self.rows, m, matched)
        self._res_vec = _vcat(self.res)
        self._unk_vec = _vcat(self.unk_syms)
        # level of a block: one more than the deepest block it depends on
        block_of_unk: dict[int, int] = {}
        levels: dict[int, list[int]] = defaultdict(list)
        level_of: list[int] = []
        for b, block in enumerate(blocks):
            lv = 0
            for e in block:
                for k in self.rows[e]:
                    bb = block_of_unk.get(k)
                    if bb is not None:
                        lv = max(lv, level_of[bb] + 1)
            level_of.append(lv)
            levels[lv].append(b)
            for e in block:
                block_of_unk[int(unk_of[e])] = b
        order_k: list[int] = []  # solved unknowns, dependencies first
        order_x: list[ca.SX] = []  # vectors of their solutions, in terms of earlier unknowns
        alg: list[tuple[int, int]] = []  # (unknown, equation) pairs kept as algebraic states
        for lv in sorted(levels):
            scalar = [blocks[b][0] for b in levels[lv] if len(blocks[b]) == 1]
            if scalar:
                self._solve_scalars(scalar, order_k, order_x, alg)
            for b in levels[lv]:
                if len(blocks[b]) > 1:
                    self._solve_block(blocks[b], order_k, order_x, alg)
        self.alg_syms = [self.unk_syms[k] for k, _ in alg]
        self.alg_start = [0.0 if self.unk_is_der[k] else self.vars[self.unk_var[k]].start
                          for k, _ in alg]
        alg_res = _index(self._res_vec, [e for _, e in alg])
        red = _index(self._res_vec, self.redundant_candidates)
        # resolve the solutions into each other: explicit in states, algebraic states,
        # parameters, event times and time
        if order_k:
            vdef, ex = ca.substitute_inplace([_index(self._unk_vec, order_k)], [ca.vertcat(*order_x)],
                                             [alg_res, red], False)
            self.sol_vec = vdef[0]
            alg_res, red = ex
        else:
            self.sol_vec = ca.SX(0, 1)
        self.sol_pos = {k: i for i, k in enumerate(order_k)}
        self.alg_pos = {k: i for i, (k, _) in enumerate(alg)}
        self.alg_res = alg_res
        self.Zalg = _vcat(self.alg_syms)
        self.check_redundant(_split(red))

    def solved_vector(self, ks: list[int]) -> ca.SX:
        """The solutions of unknowns ks (algebraic states stand for themselves)."""
        src = ca.vertcat(self.sol_vec, self.Zalg)
        n = self.sol_vec.numel()
        return _index(src, [self.sol_pos[k] if k in self.sol_pos else n + self.alg_pos[k] for k in ks])

    def _solve_scalars(self, eqs: list[int], order_k, order_x, alg):
        """One BLT level of single-equation blocks: independent of each other, solved at once."""
        ks = [int(self.matching.unk_of[e]) for e in eqs]
        res = _index(self._res_vec, eqs)
        U = _index(self._unk_vec, ks)
        dg = ca.diag(ca.jacobian(res, U))  # each equation holds only its own unknown of U
        present = set(dg.sparsity().row())
        for i, e in enumerate(eqs):
            if i not in present:
                self._singular([e], [ks[i]])
        dg = ca.densify(dg)
        if self.max_linear_block >= 1:
            nonlin = set(ca.jacobian_sparsity(dg, U).get_triplet()[0])
        else:
            nonlin = set(range(len(eqs)))
        lin = [i for i in range(len(eqs)) if i not in nonlin]
        if lin:
            r_lin, U_lin, d_lin = (res, U, dg) if len(lin) == len(eqs) else (res[lin], U[lin], dg[lin])
            r0 = ca.substitute(r_lin, U_lin, ca.DM.zeros(len(lin)))
            order_k.extend(ks[i] for i in lin)
            order_x.append(-r0 / d_lin)
        for i in sorted(nonlin):
            alg.append((ks[i], eqs[i]))

    def _solve_block(self, block: list[int], order_k, order_x, alg):
        unks = [int(self.matching.unk_of[e]) for e in block]
        res = _index(self._res_vec, block)
        U = _index(self._unk_vec, unks)
        J = ca.jacobian(res, U)
        if not ca.depends_on(J, U) and len(unks) <= self.max_linear_block:
            if ca.sprank(J.sparsity()) < len(unks) or self._always_singular(J):
                self._singular(block, unks)
            r0 = ca.substitute(res, U, ca.DM.zeros(len(unks)))
            order_k.extend(unks)
            order_x.append(ca.solve(J, -r0))
        else:
            alg.extend(zip(unks, block))

    def _always_singular(self, J: ca.SX) -> bool:
        """Is the square matrix J (of knowns and earlier unknowns) rank deficient at
        three random points? (Then it is singular whatever the values.)"""
        n = J.size1()
        syms = ca.symvar(J)
        if not syms:
            return np.linalg.matrix_rank(np.array(ca.DM(ca.evalf(J)))) < n
        f = ca.Function("block_jacobian", [_vcat(syms)], [ca.densify(J)])
        for _ in range(3):
            Jn = np.array(f(self.rng.uniform(0.5, 2.0, len(syms))))
            if not np.all(np.isfinite(Jn)) or np.linalg.matrix_rank(Jn) == n:
                return False
        return True

    def _singular(self, block, unks):
        eqs = "; ".join(self.labels[e].describe() for e in block)
        unk = ", ".join(self.unk_label(k) for k in unks)
        what = "the unknown cancels out" if len(unks) == 1 else \
            "they are not independent (their Jacobian is singular for all values)"
        raise StructuralSingularityError(f"the equations {eqs} cannot be solved for {unk}: {what}")

    def _nonzero_rows(self, exprs: list, X: ca.SX, Z: ca.SX | None = None) -> list[int]:
        """Indices of the expressions (of P, E, t, X, Z) that are not zero for all values.

        Decided on three random samples; an expression holding any other symbol (an
        unknown) is not an identity."""
        Z = ca.SX(0, 1) if Z is None else Z
        test = [i for i, e in enumerate(exprs) if not ca.SX(e).is_zero()]
        if not test:
            return []
        vec = _vcat([ca.SX(exprs[i]) for i in test])
        args = [self.P, self.E, ca.SX(self.t), X, Z]
        free = _foreign(vec, args)
        if free:
            free_rows = set(ca.jacobian_sparsity(vec, _vcat(free)).get_triplet()[0])
            out = [test[n] for n in sorted(free_rows)]
            keep = [test[n] for n in range(len(test)) if n not in free_rows]
            sub = self._nonzero_rows([exprs[i] for i in keep], X, Z)
            return sorted(out + [keep[i] for i in sub])
        f = ca.Function("identity_check", args, [vec])
        nonzero = np.zeros(len(test), dtype=bool)
        finite = np.zeros(len(test), dtype=bool)
        for _ in range(3):
            vals = [self.rng.uniform(0.5, 2.0, a.numel()) for a in args]
            vals[2] = self.rng.uniform(0.1, 1.0)
            v = np.asarray(f(*vals)).ravel()
            ok = np.isfinite(v)
            finite |= ok
            nonzero |= ok & (np.abs(np.where(ok, v, 0.0)) > 1e-9)
        return [test[n] for n in range(len(test)) if nonzero[n] or not finite[n]]

    def check_redundant(self, red):
        bad = [self.redundant_candidates[i] for i in self._nonzero_rows(red, self.X, self.Zalg)]
        if bad:
            m = self.matching
            eqs, unks = structure.overdetermined(self.rows, len(self.unk_syms), m, bad)
            se, su = sorted(eqs), sorted(unks)
            eq_text = [self.labels[e].describe() for e in se[:12]]
            unk_text = [self.unk_label(j) for j in su[:12]]
            raise WellPosednessError(
                f"the system is over-determined{self._count_text()}: {len(bad)} equation(s) too "
                f"many. These equations over-determine their unknowns: {self._group(eq_text, len(se))}"
                + (f"; unknowns involved: {self._group(unk_text, len(su))}" if unk_text else
                   "; they involve no unknown at all")
                + ". Is a variable given twice, or a position imposed on two sides?")

    # ---------------------------------------------------------------- generate
    def states(self):
        self.state_vars = [u for u in self.roots if self.is_state[u]]
        self.X = _vcat([self.sym[u] for u in self.state_vars])

    @staticmethod
    def _check_free(what: str, names: list[str], vec: ca.SX, args) -> None:
        """Generated expressions may only depend on the function inputs."""
        foreign = _foreign(vec, args)
        if not foreign:
            return
        rows = sorted(set(ca.jacobian_sparsity(vec, _vcat(foreign)).get_triplet()[0]))
        shown = ", ".join(f"'{names[r]}'" for r in rows[:6])
        raise ModelError(f"{what} {shown} depend(s) on {', '.join(sorted({s.name() for s in foreign})[:6])}, "
                         "which the model cannot compute (not a variable, parameter, event time "
                         "or the time)")

    def build(self) -> Model:
        fm = self.fm
        n_var = len(self.sym)
        ode_v = self.solved_vector([self.col_of[u] for u in self.state_vars])
        Zalg = self.Zalg
        alg_v = self.alg_res
        # the value of every root: states stand for themselves, the others are solved,
        # optional flange velocities follow by the chain rule
        opt = sorted(self.optional)
        opt_vals: list[ca.SX] = []
        if opt:
            state_pos = {u: i for i, u in enumerate(self.state_vars)}
            d_parts, alg_pos, alg_k = [], [], []
            for n, j in enumerate(opt):
                w = self.vel_member[self.unk_var[j]]
                rs, ss, os_ = self.find(self.deriv_pos[w])
                d = ca.jacobian(self._off(os_), self.t)
                if rs != KNOWN:
                    if self.is_state[rs]:
                        d = d + (ode_v[state_pos[rs]] if ss == 1.0 else -ode_v[state_pos[rs]])
                    else:
                        alg_pos.append((n, ss))
                        alg_k.append(self.col_of[rs])
                d_parts.append(d)
            if alg_k:
                S = self.solved_vector(alg_k)
                dS = ca.jtimes(S, self.X, ode_v) + ca.jacobian(S, self.t)
                if Zalg.numel() and ca.depends_on(S, Zalg):
                    # dz/dt from the time derivative of the algebraic equations g = 0
                    g = self.alg_res
                    zdot = -ca.solve(ca.jacobian(g, Zalg),
                                     ca.jtimes(g, self.X, ode_v) + ca.jacobian(g, self.t))
                    dS = dS + ca.jtimes(S, Zalg, zdot)
                dS = _split(dS)
                for (n, ss), ds in zip(alg_pos, dS):
                    d_parts[n] = d_parts[n] + (ds if ss == 1.0 else -ds)
            for j, d in zip(opt, d_parts):
                _, sw, ow = self.find(self.vel_member[self.unk_var[j]])  # member = sw * root + ow
                val = d if ow is None else d - ow
                opt_vals.append(val if sw == 1.0 else -val)
        # one source vector: [variables; solutions; algebraic states; optional velocities]
        n_sol = self.sol_vec.numel()
        n_alg = Zalg.numel()
        src = ca.vertcat(self.V, self.sol_vec, Zalg, _vcat(opt_vals))
        opt_pos = {j: n for n, j in enumerate(opt)}
        pos: dict[int, int] = {}
        for j, u in enumerate(self.unk_var):
            if self.is_state[u]:
                pos[u] = u
            elif j in opt_pos:
                pos[u] = n_var + n_sol + n_alg + opt_pos[j]
            elif j in self.sol_pos:
                pos[u] = n_var + self.sol_pos[j]
            else:
                pos[u] = n_var + n_sol + self.alg_pos[j]
        allv = self._alias_vectors(list(range(n_var)), src, pos.__getitem__)
        # outputs declared on the system (expressions of flat variable symbols)
        out_names = list(fm.outputs)
        outs = ca.SX(0, 1)
        if out_names:
            done: dict = {}
            out_list = []
            for n in out_names:
                expr = self.free_params(self.output_expr(n, fm.outputs[n], done))
                done[n] = expr
                out_list.append(expr)
            outs = ca.substitute(_vcat(out_list), self.V, allv)
        # conditions, in this order: events, invariants, switches
        cond = [e.condition for e in self.events] + [expr for _, _, expr in fm.invariants]
        cond += [expr for _, expr, _ in fm.switches]
        cond_names = [e.name for e in self.events] + [f"{o}: {msg}" for o, msg, _ in fm.invariants]
        cond_names += [name for name, _, _ in fm.switches]
        cond_v = ca.substitute(self.free_params(_vcat([ca.SX(c) for c in cond])), self.V, allv) \
            if cond else ca.SX(0, 1)
        tev = [ca.SX(te) for _, te in fm.time_events]
        tev_v = ca.substitute(self.free_params(_vcat(tev)), self.V, allv) if tev else ca.SX(0, 1)
        if tev and ca.depends_on(tev_v, ca.vertcat(self.X, Zalg, self.t)):
            raise ModelError("a time event depends on a variable; it may depend only on "
                             "parameters and event times")
        x0 = self.free_params(self._start_vector([self.vars[u].start for u in self.state_vars]))
        z0 = self.free_params(self._start_vector(self.alg_start))
        args = [self.t, self.X, Zalg, self.P, self.E]
        self._check_free("output", out_names, outs, args)
        self._check_free("condition", cond_names, cond_v, args)
        self._check_free("time event", [n for n, _ in fm.time_events], tev_v, [self.P, self.E])
        self._check_free("start value of", [self.names[u] for u in self.state_vars], x0, [self.P])
        self._check_free("start value of", [str(z) for z in self.alg_syms], z0, [self.P])
        return Model(
            name=fm.name, fm=fm, t=self.t, X=self.X, Z=Zalg, P=self.P, E=self.E,
            ode=ode_v, alg=alg_v,
            state_names=[self.names[u] for u in self.state_vars],
            alg_names=[str(s) for s in self.alg_syms],
            var_names=self.names, var_exprs=allv,
            out_names=out_names, out_exprs=outs,
            conditions=cond_v, time_events=tev_v,
            x0=x0, z0=z0,
            free_params=self.free, dep_params=self.dep,
            dep_exprs=_vcat(self.dep_exprs),
            events=self.events, jit=self.jit,
            merged=[self.names[u] for u in range(n_var) if self.is_state[u] and u in self.parent],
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

    @staticmethod
    def _start_vector(starts) -> ca.SX:
        consts: dict[float, ca.SX] = {}
        items = []
        for s in starts:
            if isinstance(s, ca.SX):
                items.append(s)
            else:
                v = float(s)
                if v not in consts:
                    consts[v] = ca.SX(v)
                items.append(consts[v])
        return _vcat(items)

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
            raise ModelError(f"unknown compile option '{key}'." + suggest(key, COMPILE_OPTIONS)
                             + f" Options: {', '.join(COMPILE_OPTIONS)}")
    with gc_paused():
        return _Compiler(fm, **options).run()
