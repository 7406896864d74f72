"""The noise floor of the hidden-excursion test (cedecouple.simulate.crossings.noise_floor):
an interval's one-sided integral of a condition counts only above the condition's
tolerance times the interval. Checked against closed forms, against a run without the
floor (the same results, fewer probes), and with real contacts just above the floor,
which must still be found."""

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import cedecouple as cd
import cedecouple.simulate.crossings as crossings
from cedecouple.analysis.tangents import Tangents
from cedecouple.compiler.conditions import Crossing, CrossingKind
from cedecouple.core.component import Component, Event, State
from cedecouple.library import (ConstantForce, Fixed, HuntCrossleyContact, KelvinVoigtStop, Mass, PositionSensor,
                                ThresholdSensor)
from cedecouple.simulate.crossings import hidden_crossings, noise_floor, suspicious
from cedecouple.simulate.indicators import condition_tolerance

MODELS = Path(__file__).resolve().parents[1] / "models" / "paper"


class Two(Component):
    """Two states of known rates and one condition g = 2 a - 3 b + 5 (units: those of a)."""

    a = State(start=1.0)
    b = State(start=-4.0)
    cross = Event(direction=+1)

    def equations(self, x):
        return {"der(a) = 1": x.der(x.a) - 1.0, "der(b) = -1": x.der(x.b) + 1.0}

    def conditions(self, x):
        return {"cross": 2 * x.a - 3 * x.b + 5}


def test_condition_tolerance_is_the_states_tolerances_carried_into_the_condition():
    s = cd.System("two")
    s.add("two", Two())
    model = s.compile()
    p, e = model.parameter_vector({}), model.no_events()
    a_idx, b_idx = model.state_names.index("two.a"), model.state_names.index("two.b")
    x = np.zeros(model.n_states)
    x[a_idx], x[b_idx] = 0.5, -7.0
    rtol, atol = 1e-6, 1e-9
    eps = condition_tolerance(model.simulator, 0.0, x, np.zeros(0), p, e, rtol, atol)
    assert eps[0] == pytest.approx(2 * (atol + rtol * 0.5) + 3 * (atol + rtol * 7.0), rel=1e-14)
    # the floor over an interval of 2 ms: the larger end's tolerance times 2 ms
    x1 = x.copy()
    x1[b_idx] = -9.0
    tol = lambda t, xx, zz: condition_tolerance(model.simulator, t, xx, zz, p, e, rtol, atol)
    floor = noise_floor(tol, 0.0, x, np.zeros(0), 2e-3, x1, np.zeros(0))
    assert floor[0] == pytest.approx(crossings.NOISE_FACTOR * 2e-3
                                     * (2 * (atol + rtol * 0.5) + 3 * (atol + rtol * 9.0)), rel=1e-14)


def test_an_integral_counts_only_above_the_floor():
    up = Crossing(0, "up", "o", CrossingKind.EVENT, +1, event_slot=0)
    g0, g1 = np.array([[-1.0, -1.0, 1.0]]), np.array([[-1.0, -1.0, 1.0]])
    pos = np.array([[2e-12, 0.5e-12, 0.0]])
    neg = np.array([[0.0, 0.0, 3e-12]])
    floor = np.full((1, 3), 1e-12)
    assert list(suspicious([up], g0, g1, pos, neg)) == [True, True, True]
    assert list(suspicious([up], g0, g1, pos, neg, floor)) == [True, False, True]
    # hidden_crossings: the same choice, with the floor from each interval's tolerance
    X = np.zeros((1, 3))
    tol = lambda t, x, z: np.array([1e-9])  # 1e-9 times 1 ms: 1e-12
    t0s, ts = np.array([0.0, 1e-3, 2e-3]), np.array([1e-3, 2e-3, 3e-3])
    stats = {}
    floor_at = lambda k: noise_floor(tol, t0s[k], X[:, k], X[:0, k], ts[k], X[:, k], X[:0, k])
    kept = hidden_crossings([up], g0, g1, pos, neg, floor_at, stats)
    assert list(kept) == [0, 2] and stats["excursions_ignored"] == 1
    assert hidden_crossings([up], g0, g1, pos, neg, floor_at, first=1) == [2]
    assert hidden_crossings([up], g0, g1, pos, neg, floor_at, last=1) == [0]


@pytest.mark.parametrize("scenario,grid,states", [("hydraulic_small_object", dict(dt=1e-3), False),
                                                  ("hydraulic_small_object", dict(dt=1e-3), True),
                                                  ("hydraulic_small_object", dict(dt=1e-4), True),
                                                  ("bistable_small_object", dict(n_out=401), True)])
def test_the_false_alarms_are_gone_and_nothing_else_changes(scenario, grid, states, monkeypatch):
    """The paper runs probe fewer intervals than without the floor (every interval the
    floor drops was a false alarm: the results are bitwise those of the run without it).
    The hydraulic model at 1 ms with quadrature indicators probed 3 intervals where the
    forward-stop condition is -7e-5 m at both ends and its integral of max(0, g) grew by
    1e-18..1e-13 m s; with indicator states 4 (the noise there: up to 1e-11 m s). Since
    the integrations up to a time event end just before it (tests/test_time_event_side.py)
    the trajectory differs within its tolerance, and the counts were 4 and 3; since the
    start takes Newton's last step (the gripper exactly at rest, tests/test_start_at_rest.py)
    they are 3 and 4 again."""
    model = cd.load(MODELS / f"{scenario}.yaml").compile()
    opts = dict(t_end=0.55, indicator_states=states, **grid)
    floored = model.simulate(**opts)
    monkeypatch.setattr(crossings, "NOISE_FACTOR", 0.0)
    bare = model.simulate(**opts)
    assert bare.stats["excursions_ignored"] == 0
    assert floored.stats["excursions_ignored"] > 0
    assert floored.stats["excursion_probes"] < bare.stats["excursion_probes"]
    assert floored.stats["excursion_probes"] + floored.stats["excursions_ignored"] >= bare.stats["excursion_probes"]
    assert floored.metrics == bare.metrics and floored.events == bare.events
    assert np.array_equal(floored.t, bare.t) and np.array_equal(floored["stroke"], bare["stroke"])
    if grid == dict(dt=1e-3):
        assert bare.stats["excursion_probes"] == (4 if states else 3)
        assert floored.stats["excursion_probes"] == 0


K, M, V = 1e6, 0.01, 1.0  # stop stiffness [N/m], body mass [kg], speed [m/s]
D_MAX, W = V * math.sqrt(M / K), math.pi * math.sqrt(M / K)  # 0.1 mm deep, 0.314 ms long


def far_stop(offset: float, kind: str):
    """A 0.01 kg body at 1 m/s onto an end-stop 11.3 mm ahead, both ``offset`` [m] from
    the origin (the gap's tolerance, atol + rtol * offset, grows with it). ``"switch"``:
    an elastic Kelvin-Voigt stop (k = 1e6 N/m, no damping), whose first touch is a
    switch: 0.1 mm deep for pi sqrt(m / k) = 0.314 ms, peak force k v sqrt(m / k) = 100 N.
    ``"event"``: the issue's Hunt-Crossley wall (k = 1e8 N/m^1.5, about 0.35 ms and
    0.107 mm deep), and a sensor event when the body passes the wall's face (it fires at
    11.3 ms, however briefly the body is past it)."""
    s = cd.System(f"far_{kind}")
    s.add("body", Mass(m=M, s0=offset, v0=V))
    s.add("wall", Fixed(s0=offset + 0.0113))
    if kind == "switch":
        s.add("contact", KelvinVoigtStop(k=K, c=0.0))
    else:
        s.add("contact", HuntCrossleyContact(k=1e8, chi=0.0))
        s.add("position", PositionSensor())
        s.add("sensor", ThresholdSensor(threshold=offset + 0.0113, direction="rising"))
        s.connect("body.flange_a", "position.flange")
        s.connect("position.s", "sensor.u")
    s.connect("body.flange_b", "contact.flange_a")
    s.connect("contact.flange_b", "wall.flange")
    return s.compile()


RTOL, ATOL = 1e-10, 1e-12


def contact_margin(offset, dt):
    """The switch contact's integral of max(0, d) [m s], (2 / pi) D_MAX W, over the floor
    of its output interval (the gap's tolerance times the interval)."""
    return (2 / math.pi) * D_MAX * W / (crossings.NOISE_FACTOR * (ATOL + RTOL * offset) * dt)


@pytest.mark.parametrize("kind", ["switch", "event"])
@pytest.mark.parametrize("offset,dt", [(2e4, 2e-3), (2e3, 2e-2)])
def test_a_contact_just_above_the_floor_is_found(offset, dt, kind):
    """A 0.3 ms contact between two samples of a 2 ms and a 20 ms grid, far enough from
    the origin that its integral is only 3-6 times the floor: found and located, against
    the closed forms (the touch at 11.3 ms, the peak force, the elastic rebound)."""
    assert 2 < contact_margin(offset, dt) < 7
    model = far_stop(offset, kind)
    opts = dict(t_end=0.04, rtol=RTOL, atol=ATOL, metrics={"peak": {"max": "contact.F"}})
    r = model.simulate(dt=dt, **opts)
    assert np.max(r["contact.F"][r.is_sample]) == 0.0  # no sample sees the contact
    assert r.stats["excursion_probes"] >= 1
    if kind == "switch":
        assert r.stats["switches"] == 1
        touch = r.t[~r.is_sample]
        assert touch == pytest.approx([0.0113, 0.0113], abs=1e-9)  # 11.3 mm at 1 m/s
        assert r.metrics["peak"] == pytest.approx(K * D_MAX, rel=1e-4)
    else:
        assert r.events["sensor.fired"] == pytest.approx(0.0113, abs=1e-9)
        fine = model.simulate(dt=5e-6, **opts)
        assert r.metrics["peak"] == pytest.approx(fine.metrics["peak"], rel=1e-3)
    assert r["body.v"][-1] == pytest.approx(-V, rel=1e-4)  # an elastic rebound


def test_a_contact_below_the_floor_is_not_seen_as_documented():
    """The limit of the rule (docs/analysis.md): 10 times further out on the 20 ms grid
    the sensor's excursion integrates to less than the floor, so the interval is taken
    for noise and the sensor does not fire (the body still rebounds: the contact force
    is in the equations; only the event is lost). A finer grid finds it."""
    assert contact_margin(2e4, 2e-2) < 0.7
    model = far_stop(2e4, "event")
    r = model.simulate(t_end=0.04, dt=2e-2, rtol=RTOL, atol=ATOL, metrics={})
    assert r.stats["excursions_ignored"] >= 1 and r.stats["excursion_probes"] == 0
    assert r.events["sensor.fired"] is None
    assert r["body.v"][-1] == pytest.approx(-V, rel=1e-4)
    finer = model.simulate(t_end=0.04, dt=2e-3, rtol=RTOL, atol=ATOL, metrics={})
    assert finer.events["sensor.fired"] == pytest.approx(0.0113, abs=1e-9)


A, VT, V0 = 1.0, 0.01, 0.1513  # deceleration [m/s^2], touch speed [m/s], start speed [m/s]


def graze(offset: float = 0.0):
    """A 0.01 kg body at 0.1513 m/s, decelerated at 1 m/s^2 by a constant force, grazes an
    elastic Kelvin-Voigt stop (k = 1e6 N/m) placed so that it arrives at 10 mm/s: the touch
    at (v0 - v_t) / a = 0.1413 s, 1 um deep for 0.314 ms, peak force
    sqrt((m a)^2 + m k v_t^2) - m a (:func:`graze_peak`; about sqrt(m k) v_t - m a).
    After 0.14 s of free flight the grid integrator's steps are far longer than the
    contact and step over it; the bridge from the last point sees it."""
    L = (V0 ** 2 - VT ** 2) / (2 * A)
    s = cd.System("graze")
    v0 = s.parameter("v0", V0, unit="m/s")
    s.add("body", Mass(m=M, s0=offset, v0=v0))
    s.add("push", ConstantForce(F=-M * A))
    s.add("stop", KelvinVoigtStop(k=K, c=0.0))
    s.add("wall", Fixed(s0=offset + L))
    s.connect("push.flange", "body.flange_a")
    s.connect("body.flange_b", "stop.flange_a")
    s.connect("stop.flange_b", "wall.flange")
    return s.compile()


@pytest.mark.parametrize("offset,dt", [(0.0, 1e-3), (0.0, 2e-2), (20.0, 2e-2)])
def test_a_graze_the_points_step_over_is_located_at_its_touch(offset, dt):
    """The touch at its closed-form time on a 1 ms and a 20 ms grid, also 20 m from the
    origin where its integral (2 / pi) d w = 2e-10 m s is 5 times the floor (it was taken
    at the end of its output interval: 18.7 ms late on the 20 ms grid)."""
    margin = (2 / math.pi) * (VT / math.sqrt(K / M)) * W / ((ATOL + RTOL * offset) * dt)
    assert margin > 3
    r = graze(offset).simulate(t_end=0.3, dt=dt, rtol=RTOL, atol=ATOL, metrics={"peak": {"max": "stop.F"}})
    assert r.stats["switches"] == 1
    touch = r.t[~r.is_sample]
    # to the position's tolerance over the touch speed (2e-9 m / 0.01 m/s at 20 m)
    assert touch == pytest.approx([(V0 - VT) / A] * 2, abs=max(1e-9, 10 * (ATOL + RTOL * offset) / VT))
    # 6e-8 at the origin; 9e-5 at 20 m, where the position's tolerance is 2e-9 m of the 1 um
    assert r.metrics["peak"] == pytest.approx(graze_peak(VT), rel=1e-6 if offset == 0 else 1e-4)


GRAZE_TOLERANCES = (0.5, 0.7, 1.0, 1.5)  # factors of RTOL and ATOL


def graze_gradients(f: float, metrics: dict, wrt=("v0",), **kw):
    """``graze().sensitivities`` at RTOL and ATOL times ``f`` (20 ms output)."""
    opts = dict(t_end=0.3, dt=2e-2, rtol=RTOL * f, atol=ATOL * f)
    return graze().sensitivities(metrics=metrics, wrt=list(wrt), **opts, **kw), opts


def graze_peak(v_t: float) -> float:
    """The peak force [N] of the elastic contact at touch speed v_t [m/s] with the push m a:
    k times the largest depth of d'' = -(k / m) d - a, d(0) = 0, d'(0) = v_t."""
    return math.sqrt((M * A) ** 2 + M * K * v_t ** 2) - M * A


def graze_peak_gradients(v_t: float) -> dict:
    """d :func:`graze_peak` / d v0 = m k v0 / sqrt((m a)^2 + m k v_t^2) (v_t = sqrt(v0^2 -
    2 a L), dv_t/dv0 = v0 / v_t) and d/d k = m v_t^2 / (2 sqrt(...))."""
    root = math.sqrt((M * A) ** 2 + M * K * v_t ** 2)
    return {"v0": M * K * V0 / root, "stop.k": M * v_t ** 2 / (2 * root)}


@pytest.mark.parametrize("f", GRAZE_TOLERANCES)
def test_the_peak_of_a_graze_has_the_closed_form_gradient(f):
    """d peak / d v0 = 1512.924 N s/m (:func:`graze_peak_gradients`) over tolerance factors,
    and against central differences. At f <= 0.8 the tangents' bridge to the touch (with
    its extra direction T) stalls and its directions are integrated one at a time, which
    ended on either side of the contact's kink: the gradient was 2.4e-4 (f 0.5) and 3.4e-4
    (f 0.7) off, and on the exact value at f >= 0.85 (Tangents._moving_end)."""
    spec = {"peak": {"max": "stop.F"}}
    S, opts = graze_gradients(f, spec)
    assert S.gradient["peak"]["v0"] == pytest.approx(graze_peak_gradients(VT)["v0"], rel=1e-6)
    h = 1e-6
    rp, rm = (graze().simulate(params={"v0": V0 + d}, metrics=spec, **opts).metrics["peak"] for d in (h, -h))
    assert S.gradient["peak"]["v0"] == pytest.approx((rp - rm) / (2 * h), rel=1e-4)


def test_the_peak_of_a_graze_has_the_closed_form_gradient_in_two_directions(monkeypatch):
    """Two directions (v0 and the stop's k) through the same split bridge: each exact (the
    touch's bridge is split at f 0.5, so this takes the bridge moving with the root)."""
    moving = []
    original = Tangents._moving_end
    monkeypatch.setattr(Tangents, "_moving_end", lambda self, *a: moving.append(a) or original(self, *a))
    S, _ = graze_gradients(0.5, {"peak": {"max": "stop.F"}}, ("v0", "stop.k"))
    assert len(moving) == 1
    for name, exact in graze_peak_gradients(VT).items():
        assert S.gradient["peak"][name] == pytest.approx(exact, rel=1e-6)


@pytest.mark.parametrize("f", GRAZE_TOLERANCES[:2])
def test_every_metric_past_a_graze_has_the_exact_gradient(f):
    """What follows the touch takes its tangents too (the same split bridge put them
    1.2e-4..3.4e-4 off): the lowest velocity, at the run's end (the window's edge),
    v(t_end) = -v_t - a (t_end - t* - t_c), and the impulse 2 m v_t - m a t_c, with the
    contact time t_c = 2 atan(u) / w (w = sqrt(k / m), u = v_t w / a); d/d v0 with
    dv_t/dv0 = v0 / v_t: 1 - 2 r + 2 r / (1 + u^2) and 2 m r u^2 / (1 + u^2) (r = v0 / v_t).
    The smooth maximum (ks_max) against the replay."""
    spec = {"v_low": {"min": "body.v"}, "impulse": {"integral": "stop.F"},
            "ks": {"ks_max": "stop.F", "sharpness": 0.05}}
    S, _ = graze_gradients(f, spec)
    r, u = V0 / VT, VT * math.sqrt(K / M) / A
    assert S.gradient["v_low"]["v0"] == pytest.approx(1 - 2 * r + 2 * r / (1 + u * u), rel=1e-6)
    assert S.gradient["impulse"]["v0"] == pytest.approx(2 * M * r * u * u / (1 + u * u), rel=1e-6)
    replay, _ = graze_gradients(f, {"ks": spec["ks"]}, method="replay")
    assert S.gradient["ks"]["v0"] == pytest.approx(replay.gradient["ks"]["v0"], rel=1e-6)
