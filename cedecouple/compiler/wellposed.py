"""Structural analysis of the equations left after alias elimination, and its messages.

The unknowns are the derivatives of the root states and the root algebraic variables.
A flange velocity that no component defines gets ``v = ds/dt``, with ``ds/dt`` from the
state derivatives or from differentiating a known expression of time (a position
source), or, for a massless node or a flange whose position no equation uses, by making
its position a state. A maximum matching then finds the equations left without an
unknown and the under- and over-determined subsets, reported by component and variable
(with the aliases that tied the variables together).

Builds on :class:`~cedecouple.compiler.aliases.AliasElimination`; used by
:class:`~cedecouple.compiler.codegen.CodeGenerator`.
"""

from __future__ import annotations

from collections import defaultdict

import casadi as ca

from . import structure
from .aliases import KNOWN, AliasElimination
from ..errors import ModelError, StructuralSingularityError, WellPosednessError
from .flatten import FlatEquation
from .sxvectors import _foreign, _index, _split, _vcat

__all__ = ["StructuralAnalysis"]


class StructuralAnalysis(AliasElimination):
    """Step 3 of :mod:`cedecouple.compiler.pipeline`: unknowns, matching, states, well-posedness."""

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
        self.d_added: set[int] = set()  # unknowns given an equation v = ds/dt
        self._members_cache = None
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

    def states(self):
        self.state_vars = [u for u in self.roots if self.is_state[u]]
        self.X = _vcat([self.sym[u] for u in self.state_vars])

    def _singular(self, block, unks):
        eqs = "; ".join(self.labels[e].describe() for e in block)
        unk = ", ".join(self.unk_label(k) for k in unks)
        what = "the unknown cancels out" if len(unks) == 1 else \
            "they are not independent (their Jacobian is singular for all values)"
        raise StructuralSingularityError(f"the equations {eqs} cannot be solved for {unk}: {what}")

    def check_redundant(self, red, Zalg: ca.SX):
        bad = [self.redundant_candidates[i] for i in self._nonzero_rows(red, self.X, Zalg)]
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
