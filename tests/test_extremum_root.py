"""A located max is the root of dy/dt, not a probe's point beside it. The search probes an
interval on 16 points of one integration and locates the root of dy/dt on bridges from
the knot; the two integrations differ by their errors, and on the bi-stable small-object
model (dead time 30 ms, mu = 0.3, k_b = 1500 N/m) at the file's rtol 1e-8 the probe's
point 3 us before the pull peak came out 1.6e-6 N above the root's value and was taken
as the max. Its envelope gradient then missed dy/dt dt*/dp (the peak moves with the dead
time): d peak / d dead_time was 2.4e-3 of the metric's largest d/d ln p off the central
differences of rtol 1e-11 runs, 3x the worst the docs give for the file tolerances."""

import math

import pytest

import cedecouple as cd
from conftest import damped_oscillator

POINT = {"dead_time": 0.03, "effector.mu": 0.3, "effector.k_b": 1500.0}
WRT = ["dead_time", "effector.mu", "effector.k_b"]
TIGHT = dict(rtol=1e-11, atol=1e-13)


@pytest.mark.slow
@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_the_pull_peak_gradient_at_file_tolerances_agrees_with_central_differences(method):
    model = cd.load("models/paper/bistable_small_object.yaml").compile()
    metric = {"peak_pull": {"max": "pull_force_nonneg"}}
    S = model.sensitivities(metrics=metric, wrt=WRT, params=POINT, method=method)
    fd = {}
    for name in WRT:
        h = 1e-4 * POINT[name]
        up = model.simulate(params={**POINT, name: POINT[name] + h}, metrics=metric, **TIGHT)
        down = model.simulate(params={**POINT, name: POINT[name] - h}, metrics=metric, **TIGHT)
        fd[name] = (up.metrics["peak_pull"] - down.metrics["peak_pull"]) / (2 * h)
    scale = max(abs(fd[n] * POINT[n]) for n in WRT)  # the largest d/d ln p, 0.6 N
    for name in WRT:
        error = abs(S.gradient["peak_pull"][name] - fd[name]) * POINT[name] / scale
        assert error < 5e-4, (name, S.gradient["peak_pull"][name], fd[name])


def _closed_form_low(d, k=400.0, m=1.0, s0=0.1):
    """The damped oscillator's first minimum, at t = pi / omega_d (conftest's model)."""
    a = d / (2 * m)
    return -s0 * math.exp(-a * math.pi / math.sqrt(k / m - a * a))


@pytest.mark.parametrize("dt", [1e-3, 1e-5])
def test_the_gradient_of_a_min_on_a_fine_output_grid_is_that_of_the_located_root(dt):
    """On a fine output grid a knot or a probe's point lies within the search's value
    tolerance (1e-9 of the value) of the extremum and stopped it before the root was
    located: the value was right, but the envelope gradient was taken where y still
    moves. The damped oscillator's d min / d damping at 10 us was 1e-7 off its closed
    form (1.3e-9 at 1 ms); the search now locates the root beside such a winner."""
    model = damped_oscillator().compile()
    S = model.sensitivities(metrics={"low": {"min": "mass.s"}}, wrt=["d"], t_end=0.2, dt=dt,
                            rtol=1e-10, atol=1e-12)
    h = 1e-6
    exact = (_closed_form_low(2 + h) - _closed_form_low(2 - h)) / (2 * h)
    assert abs(S.gradient["low"]["d"] - exact) < 1e-8 * abs(exact), (S.gradient["low"]["d"], exact)
