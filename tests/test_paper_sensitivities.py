"""Gradients of the paper models' metrics by forward AD against central differences."""

from pathlib import Path

import pytest

import cedecouple
from cedecouple.io.yamlio import simulation_options

PAPER = Path(__file__).resolve().parent.parent / "models" / "paper"
# A sampled extreme at a stiff impact (a force spike at an end-stop or at the first impact,
# the slider's deepest point on the back stop) is differentiated at its active sample; the
# trajectory is so steep there that the sampled value carries the integrator's error,
# amplified (documented in docs/analysis.md): a looser, stated tolerance.
SPIKY = {"peak_push_force", "peak_pull_force", "min_slider_x"}


SLOW = pytest.mark.slow  # the default run keeps one model of each effector and obstacle


@pytest.mark.parametrize("name,dead_time", [
    ("hydraulic_small_object", 0.07), pytest.param("hydraulic_small_object", 0.01, marks=SLOW),
    pytest.param("hydraulic_fixed_obstacle", 0.07, marks=SLOW), ("hydraulic_fixed_obstacle", 0.01),
    pytest.param("bistable_small_object", 0.07, marks=SLOW), ("bistable_small_object", 0.01),
    ("bistable_fixed_obstacle", 0.07), pytest.param("bistable_fixed_obstacle", 0.01, marks=SLOW),
])
def test_metric_gradients_match_central_differences(name, dead_time):
    system = cedecouple.load(PAPER / f"{name}.yaml")
    model = system.compile()
    # tight tolerances: the models start at rest, so the fixed-obstacle runs' pull-force
    # peak is a small force (0.04 N) of a stop compressed by ~1e-8 m, and atol 1e-12 m on
    # a 2.25e6 N/m stop would leave its central differences dominated by integrator noise
    opts = dict(simulation_options(system), rtol=1e-12, atol=1e-15)
    wrt = ["dead_time"] + (["orifice_radius", "gas_preload"] if name.startswith("hydraulic") else [])
    S = model.sensitivities(wrt=wrt, params={"dead_time": dead_time}, **opts)
    assert set(S.values) == set(model.flat.metrics)
    for p in wrt:
        p0 = S.result.parameters[p]
        h = 1e-4 * p0
        rp = model.simulate(params={"dead_time": dead_time, p: p0 + h}, **opts)
        rm = model.simulate(params={"dead_time": dead_time, p: p0 - h}, **opts)
        for metric, value in S.values.items():
            fd = (rp.metrics[metric] - rm.metrics[metric]) / (2 * h)
            ad = S.gradient[metric][p]
            # integrator noise in the difference: measured 6e-9 of the value on the
            # fixed-obstacle pull-force peak (whose true gradient is ~0) at these tolerances
            noise = 1e-8 * max(abs(value), 1e-3) / h
            tol = 3e-3 if metric in SPIKY else 1e-4
            assert abs(ad - fd) <= tol * abs(fd) + noise, (metric, p, ad, fd)


def test_the_replay_reproduces_the_simulation_exactly():
    # regression: the plan once stored an event's duration as (t_prev + T) - t_prev, one ulp
    # off; the stiff contacts amplified that to 1e-7 between the run and its replay
    import casadi as ca
    import numpy as np
    from cedecouple.analysis.sensitivity import build_graph
    system = cedecouple.load(PAPER / "hydraulic_small_object.yaml")
    model = system.compile()
    r = model.simulate(exact_plan=True, **dict(simulation_options(system), rtol=1e-10, atol=1e-12))
    assert r.stats["switches"] >= 1 and r.events["effector.sensor.fired"] is not None
    g = build_graph(model, r.plan)
    X = np.asarray(g.function("X", g.X)(r.plan.p))
    np.testing.assert_allclose(X, r.plan.XS[r.plan.is_out].T, rtol=1e-13, atol=1e-15)


def test_a_plain_run_agrees_with_the_exact_one_and_refuses_a_replay():
    import numpy as np
    from cedecouple.errors import SimulationError
    from cedecouple.analysis.sensitivity import build_graph
    system = cedecouple.load(PAPER / "hydraulic_small_object.yaml")
    model = system.compile()
    opts = simulation_options(system)
    fast, exact = model.simulate(**opts), model.simulate(exact_plan=True, **opts)
    for name, value in exact.metrics.items():  # the same run to integration accuracy
        assert fast.metrics[name] == pytest.approx(value, rel=1e-5, abs=1e-9), name
    with pytest.raises(SimulationError, match="exact_plan=True"):
        build_graph(model, fast.plan)
