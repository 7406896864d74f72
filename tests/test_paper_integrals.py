"""The paper models' integral metrics (impulse_on_robot, orifice_energy): gradients of the
replay against central differences of tight-tolerance runs, on all four models with both
dead times (slow: about 2 minutes)."""

from pathlib import Path

import pytest

import cedecouple as cd

MODELS = Path(__file__).resolve().parents[1] / "models" / "paper"
WRT = {"hydraulic": ["dead_time", "orifice_radius", "gas_preload"],
       "bistable": ["dead_time", "effector.k_b", "effector.mu"]}


@pytest.mark.slow
@pytest.mark.parametrize("dead_time", [0.07, 0.01])
@pytest.mark.parametrize("scenario", ["hydraulic_small_object", "hydraulic_fixed_obstacle",
                                      "bistable_small_object", "bistable_fixed_obstacle"])
def test_integral_metrics_gradients_equal_central_differences(scenario, dead_time):
    """Sensitivities at rtol 1e-10, differences of rtol 1e-12 runs (step 1e-4 of the
    parameter). Agreement: 1e-5 of the difference quotient, or 1e-5 of the metric's largest
    parameter-scaled gradient max_j |dM/dp_j p_j| (divided by p_i). The second only matters
    for a weak dependence: the orifice energy on the gas preload at 10 ms is 3.5e-5 off
    relative (2.3e-6 of the largest scaled gradient), and agrees to 2e-6 when the
    integrator's step is capped at 20 us: a resolution limit of the sensitivity
    integration on its own steps, not a term the method misses."""
    model = cd.load(MODELS / f"{scenario}.yaml").compile()
    names = [n for n in ("impulse_on_robot", "orifice_energy") if n in model.metrics]
    assert names and names[0] == "impulse_on_robot"
    wrt = WRT[scenario.split("_")[0]]
    base = {"dead_time": dead_time}
    S = model.sensitivities(metrics=names, wrt=wrt, params=base, rtol=1e-10, atol=1e-12)
    diffs = {}
    for p in wrt:
        p0 = S.result.parameters[p]
        h = 1e-4 * abs(p0)
        rp = model.simulate(params={**base, p: p0 + h}, metrics=names, rtol=1e-12, atol=1e-14)
        rm = model.simulate(params={**base, p: p0 - h}, metrics=names, rtol=1e-12, atol=1e-14)
        diffs[p] = {n: (rp.metrics[n] - rm.metrics[n]) / (2 * h) for n in names}
    for n in names:
        scale = max(abs(S.gradient[n][p] * S.result.parameters[p]) for p in wrt)
        for p in wrt:
            fd, ad = diffs[p][n], S.gradient[n][p]
            bound = 1e-5 * abs(fd) + 1e-5 * scale / abs(S.result.parameters[p])
            assert abs(ad - fd) <= bound, (n, p, ad, fd)
