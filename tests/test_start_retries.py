"""The start's Newton retries are evaluated only where the solve from the guess did not
converge (cedecouple.compiler.initialization.StartSolver.functions): the conditional with
them costs ten times a converged solve (2.6 ms against 0.2 ms on the hydraulic paper
files), on every run and every sensitivity call. Where the first solve converges the
start, and its derivatives, are those with the retries, bit for bit; where it does not,
the run and its tangents take the retries."""

from pathlib import Path

import numpy as np
import pytest

from cedecouple.io.yamlio import load
from conftest import charging_system

PAPER = Path(__file__).resolve().parent.parent / "models" / "paper"


def forward(f, p, seeds):
    return np.asarray(f.forward(seeds.shape[1])(p, f(p), seeds))


def seeds_of(model, names):
    S = np.zeros((len(model.parameter_names), len(names)))
    for j, n in enumerate(names):
        S[model.parameter_names.index(n), j] = 1.0
    return S


@pytest.mark.parametrize("name", ["hydraulic_small_object", "bistable_small_object"])
def test_a_converged_start_is_the_one_with_the_retries_bit_for_bit(name):
    """The paper files: Newton from the guess converges, so the start vector, x0 and its
    derivatives in four parameters are those of the functions with the retries."""
    model = load(PAPER / f"{name}.yaml").compile()
    p = model.parameter_vector()
    first = np.asarray(model.f_start(p)).ravel()
    assert first[-1] <= 1.0
    assert np.array_equal(model.start_vector(p), np.asarray(model.f_start_retries(p)).ravel())
    f_x0, f_z0 = model.start_functions(p)
    assert f_x0 is model.f_x0_first and f_z0 is model.f_z0_first
    S = seeds_of(model, [n for n in model.parameter_names if not n.startswith("robot")][:4])
    assert np.array_equal(np.asarray(f_x0(p)), np.asarray(model.f_x0(p)))
    assert np.array_equal(forward(f_x0, p, S), forward(model.f_x0, p, S))


def test_a_start_that_needs_a_retry_takes_it_in_the_run_and_its_tangents():
    """The charging DAE with an initial equation: its orifice's zero flow makes the
    Jacobian singular at the start values, so the solve from the guess does not converge
    (excess > 1) and a retry from nearby does. The run starts at the retry's state (the
    gas volume 1.1 V0, as the equation says), the tangents differentiate the function with
    the retries: d V(0) / d V0 = 1.1, and the final volume's gradient is the central
    differences'."""
    system = charging_system()
    system.initial(free=["gas.V"], equations=["gas.V = gas.V0 * 1.1"])
    model = system.compile()
    p = model.parameter_vector()
    assert not np.asarray(model.f_start(p)).ravel()[-1] <= 1.0
    assert model.start_vector(p)[-1] <= 1.0
    assert model.start_functions(p) == (model.f_x0, model.f_z0)
    V0 = model.defaults["gas.V0"]
    opts = dict(t_end=1e-3, n_out=3, rtol=1e-10, atol=1e-14)
    metrics = {"V_start": {"initial": "gas.V"}, "V_end": {"final": "gas.V"}}
    S = model.sensitivities(metrics=metrics, wrt=["gas.V0"], **opts)
    assert S.values["V_start"] == pytest.approx(1.1 * V0, rel=1e-12)
    assert S.gradient["V_start"]["gas.V0"] == pytest.approx(1.1, rel=1e-9)
    h = 1e-3 * V0
    ends = [model.simulate(params={"gas.V0": V0 + d}, metrics=metrics, **opts).metrics["V_end"] for d in (h, -h)]
    assert S.gradient["V_end"]["gas.V0"] == pytest.approx((ends[0] - ends[1]) / (2 * h), rel=1e-6)
