"""An output grid joined from two (np.unique of linspace and arange-like times) holds
times a few ulps apart: each requested time gets a sample, times within 1e-13 s of the
previous one are one sample (cedecouple.simulate.run.output_grid)."""

import numpy as np
import pytest

import cedecouple
from cedecouple.errors import ParameterError
from cedecouple.simulate.run import output_grid

MODEL = "models/paper/hydraulic_small_object.yaml"


def test_times_ulps_apart_are_one_output_time():
    base = np.linspace(0.0, 0.55, 56)
    close = base[1:] * (1 + 4e-16)  # each 1-2 ulps after a time of base
    grid = output_grid(np.unique(np.concatenate([base, close])), None, None, None)
    assert len(grid) == len(base)
    np.testing.assert_array_equal(grid[:-1], base[:-1])
    assert grid[-1] == close[-1]  # the requested end stays the end
    with pytest.raises(ParameterError):
        output_grid([0.0, 1e-14], None, None, None)


def test_near_duplicate_grid_simulates_like_the_clean_one():
    model = cedecouple.load(MODEL).compile()
    base = np.linspace(0.0, 0.55, 111)
    steps = np.cumsum(np.full(110, 0.005))  # 0.005 * k by summing: some ulps off base
    joined = np.unique(np.concatenate([base, steps]))
    assert np.min(np.diff(joined)) < 1e-15  # the grid that raised "were not computed"
    r = model.simulate(t_eval=joined)
    clean = model.simulate(t_eval=base)
    on, on_clean = r.t[r.is_sample], clean.t[clean.is_sample]
    assert len(on) == len(base)
    np.testing.assert_allclose(on, on_clean, rtol=0, atol=1e-13)
    np.testing.assert_allclose(r["flange_force"][r.is_sample], clean["flange_force"][clean.is_sample],
                               rtol=1e-9, atol=1e-9)
