"""Tight-tolerance runs and gradients work, or fail saying what to do (docs/reliability.md,
"Tight tolerances"): the tangents of a DAE at atol <= 1e-12, the replay's message on a
DAE, and a switch that chatters named as the cause of a spent step budget."""

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.errors import SimulationError
from cedecouple.library import ConstantForce, KelvinVoigtStop, Mass, PrescribedMotion

from test_tangents import _charging

GAS = {"P_int": {"integral": "gas.port.p"}, "V_end": {"final": "gas.V"}}
WRT = ["orifice.R_o", "gas.V0"]
RUN = dict(t_end=0.5, n_out=201)


def _central(model, name, p, h_rel, **tol):
    """Central difference of the metric ``name`` in parameter ``p`` from runs at ``tol``."""
    base = model.simulate(metrics={name: GAS[name]}, **RUN, **tol)
    v0 = base.parameters[p]
    h = h_rel * v0
    vp, vm = (model.simulate(params={p: v0 + d * h}, metrics={name: GAS[name]}, **RUN, **tol).metrics[name]
              for d in (1, -1))
    return (vp - vm) / (2 * h)


@pytest.mark.parametrize("atol", [1e-12, 1e-14])
def test_dae_tangents_at_a_small_atol_match_central_differences(atol):
    """IDA_TOO_MUCH_WORK before (119 299 steps at atol 1e-12 with the orifice's flow and
    its tangents in IDAS's error test; 122 without). Against the tangents at rtol 1e-12,
    atol 1e-16, and central differences (h = 1e-3 of the value: the run's integral is
    good to ~1e-9, so a smaller h is noisier; the differences' own error ~1e-6)."""
    model = _charging()
    S = model.sensitivities(metrics=GAS, wrt=WRT, rtol=1e-10, atol=atol, **RUN)
    tight = model.sensitivities(metrics=GAS, wrt=WRT, rtol=1e-12, atol=1e-16, **RUN)
    for name in GAS:
        for p in WRT:
            assert S.gradient[name][p] == pytest.approx(tight.gradient[name][p], rel=1e-8), (name, p)
            fd = _central(model, name, p, h_rel=1e-3, rtol=1e-12, atol=1e-14)
            assert S.gradient[name][p] == pytest.approx(fd, rel=2e-6), (name, p)


def test_the_replay_of_a_dae_at_a_small_atol_says_to_take_the_tangents():
    """d/d V0 by the replay at atol 1e-12: IDACalcIC's IDA_LINESEARCH_FAIL (with more steps
    allowed, or the algebraic states out of the error test, it passes: the same cause as
    the tangents' above); the message said to take the tangents without saying why."""
    model = _charging()
    with pytest.raises(SimulationError, match=r"on a DAE the replay shares the run's IDAS options.*"
                       r"the tangents leave them out"):
        model.sensitivities(metrics=GAS, wrt=["gas.V0"], method="replay", rtol=1e-10, atol=1e-12, **RUN)
    tangents = model.sensitivities(metrics=GAS, wrt=["gas.V0"], rtol=1e-10, atol=1e-12, **RUN)
    assert tangents.gradient["V_end"]["gas.V0"] == pytest.approx(0.99875162047, rel=1e-9)  # as above


def _slider():
    """A 50 g body pushed with 1 N onto a Kelvin-Voigt stop (1e6 N/m, 200 N.s/m) on a base
    driven by two inputs, its position and its velocity."""
    s = cd.System("slider")
    s.input("base_s", 0.0, unit="m")
    s.input("base_v", 0.0, unit="m/s")
    s.add("base", PrescribedMotion())
    s.add("stop", KelvinVoigtStop(k=1e6, c=200.0))
    s.add("body", Mass(m=0.05, s0=0.0))
    s.add("push", ConstantForce(F=-1.0))
    s.connect("base_s", "base.s")
    s.connect("base_v", "base.v")
    s.connect("base.flange", "stop.flange_a")
    s.connect("stop.flange_b", "body.flange_a")
    s.connect("push.flange", "body.flange_b")
    return s.compile()


def test_a_chattering_switch_is_named_as_the_cause_of_a_spent_step_budget():
    """The base held at 0 m but said to move at 0.02 m/s: at touch the damper pushes the
    body off (4 N against 1 N), out of touch the push brings it back: the body slides on
    the switch (its penetration's second derivative -60 m/s^2 above, +20 below). Before,
    the error blamed the step budget and suggested raising max_num_steps."""
    model = _slider()
    with pytest.raises(SimulationError, match=r"switch 'stop.touch' chatters at t = 0 s.*-60 just above "
                       r"and 20 just below.*more steps or a tighter rtol will not get through it"):
        model.simulate(t_end=0.05, dt=1e-3, rtol=1e-12, atol=1e-14, max_num_steps=20000,
                       inputs={"base_s": 0.0, "base_v": 0.02})
    # inputs that agree: the body comes to rest on the stop at d = F / k (closed form), at
    # rtol 1e-12 as at 1e-8
    for rtol, atol in ((1e-8, 1e-10), (1e-12, 1e-14)):
        r = model.simulate(t_end=0.05, dt=1e-3, rtol=rtol, atol=atol, inputs={"base_s": 0.0, "base_v": 0.0})
        assert r["stop.d"][-1] == pytest.approx(1e-6, rel=1e-6)
        assert np.all(r["stop.d"] >= -1e-15)
