"""Findings of the differential audit of the simulation options (docs/reliability.md,
"Options audited"): each test fails on the code before its fix."""

import re
from pathlib import Path

import numpy as np
import pytest

import cedecouple as cd
from conftest import triggered_stop_system
from cedecouple.simulate import simulator as simulator_module

PAPER = Path(__file__).resolve().parents[1] / "models" / "paper"


def test_a_bridge_that_fails_while_locating_a_crossing_is_a_simulation_error(monkeypatch):
    """CasADi's RuntimeError from the integration that locates a crossing reached the
    caller bare (no time, no cause); now a SimulationError naming the interval. Checked
    on a model whose run succeeds, with its bridges made to fail."""
    model = triggered_stop_system().compile()
    grid = np.linspace(0.0, 0.3, 301)
    plain = model.simulate(t_eval=grid)
    crossing = min(s.time for s in plain.plan.crossing_steps)
    real_locate = simulator_module.locate_crossing

    def locate_with_failing_bridge(*args, bridge, **kwargs):
        def failing(T, w=None):
            raise RuntimeError('CVode returned "CV_ERR_FAILURE". Consult CVODES documentation.')
        return real_locate(*args, bridge=failing, **kwargs)

    monkeypatch.setattr(simulator_module, "locate_crossing", locate_with_failing_bridge)
    with pytest.raises(cd.SimulationError, match=r"locating a crossing .* between t = (\S+) and (\S+) s "
                                                 r"failed.*CV_ERR_FAILURE") as info:
        model.simulate(t_eval=grid)
    found = re.search(r"between t = (\S+) and (\S+) s", str(info.value))
    lo, hi = float(found.group(1)), float(found.group(2))
    assert lo <= crossing <= hi + 1e-12 and hi - lo <= 0.001 + 1e-12  # one output step


def test_the_hydraulic_file_started_late_agrees_with_a_tight_run():
    """t_eval starting at 0.5 s (the robot's drive already moving, the flange at rest): a
    bridge over 0.13 ms at t = 1.0143 s failed (CV_ERR_FAILURE; a bare RuntimeError
    then, a SimulationError after the audit). Since the integrations up to a time event
    end just before it (tests/test_time_event_side.py) the run succeeds, and agrees with
    an rtol-1e-11 run to its integration error."""
    model = cd.load(PAPER / "hydraulic_fixed_obstacle.yaml").compile()
    grid = np.linspace(0.5, 1.35, 400)
    run, tight = model.simulate(t_eval=grid), model.simulate(t_eval=grid, rtol=1e-11, atol=1e-13)
    for name, value in tight.metrics.items():
        scale = 1.0 if name == "impulse_on_robot" else abs(value)  # N.s; near 0 here
        assert abs(run.metrics[name] - value) <= 1e-5 * scale, name
