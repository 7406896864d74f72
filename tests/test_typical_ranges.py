"""Typical ranges: a value outside the range its parameter calls typical is allowed with
a warning (a bare number is in the declared unit: orifice_radius = 8 is 8 m)."""

import os
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

import cedecouple as cd
from cedecouple.io.yamlio import loads
from cedecouple.library import Mass

PAPER = Path(__file__).resolve().parents[1] / "models" / "paper"


def _model(typical=(0.1, 10.0)):
    s = cd.System("t")
    m = s.parameter("m", 1.0, unit="kg", typical=typical)
    s.add("body", Mass(m=m, v0=1.0))
    return s.compile()


def test_a_value_outside_the_typical_range_warns_and_runs():
    model = _model()
    with pytest.warns(cd.errors.ParameterWarning, match=r"parameter 'm' = 20 kg is outside its "
                      r"typical range 0.1 kg to 10 kg"):
        r = model.simulate(params={"m": 20.0}, t_end=0.1, n_out=3)
    assert r.parameters["m"] == 20.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")                 # inside the range: silent
        model.simulate(params={"m": 10.0}, t_end=0.1, n_out=3)
        _model(typical=None).simulate(params={"m": 1e6}, t_end=0.1, n_out=3)


def test_a_bare_number_that_was_meant_in_millimetres_gets_a_hint():
    s = cd.System("r")
    s.parameter("radius", 0.008, unit="m", typical=(0.001, 0.02))
    s.add("body", Mass(v0=1.0))
    model = s.compile()
    with pytest.warns(cd.errors.ParameterWarning, match=r"= 8 m is outside its typical range 1 mm "
                      r"to 20 mm; a bare number is in m: did you mean 8 mm\?"):
        model.simulate(params={"radius": 8}, t_end=0.1, n_out=3)


def test_yaml_reads_a_typical_range_in_the_parameters_unit():
    text = ("parameters:\n  radius: {value: 8 mm, typical: [1 mm, 2 cm]}\n"
            "components:\n  body: {type: Mass, v0: 1}\n")
    system = loads(text)
    assert system.parameters["radius"].typical == pytest.approx((0.001, 0.02), rel=1e-15)
    bad = text.replace("[1 mm, 2 cm]", "[1 mm]")
    with pytest.raises(cd.ModelError, match=r"<string>:2: parameters.radius.typical: expected a "
                       r"list of two values"):
        loads(bad)
    with pytest.raises(cd.ModelError, match=r"parameters.radius.typical: .*dimension s"):
        loads(text.replace("[1 mm, 2 cm]", "[1 ms, 2 ms]"))


@pytest.mark.parametrize("file, names", [
    ("hydraulic_small_object", ["dead_time", "orifice_radius", "gas_preload"]),
    ("hydraulic_fixed_obstacle", ["dead_time", "orifice_radius", "gas_preload"]),
    ("bistable_small_object", ["dead_time"]),
    ("bistable_fixed_obstacle", ["dead_time"]),
])
def test_the_paper_models_design_parameters_have_typical_ranges(file, names):
    model = cd.load(PAPER / f"{file}.yaml").compile()
    for name in names:
        lo, hi = model.free_params[name].decl.typical
        assert lo <= model.defaults[name] <= hi
    if file.startswith("bistable"):
        for name in ("effector.H", "effector.k_b", "effector.L0", "effector.mu"):
            lo, hi = model.free_params[name].decl.typical
            assert lo < model.defaults[name] < hi


def test_the_command_line_warns_about_a_bare_si_number():
    env = dict(os.environ, MPLBACKEND="Agg")
    base = [sys.executable, "-m", "cedecouple", "simulate", str(PAPER / "hydraulic_small_object.yaml"),
            "--t-end", "20ms", "-q", "--set"]
    bare = subprocess.run(base + ["orifice_radius=8"], capture_output=True, text=True, env=env, timeout=300)
    assert bare.returncode == 0, bare.stderr
    assert ("cedecouple: warning: parameter 'orifice_radius' = 8 m is outside its typical range "
            "1 mm to 20 mm; a bare number is in m: did you mean 8 mm?") in bare.stderr
    given = subprocess.run(base + ["orifice_radius=8mm"], capture_output=True, text=True, env=env, timeout=300)
    assert given.returncode == 0 and "warning" not in given.stderr
