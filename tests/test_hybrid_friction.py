"""Stick-slip friction, hard stops and the brake: Modelica's Friction example (reference
data from Dymola in tests/data/Friction.csv), closed forms, and sensitivities through
mode changes and resets against closed forms and central differences."""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np
import pytest

import cedecouple as cd
from cedecouple.errors import ModelError
from cedecouple.library import (Brake, Constant, Fixed, Force, Mass, MassWithStopAndFriction,
                                Ramp, Sine, SignalForce, Spring, Step, SupportFriction)

from conftest import read_reference

#: Modelica's Friction example: the friction parameters of stop1 and of the table
STRIBECK = dict(F_prop=1.0, F_Coulomb=5.0, F_Stribeck=10.0, fexp=2.0)


def stribeck_table(F_prop, F_Coulomb, F_Stribeck, fexp, v_max=12.0, n=50):
    """The rows (v, f) of the sliding law at n velocities in [0, v_max] (as Modelica's
    GenerateStribeckFrictionTable)."""
    v = np.linspace(0.0, v_max, n)
    return tuple((float(a), float(F_prop * a + F_Coulomb + F_Stribeck * np.exp(-fexp * a)))
                 for a in v)


def pushed(s, name, flange):
    """A force 25 sin(2 pi 0.25 t) [N] on ``flange``."""
    s.add(name, Force(function=lambda t: 25 * ca.sin(2 * ca.pi * 0.25 * t)))
    s.connect(f"{name}.flange", flange)


@lru_cache(maxsize=None)
def friction_example():
    """The three systems of Modelica.Mechanics.Translational.Examples.Friction."""
    s = cd.System("Friction")
    s.add("stop1", MassWithStopAndFriction(m=1, L=1, s0=0, v0=0, smin=-25, smax=25, **STRIBECK))
    pushed(s, "force1", "stop1.flange_a")
    s.add("mass", Mass(m=1, L=1))
    s.add("ground", Fixed())
    s.add("supportFriction", SupportFriction(f_pos=stribeck_table(**STRIBECK)))
    s.connect("ground.flange", "supportFriction.flange_a")
    s.connect("supportFriction.flange_b", "mass.flange_b")
    pushed(s, "force2", "mass.flange_a")
    s.add("stop2", MassWithStopAndFriction(m=1, L=1, s0=0, v0=-5, smin=-0.9, smax=0.9, F_prop=1,
                                           F_Coulomb=3, F_Stribeck=5, fexp=2))
    s.add("spring", Spring(c=500, s_rel0=1))
    s.add("wall", Fixed(s0=-1.75))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "stop2.flange_a")
    return s.compile()


@lru_cache(maxsize=None)
def friction_run():
    t_ref, ref = read_reference("Friction")
    return t_ref, ref, samples_only(friction_example().simulate(t_eval=t_ref, rtol=1e-8, atol=1e-10))


def samples_only(r):
    """The Result at its output samples (without the two sides of each crossing)."""
    from cedecouple.simulate.result import Result
    on = r.is_sample
    return Result(r.t[on], {k: v[on] for k, v in r.values.items()}, r.events)


def reference_event_times(t_ref, ref):
    """The event instants of the reference: its repeated time rows and every change of a
    mode signal."""
    raw = np.loadtxt(cd_data("Friction.csv"), delimiter=",", skiprows=1)
    repeated = raw[1:, 0][np.diff(raw[:, 0]) == 0]
    changes = [t_ref[1:][np.diff(ref[k]) != 0] for k in ref if k.endswith(".mode")]
    return np.unique(np.concatenate([repeated, *changes]))


def cd_data(name):
    from conftest import DATA
    return DATA / name


def near(t, events, width):
    """Which of the times t lie within ``width`` [s] of one of ``events``."""
    k = np.clip(np.searchsorted(events, t), 1, len(events) - 1)
    return np.minimum(np.abs(t - events[k - 1]), np.abs(t - events[k])) <= width


@pytest.mark.parametrize("signal", ["mass.s", "mass.v", "stop1.s", "stop1.v", "stop2.s", "stop2.v"])
def test_friction_example_positions_and_velocities_match_the_reference(signal):
    t_ref, ref, r = friction_run()
    away = ~near(t_ref, reference_event_times(t_ref, ref), 1e-4)
    error = np.max(np.abs(r[signal] - ref[signal])[away]) / np.ptp(ref[signal])
    assert error < 1e-3, f"{signal}: {error:.2e} of its range"


@pytest.mark.parametrize("signal", ["stop1.mode", "stop2.mode", "supportFriction.mode"])
def test_friction_example_modes_match_the_reference(signal):
    t_ref, ref, r = friction_run()
    events = reference_event_times(t_ref, ref)
    differ = r[signal] != ref[signal]
    assert not np.any(differ & ~near(t_ref, events, 1e-3)), t_ref[differ][:5]
    # the sticking and breaking away happen: stop2 ends stuck, stop1 changes mode 3 times
    assert r["stop2.mode"][-1] == 0 and np.count_nonzero(np.diff(r["stop1.mode"])) == 3


def test_stop2_is_held_at_its_stops_and_ends_at_rest():
    t_ref, ref, r = friction_run()
    s, v = r["stop2.s"], r["stop2.v"]
    assert s.min() >= -0.4 - 1e-12 and s.max() <= 0.4 + 1e-12   # smin + L/2, smax - L/2
    stuck = r["stop2.mode"] == 0
    assert np.all(v[stuck] == 0.0)                              # reset to exactly zero
    assert np.all(v[t_ref > 1.1] == 0.0) and np.ptp(s[t_ref > 1.1]) == 0.0


def braked_mass(force=0.0, v0=1.0):
    s = cd.System("braked")
    s.add("ground", Fixed())
    s.add("body", Mass(m=2.0, v0=v0))
    s.add("brake", Brake(mu=0.4, fn_max=50.0))
    s.add("press", Constant(k=1.0))
    s.add("push", Force(F=force))
    s.connect("ground.flange", "brake.flange_a")
    s.connect("brake.flange_b", "body.flange_a")
    s.connect("press.y", "brake.f_normalized")
    s.connect("push.flange", "body.flange_b")
    return s.compile()


@pytest.mark.parametrize("force", [0.0, 15.0, -15.0])
def test_brake_stops_the_mass_as_the_closed_form_and_holds_it_exactly(force):
    """mu fn = 20 N against a push of |F| < 20 N: deceleration (20 - F)/m until rest at
    t* = m v0 / (20 - F), then at rest for good (the push is below the static limit)."""
    m, v0, friction = 2.0, 1.0, 0.4 * 50.0
    r = braked_mass(force, v0).simulate(t_end=1.0, n_out=1001)
    decel = (friction - force) / m
    t_stop = v0 / decel
    moving = r.t < t_stop
    assert np.max(np.abs(r["body.v"][moving] - (v0 - decel * r.t[moving]))) < 1e-8
    assert np.max(np.abs(r["body.s"] - (v0 * np.minimum(r.t, t_stop) - decel / 2
                                        * np.minimum(r.t, t_stop) ** 2))) < 1e-8
    assert np.all(r["body.v"][r.t > t_stop + 1e-9] == 0.0)      # no creep
    assert np.all(r["brake.mode"][r.t > t_stop + 1e-9] == 0)
    assert np.allclose(r["brake.f"][r.t > t_stop + 1e-9], force, atol=1e-9)   # holds the push


def test_brake_released_lets_the_push_through():
    """With f_normalized = 0 the body breaks away at once and accelerates freely."""
    s = cd.System("released")
    s.add("ground", Fixed())
    s.add("body", Mass(m=2.0))
    s.add("brake", Brake(mu=0.4, fn_max=50.0))
    s.add("press", Step(height=1.0, start_time=0.5))
    s.add("push", Force(F=4.0))
    s.connect("ground.flange", "brake.flange_a")
    s.connect("brake.flange_b", "body.flange_a")
    s.connect("press.y", "brake.f_normalized")
    s.connect("push.flange", "body.flange_b")
    r = s.compile().simulate(t_end=1.0, n_out=1001)
    # free until the brake is applied at 0.5 s (v = 1 m/s), then 20 N - 4 N decelerates
    # it at 8 m/s^2: rest at 0.625 s, held by the brake from there on
    t = r.t
    v_expected = np.where(t < 0.5, 2.0 * t, np.maximum(1.0 - 8.0 * (t - 0.5), 0.0))
    assert np.max(np.abs(r["body.v"] - v_expected)) < 1e-6
    assert np.all(r["body.v"][t > 0.625 + 1e-9] == 0.0)


def sliding_body(**params):
    s = cd.System("slide")
    s.add("body", MassWithStopAndFriction(m=1.0, L=0.0, smin=-1.0, smax=0.5, s0=0.0, v0=1.0,
                                          F_prop=0.0, F_Coulomb=0.5, F_Stribeck=0.0, fexp=1.0,
                                          **params))
    return s.compile()


def test_reset_at_a_hard_stop_zeroes_the_sensitivity_to_the_initial_velocity():
    """v0 = 2 m/s with 0.5 N of friction would slide 4 m; the stop at 0.5 m stops it (v
    reset to 0, held there). Its final position is smax whatever v0: d/dv0 = 0 and
    d/dsmax = 1, where the pre-reset sensitivity d s/d v0 = t (0.27 s) was not."""
    m = sliding_body()
    S = m.sensitivities(metrics={"s_end": {"final": "body.s"}}, wrt=["body.v0", "body.smax"],
                        params={"body.v0": 2.0}, t_end=1.0, n_out=101)
    assert S.values["s_end"] == pytest.approx(0.5, abs=1e-12)
    assert S.gradient["s_end"]["body.v0"] == pytest.approx(0.0, abs=1e-9)
    assert S.gradient["s_end"]["body.smax"] == pytest.approx(1.0, abs=1e-9)
    d = 1e-4
    fd = (m.simulate(params={"body.v0": 2.0 + d}, t_end=1.0)["body.s"][-1]
          - m.simulate(params={"body.v0": 2.0 - d}, t_end=1.0)["body.s"][-1]) / (2 * d)
    assert fd == pytest.approx(0.0, abs=1e-9)
    early = m.sensitivities(metrics={"s": {"at_time": 0.2, "of": "body.s"}}, wrt=["body.v0"],
                            params={"body.v0": 2.0}, t_end=1.0, n_out=101)
    assert early.gradient["s"]["body.v0"] == pytest.approx(0.2, abs=1e-8)


def test_sensitivity_through_sticking_matches_the_closed_form():
    """Sliding to rest by friction from v0 = 1 m/s: s_end = v0^2 m / (2 F_Coulomb), so
    d s_end / d v0 = v0 m / F_Coulomb = 2 and d s_end / d F_Coulomb = -v0^2 m / (2 F^2) = -2
    (the smax stop at 0.5 m is not reached for v0 = 0.9)."""
    m = sliding_body()
    S = m.sensitivities(metrics={"s_end": {"final": "body.s"}}, wrt=["body.v0", "body.F_Coulomb"],
                        params={"body.v0": 0.9, "body.smax": 5.0}, t_end=3.0, n_out=301,
                        rtol=1e-11, atol=1e-13)
    assert S.values["s_end"] == pytest.approx(0.81, abs=1e-9)
    assert S.gradient["s_end"]["body.v0"] == pytest.approx(1.8, rel=1e-7)
    assert S.gradient["s_end"]["body.F_Coulomb"] == pytest.approx(-1.62, rel=1e-7)


@lru_cache(maxsize=None)
def stop1_alone():
    s = cd.System("stop1")
    s.add("stop1", MassWithStopAndFriction(m=1, L=1, smin=-25, smax=25, **STRIBECK))
    pushed(s, "force1", "stop1.flange_a")
    return s.compile()


@pytest.mark.parametrize("param", ["stop1.F_Coulomb", "stop1.F_Stribeck", "stop1.m"])
def test_sensitivity_through_breakaway_and_sticking_matches_central_differences(param):
    """stop1 breaks away at 0.41 s, slides, sticks and breaks away backward (2.44 s):
    its position at 3 s against central differences."""
    m = stop1_alone()
    S = m.sensitivities(metrics={"s_end": {"final": "stop1.s"}}, wrt=[param], t_end=3.0, n_out=301)
    d = 1e-5 * m.defaults[param]
    runs = [m.simulate(params={param: m.defaults[param] + h}, t_end=3.0, n_out=301, rtol=1e-11,
                       atol=1e-13)["stop1.s"][-1] for h in (d, -d)]
    fd = (runs[0] - runs[1]) / (2 * d)
    assert abs(S.gradient["s_end"][param] - fd) < 1e-5 * max(1.0, abs(fd))


def test_signal_sources_match_their_definitions():
    s = cd.System("sources")
    s.add("step", Step(height=2.0, offset=1.0, start_time=0.3))
    s.add("ramp", Ramp(height=4.0, duration=0.5, offset=-1.0, start_time=0.2))
    s.add("sine", Sine(amplitude=3.0, f=2.0, phase=0.5, offset=0.1, start_time=0.25))
    s.add("ground", Fixed())
    s.add("body", Mass(m=2.0))
    s.add("push", SignalForce())
    s.connect("step.y", "push.f")
    s.connect("push.flange", "body.flange_a")
    s.outputs.update(step_y="step.y.u", ramp_y="ramp.y.u", sine_y="sine.y.u")
    r = s.compile().simulate(t_end=1.0, n_out=1001)
    t = r.t
    assert np.array_equal(r["step_y"], np.where(t >= 0.3, 3.0, 1.0))
    assert np.allclose(r["ramp_y"], -1.0 + 4.0 * np.clip((t - 0.2) / 0.5, 0, 1), atol=1e-12)
    sine = np.where(t >= 0.25, 3.0 * np.sin(2 * np.pi * 2.0 * (t - 0.25) + 0.5), 0.0) + 0.1
    assert np.allclose(r["sine_y"], sine, atol=1e-12)
    # the step force (1 N, then 3 N from 0.3 s) on 2 kg
    v = np.where(t < 0.3, t / 2, 0.15 + 1.5 * (t - 0.3))
    assert np.max(np.abs(r["body.v"] - v)) < 1e-8


def test_support_friction_table_is_checked():
    with pytest.raises(ModelError, match="first at v_rel = 0"):
        SupportFriction(f_pos=((0.5, 1.0), (1.0, 2.0)))


def test_yaml_example_brakes_to_the_closed_form_and_the_slider_rests_stuck():
    """models/examples/stick_slip.yaml: the body is pushed by 5 N from 1 m/s (2 kg) until
    the brake (20 N) is applied at 0.2 s (v = 1.5 m/s, s = 0.25 m); it then decelerates
    at 7.5 m/s^2 and stops 0.15 m further, at 0.4 m, for good. The slider ends stuck,
    its spring force within the static limit 1.001 (3 + 5) N."""
    from pathlib import Path
    path = Path(__file__).parent.parent / "models" / "examples" / "stick_slip.yaml"
    r = cd.load(str(path)).compile().simulate()
    assert r.metrics["body_stop_position"] == pytest.approx(0.4, abs=1e-7)
    assert r.metrics["body_final_speed"] == 0.0
    assert np.all(r["body.v"][r.t > 0.4 + 1e-6] == 0.0)
    assert r["slider.mode"][-1] == 0 and r["slider.v"][-1] == 0.0
    assert abs(r["spring.f"][-1]) <= 1.001 * 8.0
    # the located minimum of the trajectory: at the stop, to its crossing's location (1e-9 s)
    assert r.metrics["slider_lowest"] >= -0.4 - 1e-8


@pytest.mark.parametrize("a_guide", [0.5, 2.0])
def test_slider_on_an_accelerating_guide_sticks_or_slides_as_the_closed_form(a_guide):
    """A 1 kg slider pressed on a guide (mu |N| = 1 N) that accelerates at a_guide from
    rest: below 1 m/s^2 it stays stuck and moves with the guide; above, it slides
    back relative to the guide, accelerated by the friction alone (1 m/s^2)."""
    from cedecouple.library import NormalForceStickSlip, Position
    s = cd.System("guide")
    s.add("guide", Position(function=lambda t: a_guide * t ** 2 / 2))
    s.add("slider", Mass(m=1.0))
    s.add("friction", NormalForceStickSlip(mu=0.5))
    s.add("press", Constant(k=2.0))
    s.connect("guide.flange", "friction.flange_a")
    s.connect("friction.flange_b", "slider.flange_a")
    s.connect("press.y", "friction.normal_force")
    r = s.compile().simulate(t_end=1.0, n_out=101)
    if a_guide < 1.0:
        assert np.all(r["friction.mode"] == 0)
        # the slider's velocity is integrated at the guide's acceleration exactly, so
        # v_rel stays within the rounding of the integration (on a fixed support: 0)
        assert np.max(np.abs(r["friction.v_rel"])) < 1e-12
        assert np.max(np.abs(r["slider.v"] - a_guide * r.t)) < 1e-12
    else:
        assert np.all(r["friction.mode"][1:] == -1)
        assert np.max(np.abs(r["slider.v"] - 1.0 * r.t)) < 1e-8
