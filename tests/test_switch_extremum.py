"""A max and a min that sit at a switch instant (one-sided values, just past the switch):
a body slowed by a damper hits a Kelvin-Voigt stop, whose force jumps from 0 to c v at
first touch and falls from there. Values and gradients against closed forms and central
differences of tight-tolerance runs."""

import pytest

from conftest import damped_touch_system

TIGHT = dict(rtol=1e-11, atol=1e-13)
V0, D, C, K, GAP = 1.0, 1.0, 30.0, 100.0, 0.1  # m/s, N.s/m, N.s/m, N/m, m


@pytest.fixture(scope="module")
def stop_model():
    """m v' = -D v (v = V0 - D x / m in free flight), then the stop at x = GAP."""
    return damped_touch_system(m=0.5, v0=V0, d=D, c=C, k=K, gap=GAP).compile()


SPECS = {"peak_force": {"max": "stop.F"}, "deceleration": {"min": "body.a"}}
RUN = dict(t_end=0.4, n_out=5, **TIGHT)


def touch_speed(m):
    return V0 - D * GAP / m


def test_the_extremum_is_the_value_just_past_the_switch(stop_model):
    r = stop_model.simulate(metrics=SPECS, **RUN)
    assert r.stats["switches"] == 1
    m = 0.5
    assert r.metrics["peak_force"] == pytest.approx(C * touch_speed(m), rel=1e-8)
    assert r.metrics["deceleration"] == pytest.approx(-(D + C) * touch_speed(m) / m, rel=1e-8)
    # located at the far side of the switch (the knot 'after'), not between samples
    from cedecouple.simulate.extrema import located_extremum
    found = located_extremum(r, "stop.F", 1.0)
    assert r.knots.refs[found.knot][0] == "after" and found.tau == 0.0


def test_gradients_at_a_switch_equal_closed_forms_and_central_differences(stop_model):
    S = stop_model.sensitivities(metrics=SPECS, wrt=["m"], **RUN)
    m = 0.5
    # F+ = C (V0 - D GAP / m); a+ = -(D + C) (V0 / m - D GAP / m^2)
    assert S.gradient["peak_force"]["m"] == pytest.approx(C * D * GAP / m ** 2, rel=1e-6)
    assert S.gradient["deceleration"]["m"] == pytest.approx(
        (D + C) * (V0 / m ** 2 - 2 * D * GAP / m ** 3), rel=1e-6)
    h = 3e-4 * m  # truncation error ~1e-7, the runs' noise (~1e-11 of the value) ~1e-7 here
    rp = stop_model.simulate(params={"m": m + h}, metrics=SPECS, **RUN)
    rm = stop_model.simulate(params={"m": m - h}, metrics=SPECS, **RUN)
    for name in SPECS:
        fd = (rp.metrics[name] - rm.metrics[name]) / (2 * h)
        assert S.gradient[name]["m"] == pytest.approx(fd, rel=1e-5), name
