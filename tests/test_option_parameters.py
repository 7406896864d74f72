"""A component option's function of time may use its system's parameters, kept symbolic.

The check: a mass m on a spring c driven at the spring's other end by the position
source s(t) = A sin(w t), from rest at 0, moves as

    x(t) = A w0 / (w0^2 - w^2) (w0 sin(w t) - w sin(w0 t)),  w0 = sqrt(c / m).
"""

from __future__ import annotations

import math
import textwrap

import casadi as ca
import numpy as np
import pytest

import cedecouple as cd
import cedecouple.model
from cedecouple.io.yamlio import loads
from cedecouple.library import Force, Mass, Position, Spring

C, M, A, W, T_END = 100.0, 1.0, 0.01, 3.0, 2.0
TOL = dict(rtol=1e-10, atol=1e-12)
X_END = {"x_end": {"final": "mass.s"}}

YAML = """\
name: drv
parameters:
  A: 10 mm
  w: 3 1/s
components:
  src: {type: Position, function: {expression: A * sin(w * time)}}
  spring: {type: Spring, c: 100 N/m}
  mass: {type: Mass, m: 1 kg, L: 0 m}
connections:
  - [src.flange, spring.flange_a]
  - [spring.flange_b, mass.flange_a]
"""


def closed_form(t, a=A, w=W):
    w0 = math.sqrt(C / M)
    return a * w0 / (w0 ** 2 - w ** 2) * (w0 * np.sin(w * t) - w * np.sin(w0 * t))


def python_system() -> cd.System:
    s = cd.System("drv")
    a = s.parameter("A", 10.0, unit="mm")
    w = s.parameter("w", W, unit="1/s")
    s.add("src", Position(function=lambda t: a * ca.sin(w * t)))
    s.add("spring", Spring(c=C))
    s.add("mass", Mass(m=M, L=0.0))
    s.connect("src.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    return s


BUILD = {"python": python_system, "yaml": lambda: loads(YAML, "drv.yaml")}


@pytest.fixture(params=sorted(BUILD))
def model(request):
    return BUILD[request.param]().compile()


def test_the_trajectory_follows_the_closed_form(model):
    assert {"A", "w"} <= set(model.parameter_names)
    r = model.simulate(t_end=T_END, n_out=41, **TOL)
    np.testing.assert_allclose(r["mass.s"], closed_form(r.t), rtol=0, atol=1e-9)
    np.testing.assert_allclose(r["src.flange.s"], A * np.sin(W * r.t), rtol=0, atol=1e-14)
    r = model.simulate(params={"A": 0.03, "w": 5.0}, t_end=T_END, n_out=41, **TOL)
    np.testing.assert_allclose(r["mass.s"], closed_form(r.t, 0.03, 5.0), rtol=0, atol=3e-9)


def test_a_sweep_over_the_amplitude_does_not_recompile(model, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the sweep recompiled the model")
    monkeypatch.setattr(cedecouple.model, "compile_flat", refuse)
    f_ode = model.f_ode
    amplitudes = [0.005, 0.01, 0.02]
    res = model.sweep(grid={"A": amplitudes}, metrics=X_END, backend="serial", progress=False,
                      t_end=T_END, **TOL)
    assert model.f_ode is f_ode
    np.testing.assert_allclose(res.column("x_end"), [closed_form(T_END, a) for a in amplitudes],
                               rtol=1e-7, atol=0)


def test_the_gradients_match_central_differences(model):
    sens = model.sensitivities(X_END, wrt=["A", "w"], t_end=T_END, **TOL)
    assert sens.values["x_end"] == pytest.approx(closed_form(T_END), rel=0, abs=1e-9)
    for name, value in (("A", A), ("w", W)):
        h = 1e-5 * value
        up, down = (model.simulate(params={name: value + d}, t_end=T_END, n_out=2, **TOL)["mass.s"][-1]
                    for d in (h, -h))
        assert sens.gradient["x_end"][name] == pytest.approx((up - down) / (2 * h), rel=1e-6)
    # d/dA is x_end / A exactly (x is linear in A)
    assert sens.gradient["x_end"]["A"] == pytest.approx(closed_form(T_END) / A, rel=1e-6)


def test_a_force_function_uses_a_parameter_too():
    """The same mechanism for every function option: f(t) = F0 t on a free mass gives
    s = F0 t^3 / (6 m)."""
    s = cd.System("push")
    f0 = s.parameter("F0", 2.0, unit="N/s")
    s.add("force", Force(function=lambda t: f0 * t))
    s.add("mass", Mass(m=M, L=0.0))
    s.connect("force.flange", "mass.flange_a")
    model = s.compile()
    for value in (2.0, 6.0):
        r = model.simulate(params={"F0": value}, t_end=1.0, n_out=11, **TOL)
        np.testing.assert_allclose(r["mass.s"], value * r.t ** 3 / (6 * M), rtol=1e-8, atol=1e-12)
    sens = model.sensitivities(X_END, wrt=["F0"], t_end=1.0, **TOL)
    assert sens.gradient["x_end"]["F0"] == pytest.approx(1.0 / (6 * M), rel=1e-8)


def test_an_unknown_name_in_an_option_expression_is_named():
    with pytest.raises(cd.ModelError, match=r"drv.yaml:6: components.src.function: .*unknown name "
                       r"'ww'. Did you mean 'w'\?.*'time', numbers and the top-level parameters: A, w"):
        loads(YAML.replace("w * time", "ww * time"), "drv.yaml")
    with pytest.raises(cd.ModelError, match=r"unknown name 'omega'"):
        loads(YAML.replace("w * time", "omega * time"), "drv.yaml")


def _outer_with(inner_component) -> cd.System:
    outer = cd.System("outer")
    v = outer.parameter("v", 0.1, unit="m/s")
    inner = cd.System("inner")
    inner.add("src", inner_component(v))
    inner.add("spring", Spring(c=C))
    inner.add("mass", Mass(m=M))
    inner.connect("src.flange", "spring.flange_a")
    inner.connect("spring.flange_b", "mass.flange_a")
    outer.add("sub", inner)
    return outer


def _message(system) -> str:
    with pytest.raises(cd.ModelError) as info:
        system.compile()
    return str(info.value)


def test_a_parameter_of_an_outer_system_is_refused_as_for_a_parameter_value():
    by_option = _message(_outer_with(lambda v: Position(function=lambda t: v * t)))
    by_value = _message(_outer_with(lambda v: Position(s0=v, function=lambda t: 0 * t)))
    tail = ("which uses parameter 'v' of system 'outer', not a parameter of the system that "
            "holds it. A value may use only the parameters of its own system")
    assert by_option.startswith("option 'function' of 'sub.src' is set to ") and tail in by_option
    assert by_value.startswith("parameter 'sub.src.s0' is set to ") and tail in by_value
    assert by_option.split("which uses")[1] == by_value.split("which uses")[1]


def test_a_yaml_option_set_from_an_outer_file_may_not_use_its_parameters(tmp_path):
    (tmp_path / "inner.yaml").write_text(YAML.replace("name: drv", "name: inner"), encoding="utf-8")
    outer = textwrap.dedent("""\
        name: outer
        parameters:
          v: 0.1 m/s
        subsystems:
          sub: {file: inner.yaml, options: {src.function: {expression: v * time}}}
        """)
    with pytest.raises(cd.ModelError, match=r"option 'function' of 'sub.src' is set to .*, which "
                       r"uses parameter 'v' of system 'outer', not a parameter of the system"):
        loads(outer, "outer.yaml", base_dir=tmp_path)


@pytest.mark.parametrize("expression", ["A * sin(w * time)", "0.1 * time", "0.01 * sin(10 * time)",
                                        "A * exp(-w * time) + 2 * A", "A + 0.5 * time"])
def test_a_position_function_of_metres_is_accepted(expression):
    """Numbers may carry a unit in a function option (10 in 1/s, 0.1 in m/s): these are
    metres, or may be. The run follows s0 + the expression at A = 10 mm, w = 3 1/s."""
    model = loads(YAML.replace("A * sin(w * time)", expression), "drv.yaml").compile()
    r = model.simulate(t_end=0.5, n_out=6, **TOL)
    t = r.t
    expected = eval(expression, {"sin": np.sin, "exp": np.exp, "A": A, "w": W, "time": t})
    np.testing.assert_allclose(r["src.flange.s"], expected, rtol=0, atol=1e-14)


@pytest.mark.parametrize("expression, words", [
    ("w * time", "the expression 'w * time' has dimension 1 (dimensionless), expected m (length)"),
    ("A * w", "the expression 'A * w' has dimension m/s (velocity), expected m (length)"),
    ("A + A * time", "'+' of m (length) and m.s in 'A + A * time'"),
    ("A * sin(time)", "the argument of 'sin' must be dimensionless, not s (time), in 'A * sin(time)' "
     "(a number may carry a unit there: in '0.01 * sin(10 * time)', 10 is in 1/s)"),
])
def test_a_position_function_of_another_dimension_is_refused(expression, words):
    with pytest.raises(cd.CedecoupleError) as err:
        loads(YAML.replace("A * sin(w * time)", expression), "drv.yaml")
    assert str(err.value).startswith("drv.yaml:6: components.src: option 'function' of 'src' "
                                     "(Position): ")
    assert words in str(err.value)


def test_force_and_pressure_functions_are_checked_in_newtons_and_pascals():
    """A Force's function gives N, a PressureSource's Pa; also where the function comes
    from Python's time_function over the system's parameters."""
    from cedecouple.core.expressions import time_function
    from cedecouple.library import PressureSource
    s = cd.System("push")
    s.parameter("F0", 2.0, unit="N/s")
    s.add("force", Force(function=time_function("F0 * time", names=s.parameter_symbols)))
    s.add("mass", Mass(m=M, L=0.0))
    s.connect("force.flange", "mass.flange_a")
    r = s.compile().simulate(t_end=1.0, n_out=11, **TOL)
    np.testing.assert_allclose(r["mass.s"], 2.0 * r.t ** 3 / (6 * M), rtol=1e-8, atol=1e-12)
    s = cd.System("push")
    s.parameter("F0", 2.0, unit="N/s")
    s.add("force", Force(function=time_function("F0", names=s.parameter_symbols)))
    with pytest.raises(cd.CedecoupleError, match=r"option 'function' of 'force' \(Force\): the "
                       r"expression 'F0' has dimension kg.m/s\^3, expected N \(force"):
        s.flatten()
    s = cd.System("tank")
    s.parameter("rate", 1e5, unit="Pa")
    s.add("src", PressureSource(function=time_function("rate * time", names=s.parameter_symbols)))
    with pytest.raises(cd.CedecoupleError, match=r"option 'function' of 'src' \(PressureSource\): the "
                       r"expression 'rate \* time' has dimension kg/\(m.s\), expected Pa \(pressure"):
        s.flatten()
