"""The alias forest: variables tied by equations ``a = +-b + c`` (``c`` known).

An :class:`AliasForest` holds every eliminated variable as ``sign * root + offset``, the
root being another variable or :data:`KNOWN` (a variable fixed by the knowns: the
parameters, the time, the event times). Relating two variables (:meth:`AliasForest.relate`)
merges their trees, or finds the relation redundant, contradicting, or an ordinary
equation (it fixes the root). States are preferred as roots, so states tied rigidly
together (two masses connected directly) merge into one state; a state tied to a known
expression stops being a state. The class knows nothing of equations beyond their
number; :mod:`cedecouple.compiler.elimination` finds the alias equations.
"""

from __future__ import annotations

import enum
from collections import defaultdict, deque
from typing import Callable

import casadi as ca

from .sxvectors import _vcat

__all__ = ["AliasForest", "AliasOutcome", "KNOWN"]

KNOWN = -1
"""The root of the variables fixed by the knowns (``u = offset``)."""
_ZERO = ca.SX(0)  # shared constant (SX values are immutable)


class AliasOutcome(enum.Enum):
    """What :meth:`AliasForest.relate` made of a relation."""

    MERGED = "merged"
    """The two trees became one: the relation eliminated a variable."""
    REDUNDANT = "redundant"
    """Earlier relations imply it (a closed loop that holds)."""
    CONTRADICTION = "contradiction"
    """A closed loop that does not hold: the offsets differ (two fixed points at
    different positions), whatever the values of the knowns; the equation stays."""
    FIXES_ROOT = "fixes root"
    """A loop with opposite signs (a = b and a = -b): it determines the root, so it is
    an ordinary equation and stays."""


def _lin(a, ka, b, kb, c):
    """a + ka*b + kb*c for optional (None = zero) SX terms and unit coefficients."""
    out = a
    for coef, term in ((ka, b), (kb, c)):
        if term is None or coef == 0.0:
            continue
        t = term if coef == 1.0 else -term
        out = t if out is None else out + t
    return out


class AliasForest:
    """Variables 0..n-1 as ``sign * root + offset`` (sign +-1, offset an SX of the knowns).

    ``prefer_as_root[u]`` (states) makes u win over other variables as a root, except
    that a state in ``follows`` yields to the other states, then the lower index;
    :data:`KNOWN` wins over every variable. ``is_zero(expr)`` decides whether
    an offset vanishes for all values of the knowns (used only for closed loops).
    """

    def __init__(self, prefer_as_root: list[bool], is_zero: Callable[[ca.SX], bool],
                 follows: set[int] = frozenset()):
        self.prefer_as_root = list(prefer_as_root)
        self.follows = set(follows)  # states that yield to other states as roots
        self.is_zero = is_zero
        self.parent: dict[int, tuple[int, float, ca.SX | None]] = {}
        """Eliminated u -> (parent, sign, offset): u = sign * parent + offset (None: 0);
        path-compressed by :meth:`find`."""
        self.equation_of: dict[int, int] = {}
        """Eliminated u -> the number of the equation that eliminated it."""
        self.first_parent: dict[int, int] = {}
        """Eliminated u -> the root it was first tied to (for messages: the chain of ties)."""
        self.known_via: dict[int, int] = {}
        """u fixed by tying it to this variable that was already fixed (for messages)."""
        self.ties: list[tuple[int, int, int]] = []
        """(a, b, equation) of every relation that merged two trees (b may be KNOWN):
        a spanning forest of the relations, for :meth:`loop`."""
        self.pending: list[int] = []
        """Eliminated, not yet substituted into the equations (:meth:`take_pending`)."""
        self._members: dict[int, list[int]] | None = None

    def __contains__(self, u: int) -> bool:
        """Is u eliminated (not a root)?"""
        return u in self.parent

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

    def offset(self, u: int) -> ca.SX:
        """The offset of u to its root (an SX zero when there is none)."""
        o = self.find(u)[2]
        return _ZERO if o is None else o

    def _rank(self, r):
        if r == KNOWN:
            return (0, 0)
        if not self.prefer_as_root[r]:
            return (2, r)
        return (1.5 if r in self.follows else 1, r)

    def relate(self, a: int, k: float, b: int, c: ca.SX | None, equation: int) -> AliasOutcome:
        """Record ``a = k * b + c`` (k = +-1; b = KNOWN with k = 0 for ``a = c``), the
        relation given by equation number ``equation``. ``c`` None means zero."""
        ra, sa, oa = self.find(a)
        if b == KNOWN:
            rb, sb, ob = KNOWN, 1.0, None
        else:
            rb, sb, ob = self.find(b)
        # sa*ra + oa = k*(sb*rb + ob) + c
        rest = _lin(oa, -k, ob, -1.0, c)  # oa - k*ob - c
        if ra == rb:
            if not (ra == KNOWN or sa == k * sb):
                return AliasOutcome.FIXES_ROOT
            if rest is None or self.is_zero(rest):
                return AliasOutcome.REDUNDANT
            return AliasOutcome.CONTRADICTION
        if self._rank(ra) <= self._rank(rb):
            # rb becomes a child of ra: rb = (sa*ra + rest) / (k*sb)
            f = k * sb
            self._attach(rb, ra, sa * f, None if rest is None else (rest if f == 1.0 else -rest), equation)
            if ra == KNOWN:
                self.known_via[rb] = a
            self.ties.append((a, b, equation))
        else:
            # ra becomes a child of rb: ra = (k*sb*rb - rest) / sa
            neg = None if rest is None else (-rest if sa == 1.0 else rest)
            self._attach(ra, rb, 0.0 if rb == KNOWN else k * sb * sa, neg, equation)
            if rb == KNOWN and b != KNOWN:
                self.known_via[ra] = b
            self.ties.append((a, b, equation))
        return AliasOutcome.MERGED

    def _attach(self, child: int, root: int, sign: float, offset, equation: int) -> None:
        self.parent[child] = (root, sign, offset)
        self.pending.append(child)
        self.equation_of[child] = equation
        self.first_parent[child] = root
        self._members = None

    def take_pending(self) -> list[int]:
        """The variables eliminated since the last call."""
        out, self.pending = self.pending, []
        return out

    def expression(self, u: int, symbols: list[ca.SX]) -> ca.SX:
        """u as an expression of its root's symbol (``symbols[root]``) and the knowns."""
        r, s, o = self.find(u)
        if r == KNOWN:
            return _ZERO if o is None else o
        e = symbols[r] if s == 1.0 else -symbols[r]
        return e if o is None else e + o

    def values(self, us: list[int], root_values: ca.SX, position_of_root) -> ca.SX:
        """sign * root value + offset for each variable in ``us``, as one dense vector.

        ``root_values`` holds the value of every root r at ``position_of_root(r)``."""
        vals = ca.vertcat(root_values, _ZERO)
        zero = vals.numel() - 1
        ridx, sign, off_rows, off_vals = [], [], [], []
        for i, u in enumerate(us):
            r, s, o = self.find(u)
            if r == KNOWN:
                ridx.append(zero)
                sign.append(0.0)
            else:
                ridx.append(position_of_root(r))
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

    def members(self, root: int) -> list[int]:
        """The eliminated variables whose root is ``root`` (KNOWN: the fixed ones)."""
        if self._members is None:
            m: dict[int, list[int]] = defaultdict(list)
            for v in sorted(self.parent):
                m[self.find(v)[0]].append(v)
            self._members = m
        return self._members.get(root, [])

    def fixed_by(self, u: int) -> int | None:
        """The equation that first made the tree of u known (a source or a fixed point)."""
        seen = set()
        while u in self.first_parent and u not in seen:
            seen.add(u)
            if self.first_parent[u] == KNOWN:
                if u in self.known_via:
                    u = self.known_via[u]
                    continue
                return self.equation_of[u]
            u = self.first_parent[u]
        return None

    def loop(self, a: int, b: int) -> list[int]:
        """The equations that tie a to b (b may be KNOWN), in order along the path: with
        a relation between a and b, the loop it closes. Empty if they are not tied."""
        adjacent: dict[int, list[tuple[int, int]]] = defaultdict(list)
        for x, y, e in self.ties:
            adjacent[x].append((y, e))
            adjacent[y].append((x, e))
        came_from: dict[int, tuple[int, int] | None] = {a: None}
        queue = deque([a])
        while queue and b not in came_from:
            x = queue.popleft()
            for y, e in adjacent[x]:
                if y not in came_from:
                    came_from[y] = (x, e)
                    queue.append(y)
        if b not in came_from or a == b:
            return []
        out, x = [], b
        while came_from[x] is not None:
            x, e = came_from[x]
            out.append(e)
        return out[::-1]
