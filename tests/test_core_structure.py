"""Structural analysis on incidence patterns alone: matching, reachability, BLT order."""

from __future__ import annotations

import numpy as np

from cedecouple.compiler import structure


def test_perfect_matching():
    rows = [{0, 1}, {1}, {1, 2}]
    m = structure.match(rows, 3)
    assert m.unmatched_unknowns == [] and m.unmatched_equations == []
    assert m.unk_of.tolist() == [0, 1, 2]
    assert all(m.eq_of[m.unk_of[e]] == e for e in range(3))


def test_underdetermined_part():
    # e0 ties a and b, e1 fixes c: one of a, b is free
    rows = [{0, 1}, {2}]
    m = structure.match(rows, 3)
    assert len(m.unmatched_unknowns) == 1
    unks, eqs = structure.underdetermined(rows, 3, m)
    assert unks == {0, 1} and eqs == {0}


def test_overdetermined_part():
    # e0 and e1 both determine a; b is determined by e2 alone
    rows = [{0}, {0}, {1}]
    m = structure.match(rows, 2)
    assert len(m.unmatched_equations) == 1
    eqs, unks = structure.overdetermined(rows, 2, m)
    assert eqs == {0, 1} and unks == {0}


def test_reach_from_one_unknown():
    rows = [{0, 1}, {2, 3}]
    m = structure.match(rows, 4)
    cols = structure.columns(rows, 4)
    assert cols == [[0], [0], [1], [1]]
    free = m.unmatched_unknowns
    assert len(free) == 2
    reaches = [structure.reach_from_unknowns(cols, m, [u])[0] for u in free]
    assert reaches[0] | reaches[1] == {0, 1, 2, 3} and not reaches[0] & reaches[1]


def test_blt_orders_dependencies_first_and_finds_loops():
    # e3 -> x0; e0 uses x0 -> x1; e2, e4 form a loop in x2, x3 that uses x1; e1 uses x3 -> x4
    rows = [{0, 1}, {3, 4}, {1, 2, 3}, {0}, {2, 3}]
    m = structure.match(rows, 5)
    blocks = structure.blt(rows, m, list(range(5)))
    order = {e: b for b, block in enumerate(blocks) for e in block}
    assert sorted(len(b) for b in blocks) == [1, 1, 1, 2]
    assert order[2] == order[4]  # the loop is one block
    assert order[3] < order[0] < order[2] < order[1]


def test_blt_of_random_triangular_systems():
    """Permuted lower-triangular patterns: every block is one equation, and each comes
    after the blocks of the unknowns it uses."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        n = int(rng.integers(2, 40))
        base = [{i} | {int(j) for j in rng.choice(i, size=min(i, 3), replace=False)} if i else {0}
                for i in range(n)]
        perm_e, perm_u = rng.permutation(n), rng.permutation(n)
        rows = [{int(perm_u[u]) for u in base[perm_e[e]]} for e in range(n)]
        m = structure.match(rows, n)
        assert m.unmatched_unknowns == []
        blocks = structure.blt(rows, m, list(range(n)))
        assert all(len(b) == 1 for b in blocks)
        position = {b[0]: k for k, b in enumerate(blocks)}
        for e in range(n):
            for u in rows[e]:
                assert position[int(m.eq_of[u])] <= position[e]
