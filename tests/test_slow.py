"""Checks at realistic scale, marked slow: run with ``python -m pytest -q -m slow``.

The default run covers the same features on small systems; these repeat them where size
or run time is the point."""

from pathlib import Path

import numpy as np
import pytest

import cedecouple
from cedecouple.io.yamlio import simulation_options
from conftest import mass_spring_chain

PAPER = Path(__file__).resolve().parent.parent / "models" / "paper"


@pytest.mark.slow
def test_a_chain_of_a_thousand_masses_compiles_to_2000_states_and_conserves_energy():
    n = 1000
    model = mass_spring_chain(n).compile()
    assert model.n_states == 2 * n
    r = model.simulate(params={f"mass{n}.v0": 1.0}, t_end=0.2, n_out=21, rtol=1e-10, atol=1e-12)
    kinetic = sum(0.5 * r.parameters[f"mass{i}.m"] * r[f"mass{i}.v"] ** 2 for i in range(1, n + 1))
    potential = sum(0.5 * r[f"spring{i}.f"] ** 2 / r.parameters[f"spring{i}.c"] for i in range(1, n + 1))
    energy = kinetic + potential
    np.testing.assert_allclose(energy, energy[0], rtol=1e-6)


@pytest.mark.slow
def test_a_paper_sweep_equals_individual_simulations():
    system = cedecouple.load(PAPER / "hydraulic_small_object.yaml")
    model = system.compile()
    opts = simulation_options(system)
    grid = {"orifice_radius": np.linspace(0.004, 0.012, 5), "gas_preload": np.geomspace(500, 1e5, 5)}
    res = model.sweep(grid=grid, workers=2, progress=False, **opts)
    assert len(res) == 25 and not res.failed
    for row in res.rows[::6]:
        r = model.simulate(params={k: row[k] for k in grid}, **opts)
        for name, value in r.metrics.items():
            if np.isnan(value):  # e.g. a stiff preload: the sensor never fires
                assert np.isnan(row[name]), name
            else:
                assert row[name] == pytest.approx(value, rel=1e-12, abs=1e-15), name
