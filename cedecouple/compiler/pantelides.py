"""Pantelides' algorithm on the incidence of equations and variables with derivative
levels (no symbols here; :mod:`~cedecouple.compiler.indexreduction` does the calculus).

A *column* is one derivative level of a *base* variable (a root variable u of the
structural stage): level 0 the variable itself, level 1 its time derivative, and so on.
Only the highest level of each base is an unknown of the matching; the lower levels are
known (states) while the matching runs. An equation that cannot be matched (its
alternating tree reaches no free unknown: a structurally singular subset) is
differentiated, together with every equation of that tree, and the unknowns of the tree
get one more derivative level (Pantelides 1988, as restated by Mattsson and Soderlind
1993). The result is the set of equations and columns from which dummy derivatives are
chosen (:func:`~cedecouple.compiler.indexreduction.reduce_index`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["MAX_DIFFERENTIATIONS", "DerivativeGraph", "PantelidesFailure", "transversal"]

#: how often one equation may be differentiated before the system is declared
#: structurally singular (mechanical systems need at most 2; a position constraint of
#: a body whose velocity is a state: 2)
MAX_DIFFERENTIATIONS = 3


class PantelidesFailure(Exception):
    """An equation still unmatched after ``MAX_DIFFERENTIATIONS`` differentiations.

    ``equations``: the equations e of its last alternating tree (original numbering of
    the ancestors: the equations the user wrote); ``columns``: the columns visited."""

    def __init__(self, equations: list[int], columns: list[int]):
        super().__init__(f"structurally singular subset of {len(equations)} equations")
        self.equations = equations
        self.columns = columns


@dataclass
class DerivativeGraph:
    """Columns (base variable, derivative level), equations over them, and a matching of
    the highest columns to equations."""

    base: list[int]
    """Base variable (root u) of column c."""
    level: list[int]
    """Derivative level of column c (0: the variable itself)."""
    rows: list[set[int]]
    """The columns equation e holds (all levels)."""
    assign: dict[int, int]
    """Highest column c -> the equation matched to it."""
    next: list[int] = field(default_factory=list)
    """Column c -> the column of its time derivative, or -1 (c is the highest level)."""
    parent: list[int] = field(default_factory=list)
    """Equation e -> the equation it is the time derivative of, or -1."""
    child: list[int] = field(default_factory=list)
    """Equation e -> its time derivative, or -1."""

    def __post_init__(self):
        self.next = self.next or [-1] * len(self.base)
        self.parent = self.parent or [-1] * len(self.rows)
        self.child = self.child or [-1] * len(self.rows)

    def link(self, lower: int, upper: int) -> None:
        """Column ``upper`` is the time derivative of column ``lower``."""
        self.next[lower] = upper

    def depth(self, e: int) -> int:
        """How often equation e has been differentiated from the one the user wrote."""
        d = 0
        while self.parent[e] >= 0:
            e, d = self.parent[e], d + 1
        return d

    def ancestor(self, e: int) -> int:
        """The equation e was differentiated from (e itself if it was not)."""
        while self.parent[e] >= 0:
            e = self.parent[e]
        return e

    def previous(self, c: int) -> int:
        """The column whose derivative c is, or -1."""
        return self.next.index(c) if c in self.next else -1

    def highest(self, e: int) -> list[int]:
        """The columns of equation e that are unknowns of the matching."""
        return sorted(c for c in self.rows[e] if self.next[c] < 0)

    # -- Pantelides ---------------------------------------------------------------------
    def extend(self, e0: int) -> None:
        """Match equation e0, differentiating its alternating tree as often as needed;
        raises :class:`PantelidesFailure` after ``MAX_DIFFERENTIATIONS``."""
        e = e0
        for _ in range(MAX_DIFFERENTIATIONS + 1):
            found, eqs, cols = self._augment(e)
            if found:
                return
            if self.depth(e) >= MAX_DIFFERENTIATIONS or not cols and not self._any_lower(eqs):
                raise PantelidesFailure(sorted({self.ancestor(f) for f in eqs}), sorted(cols))
            for c in sorted(cols):
                self._derive_column(c)
            for f in sorted(eqs):
                self._derive_equation(f)
            for c in sorted(cols):
                self.assign[self.next[c]] = self.child[self.assign[c]]
            e = self.child[e]
        raise PantelidesFailure([self.ancestor(e)], [])  # not reached: depth checked above

    def _any_lower(self, eqs: set[int]) -> bool:
        """Whether differentiating ``eqs`` brings in a new unknown (a derivative of a
        known lower level); without one, differentiating cannot help."""
        return any(self.next[c] >= 0 for f in eqs for c in self.rows[f])

    def _derive_column(self, c: int) -> int:
        if self.next[c] < 0:
            self.base.append(self.base[c])
            self.level.append(self.level[c] + 1)
            self.next.append(-1)
            self.next[c] = len(self.base) - 1
        return self.next[c]

    def _derive_equation(self, f: int) -> int:
        row = set(self.rows[f])
        row.update(self.next[c] for c in self.rows[f])
        self.rows.append(row)
        self.parent.append(f)
        self.child.append(-1)
        self.child[f] = len(self.rows) - 1
        return self.child[f]

    def _augment(self, e0: int) -> tuple[bool, set[int], set[int]]:
        """An augmenting path from equation e0 over the highest columns (iterative
        depth-first search); returns (found, equations visited, columns visited)."""
        eqs: set[int] = set()
        cols: set[int] = set()
        frames: list[list] = []  # [equation, its highest columns, position]

        def enter(e: int) -> int:
            eqs.add(e)
            candidates = self.highest(e)
            for c in candidates:
                if c not in self.assign:
                    return c
            frames.append([e, candidates, 0])
            return -1

        free = enter(e0)
        if free >= 0:
            self.assign[free] = e0
            return True, eqs, cols
        while frames:
            frame = frames[-1]
            e, candidates, k = frame
            if k == len(candidates):
                frames.pop()
                continue
            frame[2] += 1
            c = candidates[k]
            if c in cols:
                continue
            cols.add(c)
            further = self.assign[c]
            if further in eqs:
                continue
            free = enter(further)
            if free >= 0:
                self.assign[free] = further
                for e_path, cands, pos in frames:
                    self.assign[cands[pos - 1]] = e_path
                return True, eqs, cols
        return False, eqs, cols


def transversal(n_rows: int, entries: list[tuple[int, int]], n_cols: int) -> list[int]:
    """The first columns, in index order, that can be matched to distinct rows (the
    greedy basis of the transversal matroid: each column is kept if an augmenting path
    from it reaches a free row); stops at ``n_rows`` columns."""
    rows_of: list[list[int]] = [[] for _ in range(n_cols)]
    for r, c in entries:
        rows_of[c].append(r)
    col_of_row: dict[int, int] = {}
    row_of_col: dict[int, int] = {}
    chosen: list[int] = []
    for c0 in range(n_cols):
        if len(chosen) == n_rows:
            break
        via: dict[int, int] = {}  # row -> the column it was reached from
        stack, seen = [c0], set()
        free = -1
        while stack and free < 0:
            c = stack.pop()
            for r in rows_of[c]:
                if r in seen:
                    continue
                seen.add(r)
                via[r] = c
                if r not in col_of_row:
                    free = r
                    break
                stack.append(col_of_row[r])
        if free < 0:
            continue
        r = free
        while True:  # flip the path back to c0: each column takes the row it reached
            c = via[r]
            previous = row_of_col.get(c, -1)  # the row c was matched to (reached through)
            col_of_row[r], row_of_col[c] = c, r
            if c == c0:
                break
            r = previous
        chosen.append(c0)
    return chosen
