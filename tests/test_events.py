"""Drive, threshold sensor, state and time events, and sensitivities through events."""

import casadi as ca
import numpy as np
import pytest

import cedecouple as cd
from cedecouple.library import (Constant, Damper, Mass, RelativePositionSensor, Spring,
                                ThresholdSensor, TrapezoidalDrive)
from cedecouple.library.drive import trapezoid
from cedecouple.analysis.sensitivity import build_graph

A, D, VC, DT = 5.0, 9.0, 1.0, 0.07
TOL = dict(rtol=1e-10, atol=1e-12)


def pushed_mass(trigger: str | float = "sensor", threshold=-0.02):
    """A drive pushes a mass through a spring and a damper; the sensor watches the spring."""
    s = cd.System("pushed_mass")
    s.add("drive", TrapezoidalDrive(a=A, d=D, v_cruise=VC, dead_time=DT))
    s.add("spring", Spring(c=200.0))
    s.add("damper", Damper(d=5.0))
    s.add("mass", Mass(m=1.0))
    s.add("rel", RelativePositionSensor())
    for a, b in [("drive.flange", "spring.flange_a"), ("spring.flange_b", "mass.flange_a"),
                 ("drive.flange", "damper.flange_a"), ("damper.flange_b", "mass.flange_a"),
                 ("drive.flange", "rel.flange_a"), ("mass.flange_a", "rel.flange_b")]:
        s.connect(a, b)
    if trigger == "sensor":
        s.add("sensor", ThresholdSensor(threshold=threshold, direction="falling"))
        s.connect("rel.s_rel", "sensor.u")
        s.connect("sensor.fired_at", "drive.trigger")
    else:
        s.add("trig", Constant(k=trigger))
        s.connect("trig.y", "drive.trigger")
    return s.compile()


def test_drive_follows_the_analytic_trapezoid_for_a_known_trigger():
    t_trig = 0.3
    m = pushed_mass(trigger=t_trig)
    r = m.simulate(t_end=1.0, n_out=2001, **TOL)
    s_ref, v_ref = trapezoid(r.t, A, D, VC, t_trig + DT)
    np.testing.assert_allclose(r["drive.flange.s"], s_ref, atol=1e-14)
    np.testing.assert_allclose(r["drive.flange.v"], v_ref, atol=1e-14)
    # braking starts exactly one dead time after the trigger
    v = r["drive.flange.v"]
    before = r.t <= t_trig + DT
    assert np.all(np.abs(v[before & (r.t >= VC / A)] - VC) < 1e-14)
    after = (r.t > t_trig + DT) & (r.t < t_trig + DT + VC / D)
    np.testing.assert_allclose(v[after], VC - D * (r.t[after] - t_trig - DT), atol=1e-12)
    # the kinks are integration boundaries: acceleration end, braking start, stop
    assert r.stats["segments"] == 4


def test_drive_profile_closed_form_values():
    s, v = trapezoid(np.array([0.1, 0.2, 0.3, 0.37, 0.4, 0.5]), A, D, VC, 0.37)
    np.testing.assert_allclose(v, [0.5, 1.0, 1.0, 1.0, 1.0 - 9 * 0.03, 0.0], atol=1e-15)
    s_b = 0.5 * A * 0.2 ** 2 + VC * 0.17
    np.testing.assert_allclose(s[:4], [0.025, 0.1, 0.2, s_b], atol=1e-15)
    np.testing.assert_allclose(s[5], s_b + VC ** 2 / (2 * D), atol=1e-15)


def test_sensor_event_is_located_on_the_trajectory():
    m = pushed_mass()
    r = m.simulate(t_end=0.6, n_out=601, **TOL)
    t_ev = r.events["sensor.fired"]
    assert t_ev is not None and 0.05 < t_ev < 0.3
    at = r.event_values["sensor.fired"]
    # the relative position at the located time equals the threshold; its rate there is
    # about -1 m/s, so 1e-10 s corresponds to about 1e-10 m
    rate = abs(at["mass.v"] - at["drive.flange.v"])
    assert abs(at["rel.s_rel.u"] + 0.02) < rate * 1e-10 + 1e-13
    assert at["sensor.active.u"] == 1.0
    # the drive brakes one dead time after the detection
    s_ref, v_ref = trapezoid(r.t, A, D, VC, t_ev + DT)
    np.testing.assert_allclose(r["drive.flange.v"], v_ref, atol=1e-12)
    assert r.event_occurred("fired")


def test_trigger_that_never_fires():
    m = pushed_mass(threshold=-5.0)  # the spring never deflects 5 m
    r = m.simulate(t_end=0.6, **TOL)
    assert r.events["sensor.fired"] is None
    assert not r.event_occurred("sensor.fired")
    np.testing.assert_allclose(r["drive.flange.v"][r.t >= 0.2], VC, atol=1e-14)  # never brakes
    assert np.all(r["sensor.active.u"] == 0.0)


@pytest.mark.parametrize("param", ["spring.c", "drive.dead_time", "sensor.threshold", "mass.m"])
def test_sensitivity_through_the_event_matches_central_differences(param):
    m = pushed_mass()
    t_end, n = 0.6, 601
    r = m.simulate(t_end=t_end, n_out=n, exact_plan=True, **TOL)
    g = build_graph(m, r.plan)
    out = ca.vertcat(g.X[:, -1], g.final_e)
    k = m.parameter_names.index(param)
    F = g.function("F", [out, ca.jacobian(out, g.P)[:, k]])
    val, dval = (np.asarray(v).ravel() for v in F(r.plan.p))
    np.testing.assert_allclose(val[:2], [r["mass.s"][-1], r["mass.v"][-1]], rtol=1e-12)
    p0 = r.plan.p[k]
    h = 1e-5 * abs(p0)
    rp = m.simulate(params={param: p0 + h}, t_end=t_end, n_out=n, **TOL)
    rm = m.simulate(params={param: p0 - h}, t_end=t_end, n_out=n, **TOL)
    fd = np.array([(rp["mass.s"][-1] - rm["mass.s"][-1]), (rp["mass.v"][-1] - rm["mass.v"][-1]),
                   (rp.events["sensor.fired"] - rm.events["sensor.fired"])]) / (2 * h)
    scale = np.maximum(np.abs(fd), 1e-3 * np.max(np.abs(fd)))
    assert np.all(np.abs(dval - fd) <= 1e-5 * scale + 1e-9), (dval, fd)
    if param in ("spring.c", "sensor.threshold", "mass.m"):
        assert abs(dval[2]) > 1e-6  # the event time does depend on it


def test_output_spacing_just_above_the_event_resolution_fills_every_sample():
    # regression: the refined detection grid once held near-duplicates of output times,
    # leaving output samples at zero (an infinite gas pressure in a sweep)
    m = pushed_mass()
    r = m.simulate(t_end=0.55, n_out=501, **TOL)  # spacing 1.1 ms > event_dt 1 ms
    r_fine = m.simulate(t_eval=r.t[r.is_sample], event_dt=1e-4, **TOL)
    assert np.all(np.isfinite(r["mass.s"])) and np.all(r["mass.s"][1:] > 0)
    np.testing.assert_allclose(r["mass.s"][r.is_sample], r_fine["mass.s"][r_fine.is_sample],
                               rtol=1e-6, atol=1e-9)
