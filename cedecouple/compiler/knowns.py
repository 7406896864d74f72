"""The knowns of a flat model, and identities decided by sampling them.

The knowns are the free parameters, the event times and the time. Bound parameters are
resolved into expressions of the free ones (:meth:`Knowns.parameters`,
:meth:`Knowns.free_params`). Whether an expression of the knowns vanishes for all values
is decided on random samples (one seeded generator for the whole compilation, so a
model always compiles the same way).

Base of the compiler stages: :class:`~cedecouple.compiler.aliases.AliasElimination` builds on it.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import ModelError
from .flatten import FlatModel
from .sxvectors import _foreign, _vcat

__all__ = ["Knowns"]


class Knowns:
    """Step 1 of :mod:`cedecouple.compiler.pipeline`: parameters, event times, time."""

    def __init__(self, fm: FlatModel):
        self.fm = fm
        self.t = fm.time
        self.rng = np.random.default_rng(12345)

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
