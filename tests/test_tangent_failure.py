"""A failed sensitivity integration of the tangents is a SimulationError naming the
model, the directions and the integrator's words, as the replay's is; it reached the
caller as CasADi's bare RuntimeError (found by the model-feature audit: the hydraulic
effector of models/examples/hydraulic_effector_driven.yaml driven by input tables of a
trapezoidal mount motion, its gripper chattering on the forward stop, at rtol 1e-10,
with nine metrics over 0.55 s: 2 min to reproduce, so the failure is injected here)."""

import pytest

import cedecouple as cd
from cedecouple.analysis.tangents import Tangents
from cedecouple.errors import SimulationError
from test_transitions import Ball  # noqa: E402


def test_a_failed_tangent_integration_is_a_simulation_error(monkeypatch):
    s = cd.System("ball")
    s.add("ball", Ball())
    model = s.compile()
    spec = {"h_end": {"final": "ball.h"}}
    good = model.sensitivities(metrics=spec, wrt=["ball.e"], t_end=1.0, n_out=11)
    assert good.gradient["h_end"]["ball.e"] != 0

    def stalls(*args, **kwargs):
        raise RuntimeError('cvodes_interface.cpp:403: CVode returned "CV_TOO_MUCH_WORK".')
    monkeypatch.setattr(Tangents, "_integrate", stalls)
    for wrt in (["ball.e"], ["ball.e", "ball.h0"]):  # one direction, and one at a time
        with pytest.raises(SimulationError, match=r"'ball': the tangents' sensitivity integration "
                           rf"failed \(d/d {', '.join(wrt)}; the integrator said: .*CV_TOO_MUCH_WORK"):
            model.sensitivities(metrics=spec, wrt=wrt, t_end=1.0, n_out=11)
