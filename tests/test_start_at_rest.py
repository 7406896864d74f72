"""The paper's hydraulic files start exactly at rest (docs/reliability.md, "Initialization,
audited"): the start takes the Newton step the rootfinder computed and did not take (it
left der(gripper.v) = 5.3e-11 and 1.3e-10 m/s^2), and stays differentiable in p."""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from cedecouple.io.yamlio import load

PAPER = Path(__file__).resolve().parent.parent / "models" / "paper"
#: the start's parameters: preload [Pa], forward stop stiffness [N/m], gas volume [m^3], piston radius [m]
START_PARAMETERS = ("gas_preload", "effector.k_fe", "effector.V_g0", "effector.R_p")


@pytest.fixture(scope="module")
def small_object():
    return load(PAPER / "hydraulic_small_object.yaml").compile()


@pytest.mark.parametrize("name", ["hydraulic_small_object", "hydraulic_fixed_obstacle"])
def test_the_hydraulic_files_start_with_their_steady_rows_at_zero(name):
    """der(gripper.s) and der(gripper.v) at the start below 1e-13 m/s (m/s^2): the gripper
    rests on its forward stop (before: der(v) 5.3e-11 and 1.3e-10 m/s^2)."""
    model = load(PAPER / f"{name}.yaml").compile()
    p = model.parameter_vector()
    x0, z0 = model.start_state(np.asarray(model.f_start(p)).ravel(), p)
    rows = list(model.initialization.steady_rows)
    assert [model.state_names[r] for r in rows] == ["effector.gripper.s", "effector.gripper.v"]
    f = np.asarray(model.f_ode(0.0, x0, z0, p, model.no_events())).ravel()
    assert np.max(np.abs(f[rows])) <= 1e-13
    assert 1e-7 < x0[model.state_names.index("effector.gripper.s")] < 1e-5  # on the stop, not at 0


@pytest.mark.parametrize("name", ["hydraulic_small_object", "hydraulic_fixed_obstacle"])
def test_the_hydraulic_files_start_at_rest_over_perturbed_parameters(name):
    """Twelve parameter sets, each with 30 % of the parameters scaled by up to e^0.5 either
    way: every start solves and its steady rows are at most 1e-12 (before the start took
    Newton's last step, 27 and 46 of 80 such sets left more, up to 8.8e-11 and 5.7e-10
    m/s^2)."""
    model = load(PAPER / f"{name}.yaml").compile()
    rng = np.random.default_rng(7)
    p0 = np.asarray(model.parameter_vector(), dtype=float)
    rows = list(model.initialization.steady_rows)
    for _ in range(12):
        p = p0.copy()
        moved = rng.random(p.size) < 0.3
        p[moved] *= np.exp(rng.uniform(-0.5, 0.5, moved.sum()))
        x0, z0 = np.asarray(model.f_x0(p)).ravel(), np.asarray(model.f_z0(p)).ravel()
        f = np.asarray(model.f_ode(0.0, x0, z0, p, model.no_events())).ravel()
        assert np.all(np.isfinite(x0)) and np.max(np.abs(f[rows])) <= 1e-12


def test_the_start_derivatives_match_central_differences(small_object):
    """d x0 / dp of the released gripper position and gas volume (f_x0's jacobian: the
    rootfinder's implicit derivative through the last step) against central differences
    (relative step 1e-4: truncation ~1e-8), for the parameters that move the start."""
    model = small_object
    p = model.parameter_vector()
    P = ca.MX.sym("p", p.size)
    J = np.asarray(ca.Function("j", [P], [ca.jacobian(model.f_x0(P), P)])(p))
    rows = [model.state_names.index(n) for n in ("effector.gripper.s", "effector.gas.V")]
    for name in START_PARAMETERS:
        k = model.parameter_names.index(name)
        h = 1e-4 * abs(p[k])
        up, down = p.copy(), p.copy()
        up[k] += h
        down[k] -= h
        fd = (np.asarray(model.f_x0(up)).ravel() - np.asarray(model.f_x0(down)).ravel()) / (2 * h)
        for r in rows:
            assert J[r, k] == pytest.approx(fd[r], rel=1e-6, abs=1e-12 * abs(fd[rows[0]])), (name, r)
        assert abs(J[rows[0], k]) > 0.0


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_the_start_metric_derivatives_by_both_methods_match_the_start_jacobian(small_object, method):
    """d initial(gripper.s) / dp and d initial(gas.V) / dp of a short run, by tangents and
    by replay, equal f_x0's jacobian (to 1e-9 relative)."""
    model = small_object
    p = model.parameter_vector()
    P = ca.MX.sym("p", p.size)
    J = np.asarray(ca.Function("j", [P], [ca.jacobian(model.f_x0(P), P)])(p))
    metrics = {"s0": {"initial": "effector.gripper.s"}, "V0": {"initial": "effector.gas.V"}}
    g = model.sensitivities(metrics=metrics, wrt=list(START_PARAMETERS), t_end=0.01, method=method).gradient
    for metric, state in (("s0", "effector.gripper.s"), ("V0", "effector.gas.V")):
        r = model.state_names.index(state)
        for name in START_PARAMETERS:
            want = J[r, model.parameter_names.index(name)]
            assert g[metric][name] == pytest.approx(want, rel=1e-9, abs=1e-15 * abs(want) + 1e-30)
