"""Warnings of a run: an output that is not finite, and where each warning points (the
user's calling line, with or without ``inputs=``)."""

import warnings

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.errors import MetricWarning, OutputWarning, ParameterWarning, StartWarning
from cedecouple.library import Fixed, KelvinVoigtStop, Mass, PrescribedMotion, Spring
from conftest import damped_oscillator


def oscillator(**outputs):
    """A mass on a spring (an undamped damped_oscillator), s = 0.1 cos(10 t), with these
    outputs."""
    s = damped_oscillator(k=100.0, d=0.0)
    s.outputs.update(outputs)
    return s.compile()


def test_an_output_that_is_not_finite_warns_with_its_name_and_first_time():
    """An overflow and sqrt of a state that turns negative gave inf and NaN columns
    silently; now each warns, naming the output and its first non-finite sample (a
    warning, not an error: nothing depends on an output, and the run's other outputs are
    sound). The overflow is the run's ((1e300 s)^2, s of 0.1 m at most): a constant that
    overflows, '1/0', is an error where it is written (test_robustness_fuzzed_more.py)."""
    model = oscillator(infinite="(1e300 * mass.s)**2", root="sqrt(mass.s)", fine="mass.s")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = model.simulate(t_end=0.3, dt=0.01)
    found = {str(x.message).split("'")[3]: str(x.message) for x in w if x.category is OutputWarning}
    assert set(found) == {"infinite", "root"}, [str(x.message) for x in w]
    assert "not finite (inf) first at t = 0 s, on 31 of its 31 samples" in found["infinite"]
    first = r.t[np.argmax(r["mass.s"] < 0)]  # s < 0 from t = pi/20 = 0.157 s: the sample 0.16 s
    assert np.pi / 20 < first < np.pi / 20 + 0.01 and np.all(np.isfinite(r["root"][r.t < first]))
    assert f"not finite (nan) first at t = {first:g} s" in found["root"]
    assert all(x.filename == __file__ for x in w)  # the line that simulated


def test_a_non_finite_output_warns_once_per_model_not_on_every_run_of_a_sweep():
    """sqrt(mass.s) turns NaN once the mass swings below 0 at every stiffness: a sweep of
    four points warned four times (a warning per run, so one per point of a sweep of
    thousands, and per iterate of an optimisation); now once, and the model's later
    runs say nothing more of that output."""
    model = oscillator(root="sqrt(mass.s)")
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        res = model.sweep(grid={"spring.c": [50.0, 100.0, 200.0, 400.0]}, metrics={"x": {"max": "mass.s"}},
                          t_end=0.3, dt=0.01, progress=False)
        r = model.simulate(t_end=0.3, dt=0.01)
    assert len(res) == 4 and not res.failed
    assert not np.all(np.isfinite(r["root"]))  # the later run is still not finite
    messages = [str(x.message) for x in w if x.category is OutputWarning]
    assert len(messages) == 1 and "output 'root' is not finite (nan)" in messages[0], messages


def test_finite_outputs_do_not_warn():
    model = oscillator(power="spring.f * mass.v")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.simulate(t_end=0.2)


def driven_with_warnings():
    """A mass driven through a spring by two inputs, against a stop it starts 1 mm into
    (StartWarning), with an output 1/v, inf at the start (OutputWarning), a metric window past the run
    (MetricWarning) and a stiffness with a typical range (ParameterWarning at 1e4 N/m)."""
    s = cd.System("driven")
    k = s.parameter("k", 200.0, unit="N/m", typical=(100.0, 300.0))
    s.input("base_s", 0.0, unit="m")
    s.input("base_v", 0.0, unit="m/s")
    s.add("base", PrescribedMotion())
    s.add("spring", Spring(c=k))
    s.add("mass", Mass(m=0.5))
    s.add("wall", Fixed())
    s.add("stop", KelvinVoigtStop(gap=-0.001))
    s.connect("base_s", "base.s")
    s.connect("base_v.y", "base.v")
    s.connect("base.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    s.connect("mass.flange_b", "stop.flange_a")
    s.connect("wall.flange", "stop.flange_b")
    s.outputs["bad"] = "1/mass.v"
    s.metrics["late"] = {"max": "mass.s", "window": [0.0, 5.0]}
    return s.compile()


@pytest.mark.parametrize("inputs", [None, {"base_s": lambda t: 0.01 * t, "base_v": 0.01}])
def test_the_warnings_of_a_run_point_at_the_callers_line(inputs):
    """With inputs=, simulate called the driven copy's own simulate, one frame deeper, and
    every warning of the run pointed at cedecouple/model.py instead of here."""
    model = driven_with_warnings()
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        model.simulate(t_end=0.5, params={"k": 1e4}, inputs=inputs)
    kinds = {x.category for x in w}
    assert {ParameterWarning, StartWarning, OutputWarning, MetricWarning} <= kinds, kinds
    assert [(x.filename, x.category.__name__) for x in w if x.filename != __file__] == []


@pytest.mark.parametrize("study", ["sensitivities", "sweep"])
def test_the_warnings_of_a_study_point_at_the_callers_line(study):
    """Runs inside sensitivities (and a sweep with gradients) warned from
    cedecouple/analysis/sensitivity.py and cedecouple/model.py: every warning now comes
    from the first frame outside the package, whatever the depth."""
    model = driven_with_warnings()
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        if study == "sensitivities":
            model.sensitivities(params={"k": 1e4}, wrt=["k"], t_end=0.5)
        else:
            model.sweep({"k": [1e4, 2e4]}, wrt=["k"], t_end=0.5)
    kinds = {x.category for x in w}
    assert {ParameterWarning, StartWarning, OutputWarning} <= kinds, kinds
    assert [(x.filename, x.category.__name__) for x in w if x.filename != __file__] == []
