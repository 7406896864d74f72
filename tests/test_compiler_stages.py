"""The compiler's stages on their own: the alias forest, the sampled identities, and the
records each stage hands to the next (checked against the equations they came from)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from cedecouple import System
from cedecouple.compiler.aliases import KNOWN, AliasForest, AliasOutcome
from cedecouple.compiler.blocks import solve_blocks
from cedecouple.compiler.elimination import eliminate_aliases
from cedecouple.compiler.flatten import flatten
from cedecouple.compiler.knowns import Identities, resolve_knowns
from cedecouple.compiler.variables import number_model
from cedecouple.compiler.wellposed import analyse_structure
from cedecouple.errors import WellPosednessError
from cedecouple.library import Damper, Fixed, Force, Mass, Spring

P = ca.SX.sym("p")


def _forest(n, states=(), is_zero=None):
    def sampled_zero(expr):  # offsets here are expressions of P only
        f = ca.Function("f", [P], [ca.SX(expr)])
        return all(abs(float(f(v))) < 1e-12 for v in (0.3, 1.7, -2.2))
    return AliasForest([u in states for u in range(n)], is_zero or sampled_zero)


def _value(forest, u, roots: dict, p: float) -> float:
    """Variable u from the forest, with the roots' values and the known p."""
    symbols = [ca.SX.sym(f"v{k}") for k in range(len(forest.prefer_as_root))]
    expr = forest.expression(u, symbols)
    f = ca.Function("value", [ca.vertcat(*symbols), P], [ca.SX(expr)])
    vals = [roots.get(k, np.nan) for k in range(len(symbols))]
    return float(f(vals, p))


def test_forest_relations_hold_with_signs_and_offsets():
    """a = b + p, b = -c + 2, d = -a: every relation holds for the roots' values."""
    forest = _forest(4)
    relations = [(0, 1.0, 1, P), (1, -1.0, 2, ca.SX(2.0)), (3, -1.0, 0, None)]
    for k, (a, sign, b, c) in enumerate(relations):
        assert forest.relate(a, sign, b, c, k) is AliasOutcome.MERGED
    roots = {u: forest.find(u)[0] for u in range(4)}
    assert len(set(roots.values())) == 1
    root = roots[0]
    for root_value in (0.0, 1.25, -3.0):
        for p in (0.5, 2.0):
            x = {u: _value(forest, u, {root: root_value}, p) for u in range(4)}
            assert x[0] == pytest.approx(x[1] + p, abs=1e-12)
            assert x[1] == pytest.approx(-x[2] + 2.0, abs=1e-12)
            assert x[3] == pytest.approx(-x[0], abs=1e-12)
            assert x[root] == pytest.approx(root_value, abs=1e-12)


def test_forest_prefers_states_then_lower_index_as_roots():
    forest = _forest(3, states={2})
    forest.relate(0, 1.0, 1, None, 0)
    assert forest.find(1)[0] == 0  # two algebraic variables: the lower index is the root
    forest.relate(1, 1.0, 2, None, 1)
    assert forest.find(0)[0] == 2 and forest.find(1)[0] == 2  # the state wins
    assert sorted(forest.members(2)) == [0, 1]
    assert 2 not in forest and 0 in forest


def test_forest_known_root_and_what_fixed_it():
    """a = 2p (equation 7), b = a + 1 (equation 8): both known; b was fixed through a."""
    forest = _forest(2)
    assert forest.relate(0, 0.0, KNOWN, 2 * P, 7) is AliasOutcome.MERGED
    assert forest.relate(1, 1.0, 0, ca.SX(1.0), 8) is AliasOutcome.MERGED
    for u, expected in ((0, lambda p: 2 * p), (1, lambda p: 2 * p + 1)):
        r, _, o = forest.find(u)
        assert r == KNOWN
        assert float(ca.Function("o", [P], [o])(0.75)) == pytest.approx(expected(0.75), abs=1e-12)
    assert forest.fixed_by(1) == 7
    assert forest.loop(1, KNOWN) == [8, 7]


def test_forest_closed_loops_redundant_contradicting_or_fixing_the_root():
    forest = _forest(3)
    forest.relate(0, 1.0, 1, None, 0)  # a = b
    forest.relate(1, 1.0, 2, P, 1)  # b = c + p
    assert forest.relate(0, 1.0, 2, P, 2) is AliasOutcome.REDUNDANT  # a = c + p: implied
    assert forest.relate(2, 1.0, 0, ca.SX(1.0), 3) is AliasOutcome.CONTRADICTION  # c = a + 1
    assert forest.loop(2, 0) == [1, 0]  # the loop the contradiction closes: c-b, b-a
    assert forest.relate(0, -1.0, 2, None, 4) is AliasOutcome.FIXES_ROOT  # a = -c: fixes c
    assert forest.relate(0, 0.0, KNOWN, ca.SX(1.0), 5) is AliasOutcome.MERGED  # a = 1
    # now all three are known; a second value for b contradicts, through both equations
    assert forest.relate(1, 0.0, KNOWN, ca.SX(3.0), 6) is AliasOutcome.CONTRADICTION
    assert forest.loop(1, KNOWN) == [0, 5]  # b = a, a = 1


def test_contradicting_alias_loop_is_reported_with_its_equations():
    """A mass of length L whose two flanges are joined: s - L/2 = s + L/2 never holds."""
    s = System("self_joined")
    s.add("mass", Mass(m=1.0, L=0.1))
    s.connect("mass.flange_a", "mass.flange_b")
    with pytest.raises(WellPosednessError, match="over-determined") as err:
        s.compile()
    text = str(err.value)
    assert "closes a loop with: mass: flange_a.s = s - L/2; mass: flange_b.s = s + L/2" in text
    assert "connection: mass.flange_b.s = mass.flange_a.s" in text


def test_identities_decide_on_samples():
    s = System("k")
    k = s.parameter("k", 2.0)
    s.add("wall", Fixed())
    s.add("spring", Spring(c=k))
    s.add("mass", Mass(m=1.0))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    knowns = resolve_knowns(flatten(s))
    ids = Identities(knowns)
    p = knowns.parameters[0]
    assert ids.is_zero(ca.sin(p) ** 2 + ca.cos(p) ** 2 - 1)
    assert not ids.is_zero(p - 2.0)
    x = ca.SX.sym("x")
    assert ids.nonzero_rows([p - p, x * p, ca.SX(0), knowns.time], x) == [1, 3]


def _oscillator_with_bound_mass():
    s = System("osc")
    k = s.parameter("k", 40.0)
    m0 = s.parameter("m0", 1.5)
    s.add("wall", Fixed())
    s.add("spring", Spring(c=k))
    s.add("damper", Damper(d=0.3))
    s.add("mass", Mass(m=2 * m0, s0=0.1))
    s.add("push", Force(F=1.0))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("wall.flange", "damper.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    s.connect("damper.flange_b", "mass.flange_a")
    s.connect("push.flange", "mass.flange_b")
    return s


def test_stage_records_of_an_oscillator():
    """Knowns, aliases, structure and solution of a damped oscillator, each record
    checked against what the equations say."""
    fm = flatten(_oscillator_with_bound_mass())
    knowns = resolve_knowns(fm)
    bound = [p.name for p in knowns.bound_parameters]
    assert bound == ["spring.c", "mass.m"]
    f_bound = ca.Function("b", [knowns.parameters], [knowns.bound_values])
    free = [p.name for p in knowns.free_parameters]
    pvals = np.array([knowns.free_parameters[i].value for i in range(len(free))])
    np.testing.assert_allclose(np.asarray(f_bound(pvals)).ravel(),
                               [pvals[free.index("k")], 2 * pvals[free.index("m0")]], rtol=1e-15)
    ids = Identities(knowns)
    variables, flat = number_model(fm, knowns)
    assert len(variables) == len(fm.variables) and flat.residuals.numel() == len(fm.equations)
    reduced = eliminate_aliases(variables, flat, ids)
    st = analyse_structure(variables, reduced, knowns, ids)
    assert [variables.names[u] for u in st.states] == ["mass.s", "mass.v"]
    # as many equations as unknowns, each matched once
    assert len(st.equations) == len(st.unknowns)
    assert sorted(st.matching.unk_of.tolist()) == list(range(len(st.unknowns)))
    solved = solve_blocks(st, ids, 24)
    assert solved.algebraic == []
    # the solution satisfies every equation at a random point
    ode = solved.solved([st.unknowns.column_of_root[u] for u in st.states])
    res = ca.substitute(ca.vertcat(*st.equations.residuals), ca.vertcat(*st.unknowns.symbols),
                        solved.solved(list(range(len(st.unknowns)))))
    f = ca.Function("check", [st.state_vector, knowns.parameters, knowns.time], [res, ode])
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, 2)
    r, xdot = f(x, pvals, 0.2)
    assert np.max(np.abs(np.asarray(r))) < 1e-12
    c, d, m = pvals[free.index("k")], pvals[free.index("damper.d")], 2 * pvals[free.index("m0")]
    assert d == 0.3
    expected = [x[1], (-c * (x[0] - 0.0) - d * x[1] + 1.0) / m]  # spring s_rel0 = 0
    np.testing.assert_allclose(np.asarray(xdot).ravel(), expected, rtol=1e-12, atol=1e-12)


def test_structural_state_of_massless_nodes():
    """Spring - node - damper - mass: the node's position is made a state (its velocity is
    needed by the damper and no equation defines it), and the system solves."""
    s = System("maxwell")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=100.0))
    s.add("damper", Damper(d=2.0))
    s.add("mass", Mass(m=1.0))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "damper.flange_a")
    s.connect("damper.flange_b", "mass.flange_a")
    fm = flatten(s)
    knowns = resolve_knowns(fm)
    ids = Identities(knowns)
    variables, flat = number_model(fm, knowns)
    st = analyse_structure(variables, eliminate_aliases(variables, flat, ids), knowns, ids)
    promoted = [variables.names[u] for u in st.promoted]
    assert len(promoted) == 1 and promoted[0] in ("spring.flange_b.s", "damper.flange_a.s")
    assert len(st.states) == 3 and st.state_vector.numel() == 3
    added = [st.equations.labels[e].label for e in range(len(st.equations)) if st.equations.origin[e] < 0]
    assert len(added) == len(st.derivative_added) >= 1
    assert all(" = d/dt " in text for text in added)
    # spring force = damper force at the node: ds_node/dt = c (s_node - 0) / d ... checked
    # through the solution: der(node) = -c s_node / d + v_mass
    solved = solve_blocks(st, ids, 24)
    ode = solved.solved([st.unknowns.column_of_root[u] for u in st.states])
    f = ca.Function("ode", [st.state_vector, knowns.parameters], [ode])
    pvals = [p.value for p in knowns.free_parameters]
    names = [variables.names[u] for u in st.states]
    x = np.array([0.03, -0.02, 0.5])
    xdot = dict(zip(names, np.asarray(f(x, pvals)).ravel()))
    values = dict(zip(names, x))
    node = promoted[0]
    f_spring = 100.0 * values[node]
    assert xdot[node] == pytest.approx(values["mass.v"] - f_spring / 2.0, rel=1e-12)
    assert xdot["mass.v"] == pytest.approx(-f_spring / 1.0, rel=1e-12)
