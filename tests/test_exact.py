"""Results that do not depend on the output grid: crossings found between any two
samples, extrema located on the continuous trajectory, integrals as quadratures, the
two sides of every crossing in the Result; checked against closed forms, fine-output
runs and central differences."""

import math

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.library import Fixed, HuntCrossleyContact, Mass

TIGHT = dict(rtol=1e-10, atol=1e-12)


def hunt_crossley_wall(chi=0.0):
    """A 0.01 kg body at 1 m/s onto a Hunt-Crossley wall (k = 1e8 N/m^1.5) 11.3 mm ahead:
    the contact starts at 11.3 ms and lasts about 0.35 ms."""
    s = cd.System("wall_impact")
    m = s.parameter("m", 0.01, unit="kg")
    s.add("body", Mass(m=m, s0=0.0, v0=1.0))
    s.add("contact", HuntCrossleyContact(k=1e8, chi=chi))
    s.add("wall", Fixed(s0=0.0113))
    s.connect("body.flange_b", "contact.flange_a")
    s.connect("contact.flange_b", "wall.flange")
    return s.compile()


def closed_form_peak(m=0.01, v=1.0, k=1e8):
    """Undamped Hunt-Crossley impact: m v^2 / 2 = (2/5) k d^2.5 at the deepest point,
    where the force k d^1.5 peaks [N]."""
    d_max = (5 * m * v ** 2 / (4 * k)) ** 0.4
    return k * d_max ** 1.5


METRICS = {"peak": {"max": "contact.F"}, "impulse": {"integral": "contact.F"},
           "deceleration": {"min": "body.a"}}


@pytest.fixture(scope="module")
def wall():
    return hunt_crossley_wall()


def test_a_contact_between_two_samples_is_found_and_its_peak_located(wall):
    coarse = wall.simulate(t_end=0.02, dt=2e-3, metrics=METRICS, **TIGHT)
    assert np.max(coarse["contact.F"][coarse.is_sample]) == 0.0  # no sample sees the contact
    fine = wall.simulate(t_end=0.02, dt=5e-6, metrics=METRICS, **TIGHT)
    assert coarse.metrics["peak"] == pytest.approx(np.max(fine["contact.F"]), rel=1e-3)
    assert coarse.metrics["peak"] == pytest.approx(fine.metrics["peak"], rel=1e-7)
    assert coarse.metrics["peak"] == pytest.approx(closed_form_peak(), rel=1e-6)
    # impulse of an elastic impact: 2 m v; it leaves at -1 m/s
    assert coarse.metrics["impulse"] == pytest.approx(2 * 0.01 * 1.0, rel=1e-6)
    assert coarse.metrics["deceleration"] == pytest.approx(-closed_form_peak() / 0.01, rel=1e-6)


def test_gradients_of_max_min_integral_equal_closed_forms_and_differences(wall):
    S = wall.sensitivities(metrics=METRICS, wrt=["m"], t_end=0.02, dt=2e-3, **TIGHT)
    # peak = k d^1.5 with d ~ m^0.4: d peak / dm = 0.6 peak / m; impulse 2 m v: 2 v;
    # the deceleration -peak / m: 0.4 peak / m^2
    peak = closed_form_peak()
    assert S.gradient["peak"]["m"] == pytest.approx(0.6 * peak / 0.01, rel=1e-5)
    assert S.gradient["deceleration"]["m"] == pytest.approx(0.4 * peak / 0.01 ** 2, rel=1e-5)
    assert S.gradient["impulse"]["m"] == pytest.approx(2.0, rel=1e-5)
    h = 1e-5
    rp = wall.simulate(params={"m": 0.01 + h}, t_end=0.02, dt=2e-3, metrics=METRICS, **TIGHT)
    rm = wall.simulate(params={"m": 0.01 - h}, t_end=0.02, dt=2e-3, metrics=METRICS, **TIGHT)
    for name in METRICS:
        fd = (rp.metrics[name] - rm.metrics[name]) / (2 * h)
        assert S.gradient[name]["m"] == pytest.approx(fd, rel=1e-5, abs=1e-6), name


def test_the_result_holds_both_sides_of_each_crossing():
    """The triggered stop's forward stop: its force jumps at first touch; the Result has
    the value just before (0) and just past it (c v at the touch), the time repeated."""
    from conftest import triggered_stop_system
    model = triggered_stop_system().compile()
    r = model.simulate(t_end=0.5, n_out=51, **TIGHT)
    sides = np.flatnonzero(~r.is_sample)
    assert len(sides) == 2 * (r.stats["switches"] + sum(v is not None for v in r.events.values()))
    t, F = r.t[sides], r["stop.F"][sides]
    touch = [k for k in range(0, len(sides), 2) if F[k] == 0.0 and F[k + 1] > 0]
    assert touch, "the stop's first touch is in the result"
    k = touch[0]
    assert 0 < t[k + 1] - t[k] < 1e-9
    speed = r["mass.v"][sides][k + 1] - 0.0  # the wall stands still
    assert F[k + 1] == pytest.approx(30.0 * speed, rel=1e-6)  # c d' at d = 0


def test_memory_does_not_grow_with_t_end_over_1ms():
    # once a 1 ms detection grid: t_end = 2000 s asked for 2e6 points (over the limit);
    # now the knots are the 11 samples, the segment ends and both sides of each crossing
    from conftest import triggered_stop_system
    model = triggered_stop_system().compile()
    r = model.simulate(t_end=2000.0, n_out=11, rtol=1e-6, atol=1e-9)
    crossings = r.stats["switches"] + sum(v is not None for v in r.events.values())
    assert crossings >= 2 and len(r.t) == 11 + 2 * crossings
    assert len(r.knots) < 11 + 4 * crossings + 10


@pytest.mark.parametrize("scenario", ["hydraulic_small_object"])
def test_paper_metrics_agree_with_a_10us_run_fast_subset(scenario):
    _check_grid_independence(scenario, 0.07, ("1ms",))


@pytest.mark.slow
@pytest.mark.parametrize("dead_time", [0.07, 0.01])
@pytest.mark.parametrize("scenario", ["hydraulic_small_object", "hydraulic_fixed_obstacle",
                                      "bistable_small_object", "bistable_fixed_obstacle"])
def test_paper_metrics_agree_with_a_10us_run(scenario, dead_time):
    _check_grid_independence(scenario, dead_time, ("1ms", "0.5ms", "0.1ms", "default"))


GRIDS = {"1ms": dict(dt=1e-3), "0.5ms": dict(dt=5e-4), "0.1ms": dict(dt=1e-4), "default": dict(n_out=501)}


def _check_grid_independence(scenario, dead_time, grids):
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "models" / "paper" / f"{scenario}.yaml"
    model = cd.load(path).compile()
    params = {"dead_time": dead_time}
    ref = model.simulate(params=params, t_end=0.55, dt=1e-5)
    for grid in grids:
        r = model.simulate(params=params, t_end=0.55, **GRIDS[grid])
        for name, value in ref.metrics.items():
            got = r.metrics[name]
            if math.isnan(value):
                assert math.isnan(got), (grid, name)
            elif "time" in name:
                assert abs(got - value) <= 1e-7, (grid, name, got, value)
            else:
                assert got == pytest.approx(value, rel=1e-3, abs=1e-12), (grid, name, got, value)
        for event, te in ref.events.items():  # every event, also those no metric reads
            if te is None:
                assert r.events[event] is None, (grid, event)
            else:
                assert abs(r.events[event] - te) <= 1e-7, (grid, event, r.events[event], te)


def test_variables_whose_names_differ_only_in_punctuation_are_located_apart():
    """``m.s`` and an output ``m_s = 3 m.s`` once shared one mapped value-and-rate
    function (its name dropped the dot); each now has its own, and the peaks are in the
    ratio 3 (spring-mass from s0 = 0.1 m, v0 = -1 m/s: peak sqrt(s0^2 + (v0/w)^2))."""
    import cedecouple as cd
    from cedecouple.library import Fixed, Mass, Spring
    from cedecouple.simulate.trajectory_points import value_and_rate
    s = cd.System("c")
    s.add("wall", Fixed())
    s.add("k", Spring(c=100.0))
    s.add("m", Mass(m=1.0, s0=0.1, v0=-1.0))
    s.connect("wall.flange", "k.flange_a")
    s.connect("k.flange_b", "m.flange_a")
    s.outputs["m_s"] = "3 * m.s"
    model = s.compile()
    sim = model.simulator
    assert sim.mapped(value_and_rate(sim, "m.s"), 5) is not sim.mapped(value_and_rate(sim, "m_s"), 5)
    r = model.simulate(t_end=1.0, n_out=21, rtol=1e-10, atol=1e-12,
                       metrics={"a": {"max": "m.s"}, "b": {"max": "m_s"}})
    assert r.metrics["a"] == pytest.approx(np.hypot(0.1, 0.1), rel=1e-7)
    assert r.metrics["b"] == pytest.approx(3 * r.metrics["a"], rel=1e-12)
