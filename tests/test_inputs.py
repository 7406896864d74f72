"""Top-level signal inputs: declared in Python and YAML, driven by functions of time or
tables, checked against a closed form and against the full model they were cut from."""

import re
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import cedecouple as cd
from cedecouple.errors import ParameterError, PortConnectionError
from cedecouple.io.yamlio import YamlError, loads
from cedecouple.core.ports import RealInput
from cedecouple.library import Mass, PrescribedMotion, Spring

ROOT = Path(__file__).resolve().parents[1]
M, K, A, W = 0.5, 200.0, 0.01, 7.0  # kg, N/m, m, rad/s
W0 = np.sqrt(K / M)


def base_driven_oscillator():
    """A mass on a spring whose other end follows the input motion (s, v)."""
    return driven_system().compile()


def driven_system() -> cd.System:
    """The system of :func:`base_driven_oscillator`, not compiled."""
    s = cd.System("driven")
    s.input("base_s", 0.0, unit="m", doc="base position")
    s.input("base_v", 0.0, unit="m/s", doc="base velocity")
    s.add("base", PrescribedMotion())
    s.add("spring", Spring(c=K))
    s.add("mass", Mass(m=M))
    s.connect("base_s", "base.s")
    s.connect("base_v.y", "base.v")
    s.connect("base.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    return s


def closed_form(t):
    """x'' + w0^2 x = w0^2 A sin(w t) from rest at 0."""
    return A * W0 ** 2 / (W0 ** 2 - W ** 2) * (np.sin(W * t) - W / W0 * np.sin(W0 * t))


@pytest.fixture(scope="module")
def oscillator():
    return base_driven_oscillator()


def test_inputs_are_listed_with_unit_and_start(oscillator):
    assert oscillator.input_names == ["base_s", "base_v"]
    assert oscillator.free_params["base_v"].decl.unit == "m/s"
    assert oscillator.defaults["base_s"] == 0.0


def test_input_functions_of_time_match_the_closed_form(oscillator):
    t = np.linspace(0, 2.0, 401)
    r = oscillator.simulate(t_eval=t, rtol=1e-10, atol=1e-12,
                            inputs={"base_s": lambda t: A * ca.sin(W * t),
                                    "base_v": lambda t: A * W * ca.cos(W * t)})
    assert np.max(np.abs(r["mass.s"] - closed_form(t))) < 1e-8
    assert np.allclose(r["base.flange.s"], A * np.sin(W * t), atol=1e-15)


def test_input_tables_are_linear_between_points(oscillator):
    """A table of the same motion: the error is that of linear interpolation, O(h^2)."""
    t = np.linspace(0, 2.0, 401)
    errors = []
    for n in (201, 801):
        tt = np.linspace(0, 2.0, n)
        r = oscillator.simulate(t_eval=t, inputs={"base_s": (tt, A * np.sin(W * tt)),
                                                  "base_v": np.column_stack([tt, A * W * np.cos(W * tt)])})
        errors.append(np.max(np.abs(r["mass.s"] - closed_form(t))))
    assert errors[1] < errors[0] / 8  # second order: 16x smaller for 4x the points
    assert errors[1] < 2e-6


def test_an_input_without_signal_keeps_its_start_value(oscillator):
    r = oscillator.simulate(params={"base_s": 0.02}, t_end=0.5)
    # the base jumps to 2 cm at t = 0: the mass oscillates about it, from 0
    assert np.allclose(r["mass.s"], 0.02 * (1 - np.cos(W0 * r.t)), atol=1e-7)


def test_unknown_input_and_bad_tables_are_refused(oscillator):
    with pytest.raises(ParameterError, match="no input 'base_x'.*base_s"):
        oscillator.simulate(t_end=0.1, inputs={"base_x": 1.0})
    with pytest.raises(ParameterError, match="strictly increasing"):
        oscillator.simulate(t_end=0.1, inputs={"base_s": ([0.0, 0.0], [1.0, 2.0])})


@pytest.mark.parametrize("inputs, words", [
    ({"base_s": lambda t: 1 / 0}, "input 'base_s': the function raised ZeroDivisionError: division by zero"),
    ({"base_s": lambda: 0.0}, "input 'base_s': the function raised TypeError"),
    ({"base_s": lambda t: "x"}, "input 'base_s': the function must return one number or expression of t, got str"),
    ([("base_s", 1.0)], "inputs must map input names to signals"),
])
def test_a_bad_input_signal_is_named(oscillator, inputs, words):
    """The function's own exception, CasADi's NotImplementedError for a text, or an
    AttributeError ('list' object has no attribute 'items') used to escape."""
    with pytest.raises(ParameterError) as err:
        oscillator.simulate(t_end=0.1, inputs=inputs)
    assert words in str(err.value)


def test_a_constant_input_may_be_a_quantity(oscillator):
    """'2 cm' used to fail in float() (ValueError); a parameter takes it, so does an input."""
    given = oscillator.simulate(t_end=0.5, inputs={"base_s": "2 cm"})
    plain = oscillator.simulate(t_end=0.5, inputs={"base_s": 0.02})
    assert np.array_equal(given["mass.s"], plain["mass.s"])


def test_gradients_with_inputs_are_those_of_the_driven_model(oscillator):
    """sensitivities(inputs=...) ran the driven model but differentiated the undriven one:
    the values were right and the gradients silently wrong (0 here: at rest)."""
    signals = {"base_s": lambda t: A * ca.sin(W * t), "base_v": lambda t: A * W * ca.cos(W * t)}
    metric = {"x_end": {"final": "mass.s"}}
    given = oscillator.sensitivities(metrics=metric, wrt=["spring.c"], t_end=1.0, inputs=signals)
    bound = oscillator.with_inputs(signals).sensitivities(metrics=metric, wrt=["spring.c"], t_end=1.0)
    assert given.gradient == bound.gradient and given.values == bound.values
    h = 1e-3 * K
    fd = [oscillator.simulate(params={"spring.c": K + d}, t_end=1.0, inputs=signals, rtol=1e-10,
                              atol=1e-12)["mass.s"][-1] for d in (h, -h)]
    assert given.gradient["x_end"]["spring.c"] == pytest.approx((fd[0] - fd[1]) / (2 * h), rel=1e-4)
    with pytest.raises(ParameterError, match="wrt: input 'base_s' follows the signal given for it"):
        oscillator.sensitivities(metrics=metric, wrt=["base_s"], t_end=1.0, inputs=signals)
    assert "base_s" not in oscillator.sensitivities(metrics=metric, t_end=1.0, inputs=signals).wrt
    # its value in params as well: the start used it and the run the signal
    with pytest.raises(ParameterError, match="input 'base_s' follows the signal given for it"):
        oscillator.simulate(params={"base_s": 0.5}, t_end=1.0, inputs=signals)


def test_a_steady_start_rests_where_the_signals_put_the_base_at_t0():
    """A steady start (initial: steady) of a driven model solves its initialization with
    the signals' values at t = 0 (the mass at rest where its spring is slack, x = base_s):
    the compiled start solver took the inputs' parameter values (0 m), so the mass started
    0.02 m off and the run rang at A = 0.02 m instead of resting."""
    s = driven_system()
    s.add("damper", cd.library.Damper(d=1.0))
    s.connect("mass.flange_b", "damper.flange_a")
    s.connect("base.flange", "damper.flange_b")
    s.initial(steady=["mass"])
    m = s.compile()
    signals = {"base_s": lambda t: 0.02 + 0 * t, "base_v": 0.0}
    r = m.simulate(t_end=0.1, inputs=signals)
    assert r["mass.s"][0] == pytest.approx(0.02, abs=1e-12)
    assert np.abs(r["mass.s"] - 0.02).max() < 1e-9  # it rests: nothing moves the base
    table = {"base_s": ([0.0, 1.0], [0.03, 0.03]), "base_v": 0.0}
    assert m.simulate(t_end=0.1, inputs=table)["mass.s"][0] == pytest.approx(0.03, abs=1e-12)


def test_input_names_clash_with_components():
    s = cd.System("clash")
    s.add("mass", Mass(m=1.0))
    with pytest.raises(Exception, match="mass"):
        s.input("mass")
    assert "mass" not in s.parameters
    s.input("u")
    with pytest.raises(PortConnectionError):
        s.connect("u", "mass.flange_a")


def test_yaml_inputs_section():
    text = """
name: pushed
inputs:
  push: {start: 2 N, doc: force on the mass}
  other: 0
components:
  mass: {type: Mass, m: 1 kg}
  force: {type: Force, F: push}
connections:
  - [force.flange, mass.flange_a]
"""
    model = loads(text).compile()
    assert model.input_names == ["push", "other"]
    assert model.free_params["push"].decl.unit == "N"
    r = model.simulate(t_end=1.0, inputs={"push": lambda t: 3.0 * t})
    assert np.isclose(r["mass.s"][-1], 3.0 / 6.0, rtol=1e-7)  # s = t^3 / 2 for a = 3 t
    with pytest.raises(YamlError, match=r"inputs.push.*'strat'"):
        loads(text.replace("start: 2 N", "strat: 2 N"))


def test_the_driven_effector_reproduces_the_full_model(monkeypatch):
    """The end-effector alone, its mount following the robot flange of the full paper
    model, gives the same force on the mount and the same metrics. docs/fmu.md, whose
    snippet this runs, gives the position as a Hermite table with the velocity as its
    rates and the velocity as its rate_of: 4.7e-5 of the peak (0.1 ms samples: the
    spline's error is O(h^4)); two linear tables, 7e-4, do not pass 2e-4."""
    doc = (ROOT / "docs" / "fmu.md").read_text(encoding="utf-8")
    code = next(c for c in re.findall(r"```python\n(.*?)```", doc, re.S) if "driven.simulate" in c)
    monkeypatch.chdir(ROOT)
    ns = {"cd": cd}
    exec(compile(code, "docs/fmu.md", "exec"), ns)  # the doc's own code
    r, rd, on = ns["run"], ns["r"], ns["on"]
    peak = np.max(np.abs(r["flange_force"]))
    assert np.max(np.abs(rd["flange_force"][rd.is_sample] - r["flange_force"][on])) < 2e-4 * peak
    assert rd.metrics["detection_time"] == pytest.approx(r.metrics["detection_time"], rel=1e-6)
    assert rd.metrics["max_stroke"] == pytest.approx(r.metrics["max_stroke"], rel=1e-4)


class Launcher(cd.Component):
    """A ball falling from h0 whose velocity, at the floor, is reset to its input."""

    g = cd.Parameter(9.81, unit="m/s^2")
    h0 = cd.Parameter(1.0, unit="m")
    h = cd.State(start="h0", unit="m")
    v = cd.State(start=0.0, unit="m/s")
    speed = RealInput("launch speed at the floor [m/s]", unit="m/s")

    def equations(self, x):
        return {"der(h) = v": x.der(x.h) - x.v, "der(v) = -g": x.der(x.v) + x.g}

    def transitions(self, x):
        return {"launch": cd.Transition(x.h, -1, reset={"v": x.speed.u})}


def launched_height(t, h0=1.0, g=9.81):
    """h(t) after the reset at t1 = sqrt(2 h0 / g) to v1 = u(t1), u = 2 + 10 t."""
    t1 = np.sqrt(2 * h0 / g)
    return (2 + 10 * t1) * (t - t1) - g / 2 * (t - t1) ** 2


def test_a_reset_that_uses_an_input_takes_the_signal():
    """bind_inputs rebuilt every function of the model but the transitions' actions
    (f_actions, a list): the reset took the input's start value (1 m/s) instead of the
    signal's at the reset, in the run and in its sensitivities."""
    s = cd.System("launch")
    s.input("speed", 1.0, unit="m/s")
    s.add("ball", Launcher())
    s.connect("speed.y", "ball.speed")
    model = s.compile()
    signal = {"speed": lambda t: 2 + 10 * t}
    r = model.simulate(t_end=0.6, rtol=1e-10, atol=1e-12, inputs=signal)
    after = r.t > np.sqrt(2 / 9.81) + 1e-9
    np.testing.assert_allclose(r["ball.h"][after], launched_height(r.t[after]), atol=1e-8)
    S = model.sensitivities(metrics={"h_end": {"final": "ball.h"}}, wrt=["ball.h0"], t_end=0.6,
                            rtol=1e-10, atol=1e-12, inputs=signal)
    d = 1e-6
    exact = (launched_height(0.6, 1.0 + d) - launched_height(0.6, 1.0 - d)) / (2 * d)
    assert S.values["h_end"] == pytest.approx(launched_height(0.6), abs=1e-8)
    assert S.gradient["h_end"]["ball.h0"] == pytest.approx(exact, rel=1e-6)
