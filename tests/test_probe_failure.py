"""A probe bridge that fails inside the run is a SimulationError that names the interval
(cedecouple.simulate.run: the excursion probes and the check for an earlier root); CasADi's
RuntimeError from such a bridge used to reach the caller as it was."""

import pytest

import cedecouple.simulate.simulator as simulator_module
from cedecouple.errors import SimulationError
from cedecouple.simulate.crossings import PROBE_POINTS
from test_excursion_floor import ATOL, RTOL, far_stop


def test_a_failed_excursion_probe_names_its_interval(monkeypatch):
    """A 0.3 ms contact between two points 2 ms apart, which neither sees: the run
    probes that interval with a bridge of PROBE_POINTS points. That bridge failing
    (CVODES's CV_ERR_FAILURE, as on a switch that chatters at rtol 1e-12) ends the run
    with a SimulationError for the interval (0.01, 0.012] s, the integrator's words kept."""
    model = far_stop(2e4, "switch")
    ok = model.simulate(t_end=0.04, dt=2e-3, rtol=RTOL, atol=ATOL)
    assert ok.stats["excursion_probes"] >= 1
    real = simulator_module.Simulator.bridge

    def failing(self, *args, n_points=1, **kwargs):
        if n_points == PROBE_POINTS:
            raise RuntimeError('cvodes_interface.cpp:403: CVode returned "CV_ERR_FAILURE".')
        return real(self, *args, n_points=n_points, **kwargs)

    monkeypatch.setattr(simulator_module.Simulator, "bridge", failing)
    with pytest.raises(SimulationError, match=r"between t = 0\.01 and 0\.012 s failed.*CV_ERR_FAILURE"):
        model.simulate(t_end=0.04, dt=2e-3, rtol=RTOL, atol=ATOL)
