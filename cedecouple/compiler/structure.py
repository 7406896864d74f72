"""Structural analysis on the incidence of equations and unknowns (no symbols here).

Maximum matching (Hopcroft-Karp from SciPy), the Dulmage-Mendelsohn style split into
under- and over-determined parts, and the block-lower-triangular order (Tarjan's
strongly connected components, dependencies first).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import maximum_bipartite_matching

__all__ = ["Matching", "match", "columns", "reach_from_unknowns", "underdetermined", "overdetermined", "blt"]


@dataclass
class Matching:
    """A matching of equations to unknowns."""

    eq_of: np.ndarray
    """The equation matched to unknown u, or -1 (int array, n_unknowns)."""
    unk_of: np.ndarray
    """The unknown matched to equation e, or -1 (int array, n_equations)."""

    @property
    def unmatched_unknowns(self) -> list[int]:
        return [int(u) for u in np.flatnonzero(self.eq_of < 0)]

    @property
    def unmatched_equations(self) -> list[int]:
        return [int(e) for e in np.flatnonzero(self.unk_of < 0)]


def _matrix(rows: list[set[int]], n_unknowns: int) -> sp.csr_matrix:
    indptr = np.zeros(len(rows) + 1, dtype=np.int64)
    for i, r in enumerate(rows):
        indptr[i + 1] = indptr[i] + len(r)
    indices = np.fromiter((c for r in rows for c in sorted(r)), dtype=np.int32, count=int(indptr[-1]))
    data = np.ones(len(indices), dtype=np.int8)
    return sp.csr_matrix((data, indices, indptr), shape=(len(rows), n_unknowns))


def match(rows: list[set[int]], n_unknowns: int) -> Matching:
    """Maximum matching of equations (rows, each a set of unknown indices) to unknowns."""
    n_eq = len(rows)
    if n_eq == 0 or n_unknowns == 0:
        return Matching(-np.ones(n_unknowns, dtype=np.int64), -np.ones(n_eq, dtype=np.int64))
    m = _matrix(rows, n_unknowns)
    unk_of = np.asarray(maximum_bipartite_matching(m, perm_type="column"), dtype=np.int64)
    eq_of = -np.ones(n_unknowns, dtype=np.int64)
    for e, u in enumerate(unk_of):
        if u >= 0:
            eq_of[u] = e
    return Matching(eq_of, unk_of)


def columns(rows: list[set[int]], n_unknowns: int) -> list[list[int]]:
    """The equations each unknown appears in (the transpose of ``rows``)."""
    cols: list[list[int]] = [[] for _ in range(n_unknowns)]
    for e, r in enumerate(rows):
        for u in r:
            cols[u].append(e)
    return cols


def underdetermined(rows: list[set[int]], n_unknowns: int, m: Matching) -> tuple[set[int], set[int]]:
    """Unknowns and equations reachable by alternating paths from unmatched unknowns."""
    return reach_from_unknowns(columns(rows, n_unknowns), m, m.unmatched_unknowns)


def reach_from_unknowns(cols: list[list[int]], m: Matching, start,
                        avoid: set[int] | None = None) -> tuple[set[int], set[int]] | None:
    """Unknowns and equations reachable by alternating paths from the ``start`` unknowns.

    ``cols`` is :func:`columns` of the incidence. From an unknown, every equation it
    appears in is reached, and from an equation the unknown matched to it. With
    ``avoid``: None as soon as one of those unknowns is reached.
    """
    unks = set(int(u) for u in start)
    if avoid and unks & avoid:
        return None
    eqs: set[int] = set()
    stack = list(unks)
    while stack:
        u = stack.pop()
        for e in cols[u]:
            if e not in eqs:
                eqs.add(e)
                v = int(m.unk_of[e])
                if v >= 0 and v not in unks:
                    if avoid and v in avoid:
                        return None
                    unks.add(v)
                    stack.append(v)
    return unks, eqs


def overdetermined(rows: list[set[int]], n_unknowns: int, m: Matching,
                   start: list[int] | None = None) -> tuple[set[int], set[int]]:
    """Equations and unknowns reachable by alternating paths from unmatched equations."""
    eqs = set(m.unmatched_equations if start is None else start)
    unks: set[int] = set()
    stack = list(eqs)
    while stack:
        e = stack.pop()
        for u in rows[e]:
            if u not in unks:
                unks.add(u)
                f = int(m.eq_of[u])
                if f >= 0 and f not in eqs:
                    eqs.add(f)
                    stack.append(f)
    return eqs, unks


def blt(rows: list[set[int]], m: Matching, equations: list[int]) -> list[list[int]]:
    """Block-lower-triangular order of the matched ``equations``.

    Returns blocks (lists of equation indices), each block depending only on itself and
    earlier blocks. Iterative Tarjan: an SCC is emitted once all it depends on has been.
    """
    eqset = set(equations)
    succ = {e: [int(m.eq_of[u]) for u in rows[e] if int(m.eq_of[u]) != e and int(m.eq_of[u]) in eqset]
            for e in equations}
    index: dict[int, int] = {}
    low: dict[int, int] = {}
    on_stack: set[int] = set()
    stack: list[int] = []
    blocks: list[list[int]] = []
    counter = 0
    for root in equations:
        if root in index:
            continue
        work = [(root, 0)]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on_stack.add(root)
        while work:
            node, i = work[-1]
            nbrs = succ[node]
            if i < len(nbrs):
                work[-1] = (node, i + 1)
                w = nbrs[i]
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, 0))
                elif w in on_stack:
                    low[node] = min(low[node], index[w])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                block = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    block.append(w)
                    if w == node:
                        break
                blocks.append(sorted(block))
    return blocks
