"""A bracket (output interval) in which a condition changes sign several times: the
crossing located is the first one, and a located extremum does not depend on the output
grid (a contact begun, ended and begun again inside one output interval once had its
first touch skipped, and with it the pull peak just after it:
cedecouple.simulate.crossings.first_in_bracket, find_excursion)."""

import numpy as np
import pytest
from scipy.optimize import brentq

import cedecouple
import cedecouple as cd
from cedecouple.library import Damper, Fixed, Mass, RelativePositionSensor, Spring, ThresholdSensor

K, M, D, S0, LEVEL = 400.0, 1.0, 0.2, 0.1, -0.09  # N/m, kg, N.s/m, m, m
TIGHT = dict(rtol=1e-10, atol=1e-12)
HYDRAULIC = "models/paper/hydraulic_small_object.yaml"
DESIGN = {"orifice_radius": 0.009, "gas_preload": 600.0, "dead_time": 0.07}  # m, Pa, s


def ringing():
    """A lightly damped oscillator from S0 [m]; a sensor fires when it falls through LEVEL."""
    s = cd.System("ringing")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=K))
    s.add("damper", Damper(d=D))
    s.add("mass", Mass(m=M, s0=S0))
    s.add("rel", RelativePositionSensor())
    s.add("sensor", ThresholdSensor(threshold=LEVEL, direction="falling"))
    for a, b in [("wall.flange", "spring.flange_a"), ("wall.flange", "damper.flange_a"),
                 ("spring.flange_b", "mass.flange_a"), ("damper.flange_b", "mass.flange_a"),
                 ("wall.flange", "rel.flange_a"), ("mass.flange_a", "rel.flange_b"), ("rel.s_rel", "sensor.u")]:
        s.connect(a, b)
    return s.compile()


def position(t):
    """The closed form [m] of the mass released at rest from S0."""
    a = D / (2 * M)
    wd = np.sqrt(K / M - a * a)
    return S0 * np.exp(-a * t) * (np.cos(wd * t) + a / wd * np.sin(wd * t))


@pytest.mark.parametrize("t_end", [0.46, 0.47, 0.48])
def test_the_first_of_three_sign_changes_in_one_interval_fires(t_end):
    # s falls through LEVEL at ~0.136 s, rises back at ~0.178 s, falls again at ~0.454 s:
    # the one output interval [0, t_end] shows a single sign change
    first = brentq(lambda t: position(t) - LEVEL, 0.10, 0.157, xtol=1e-15)
    third = brentq(lambda t: position(t) - LEVEL, 0.40, 0.471, xtol=1e-15)
    assert position(t_end) < LEVEL < position(0.3) and third < t_end
    r = ringing().simulate(t_eval=[0.0, t_end], **TIGHT)
    assert r.events["sensor.fired"] == pytest.approx(first, abs=1e-9)


def test_located_minimum_inside_one_interval_with_several_peaks():
    # three troughs inside the single output interval [0, 1 s]: the deepest is the first
    a = D / (2 * M)
    wd = np.sqrt(K / M - a * a)
    r = ringing().simulate(t_eval=[0.0, 1.0], metrics={"low": {"min": "mass.s"}, "high": {"max": "mass.v"}},
                           **TIGHT)
    assert r.metrics["low"] == pytest.approx(-S0 * np.exp(-a * np.pi / wd), rel=1e-8)
    # the largest speed towards +x: v = S0 (w0^2 / wd) e^{-a t} sin(wd t) (-1), first peak
    w0 = np.sqrt(K / M)
    t_v = (np.pi + np.arctan(wd / a)) / wd
    v_peak = -S0 * w0 ** 2 / wd * np.exp(-a * t_v) * np.sin(wd * t_v)
    assert r.metrics["high"] == pytest.approx(v_peak, rel=1e-8)


def test_located_pull_peak_is_the_same_on_any_output_grid():
    model = cedecouple.load(HYDRAULIC).compile()
    spec = {"pull": {"max": "flange_force"}}
    fine = model.simulate(DESIGN, dt=1e-5, metrics=spec, **TIGHT)
    assert fine.stats["switches"] == 3  # touch, leave, touch again within 11 ms
    for grid in (dict(n_out=12), dict(n_out=56), dict(dt=0.05)):
        got = model.simulate(DESIGN, metrics=spec, **grid, **TIGHT)
        assert got.stats["switches"] == fine.stats["switches"], grid
        assert got.metrics["pull"] == pytest.approx(fine.metrics["pull"], rel=1e-6), grid


def test_earlier_crossing_probed_only_where_the_indicators_show_one():
    # Newton's bridges carry the condition indicators: with one sign change in [0, 0.15]
    # the sensor's condition was never below LEVEL before the root (no probe); with three
    # in [0, 0.47] Newton lands on a later one, the indicators show the earlier stretch
    # below LEVEL, and the probe finds the first
    first = brentq(lambda t: position(t) - LEVEL, 0.10, 0.157, xtol=1e-15)
    model = ringing()
    one = model.simulate(t_eval=[0.0, 0.15], **TIGHT)
    assert one.events["sensor.fired"] == pytest.approx(first, abs=1e-9)
    assert one.stats["first_checks"] == 0
    three = model.simulate(t_eval=[0.0, 0.47], **TIGHT)
    assert three.events["sensor.fired"] == pytest.approx(first, abs=1e-9)
    assert three.stats["first_checks"] >= 1
