"""Parameter units found by fuzzing (mutated model files and generated signal chains):
a parameter of no unit takes the unit of its first use of a dimension (alone, in an
expression, as a signal's threshold), bounds in a unit declare it, and a Python
parameter's bounds are checked when declared; each case against its closed form or its
message, file, line and key (the other fuzzed inputs: tests/test_robustness_fuzzed.py)."""

from __future__ import annotations

import math
import re

import pytest

from cedecouple.core.units import DimensionError
from cedecouple.errors import ParameterError
from cedecouple.io.yamlio import YamlError, loads


PUSHED_TWICE = """\
name: pushed
parameters:
  p0: 0.005
components:
  {first}
  {second}
  push: {{type: ConstantForce, F: 1 N}}
  pos: {{type: PositionSensor}}
connections:
  - [push.flange, body.flange_a]
  - [body.flange_b, pos.flange]
  - [pos.s, sensor.u]
"""
SENSOR = "sensor: {type: ThresholdSensor, threshold: p0, direction: rising}"


@pytest.mark.parametrize("sensor_first", [True, False])
def test_a_parameter_of_no_unit_takes_its_first_dimensional_use_after_a_threshold(sensor_first):
    """p0 as a threshold (of any dimension) and as a Mass's m: with the sensor written
    first, p0 was given the threshold's "any" unit and dropped from the parameters still
    to take one, so the mass never gave it kg and nothing checked it: the file was
    accepted, p0 in m, and --set p0=1m set the mass. Now both orders are the same error."""
    lines = [SENSOR, "body: {type: Mass, m: p0}"]
    first, second = lines if sensor_first else lines[::-1]
    with pytest.raises(YamlError) as info:
        loads(PUSHED_TWICE.format(first=first, second=second), "pushed.yaml")
    assert info.value.line == (5 if sensor_first else 6)
    assert info.value.key == "components.sensor.threshold"
    assert ("parameter 'sensor.threshold' of ThresholdSensor 'sensor' is bound to p0, in kg (mass), "
            "but it is in the unit of its signal u, which carries m (length)") in str(info.value)


def test_a_threshold_parameter_takes_the_unit_of_a_later_length():
    """p0 as the threshold of a position and as a Spring's unstretched length: both m;
    the sensor fires at sqrt(2 p0) for the 1 kg mass pushed by 1 N (s = t^2 / 2)."""
    text = PUSHED_TWICE.format(first=SENSOR, second="body: {type: Mass, m: 1 kg}") \
        .replace("  push:", "  spring: {type: Spring, c: 0 N/m, s_rel0: p0}\n  push:") \
        .replace("  - [pos.s", "  - [body.flange_b, spring.flange_a]\n  - [pos.s")
    model = loads(text, "pushed.yaml").compile()
    assert model.units["p0"] == "m"
    run = model.simulate({"p0": "20 mm"}, t_end=0.3, rtol=1e-10, atol=1e-12)
    assert run.events["sensor.fired"] == pytest.approx(math.sqrt(2 * 0.02), abs=1e-8)
    with pytest.raises(DimensionError, match=r"'p0' '1 kg' has dimension kg \(mass\), expected m"):
        model.parameter_value("p0", "1 kg")


SPRING_MASS = """\
name: osc
parameters:
  p0: 2
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: 100 N/m}
  body: {type: Mass, m: VALUE, s0: 0.1 m}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, body.flange_a]
metrics:
  end: {final: body.s}
simulation: {t_end: 0.3 s, dt: 1 ms, rtol: 1e-10, atol: 1e-12}
"""


@pytest.mark.parametrize("value, unit, mass", [("2 * p0", "kg", lambda p: 2 * p),
                                               ("p0**2 / 4", "kg^0.5", lambda p: p * p / 4),
                                               ("2 * (p0 + 1)", "kg", lambda p: 2 * (p + 1))])
def test_a_parameter_of_no_unit_in_an_expression_takes_the_unit_that_fits(value, unit, mass):
    """'m: 2 * p0' with p0 of no unit left p0 without one: --set p0=5mm was accepted as a
    mass of 10 g. p0 now takes the unit that makes the expression a mass; the run is the
    oscillator s = 0.1 cos(sqrt(c / m) t), and a length for p0 is refused."""
    model = loads(SPRING_MASS.replace("VALUE", value), "osc.yaml").compile()
    assert model.units["p0"] == unit
    for p0 in (2.0, 3.0):
        end = model.simulate({"p0": p0}).metrics["end"]
        assert end == pytest.approx(0.1 * math.cos(math.sqrt(100 / mass(p0)) * 0.3), abs=1e-8)
    with pytest.raises(DimensionError, match=r"'p0' '5 mm' has dimension m \(length\), expected " + re.escape(unit)):
        model.parameter_value("p0", "5 mm")


SIGNALS = """\
name: signals
parameters:
  p0: 0.005
inputs:
  F: {start: 0, unit: N}
components:
  body: {type: Mass, m: 1 kg}
  push: {type: ConstantForce, F: 1 N}
  pos: {type: PositionSensor}
  on_position: {type: ThresholdSensor, threshold: VALUE, direction: rising}
  on_force: {type: ThresholdSensor, threshold: 1, direction: rising}
connections:
  - [push.flange, body.flange_a]
  - [body.flange_b, pos.flange]
  - [pos.s, on_position.u]
  - [F, on_force.u]
"""


def test_a_parameter_of_no_unit_in_a_thresholds_expression_takes_the_signals_unit():
    """'threshold: 2 * p0' on a position, p0 of no unit: p0 kept none, so any quantity was
    taken for it (p0 = 1 N made the threshold 2 m). It is now in m: the sensor fires at
    sqrt(2 * 2 p0) for the mass pushed from rest by 1 N (s = t^2 / 2)."""
    model = loads(SIGNALS.replace("VALUE", "2 * p0"), "signals.yaml").compile()
    assert model.units["p0"] == "m"
    run = model.simulate({"p0": "4 mm"}, t_end=0.5, rtol=1e-10, atol=1e-12)
    assert run.events["on_position.fired"] == pytest.approx(math.sqrt(2 * 2 * 0.004), abs=1e-8)
    with pytest.raises(DimensionError, match=r"'p0' '1 N' has dimension .*\(force\), expected m"):
        model.parameter_value("p0", "1 N")


@pytest.mark.parametrize("force_first", [False, True])
def test_a_parameter_alone_and_in_an_expression_on_signals_of_two_units_is_an_error(force_first):
    """p0 the threshold of a force alone and, doubled, of a position: p0 took N from the
    first and the expression was never checked again, so the position's threshold was
    10 mm in name and 2 p0 newtons in --set. Now an error at p0's line naming both, in
    either order of the components."""
    text = SIGNALS.replace("VALUE", "2 * p0").replace("threshold: 1,", "threshold: p0,")
    if force_first:
        lines = text.splitlines(keepends=True)
        lines[9], lines[10] = lines[10], lines[9]
        text = "".join(lines)
    with pytest.raises(YamlError) as info:
        loads(text, "signals.yaml")
    assert (info.value.line, info.value.key) == (3, "parameters.p0")
    if force_first:
        assert ("parameter 'p0' is the value of 'on_force.threshold', in N (force, kg.m/s^2), and "
                "'on_position.threshold' is bound to (2.*p0), in N (force, kg.m/s^2), but it is in "
                "the unit of its signal, which carries m (length): give each its own parameter"
                ) in str(info.value)
    else:
        assert ("parameter 'p0' is the value of 'on_position.threshold', in m (length), and of "
                "'on_force.threshold', in N (force, kg.m/s^2): give each its own parameter"
                ) in str(info.value)


def test_a_signal_of_no_unit_takes_the_unit_an_expressions_parameter_takes_elsewhere():
    """p0 the level of a Constant driving a SignalForce (N) and, doubled, the threshold of
    another Constant's signal of no unit: that signal was left dimensionless with a
    threshold of 2 p0 newtons; it now carries N, as with p0 declared in N."""
    text = SIGNALS.replace("VALUE", "0") + """\
  - [level.y, force.f]
  - [force.flange, load.flange_a]
  - [other.y, on_other.u]
"""
    text = text.replace("components:\n", "components:\n  level: {type: Constant, k: p0}\n"
                        "  force: {type: SignalForce}\n  load: {type: Mass, m: 1 kg}\n"
                        "  other: {type: Constant, k: 1}\n"
                        "  on_other: {type: ThresholdSensor, threshold: 2 * p0}\n")
    model = loads(text, "signals.yaml").compile()
    assert (model.units["p0"], model.units["on_other.threshold"], model.units["other.k"]) == ("N", "N", "N")
    assert model.units["other.y.u"] == "N"


@pytest.mark.parametrize("spec, key", [("{value: 3, min: 1 mm}", "min"),
                                       ("{value: 3, typical: [1 mm, 5 mm]}", "typical")])
def test_a_bound_with_a_unit_declares_the_unit_of_a_parameter_of_none(spec, key):
    """'{value: 3, typical: [1 mm, 5 mm]}' used as a mass: the bounds were read as SI
    numbers of no unit, then the mass gave p0 kg, so its typical range was 1 g to 5 g.
    A bound's unit now declares the parameter's, as a value's does: m, and the mass
    refuses it at its line."""
    with pytest.raises(YamlError) as info:
        loads(SPRING_MASS.replace("p0: 2", f"p0: {spec}").replace("VALUE", "p0"), "osc.yaml")
    assert (info.value.line, info.value.key) == (7, "components.body.m")
    assert "value 'p0' has dimension m (length), expected kg (mass)" in str(info.value)


def test_a_parameters_bounds_in_a_unit_are_its_limits_in_si():
    """A bare 0.003 with 'min: 1 mm, max: 2 cm' is a length between 0.001 m and 0.02 m:
    the spring's unstretched length, refused outside."""
    text = SPRING_MASS.replace("p0: 2", "p0: {value: 0.003, min: 1 mm, max: 2 cm}") \
        .replace("VALUE", "1 kg").replace("c: 100 N/m}", "c: 100 N/m, s_rel0: p0}")
    model = loads(text, "osc.yaml").compile()
    assert model.units["p0"] == "m"
    assert model.parameter_value("p0", "15 mm") == pytest.approx(0.015, abs=1e-15)
    with pytest.raises(ParameterError, match=r"'p0' must be >= 0.001 m, got 0.0005 m"):
        model.simulate({"p0": "0.5 mm"})
    # the mass released at 0.1 m from a spring of unstretched length p0 swings about p0
    end = model.simulate({"p0": "10 mm"}).metrics["end"]
    assert end == pytest.approx(0.01 + 0.09 * math.cos(10 * 0.3), abs=1e-8)



@pytest.mark.parametrize("bounds, error, message", [
    ({"min": "1 kg"}, DimensionError, "system 's': parameter 'k': min '1 kg' has dimension kg (mass), "
                                      "expected N/m (stiffness, kg/s^2)"),
    ({"typical": ("1 N/m", "5 kg")}, DimensionError, "system 's': parameter 'k': typical '5 kg' has dimension kg"),
    ({"min": math.nan}, ParameterError, "system 's': parameter 'k': min must be a finite number, got nan"),
    ({"min": 500, "max": 200}, ParameterError, "system 's': parameter 'k': min (500) exceeds max (200)"),
    ({"positive": "yes"}, ParameterError, "system 's': parameter 'k': positive must be True or False, got 'yes'"),
    ({"typical": 5}, ParameterError, "system 's': parameter 'k': typical must be (low, high), got 5"),
])
def test_a_python_parameters_bounds_are_checked_when_declared(bounds, error, message):
    """System.parameter(..., min='1 kg') or typical=('1 N/m', '5 kg') ended the compile in
    'TypeError: < not supported between float and str' (or numpy's ValueError), min=NaN
    and positive='yes' were accepted (NaN bounds nothing, 'yes' is true)."""
    from cedecouple import System
    with pytest.raises(error) as info:
        System("s").parameter("k", 100.0, unit="N/m", **bounds)
    assert str(info.value).startswith(message)


def test_a_python_parameters_bounds_may_be_quantities_in_its_unit():
    """Bounds as quantities are converted to the declared unit, then to SI, as the
    default is (a bare bound is in the declared unit: max=50 is 50 mm); the spring of
    unstretched length p swings the 1 kg mass about it, s = p + (0.1 - p) cos(10 t)."""
    from cedecouple import System
    from cedecouple.library import Fixed, Mass, Spring
    s = System("s")
    p = s.parameter("p", 10, unit="mm", min="5 mm", max=50, typical=("1 mm", "2 cm"))
    decl = s.parameters["p"]
    assert [decl.default, decl.min, decl.max, *decl.typical] == pytest.approx([0.01, 0.005, 0.05, 0.001, 0.02],
                                                                              abs=1e-15)
    s.add("wall", Fixed())
    s.add("spring", Spring(c=100.0, s_rel0=p))
    s.add("body", Mass(m=1.0, s0=0.1))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "body.flange_a")
    model = s.compile()
    end = model.simulate({"p": "20 mm"}, t_end=0.3, rtol=1e-10, atol=1e-12)["body.s"][-1]
    assert end == pytest.approx(0.02 + 0.08 * math.cos(3.0), abs=1e-8)
    with pytest.raises(ParameterError, match=r"'p' must be >= 0.005 m, got 0.002 m"):
        model.simulate({"p": "2 mm"}, t_end=0.3)
