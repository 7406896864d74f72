"""A brake (a component that holds a velocity and resets it when it sticks) on either body
of a rod pair: index reduction keeps m1's states and demotes m2's velocity, which follows
m1's rigidly (v2 = v1), so the hold and the reset act on m1.v. The pair brakes as one
body of mass m1 + m2 to the closed form, whichever body the brake holds; a held variable
that follows the kept states in any other way is refused, naming the component."""

import casadi as ca
import numpy as np
import pytest

import cedecouple as cd
from cedecouple.core.component import Component, Parameter
from cedecouple.core.ports import Flange
from cedecouple.errors import ModelError
from cedecouple.library import Brake, Constant, Fixed, Force, Mass, Rod

M1, M2, L, V0, FRICTION = 1.5, 0.5, 0.1, 1.0, 0.4 * 50.0  # kg, kg, m, m/s, N (mu fn)
TIGHT = {"rtol": 1e-10, "atol": 1e-12}


class Cam(Component):
    """A nonlinear rigid joint: flange_b.s = flange_a.s + k flange_a.s^2 (no power lost)."""

    k = Parameter(1.0, unit="1/m", doc="curvature")
    flange_a = Flange("input")
    flange_b = Flange("output")

    def equations(self, x):
        ratio = 1 + 2 * x.k * x.flange_a.s
        return {"flange_b.s = flange_a.s + k flange_a.s^2": x.flange_b.s - x.flange_a.s - x.k * x.flange_a.s ** 2,
                "flange_a.f + ratio flange_b.f = 0": x.flange_a.f + ratio * x.flange_b.f}


def braked_pair(on: str, push: float = 0.0, joint: str = "rod") -> cd.System:
    """ground - brake (mu fn = 20 N) - ``on``; m1 (1.5 kg) = rod (L) = m2 (0.5 kg), both
    starting at V0, a push on m1."""
    s = cd.System("braked_pair")
    s.add("ground", Fixed())
    s.add("brake", Brake(mu=0.4, fn_max=50.0))
    s.add("press", Constant(k=1.0))
    s.add("m1", Mass(m=M1, v0=V0))
    s.add("rod", Rod(L=L) if joint == "rod" else Cam())
    s.add("m2", Mass(m=M2, s0=L, v0=V0))
    s.add("push", Force(F=push))
    s.connect("ground.flange", "brake.flange_a")
    s.connect("press.y", "brake.f_normalized")
    s.connect("brake.flange_b", f"{on}.flange_b")
    s.connect("m1.flange_b", "rod.flange_a")
    s.connect("rod.flange_b", "m2.flange_a")
    s.connect("push.flange", "m1.flange_a")
    return s


@pytest.mark.parametrize("push", [0.0, 15.0])
@pytest.mark.parametrize("on", ["m1", "m2"])
def test_a_brake_on_either_body_of_a_rod_pair_stops_it_as_one_body(on, push):
    """Deceleration (20 N - F) / (m1 + m2) until rest at t* = V0 (m1 + m2) / (20 N - F)
    after V0 t* / 2, then stuck for good (the push is below the static limit), m2 at L ahead."""
    model = braked_pair(on, push).compile()
    assert model.state_names == ["m1.s", "m1.v"]
    r = model.simulate(t_end=0.5, n_out=501, **TIGHT)
    decel = (FRICTION - push) / (M1 + M2)
    t_stop = V0 / decel
    stops = [st.time for st in r.plan.crossing_steps if st.crossing.name == "brake.stick_forward"]
    assert len(stops) == 1 and float(stops[0]) == pytest.approx(t_stop, abs=1e-9)
    t = np.minimum(r.t, t_stop)
    for body, offset in (("m1", 0.0), ("m2", L)):
        assert np.max(np.abs(r[f"{body}.s"] - (offset + V0 * t - decel / 2 * t**2))) < 1e-9
        assert np.max(np.abs(r[f"{body}.v"] - (V0 - decel * t))) < 1e-9
    after = r.t > t_stop + 1e-9
    assert np.all(r["m1.v"][after] == 0.0) and np.all(r["m2.v"][after] == 0.0)  # no creep
    assert np.ptp(r["m1.s"][after]) == 0.0 and np.all(r["brake.mode"][after] == 0)
    assert r["m1.s"][-1] == pytest.approx(V0 * t_stop / 2, abs=1e-9)


def test_the_brake_on_m2_gives_the_run_and_the_sensitivities_of_the_brake_on_m1():
    """Same pair, same push: the same samples, stop and gradients of s_end = V0^2 M /
    (2 (20 N - F)), M = m1 + m2: d/dm2 = V0^2 / (2 (20 - F)), d/dmu = -V0^2 M fn / (2 (20 - F)^2)."""
    runs, grads = {}, {}
    metrics = {"s_end": {"final": "m2.s"}}
    for on in ("m1", "m2"):
        model = braked_pair(on, push=4.0).compile()
        runs[on] = model.simulate(t_end=0.5, n_out=501, **TIGHT)
        grads[on] = model.sensitivities(metrics=metrics, wrt=["m2.m", "brake.mu"], t_end=0.5,
                                        n_out=51, **TIGHT).gradient["s_end"]
    for name in ("m1.s", "m1.v", "m2.s", "m2.v", "brake.mode"):
        assert np.max(np.abs(runs["m1"][name] - runs["m2"][name])) < 1e-9
    slack = FRICTION - 4.0
    expected = {"m2.m": V0**2 / (2 * slack), "brake.mu": -V0**2 * (M1 + M2) * 50.0 / (2 * slack**2)}
    for on in ("m1", "m2"):
        for name, value in expected.items():
            assert grads[on][name] == pytest.approx(value, rel=1e-6)


@pytest.mark.parametrize("ratio", [2.0, 3.0])
def test_a_brake_behind_a_lever_stops_the_pair_with_its_reduced_mass(ratio):
    """m2 behind a lever (v2 = ratio v1, the ratio a parameter): the brake's 20 N on m2 is
    ratio * 20 N on m1, whose reduced mass is m1 + ratio^2 m2: rest at t* = V0 (m1 +
    ratio^2 m2) / (ratio 20 N), after V0 t* / 2; m2 stuck too."""
    from test_index_reduction import Lever
    s = cd.System("levered")
    s.add("ground", Fixed())
    s.add("brake", Brake(mu=0.4, fn_max=50.0))
    s.add("press", Constant(k=1.0))
    s.add("m1", Mass(m=M1, v0=V0))
    s.add("lever", Lever())
    s.add("m2", Mass(m=M2, v0=2.0 * V0))
    for a, b in (("ground.flange", "brake.flange_a"), ("press.y", "brake.f_normalized"),
                 ("brake.flange_b", "m2.flange_b"), ("m1.flange_b", "lever.flange_a"),
                 ("lever.flange_b", "m2.flange_a")):
        s.connect(a, b)
    model = s.compile()
    assert model.state_names == ["m1.s", "m1.v"]
    r = model.simulate(params={"lever.ratio": ratio, "m2.v0": ratio * V0}, t_end=0.5, n_out=501, **TIGHT)
    t_stop = V0 * (M1 + ratio**2 * M2) / (ratio * FRICTION)
    stops = [float(st.time) for st in r.plan.crossing_steps]
    assert stops == [pytest.approx(t_stop, abs=1e-9)]
    assert r["m1.s"][-1] == pytest.approx(V0 * t_stop / 2, abs=1e-9)
    after = r.t > t_stop + 1e-9
    assert np.all(r["m1.v"][after] == 0.0) and np.all(r["m2.v"][after] == 0.0)


def test_a_held_body_that_follows_the_kept_state_nonlinearly_is_refused_naming_the_brake():
    """Behind a cam (s2 = s1 + k s1^2) m2's velocity is v1 (1 + 2 k s1), not an offset of
    one state: the brake on m2 cannot hold it, and the error says so."""
    with pytest.raises(ModelError, match=r"'brake\.v_b' is held by its component 'brake'.*"
                                         r"follows one kept state rigidly"):
        braked_pair("m2", joint="cam").compile()
