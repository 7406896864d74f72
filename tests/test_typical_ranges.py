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
    s.outputs["momentum"] = "m * body.v"  # m enters the model (no 'no effect' warning)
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


def test_a_sweep_warns_once_per_parameter_not_once_per_point():
    """Every point outside the range used to warn on its own (30 lines for a 60-point
    sweep); the sweep now says it once, with how many points and their span."""
    model = _model()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = model.sweep(grid={"m": [5.0, 20.0, 30.0, 40.0]}, metrics={"x": {"final": "body.s"}},
                       backend="serial", t_end=0.1, n_out=3)
    messages = [str(w.message) for w in caught if issubclass(w.category, cd.errors.ParameterWarning)]
    assert messages == ["parameter 'm' is outside its typical range 0.1 kg to 10 kg at 3 of 4 points "
                        "(20 kg to 40 kg)"]
    assert res.column("x") == pytest.approx([0.1] * 4, rel=1e-9)  # v0 = 1 m/s for 0.1 s
    with pytest.warns(cd.errors.ParameterWarning, match=r"parameter 'm' = 50 kg is outside"):
        _model().sweep(grid={"m": [50.0, 50.0]}, metrics={"x": {"final": "body.s"}},
                 backend="serial", t_end=0.1, n_out=3)


def test_an_optimisation_warns_for_its_bounds_once_not_for_every_iterate(tmp_path):
    """The bounds reaching outside the typical range are said once, before the first
    iterate; the iterates there (each a new value) used to warn one by one."""
    text = (Path(__file__).resolve().parents[1] / "models" / "examples" / "oscillator.yaml").read_text()
    text = text.replace("stiffness: 400 N/m", "stiffness: {value: 400 N/m, typical: [450 N/m, 1 kN/m]}")
    with pytest.warns(cd.errors.ParameterWarning, match=r"= 400 N/m is outside"):
        model = loads(text).compile()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = cd.optimize([model], vary={"stiffness": (100.0, 450.0)}, minimize="final_position",
                          progress=False, max_iter=8)
    messages = [str(w.message) for w in caught if issubclass(w.category, cd.errors.ParameterWarning)]
    assert messages == ["parameter 'stiffness': the bounds 100 N/m to 450 N/m reach outside its "
                        "typical range 450 N/m to 1 kN/m"]
    designs = {h["design"]["stiffness"] for h in res.history}
    assert len(designs) >= 4 and max(designs) < 450.0   # iterates outside the range, quiet
    with pytest.warns(cd.errors.ParameterWarning, match=r"= 200 N/m is outside"):  # quiet no more
        model.simulate(params={"stiffness": 200.0}, t_end=0.3)


def test_a_sweep_and_an_optimisation_over_bare_numbers_meant_in_millimetres_get_the_hint():
    """'--param orifice_radius=4:12:9' and '--vary orifice_radius=3:15' are metres: the
    study's one warning asks whether millimetres were meant, as a single value's does,
    and the refused start names its units (the initial 8 mm against bounds 3 m to 15 m,
    not '0.008 outside 3..15')."""
    s = cd.System("r")
    s.parameter("radius", 0.008, unit="m", typical=(0.001, 0.02))
    s.add("body", Mass(v0=1.0))
    s.outputs["reach"] = "body.s + radius"
    model = s.compile()
    with pytest.warns(cd.errors.ParameterWarning) as caught:
        model.sweep(grid={"radius": [4.0, 12.0]}, metrics={"x": {"final": "reach"}},
                    backend="serial", t_end=0.1, n_out=3)
    assert [str(w.message) for w in caught] == [
        "parameter 'radius' is outside its typical range 1 mm to 20 mm at 2 of 2 points (4 m to 12 m)"
        "; a bare number is in m: did you mean 4 mm to 12 mm?"]
    with pytest.warns(cd.errors.ParameterWarning, match=r"the bounds 3 m to 15 m reach outside its "
                      r"typical range 1 mm to 20 mm; a bare number is in m: did you mean 3 mm to 15 mm\?"):
        model.warn_atypical_bounds(["radius"], [3.0], [15.0])  # as optimize() warns its bounds
    with pytest.raises(cd.errors.ParameterError) as err:
        cd.optimize([cd.Scenario(model, {}, metrics={"x": {"final": "reach"}})],
                    vary={"radius": (3.0, 15.0)}, minimize="x", progress=False)
    assert str(err.value) == ("design variable 'radius': the initial value 8 mm (the model's value) "
                              "lies outside its bounds 3 m to 15 m; a bare number is in m: did you "
                              "mean bounds of 3 mm to 15 mm?")
