"""A located max is the root of dy/dt, not a probe's point beside it. The search probes an
interval on 16 points of one integration and locates the root of dy/dt on bridges from
the knot; the two integrations differ by their errors, and on the bi-stable small-object
model (dead time 30 ms, mu = 0.3, k_b = 1500 N/m) at the file's rtol 1e-8 the probe's
point 3 us before the pull peak came out 1.6e-6 N above the root's value and was taken
as the max. Its envelope gradient then missed dy/dt dt*/dp (the peak moves with the dead
time): d peak / d dead_time was 2.4e-3 of the metric's largest d/d ln p off the central
differences of rtol 1e-11 runs, 3x the worst the docs give for the file tolerances."""

import pytest

import cedecouple as cd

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
