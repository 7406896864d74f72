"""Alias elimination: equations ``a = +-b + c`` remove variables before matching.

Every equation of the form ``a = +-b + c`` (or ``a = c``) where ``c`` is known
(parameters, time, event times) is used to eliminate a variable. The eliminated
variables form a forest: :meth:`AliasElimination.find` gives each variable as
``sign * root + offset``, the root being ``KNOWN`` for a variable fixed by the knowns.
States tied rigidly together (two masses connected directly) merge into one state; a
state tied to a known expression stops being a state.

Builds on :class:`~cedecouple.compiler.knowns.Knowns`; used by
:class:`~cedecouple.compiler.wellposed.StructuralAnalysis`.
"""

from __future__ import annotations

from collections import defaultdict

import casadi as ca
import numpy as np

from .knowns import Knowns
from .sxvectors import _index, _split, _vcat

__all__ = ["AliasElimination", "KNOWN"]

KNOWN = -1
_ZERO = ca.SX(0)  # shared constant (SX values are immutable)
_MAX_ALIAS_ROUNDS = 50


def _lin(a, ka, b, kb, c):
    """a + ka*b + kb*c for optional (None = zero) SX terms and unit coefficients."""
    out = a
    for coef, term in ((ka, b), (kb, c)):
        if term is None or coef == 0.0:
            continue
        t = term if coef == 1.0 else -term
        out = t if out is None else out + t
    return out


class AliasElimination(Knowns):
    """Step 2 of :mod:`cedecouple.compiler.pipeline`: the variable table and the alias forest."""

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
        self.alive = [True] * self.Rv.numel()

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
