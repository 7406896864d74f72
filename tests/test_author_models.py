"""Small models written from the docs alone, each against a closed form, with gradients
against central differences of it: two masses joined by a rod on a spring (index
reduction), a user component with an Event (a cubic spring's half period), one with a
reset Transition (a bouncing ball), stick-slip driven through a spring, a Maxwell element
(a massless node), a mass between two end-stops (energy)."""

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad

import cedecouple as cd
from cedecouple import Component, Event, Parameter, State, Variable
from cedecouple import Transition
from cedecouple.core.ports import Flange
from cedecouple.library import (Damper, Fixed, KelvinVoigtStop, Mass, Position, Rod, Spring,
                                SupportFriction)

TOL = dict(rtol=1e-10, atol=1e-12)


def central(f, x, h):
    return (f(x + h) - f(x - h)) / (2 * h)


def test_rod_pair_on_a_spring_moves_as_one_body():
    """m1 + m2 on k: s1 = 0.1 cos(w t), w = sqrt(k / (m1 + m2)); the rod carries m2 a."""
    s = cd.System("rodpair")
    k, m1 = s.parameter("k", 100.0, unit="N/m"), s.parameter("m1", 1.0, unit="kg")
    for name, comp in [("wall", Fixed()), ("spring", Spring(c=k)), ("a", Mass(m=m1, s0=0.1)),
                       ("rod", Rod(L=0.5)), ("b", Mass(m=3.0, s0=0.6))]:
        s.add(name, comp)
    for a, b in [("wall.flange", "spring.flange_a"), ("spring.flange_b", "a.flange_a"),
                 ("a.flange_b", "rod.flange_a"), ("rod.flange_b", "b.flange_a")]:
        s.connect(a, b)
    model = s.compile()
    assert model.state_names == ["a.s", "a.v"]
    r = model.simulate(t_end=2.0, n_out=201, **TOL)
    w = np.sqrt(100.0 / 4.0)
    assert np.max(np.abs(r["b.s"] - 0.5 - 0.1 * np.cos(w * r.t))) < 1e-8
    assert np.max(np.abs(r["rod.flange_b.f"] - 3.0 * 0.1 * w ** 2 * np.cos(w * r.t))) < 1e-6
    S = model.sensitivities(metrics={"x": {"final": "b.s"}}, wrt=["k", "m1"], t_end=2.0, **TOL)
    xe = lambda k, m1: 0.5 + 0.1 * np.cos(2.0 * np.sqrt(k / (m1 + 3.0)))
    assert S.gradient["x"]["k"] == pytest.approx(central(lambda k: xe(k, 1.0), 100.0, 1e-4), rel=1e-6)
    assert S.gradient["x"]["m1"] == pytest.approx(central(lambda m: xe(100.0, m), 1.0, 1e-6), rel=1e-6)


class Cubic(Component):
    """f = k3 d^3 [N], d = flange_b.s - flange_a.s [m]."""

    k3 = Parameter(1e3, unit="N/m^3", doc="cubic stiffness", nonnegative=True)
    flange_a, flange_b = Flange("a"), Flange("b")
    f = Variable(unit="N", doc="force")

    def equations(self, x):
        d = x.flange_b.s - x.flange_a.s
        return {"f = k3 d^3": x.f - x.k3 * d ** 3, "flange_b.f = f": x.flange_b.f - x.f,
                "flange_a.f = -f": x.flange_a.f + x.f}


class Turn(Component):
    """Fires when the flange's velocity rises through zero."""

    flange = Flange("watched")
    turned = Event(direction=+1, doc="velocity up through 0")

    def conditions(self, x):
        return {"turned": x.flange.v}

    def equations(self, x):
        return {"flange.f = 0": x.flange.f}


def test_cubic_spring_half_period_and_its_gradient():
    """m x'' = -k3 x^3 from rest at A: T = 4 sqrt(2 m / k3) / A int_0^1 du / sqrt(1 - u^4);
    the turn at T / 2 scales as k3^-1/2, m^1/2, A^-1."""
    s = cd.System("cubic")
    k3 = s.parameter("k3", 1e3, unit="N/m^3")
    s.add("wall", Fixed()), s.add("spring", Cubic(k3=k3)), s.add("m", Mass(m=2.0, s0=0.1)), s.add("turn", Turn())
    for a, b in [("wall.flange", "spring.flange_a"), ("spring.flange_b", "m.flange_a"), ("m.flange_b", "turn.flange")]:
        s.connect(a, b)
    model = s.compile()
    half = 2 * np.sqrt(2 * 2.0 / 1e3) / 0.1 * quad(lambda u: 1 / np.sqrt(1 - u ** 4), 0, 1, epsabs=1e-14)[0]
    S = model.sensitivities(metrics={"t": {"event": "turn.turned"}}, wrt=["k3", "m.m", "m.s0"],
                            t_end=1.5 * half, **TOL)
    assert S.values["t"] == pytest.approx(half, rel=1e-8)
    g = S.gradient["t"]
    assert g["k3"] == pytest.approx(-0.5 * half / 1e3, rel=1e-6)
    assert g["m.m"] == pytest.approx(0.5 * half / 2.0, rel=1e-6)
    assert g["m.s0"] == pytest.approx(-half / 0.1, rel=1e-6)


class Ball(Component):
    """der(s) = v, m der(v) = -m g + flange.f; at s = 0 falling, v := -e v."""

    m = Parameter(1.0, unit="kg", positive=True, doc="mass")
    g = Parameter(9.81, unit="m/s^2", doc="gravity")
    e = Parameter(0.8, unit="1", doc="restitution", min=0, max=1)
    h0 = Parameter(1.0, unit="m", doc="drop height")
    s = State(unit="m", doc="height", start="h0")
    v = State(unit="m/s", doc="velocity", start=0.0)
    flange = Flange("body")

    def equations(self, x):
        return {"der(s) = v": x.der(x.s) - x.v,
                "m der(v) = -m g + flange.f": x.m * x.der(x.v) - (-x.m * x.g + x.flange.f),
                "flange.s = s": x.flange.s - x.s}

    def transitions(self, x):
        return {"bounce": Transition(x.s, -1, reset={"v": -x.e * x.v}, doc="floor")}


def test_bouncing_ball_after_four_bounces():
    g, T = 9.81, 2.3142719353940246

    def height(e, h):
        t = np.sqrt(2 * h / g)
        v = g * t
        for _ in range(3):
            t, v = t + 2 * e * v / g, e * v
        tau = T - t
        return e * v * tau - 0.5 * g * tau ** 2

    s = cd.System("ball")
    s.add("ball", Ball())
    model = s.compile()
    S = model.sensitivities(metrics={"s": {"final": "ball.s"}, "top": {"max": "ball.s", "window": [1.2, 1.7]}},
                            wrt=["ball.e", "ball.h0"], t_end=T, **TOL)
    assert S.values["s"] == pytest.approx(height(0.8, 1.0), abs=1e-8)
    assert S.values["top"] == pytest.approx(0.8 ** 4, abs=1e-9)   # the third apex: e^4 h
    assert S.gradient["s"]["ball.e"] == pytest.approx(central(lambda e: height(e, 1.0), 0.8, 1e-6), rel=1e-6)
    assert S.gradient["s"]["ball.h0"] == pytest.approx(central(lambda h: height(0.8, h), 1.0, 1e-6), rel=1e-6)
    assert S.gradient["top"]["ball.e"] == pytest.approx(4 * 0.8 ** 3, rel=1e-7)


def test_stick_slip_pulled_through_a_spring():
    """A spring pulled at V holds a body stuck by friction F (static peak F): it breaks away
    at peak F / (k V), slides one arc of y = D cos + V/w sin (D = (peak - 1) F / k) and sticks
    again when its velocity returns to 0; final position and top speed in closed form."""
    V, m, F = 0.1, 1.0, 2.0
    s = cd.System("stickslip")
    k, peak = s.parameter("k", 100.0, unit="N/m"), s.parameter("peak", 1.5, unit="1")
    s.add("drive", Position(function=lambda t: V * t)), s.add("spring", Spring(c=k)), s.add("m", Mass(m=m))
    s.add("ground", Fixed()), s.add("fr", SupportFriction(peak=peak, f_pos=((0.0, F), (1.0, F))))
    for a, b in [("drive.flange", "spring.flange_a"), ("spring.flange_b", "m.flange_a"),
                 ("ground.flange", "fr.flange_a"), ("fr.flange_b", "m.flange_b")]:
        s.connect(a, b)
    t_end = 1.171238898038469

    def final(k, peak):
        w, D = np.sqrt(k / m), (peak - 1) * F / k
        th = 2 * (np.pi - np.arctan(D * w / V))
        t_stick = peak * F / (k * V) + th / w
        y = D * np.cos(th) + V / w * np.sin(th)
        t_break = t_stick + (peak * F - F - k * y) / (k * V)
        tau = t_end - t_break
        y = D * np.cos(w * tau) + V / w * np.sin(w * tau) if tau > 0 else y
        return V * (t_break + max(tau, 0.0)) - F / k - y

    S = s.compile().sensitivities(metrics={"x": {"final": "m.s"}, "vmax": {"max": "m.v"}},
                                  wrt=["k", "peak"], t_end=t_end, **TOL)
    assert S.values["x"] == pytest.approx(final(100.0, 1.5), abs=1e-9)
    assert S.values["vmax"] == pytest.approx(V + np.hypot(V, 0.5 * F / 100.0 * 10.0), abs=1e-9)
    assert S.gradient["x"]["k"] == pytest.approx(central(lambda k: final(k, 1.5), 100.0, 1e-3), rel=1e-6)
    assert S.gradient["x"]["peak"] == pytest.approx(central(lambda p: final(100.0, p), 1.5, 1e-5), rel=1e-6)


def test_maxwell_element_under_a_constant_speed():
    """Spring k and damper d in series (a massless node) pulled at V: f = d V (1 - exp(-k t / d))."""
    V = 0.2
    s = cd.System("maxwell")
    k, d = s.parameter("k", 100.0, unit="N/m"), s.parameter("d", 5.0, unit="N.s/m")
    s.add("wall", Fixed()), s.add("spring", Spring(c=k)), s.add("damper", Damper(d=d))
    s.add("drive", Position(function=lambda t: V * t))
    for a, b in [("wall.flange", "spring.flange_a"), ("spring.flange_b", "damper.flange_a"),
                 ("damper.flange_b", "drive.flange")]:
        s.connect(a, b)
    model = s.compile()
    assert model.state_names == ["spring.flange_b.s"]
    f = lambda k, d: d * V * (1 - np.exp(-k * 0.2 / d))
    S = model.sensitivities(metrics={"f": {"final": "spring.f"}}, wrt=["k", "d"], t_end=0.2, **TOL)
    assert S.values["f"] == pytest.approx(f(100.0, 5.0), abs=1e-8)
    assert S.gradient["f"]["k"] == pytest.approx(central(lambda k: f(k, 5.0), 100.0, 1e-4), rel=1e-6)
    assert S.gradient["f"]["d"] == pytest.approx(central(lambda d: f(100.0, d), 5.0, 1e-6), rel=1e-6)


def test_mass_between_two_end_stops_keeps_its_energy():
    """Undamped Kelvin-Voigt stops at 0.1 m and 0.9 m, the mass at 1 m/s: energy constant,
    penetration v sqrt(m / k), two round trips of 1.6 / v + 2 pi sqrt(m / k)."""
    s = cd.System("box")
    k = s.parameter("k", 1e4, unit="N/m")
    s.add("lw", Fixed(s0=0.1)), s.add("rw", Fixed(s0=0.9)), s.add("m", Mass(m=1.0, s0=0.5, v0=1.0))
    s.add("left", KelvinVoigtStop(k=k, c=0.0)), s.add("right", KelvinVoigtStop(k=k, c=0.0))
    for a, b in [("lw.flange", "left.flange_a"), ("left.flange_b", "m.flange_a"),
                 ("m.flange_b", "right.flange_a"), ("right.flange_b", "rw.flange")]:
        s.connect(a, b)
    model = s.compile()
    T = 1.6 + 2 * np.pi / 100.0
    r = model.simulate(t_end=2 * T + 0.1, n_out=2001, **TOL)
    E = 0.5 * r["m.v"] ** 2 + 0.5e4 * (np.clip(r["left.d"], 0, None) ** 2 + np.clip(r["right.d"], 0, None) ** 2)
    assert np.max(np.abs(E - 0.5)) < 1e-7
    S = model.sensitivities(metrics={"x": {"final": "m.s"}, "top": {"max": "m.s"}}, wrt=["k"],
                            t_end=2 * T + 0.1, **TOL)
    assert S.values["x"] == pytest.approx(0.6, abs=1e-7)
    assert S.values["top"] == pytest.approx(0.91, abs=1e-9)
    assert S.gradient["x"]["k"] == pytest.approx(2 * np.pi * 1e-6, rel=1e-4)     # 4 contacts: 4 pi / 2 k^-3/2
    assert S.gradient["top"]["k"] == pytest.approx(-0.5e-6, rel=1e-6)
