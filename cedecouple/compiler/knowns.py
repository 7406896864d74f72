"""Stage 1: the knowns of a flat model, and identities decided by sampling them.

The knowns are the free parameters, the discrete variables (event times, modes) and the
time. Bound parameters are
resolved into expressions of the free ones (:func:`resolve_knowns` gives a
:class:`Knowns` record). Whether an expression of the knowns vanishes for all values is
decided on random samples by :class:`Identities` (one seeded generator for the whole
compilation, so a model always compiles the same way).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import ModelError
from .flatten import FlatEvent, FlatModel, FlatParameter
from .sxvectors import _foreign, _vcat

__all__ = ["Knowns", "resolve_knowns", "Identities"]


@dataclass
class Knowns:
    """What every compiled function takes as input besides the unknowns."""

    time: ca.SX
    """The time symbol t [s] (1 x 1)."""
    free_parameters: list[FlatParameter]
    """Parameters with a value of their own, in the order of ``parameters``."""
    parameters: ca.SX
    """Symbols of the free parameters (n_p x 1): the input ``p`` of the model."""
    bound_parameters: list[FlatParameter]
    """Parameters bound to an expression of others (a mass set to ``2 * m``)."""
    bound_symbols: ca.SX
    """Symbols of the bound parameters (n_b x 1), in the order of ``bound_parameters``."""
    bound_values: ca.SX
    """Their values as dense expressions of the free parameters only (n_b x 1)."""
    events: list[FlatEvent]
    """The once-firing state events, in the order of ``event_times``."""
    event_times: ca.SX
    """Symbols of the discrete variables (n_e x 1), the input ``e`` of the model: the
    event times [s] (``Event.NOT_FIRED`` until the event fires), then the modes."""
    modes: list = field(default_factory=list)
    """The discrete modes (:class:`~cedecouple.compiler.modes.FlatMode`), after the
    events in ``event_times``."""

    @property
    def symbols(self) -> ca.SX:
        """Every known symbol: ``[parameters; event_times; time]``."""
        return ca.vertcat(self.parameters, self.event_times, self.time)

    def in_free_parameters(self, expr):
        """``expr`` with the bound parameters replaced by expressions of the free ones."""
        if self.bound_parameters and isinstance(expr, ca.SX):
            return ca.substitute(expr, self.bound_symbols, self.bound_values)
        return expr


def resolve_knowns(fm: FlatModel) -> Knowns:
    """The knowns of ``fm``; bound parameters resolved into expressions of the free ones.

    Raises :class:`ModelError` naming the parameters bound to each other in a cycle."""
    free = [p for p in fm.parameters.values() if p.is_free]
    bound = [p for p in fm.parameters.values() if not p.is_free]
    bound_syms, bound_exprs = [], []
    for p in bound:
        e = p.expr
        if bound_syms:
            e = ca.substitute(e, _vcat(bound_syms), ca.densify(_vcat(bound_exprs)))
        bound_syms.append(p.symbol)
        bound_exprs.append(e)
    # a later bound parameter may be referred to by an earlier one: iterate
    for _ in range(len(bound)):
        if not bound_syms:
            break
        syms = _vcat(bound_syms)
        exprs = _vcat(bound_exprs)
        if not ca.depends_on(exprs, syms):
            break
        exprs = ca.substitute(exprs, syms, exprs)
        bound_exprs = ca.vertsplit(exprs)
    else:
        if bound_syms and ca.depends_on(_vcat(bound_exprs), _vcat(bound_syms)):
            names = ", ".join(p.name for p in bound)
            raise ModelError(f"parameters bound in a cycle: {names}")
    events = list(fm.events.values())
    return Knowns(
        time=fm.time, free_parameters=free, parameters=_vcat([p.symbol for p in free]),
        bound_parameters=bound, bound_symbols=_vcat(bound_syms),
        bound_values=ca.densify(_vcat(bound_exprs)),
        events=events, event_times=_vcat([e.symbol for e in events]
                                         + [md.symbol for md in fm.modes.values()]),
        modes=list(fm.modes.values()))


class Identities:
    """Decides on random samples whether expressions of the knowns (and of given
    unknowns) vanish for all values.

    One seeded generator serves the whole compilation (alias elimination, the checks of
    equations without unknowns, the singularity test of linear blocks), so a model
    always compiles the same way: share one instance between the stages, in order."""

    def __init__(self, knowns: Knowns, seed: int = 12345):
        self.knowns = knowns
        self.rng = np.random.default_rng(seed)
        self._known_symbols = knowns.symbols

    def is_zero(self, expr) -> bool:
        """Is an expression of parameters, time and event times zero for all values?"""
        kn = self.knowns
        expr = ca.SX(expr)
        if expr.is_zero():
            return True
        if not ca.depends_on(expr, self._known_symbols):
            return abs(float(ca.DM(ca.evalf(expr)))) < 1e-12
        f = ca.Function("sample", [kn.parameters, kn.event_times, kn.time], [expr], {"allow_free": True})
        if f.has_free():
            return False
        for _ in range(3):
            p = self.rng.uniform(0.5, 2.0, kn.parameters.numel())
            e = self.rng.uniform(0.5, 2.0, kn.event_times.numel())
            val = float(f(p, e, self.rng.uniform(0.1, 1.0)))
            if not abs(val) <= 1e-9:
                return False
        return True

    def nonzero_rows(self, exprs: list, X: ca.SX, Z: ca.SX | None = None) -> list[int]:
        """Indices of the expressions (of the knowns, X, Z) that are not zero for all values.

        Decided on three random samples; an expression holding any other symbol (an
        unknown) is not an identity."""
        kn = self.knowns
        Z = ca.SX(0, 1) if Z is None else Z
        test = [i for i, e in enumerate(exprs) if not ca.SX(e).is_zero()]
        if not test:
            return []
        vec = _vcat([ca.SX(exprs[i]) for i in test])
        args = [kn.parameters, kn.event_times, ca.SX(kn.time), X, Z]
        free = _foreign(vec, args)
        if free:
            free_rows = set(ca.jacobian_sparsity(vec, _vcat(free)).get_triplet()[0])
            out = [test[n] for n in sorted(free_rows)]
            keep = [test[n] for n in range(len(test)) if n not in free_rows]
            sub = self.nonzero_rows([exprs[i] for i in keep], X, Z)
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

    def always_singular(self, J: ca.SX) -> bool:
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
