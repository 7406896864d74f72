"""The compiler: state selection, generated right-hand side, symbolic parameters, hierarchy."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from cedecouple import Component, Parameter, State, System, Variable
from cedecouple.compiler.pipeline import compile_flat
from cedecouple.library import Damper, Fixed, Force, Mass, Position, Spring
from cedecouple.core.ports import Flange

from conftest import mass_spring_chain

TOL = dict(rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("n", [1, 2, 5, 17])
def test_chain_has_two_states_per_mass(n):
    model = mass_spring_chain(n).compile()
    assert model.n_states == 2 * n
    assert model.alg_names == []
    assert set(model.state_names) == {f"mass{i}.{q}" for i in range(1, n + 1) for q in "sv"}


@pytest.mark.parametrize("n", [2, 4])
def test_directly_connected_masses_merge(n):
    """n masses in contact, held by one spring: one rigid body, two states."""
    s = System("rigid")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=10.0))
    s.connect("wall.flange", "spring.flange_a")
    prev = "spring.flange_b"
    for i in range(1, n + 1):
        s.add(f"m{i}", Mass(m=float(i), L=0.1, s0=0.07 + 0.1 * (i - 1)))
        s.connect(prev, f"m{i}.flange_a")
        prev = f"m{i}.flange_b"
    model = s.compile()
    assert model.n_states == 2
    assert sorted(model.merged_states) == sorted(f"m{i}.{q}" for i in range(2, n + 1) for q in "sv")
    # the merged body oscillates with the total mass
    total = n * (n + 1) / 2
    r = model.simulate(t_end=1.0, n_out=51, **TOL)
    x0 = 0.02  # m1.flange_a starts 2 cm from the wall, where the spring is unstretched
    w = math.sqrt(10.0 / total)
    np.testing.assert_allclose(r["m1.flange_a.s"], x0 * np.cos(w * r.t), atol=1e-9)
    s_last = r[f"m{n}.s"] - r["m1.s"]
    np.testing.assert_allclose(s_last, 0.1 * (n - 1), rtol=0, atol=1e-12)


def chain_rhs(n, x_named, p):
    """Hand-written derivative of the damped chain with a force on the last mass."""
    s = np.array([x_named[f"mass{i}.s"] for i in range(1, n + 1)])
    v = np.array([x_named[f"mass{i}.v"] for i in range(1, n + 1)])
    L = np.array([p[f"mass{i}.L"] for i in range(1, n + 1)])
    m = np.array([p[f"mass{i}.m"] for i in range(1, n + 1)])
    left_s = np.concatenate([[p["wall.s0"]], s[:-1] + L[:-1] / 2])  # flange_a of spring i
    left_v = np.concatenate([[0.0], v[:-1]])
    f = np.empty(n)
    for i in range(n):
        k = f"spring{i + 1}"
        stretch = (s[i] - L[i] / 2) - left_s[i] - p[f"{k}.s_rel0"]
        f[i] = p[f"{k}.c"] * stretch + p[f"{k}.d"] * (v[i] - left_v[i])
    force_on = -f + np.concatenate([f[1:], [p["force.F"]]])
    a = force_on / m
    return {**{f"mass{i + 1}.s": v[i] for i in range(n)}, **{f"mass{i + 1}.v": a[i] for i in range(n)}}


def test_generated_rhs_matches_hand_written_rhs():
    n = 6
    s = mass_spring_chain(n, damped=True)
    s.add("force", Force(F=1.0))
    s.connect(f"mass{n}.flange_b", "force.flange")
    model = s.compile()
    rng = np.random.default_rng(20240611)
    for _ in range(5):
        p = {name: rng.uniform(0.5, 2.0) for name in model.parameter_names}
        pvec = np.array([p[k] for k in model.parameter_names])
        x = rng.normal(size=model.n_states)
        t = rng.uniform(0.0, 1.0)
        got = np.asarray(model.f_ode(t, x, [], pvec, model.no_events())).ravel()
        want_named = chain_rhs(n, dict(zip(model.state_names, x)), p)
        want = np.array([want_named[k] for k in model.state_names])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
        # the public helper evaluates the same function
        np.testing.assert_allclose(model.rhs(t, x, params=p), want, rtol=1e-12, atol=1e-12)


def test_parameters_stay_symbolic():
    """One compiled model answers for two stiffnesses without recompiling."""
    s = System("osc")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=100.0))
    s.add("mass", Mass(m=1.0, s0=0.1))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    model = s.compile()
    f_ode = model.f_ode
    for c in (100.0, 400.0):
        r = model.simulate(params={"spring.c": c}, t_end=1.0, n_out=101, **TOL)
        np.testing.assert_allclose(r["mass.s"], 0.1 * np.cos(math.sqrt(c) * r.t), rtol=0, atol=1e-7)
        assert r.parameters["spring.c"] == c
    assert model.f_ode is f_ode
    # a parameter may also set an initial state
    r = model.simulate(params={"mass.s0": -0.2}, t_end=1.0, n_out=101, **TOL)
    np.testing.assert_allclose(r["mass.s"], -0.2 * np.cos(10.0 * r.t), rtol=0, atol=1e-7)


def cell() -> System:
    """spring - mass, with a stiffness parameter and ports 'left' and 'right'."""
    sub = System("cell")
    k = sub.parameter("k", 100.0, unit="N/m", doc="cell stiffness", positive=True)
    sub.add("spring", Spring(c=k))
    sub.add("mass", Mass(m=1.0))
    sub.connect("spring.flange_b", "mass.flange_a")
    sub.expose("left", "spring.flange_a")
    sub.expose("right", "mass.flange_b")
    return sub


def test_hierarchical_system_names_ports_and_parameters():
    top = System("top")
    top.add("wall", Fixed())
    top.add("c1", cell(), params={"k": 200.0})
    top.add("c2", cell(), params={"mass.m": 2.0, "mass.s0": 0.05})
    top.connect("wall.flange", "c1.left")
    top.connect("c1.right", "c2.left")
    model = top.compile()
    assert model.n_states == 4
    assert {"c1.mass.s", "c1.mass.v", "c2.mass.s", "c2.mass.v"} == set(model.state_names)
    assert "c1.k" in model.parameter_names and "c2.k" in model.parameter_names
    assert "c1.spring.c" in model.dep_params  # bound to c1.k
    assert model.defaults["c1.k"] == 200.0 and model.defaults["c2.k"] == 100.0
    assert model.defaults["c2.mass.m"] == 2.0
    r = model.simulate(t_end=0.5, n_out=51, **TOL)
    assert r.parameters["c1.spring.c"] == 200.0
    assert "c2.spring.flange_a.f" in r.names

    # the same system written flat gives the same trajectory
    flat = System("flat")
    flat.add("wall", Fixed())
    flat.add("k1", Spring(c=200.0))
    flat.add("m1", Mass(m=1.0))
    flat.add("k2", Spring(c=100.0))
    flat.add("m2", Mass(m=2.0, s0=0.05))
    for a, b in [("wall.flange", "k1.flange_a"), ("k1.flange_b", "m1.flange_a"),
                 ("m1.flange_b", "k2.flange_a"), ("k2.flange_b", "m2.flange_a")]:
        flat.connect(a, b)
    rf = flat.compile().simulate(t_end=0.5, n_out=51, **TOL)
    np.testing.assert_allclose(r["c2.mass.s"], rf["m2.s"], rtol=0, atol=1e-10)
    np.testing.assert_allclose(r["c1.mass.v"], rf["m1.v"], rtol=0, atol=1e-10)

    # a subsystem parameter drives its bound component parameters, no recompile
    r2 = model.simulate(params={"c1.k": 50.0}, t_end=0.5, n_out=51, **TOL)
    assert r2.parameters["c1.spring.c"] == 50.0
    assert not np.allclose(r2["c2.mass.s"], r["c2.mass.s"], atol=1e-6)


def test_nested_subsystems_and_parameter_expressions():
    """Two levels of hierarchy; overrides by dotted inner paths and by expressions."""
    mid = System("mid")
    scale = mid.parameter("scale", 2.0)
    mid.add("inner", cell(), params={"k": 50.0 * scale})
    mid.expose("a", "inner.left")
    mid.expose("b", "inner.right")
    top = System("top")
    top.add("wall", Fixed())
    top.add("m", mid, params={"scale": 3.0, "inner.mass.m": 0.5})
    top.connect("wall.flange", "m.a")
    model = top.compile()
    assert model.state_names == ["m.inner.mass.s", "m.inner.mass.v"]
    assert model.parameter_names.count("m.scale") == 1
    r = model.simulate(params={"m.inner.mass.s0": 0.1}, t_end=0.5, n_out=51, **TOL)
    assert r.parameters["m.inner.k"] == 150.0
    assert r.parameters["m.inner.spring.c"] == 150.0
    w = math.sqrt(150.0 / 0.5)
    np.testing.assert_allclose(r["m.inner.mass.s"], 0.1 * np.cos(w * r.t), rtol=0, atol=1e-7)
    r = model.simulate(params={"m.scale": 1.0, "m.inner.mass.s0": 0.1}, t_end=0.5, n_out=51, **TOL)
    np.testing.assert_allclose(r["m.inner.mass.s"], 0.1 * np.cos(10.0 * r.t), rtol=0, atol=1e-7)


def test_compile_flat_is_deterministic():
    """Two compilations of the same system give the same layout."""
    a = mass_spring_chain(4, damped=True).compile()
    b = compile_flat(mass_spring_chain(4, damped=True).flatten())
    assert a.state_names == b.state_names
    assert a.parameter_names == b.parameter_names
    assert a.var_names == b.var_names


class Stroke(Component):
    """Prescribed stroke between two flanges: flange_b.s = flange_a.s + A sin(w t)."""

    A = Parameter(0.1, unit="m", doc="stroke amplitude")
    w = Parameter(3.0, unit="rad/s", doc="stroke frequency")
    flange_a = Flange("first end")
    flange_b = Flange("second end")

    def equations(self, x):
        return {"flange_b.s = flange_a.s + u(t)": x.flange_b.s - x.flange_a.s - x.A * ca.sin(x.w * x.time),
                "flange_a.f + flange_b.f = 0": x.flange_a.f + x.flange_b.f}


@pytest.mark.parametrize("element", ["damper", "spring"])
def test_velocity_through_a_time_varying_offset(element):
    """mass - stroke - element - wall: the velocity of the stroke's far end is
    v_mass + A w cos(w t), whether the element needs it (damper) or not (spring)."""
    A, w, m = 0.1, 3.0, 2.0
    s = System("stroke")
    s.add("mass", Mass(m=m, L=0.2))
    s.add("act", Stroke(A=A, w=w))
    s.add("el", Damper(d=4.0) if element == "damper" else Spring(c=50.0, s_rel0=1.0))
    s.add("wall", Fixed(s0=1.1))
    s.connect("mass.flange_b", "act.flange_a")
    s.connect("act.flange_b", "el.flange_a")
    s.connect("el.flange_b", "wall.flange")
    model = s.compile()
    assert model.n_states == 2
    r = model.simulate(t_end=2.0, n_out=201, **TOL)
    du = A * w * np.cos(w * r.t)
    np.testing.assert_allclose(r["act.flange_b.v"], r["mass.v"] + du, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["el.flange_a.s"], r["mass.s"] + 0.1 + A * np.sin(w * r.t),
                               rtol=0, atol=1e-12)
    if element == "damper":  # m v' = -d (v + u'), v(0) = 0
        lam = 4.0 / m
        k = lam * A * w / (lam ** 2 + w ** 2)
        v = -(k * (lam * np.cos(w * r.t) + w * np.sin(w * r.t)) - lam * k * np.exp(-lam * r.t))
        np.testing.assert_allclose(r["mass.v"], v, rtol=0, atol=1e-6)


class Loops(Component):
    """A linear algebraic loop (a, b) and a nonlinear one (y) driving one state each."""

    k = Parameter(2.0)
    x = State(start=1.0)
    z = State(start=2.0)
    a = Variable()
    b = Variable()
    y = Variable(start=1.0)

    def equations(self, x):
        return {"a + b = x": x.a + x.b - x.x, "a = k b": x.a - x.k * x.b,
                "der(x) = -a": x.der(x.x) + x.a,
                "y^3 + y = z": x.y ** 3 + x.y - x.z, "der(z) = -y": x.der(x.z) + x.y}


def test_algebraic_loops():
    s = System("loops")
    s.add("c", Loops())
    model = s.compile()
    assert model.state_names == ["c.x", "c.z"]
    assert model.alg_names == ["c.y"]  # the nonlinear loop stays implicit (IDAS)
    r = model.simulate(t_end=1.0, n_out=51, **TOL)
    np.testing.assert_allclose(r["c.x"], np.exp(-2.0 / 3.0 * r.t), rtol=0, atol=1e-7)
    np.testing.assert_allclose(r["c.a"], 2.0 / 3.0 * r["c.x"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["c.y"] ** 3 + r["c.y"], r["c.z"], rtol=0, atol=1e-8)
    # z' = -y with y^3 + y = z: t = int_z^2 (3y^2 + 1)/y dy
    y = r["c.y"]
    t_of_y = 1.5 * (1.0 - y ** 2) - np.log(y)
    np.testing.assert_allclose(t_of_y, r.t, rtol=0, atol=1e-6)
    # without symbolic solution of linear blocks, the linear loop is implicit too
    implicit = s.compile(max_linear_block=1)
    assert sorted(implicit.alg_names) == ["c.a", "c.b", "c.y"]
    r2 = implicit.simulate(t_end=1.0, n_out=51, **TOL)
    np.testing.assert_allclose(r2["c.x"], r["c.x"], rtol=0, atol=1e-7)


class Drag(Component):
    """Viscous drag on one flange through its own velocity variable: f = d vel."""

    d = Parameter(2.0, unit="N.s/m")
    vel = Variable(unit="m/s")
    flange = Flange("dragged flange")

    def equations(self, x):
        return {"vel = flange.v": x.vel - x.flange.v, "flange.f = d vel": x.flange.f - x.d * x.vel}


@pytest.mark.parametrize("drag_first", [True, False])
def test_flange_velocity_behind_a_component_variable(drag_first):
    """Regression: when a component's own variable was the representative of a flange
    velocity (it was declared first), v = ds/dt was never added and the system was
    reported under-determined; the result depended on the order of add()."""
    s = System("drag")
    parts = [("drag", Drag()), ("src", Position(function=lambda t: 0.5 * t ** 2))]
    for name, comp in (parts if drag_first else parts[::-1]):
        s.add(name, comp)
    s.connect("src.flange", "drag.flange")
    r = s.compile().simulate(t_end=1.0, n_out=11, **TOL)
    np.testing.assert_allclose(r["drag.vel"], r.t, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["src.flange.f"], -2.0 * r.t, rtol=0, atol=1e-12)


class Cubic(Component):
    """Hardening spring: f = c (s_rel + s_rel^3) [N] (a nonlinear algebraic loop)."""

    c = Parameter(10.0, unit="N/m")
    flange_a = Flange("first end")
    flange_b = Flange("second end")

    def equations(self, x):
        s_rel = x.flange_b.s - x.flange_a.s
        return {"flange_b.f = c (s + s^3)": x.flange_b.f - x.c * (s_rel + s_rel ** 3),
                "flange_a.f + flange_b.f = 0": x.flange_a.f + x.flange_b.f}


def test_velocity_of_an_algebraic_node():
    """wall - cubic spring - node - force sin(t): the node position z solves
    c (z + z^3) = sin t, so its velocity is cos t / (c (1 + 3 z^2)).

    Regression: the chain rule ignored the dependence on the algebraic state (v = 0)."""
    s = System("dae")
    s.add("wall", Fixed())
    s.add("k", Cubic(c=10.0))
    s.add("push", Force(function=lambda t: ca.sin(t)))
    s.connect("wall.flange", "k.flange_a")
    s.connect("k.flange_b", "push.flange")
    s.add("m", Mass(v0=1.0))  # a state, so that the model is a DAE
    model = s.compile()
    assert model.alg_names == ["k.flange_b.s"]
    r = model.simulate(t_end=2.0, n_out=41, **TOL)
    z = r["k.flange_b.s"]
    np.testing.assert_allclose(10.0 * (z + z ** 3), np.sin(r.t), rtol=0, atol=1e-8)
    np.testing.assert_allclose(r["push.flange.v"], np.cos(r.t) / (10.0 * (1.0 + 3.0 * z ** 2)),
                               rtol=0, atol=1e-8)
