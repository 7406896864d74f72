"""An integration up to a time event integrates the law before it, up to its end.

A Step's law switches at t >= start_time: the last step of an integration that ended
exactly at the event saw the new law at its end point (and CVODES rejected it, step
after step, until the leak fell below the tolerance). The integration now ends 4 to 8
ulps of the event's time before it (``TimeRef.approach``): the state at the event is
the left limit of the old law's trajectory.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.io.yamlio import load, simulation_options
from cedecouple.core.component import Component, Variable
from cedecouple.core.ports import Flange, RealInput
from cedecouple.library import (Constant, Fixed, Gain, Mass, SignalForce, Spring, SpringDamper, Step,
                                TrapezoidalDrive)
from cedecouple.simulate.plan import EVENT_SIDE_FRACTION, TimeRef

MODELS = Path(__file__).resolve().parent.parent / "models" / "examples"
K, T_STEP, F = 100.0, 0.25, 1.0  # N/m, s, N


@pytest.fixture(scope="module")
def stepped():
    """A 1 kg mass at rest on a 100 N/m spring; a 1 N step force from 0.25 s on."""
    s = cd.System("stepped")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=K))
    s.add("mass", Mass(m=1.0))
    s.add("push", SignalForce())
    s.add("step", Step(height=F, start_time=T_STEP))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    s.connect("push.flange", "mass.flange_b")
    s.connect("step.y", "push.f")
    return s.compile()


def test_the_state_at_a_step_is_the_rest_before_it(stepped):
    r = stepped.simulate(t_end=0.5, dt=0.01, rtol=1e-8, atol=1e-10)
    at = int(np.searchsorted(r.t, T_STEP))
    assert r.t[at] == T_STEP
    # the force is zero up to the step: exactly at rest there (was v = 9.6e-11 m/s)
    assert r["mass.s"][at] == 0.0 and r["mass.v"][at] == 0.0
    after = r.t >= T_STEP
    w = math.sqrt(K)
    exact = F / K * (1 - np.cos(w * (r.t[after] - T_STEP)))
    assert np.max(np.abs(np.abs(r["mass.s"][after]) - exact)) < 1e-6 * F / K  # atol 1e-10 m


def test_a_braked_body_stops_where_the_closed_form_says():
    """models/examples/stick_slip.yaml: the body (2 kg, 1 m/s, pushed by 5 N) is braked
    by 20 N from brake_time = 0.2 s on: v = 1.5 m/s there, and it stops at
    s = 0.25 + 1.5^2 / (2 * 7.5) = 0.4 m; d s_stop / d brake_time = v (1 + 2.5 / 7.5) = 2."""
    system = load(MODELS / "stick_slip.yaml")
    model, settings = system.compile(), simulation_options(system)
    r = model.simulate(**settings)
    at = int(np.searchsorted(r.t, 0.2))
    assert abs(r["body.v"][at] - 1.5) < 1e-12  # was 1.4999998 (the brake in the last step)
    assert abs(r.metrics["body_stop_position"] - 0.4) < 1e-9  # was 4.1e-8 off
    for method in ("tangents", "replay"):
        S = model.sensitivities(metrics={"stop": {"final": "body.s"}}, wrt=["brake_time"],
                                method=method, **settings)
        assert abs(S.values["stop"] - 0.4) < 1e-9
        assert abs(S.gradient["stop"]["brake_time"] - 2.0) < 1e-8  # was 1e-7 off


def test_the_approach_leaves_room_only_where_the_span_allows():
    te = TimeRef.time_event(0, 0.2)
    gap = te.approach(0.1)
    assert gap == 0.2 * EVENT_SIDE_FRACTION and 4 <= gap / np.spacing(0.2) < 8
    for t in (1e-3, 0.25, 0.5, 1.0, 3.7, 1e4):  # 4 to 8 ulps, whatever the time
        assert 4 <= TimeRef.time_event(0, t).approach(0.0) / np.spacing(t) < 8
    assert 0.1 + ((0.2 - 0.1) - gap) < 0.2  # the bridge's last time, as the DAE computes it
    assert te.approach(0.2 - gap) == 0.0  # a span of a few ulps is integrated whole
    assert TimeRef.fixed(0.2).approach(0.1) == 0.0
    assert TimeRef.crossing(3, 0.2).approach(0.1) == 0.0


def test_an_fmu_gives_the_left_limit_at_a_time_event_until_its_event_mode(stepped, tmp_path):
    """FMI 2.0: an importer integrates up to nextEventTime in Continuous-Time Mode, then
    enters Event Mode there. At t = nextEventTime the derivatives are the left limit (the
    force before the step: 0), after fmi2NewDiscreteStates the right limit (1 N/kg)."""
    fmpy = pytest.importorskip("fmpy", reason="FMPy is needed to check the FMUs")
    from fmu_support import NO_COMPILER
    if NO_COMPILER:
        pytest.skip(NO_COMPILER)
    path = stepped.export_fmu(tmp_path / "stepped.fmu")
    md = fmpy.read_model_description(str(path))
    fmu = fmpy.instantiate_fmu(fmpy.extract(str(path)), md, "ModelExchange")
    accel = stepped.state_names.index("mass.v")

    def derivatives(t):
        fmu.setTime(t)
        dx = np.zeros(len(stepped.state_names))
        fmu.getDerivatives(dx.ctypes.data_as(fmpy.fmi2.POINTER(fmpy.fmi2.c_double)), dx.size)
        return dx
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        info = fmu.newDiscreteStates()
        assert info[4] and info[5] == T_STEP  # nextEventTimeDefined, nextEventTime
        fmu.enterContinuousTimeMode()
        assert derivatives(T_STEP - 1e-3)[accel] == 0.0
        assert derivatives(T_STEP)[accel] == 0.0  # was 1: the law after the step
        fmu.enterEventMode()
        fmu.newDiscreteStates()
        fmu.enterContinuousTimeMode()
        assert derivatives(T_STEP)[accel] == pytest.approx(F / 1.0, rel=1e-15)
        assert derivatives(T_STEP + 1e-3)[accel] == pytest.approx(F, rel=1e-15)  # still at x = 0
    finally:
        fmu.terminate()
        fmu.freeInstance()


def test_a_ks_stretch_up_to_a_time_event_ends_before_it(stepped, monkeypatch):
    """A ks_max stretch that ends at a time event integrates the law before it too
    (``smoothmax.stretches``: tau_b < 0). The step force's smooth maximum over [0, t_s]
    is exactly 0 (was 0.7e-9..1.3e-9 for these four step times, after 194-216 steps of
    which 60-69 rejected: the integrand exp(10 f) seen past the step in the last one)."""
    import casadi as ca
    from cedecouple.simulate import smoothmax
    stats, call = [], smoothmax._stretch_call

    def counted(F, x, z, head, shift, log_scale):
        out = call(F, x, z, head, shift, log_scale)
        if not isinstance(head, ca.MX):
            stats.append(F.stats())
        return out
    monkeypatch.setattr(smoothmax, "_stretch_call", counted)
    rho, t_end = 10.0, 0.6
    for t_s in np.linspace(0.01, 0.55, 200)[19:23]:
        stats.clear()
        metrics = {"early": {"ks_max": "push.f.u", "sharpness": rho, "window": [0.0, float(t_s)]},
                   "whole": {"ks_max": "push.f.u", "sharpness": rho}}
        r = stepped.simulate(metrics=metrics, params={"step.start_time": t_s}, t_end=t_end, dt=0.01,
                             rtol=1e-8, atol=1e-10)
        assert r.metrics["early"] == 0.0
        assert all(st["netfails"] == 0 and st["nsteps"] < 40 for st in stats[:2])  # the stretches to t_s
        # (1/rho) log((t_s + (t_end - t_s) e^(rho F)) / t_end) and its derivatives
        big = math.exp(rho * F)
        mean = t_s + (t_end - t_s) * big
        assert abs(r.metrics["whole"] - math.log(mean / t_end) / rho) < 1e-14
    for method in ("tangents", "replay"):
        S = stepped.sensitivities(metrics={"whole": metrics["whole"]}, wrt=["step.start_time", "step.height"],
                                  method=method, params={"step.start_time": t_s}, t_end=t_end, dt=0.01,
                                  rtol=1e-8, atol=1e-10)
        g = S.gradient["whole"]
        assert abs(g["step.start_time"] - (1 - big) / mean / rho) < 1e-12
        assert abs(g["step.height"] - (t_end - t_s) * big / mean) < 1e-12


class CubicForce(Component):
    """flange.f = -w with w + w^3 = u: an algebraic force (the model is a DAE)."""

    u = RealInput("the signal", unit="N")
    flange = Flange("driven flange")
    w = Variable(unit="N", doc="w + w^3 = u")

    def equations(self, x):
        return {"flange.f = -w": x.flange.f + x.w, "w + w^3 = u": x.w + x.w ** 3 - x.u.u}


def test_a_dae_sample_at_a_time_event_is_its_right_limit_throughout():
    """A Step of 1 through a gain of 2 into w + w^3 = u: at t_s the sample held u = 2 (the
    law at t_s) beside w = 0 (the algebraic state of the integration up to t_s), which
    breaks its equation; now w is solved again there, w = 1, as an ODE's sample at t_s is
    the right limit in every variable."""
    s = cd.System("cubic")
    s.add("mass", Mass(m=1.0))
    s.add("push", CubicForce())
    s.add("step", Step(height=1.0, start_time=T_STEP))
    s.add("gain", Gain(k=2.0))
    s.connect("push.flange", "mass.flange_b")
    s.connect("step.y", "gain.u")
    s.connect("gain.y", "push.u")
    model = s.compile()
    assert model.alg_names  # a DAE
    r = model.simulate(t_end=0.5, dt=0.01)
    w, u = r["push.w"], r["gain.y.u"]
    assert np.max(np.abs(w + w ** 3 - u)) < 1e-12  # every sample, the one at t_s too
    at = int(np.flatnonzero(np.abs(r.t - T_STEP) < 1e-12)[0])
    assert (w[at - 1], w[at], r["mass.v"][at]) == (0.0, pytest.approx(1.0, abs=1e-12), 0.0)
    after = r.t > T_STEP
    np.testing.assert_allclose(r["mass.v"][after], 1.0 * (r.t[after] - T_STEP), atol=1e-9)


def drive_pair():
    """A trapezoidal drive (a 5, d 9 m/s^2, 1 m/s, braking 70 ms after t = 0.3 s) moves a
    2 kg body rigidly; a spring-damper (400 N/m, 3 N.s/m) ties a 0.7 kg body to it, at
    rest at the start. The drive's reaction force is least just before the stop, while
    the body still brakes at 9 m/s^2 and the spring pulls it back."""
    s = cd.System("drive_pair")
    s.add("trig", Constant(k=0.3))
    s.add("drive", TrapezoidalDrive(a=5.0, d=9.0, v_cruise=1.0, dead_time=0.07))
    s.add("mass", Mass(m=2.0))
    s.add("k", SpringDamper(c=400.0, d=3.0, s_rel0=0.2))
    s.add("m2", Mass(m=0.7, s0=0.25))
    for a, b in [("trig.y", "drive.trigger"), ("drive.flange", "mass.flange_a"),
                 ("mass.flange_b", "k.flange_a"), ("k.flange_b", "m2.flange_a")]:
        s.connect(a, b)
    s.initial(steady=["m2"])
    return s.compile()


def test_a_min_just_before_a_time_event_moves_with_the_event():
    """The minimum of the drive's reaction force is its left limit at the drive's stop (a
    time event): the search offered only the knot's right limit there and found the
    minimum 6.6e-12 s before the stop as an interior root, whose gradient (both methods)
    missed the stop time's shift: d/d dead_time 37.1 against -49.6 (central differences),
    d/d d -3.21 against -2.14. Now the knot's left limit is a candidate, at the knot."""
    model = drive_pair()
    run = dict(t_end=0.6, dt=1e-3, rtol=1e-11, atol=1e-13)
    metrics = {"F_min": {"min": "mass.flange_a.f"}}
    wrt = ["drive.dead_time", "drive.d"]
    for method in ("tangents", "replay"):
        grad = model.sensitivities(metrics=metrics, wrt=wrt, method=method, **run).gradient["F_min"]
        for name in wrt:
            p0 = model.defaults[name]
            h = 1e-4 * p0
            up, down = (model.simulate(params={name: p0 + sign * h}, metrics=metrics, **run).metrics["F_min"]
                        for sign in (1, -1))
            assert grad[name] == pytest.approx((up - down) / (2 * h), rel=1e-4), (method, name)
