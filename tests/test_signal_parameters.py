"""Parameters in the unit of a signal (a ThresholdSensor's threshold, a Constant's k, the
signal sources' levels): a quantity of another unit than the signal's is an error naming
the component and both units, a bare number is SI of the signal's unit, and the tables,
--set and parameter_value take the parameter in it; the value stays symbolic."""

from __future__ import annotations

import copy
import json
import math
import pickle

import casadi as ca
import pytest

from cedecouple import System
from cedecouple.cli.main import main
from cedecouple.compiler.signal_parameters import sx_dimension
from cedecouple.core.expressions import infer_dimension
from cedecouple.core.parameter import GivenQuantity
from cedecouple.core.units import DimensionError, unit_dimension
from cedecouple.errors import ModelError
from cedecouple.io.yamlio import YamlError, load, loads
from cedecouple.library import ConstantForce, Mass, PositionSensor, SignalForce, ThresholdSensor

#: a 1 kg mass pushed from rest by 1 N: s = t^2 / 2, so a position threshold h is
#: crossed at t = sqrt(2 h)
PUSHED = """
name: pushed
components:
  body: {type: Mass, m: 1 kg}
  push: {type: ConstantForce, F: 1 N}
  pos: {type: PositionSensor}
  sensor:
    type: ThresholdSensor
    direction: rising
    threshold: {threshold}
connections:
  - [push.flange, body.flange_a]
  - [body.flange_b, pos.flange]
  - [pos.s, sensor.u]
"""


def _pushed(threshold):
    return loads(PUSHED.replace("{threshold}", threshold), "pushed.yaml")


@pytest.mark.parametrize("given", ["5 N", "2 s", "5 m/s"])
def test_a_threshold_in_another_unit_than_its_input_is_an_error_at_its_line(given):
    """'5 N' on a position was taken as 5 m: the error names the file, the threshold's
    line, the sensor and both units."""
    with pytest.raises(YamlError) as info:
        _pushed(given)
    err = info.value
    assert (err.file, err.line, err.key) == ("pushed.yaml", 10, "components.sensor.threshold")
    unit = given.split()[1]
    assert (f"parameter 'sensor.threshold' of ThresholdSensor 'sensor' is given in {unit} " in str(err)
            and "its signal u, which carries m (length): give it in m" in str(err))


def test_a_threshold_in_the_inputs_unit_or_bare_is_si_of_it_and_stays_symbolic():
    """5 mm and the bare 0.005 are one threshold, crossed at sqrt(2 * 0.005) s; the
    tables, parameter_value and a run's params take it in m, and changing it does not
    recompile: 20 mm is crossed at 0.2 s."""
    given, bare = _pushed("5 mm").compile(), _pushed("0.005").compile()
    for model in (given, bare):
        assert model.units["sensor.threshold"] == "m"
        assert model.defaults["sensor.threshold"] == pytest.approx(0.005, abs=1e-15)
        r = model.simulate(t_end=0.3, rtol=1e-10, atol=1e-12)
        assert r.events["sensor.fired"] == pytest.approx(math.sqrt(0.01), abs=1e-8)
    assert given.parameter_value("sensor.threshold", "20 mm") == pytest.approx(0.02, abs=1e-15)
    with pytest.raises(DimensionError, match=r"'sensor.threshold' '3 N' has dimension .*expected m"):
        given.parameter_value("sensor.threshold", "3 N")
    far = given.simulate({"sensor.threshold": "20 mm"}, t_end=0.3, rtol=1e-10, atol=1e-12)
    assert far.events["sensor.fired"] == pytest.approx(0.2, abs=1e-8)
    assert "sensor.threshold" in given.parameter_names  # a free, symbolic parameter


def test_set_takes_a_threshold_in_its_inputs_unit(tmp_path, capsys):
    path = tmp_path / "pushed.yaml"
    path.write_text(PUSHED.replace("{threshold}", "5 mm"))
    out = tmp_path / "r.json"
    assert main(["simulate", str(path), "--t-end", "0.3", "--set", "sensor.threshold=20mm",
                 "--json", str(out), "-q"]) == 0
    assert json.loads(out.read_text())["events"]["sensor.fired"] == pytest.approx(0.2, abs=1e-6)
    assert main(["simulate", str(path), "--t-end", "0.3", "--set", "sensor.threshold=5N", "-q"]) == 1
    assert "'5N' has dimension kg.m/s^2 (force), expected m (length)" in capsys.readouterr().err


def _python_pushed(threshold_of):
    s = System("pushed")
    s.add("body", Mass(m=1.0))
    s.add("push", ConstantForce(F=1.0))
    s.add("pos", PositionSensor())
    s.add("sensor", ThresholdSensor(threshold=threshold_of(s), direction="rising"))
    s.connect("push.flange", "body.flange_a")
    s.connect("body.flange_b", "pos.flange")
    s.connect("pos.s", "sensor.u")
    return s


def test_a_threshold_bound_to_parameters_has_their_expressions_dimension():
    """2 * x0 + 1e-3 with x0 in N is a force: refused, naming the sensor; with x0 in m it
    is the threshold, crossed at sqrt(2 * (2 * 2 mm + 1 mm)) s."""
    with pytest.raises(DimensionError, match=r"'sensor.threshold' of ThresholdSensor 'sensor' is bound to "
                                             r"\(\(2\.?\*x0\)\+0\.001\), in N \(force.*carries m \(length\): "
                                             r"declare 'x0' in units that make it m"):
        _python_pushed(lambda s: 2 * s.parameter("x0", 2.0, unit="N") + 1e-3).compile()
    model = _python_pushed(lambda s: 2 * s.parameter("x0", 2.0, unit="mm") + 1e-3).compile()
    r = model.simulate(t_end=0.3, rtol=1e-10, atol=1e-12)
    assert r.events["sensor.fired"] == pytest.approx(math.sqrt(2 * 0.005), abs=1e-8)
    assert model.units["sensor.threshold"] == "m"


def test_a_bare_python_threshold_and_a_unitless_yaml_parameter_take_the_inputs_unit():
    assert _python_pushed(lambda s: 0.005).compile().units["sensor.threshold"] == "m"
    text = PUSHED.replace("name: pushed", "name: pushed\nparameters:\n  level: 0.005") \
                 .replace("{threshold}", "level")
    model = loads(text).compile()
    assert (model.units["level"], model.units["sensor.threshold"]) == ("m", "m")
    assert model.parameter_value("level", "5 mm") == pytest.approx(0.005, abs=1e-15)


def test_a_subsystems_threshold_is_refused_at_the_line_that_gives_it(tmp_path):
    (tmp_path / "probe.yaml").write_text("""
name: probe
components:
  pos: {type: PositionSensor}
  sensor: {type: ThresholdSensor, threshold: 2 mm}
connections:
  - [pos.s, sensor.u]
expose:
  flange: pos.flange
""")
    (tmp_path / "outer.yaml").write_text("""
name: outer
components:
  body: {type: Mass, m: 1 kg}
subsystems:
  probe:
    file: probe.yaml
    parameters:
      sensor.threshold: 3 N
connections:
  - [body.flange_a, probe.flange]
""")
    with pytest.raises(YamlError) as info:
        load(tmp_path / "outer.yaml")
    assert (info.value.line, info.value.key) == (9, "subsystems.probe.parameters.sensor.threshold")
    assert "ThresholdSensor 'probe.sensor' is given in N" in str(info.value)
    # the threshold bound to the probe's parameter of no unit, which the outer file sets
    probe = (tmp_path / "probe.yaml").read_text().replace("threshold: 2 mm", "threshold: thr")
    (tmp_path / "probe.yaml").write_text(probe.replace("components:", "parameters:\n  thr: 0.002\ncomponents:", 1))
    outer = (tmp_path / "outer.yaml").read_text()
    (tmp_path / "outer.yaml").write_text(outer.replace("sensor.threshold: 3 N", "thr: 3 N"))
    with pytest.raises(YamlError, match=r"parameter 'probe\.thr' is given in N \(force.*, but parameter "
                                        r"'probe\.sensor\.threshold' of ThresholdSensor 'probe\.sensor' "
                                        r"is bound to probe\.thr, .*: give 'probe\.thr' in m") as info:
        load(tmp_path / "outer.yaml")
    # at the outer file's line that gave 3 N (it pointed at the probe's threshold line)
    assert (info.value.file, info.value.line, info.value.key) == (
        str(tmp_path / "outer.yaml"), 9, "subsystems.probe.parameters.thr")
    # bound to an expression of it: the same line, and the fix says to give it, not declare it
    (tmp_path / "probe.yaml").write_text(probe.replace("components:", "parameters:\n  thr: 0.002\ncomponents:", 1)
                                         .replace("threshold: thr", "threshold: -thr"))
    with pytest.raises(YamlError, match=r"bound to \(-probe\.thr\), .*: give 'probe\.thr' in units that "
                                        r"make it m$") as info:
        load(tmp_path / "outer.yaml")
    assert (info.value.line, info.value.key) == (9, "subsystems.probe.parameters.thr")
    (tmp_path / "probe.yaml").write_text(probe.replace("components:", "parameters:\n  thr: 0.002\ncomponents:", 1))
    (tmp_path / "outer.yaml").write_text(outer.replace("sensor.threshold: 3 N", "thr: 3 mm"))
    model = load(tmp_path / "outer.yaml").compile()
    assert (model.units["probe.thr"], model.defaults["probe.thr"]) == ("m", pytest.approx(0.003, abs=1e-15))


CHAIN = """
name: chain
components:
  c: {type: Constant, k: {k}}
  g: {type: Gain, k: 3}
  {end}
connections:
  - [c.y, g.u]
  - [g.y, {port}]
"""
FORCE = ("f: {type: SignalForce}\n  body: {type: Mass, m: 1 kg}", "f.f")


def _chain(k, end, port, extra=""):
    return loads(CHAIN.replace("{k}", k).replace("{end}", end).replace("{port}", port) + extra)


def test_a_constant_driving_a_force_is_in_newtons():
    """k: 5 mm into a SignalForce's N was taken as 5 N; refused, naming the Constant. A
    bare k is in N: the body, pushed by 3 k, is at 3 k t^2 / 2 after t."""
    extra = "  - [f.flange, body.flange_a]\n"
    with pytest.raises(YamlError, match=r":4: components\.c\.k: parameter 'c\.k' of Constant 'c' is "
                                        r"given in m \(length\).*carries N \(force"):
        _chain("5 mm", *FORCE, extra)
    model = _chain("2", *FORCE, extra).compile()
    assert model.units["c.k"] == "N"
    r = model.simulate(t_end=0.5, rtol=1e-10, atol=1e-12)
    assert r["body.s"][-1] == pytest.approx(3 * 2 * 0.5 ** 2 / 2, rel=1e-9)


def test_a_constant_given_in_a_unit_gives_it_to_its_chain_and_the_threshold():
    """k: 2 N -> Gain -> ThresholdSensor: every signal is a force, the bare threshold is in
    N (it was all dimensionless); a threshold given in mm there contradicts k."""
    model = _chain("2 N", "s: {type: ThresholdSensor, threshold: 5}", "s.u").compile()
    assert [model.units[n] for n in ("c.y.u", "g.u.u", "g.y.u", "s.u.u", "c.k", "s.threshold")] == ["N"] * 6
    with pytest.raises(YamlError, match=r"parameters 'c\.k' and 's\.threshold' are in the unit of one "
                                        r"signal \(c\.y, g\.u, g\.y, s\.u\), but are given in N .* and m"):
        _chain("2 N", "s: {type: ThresholdSensor, threshold: 5 mm}", "s.u")


def test_a_steps_height_and_offset_share_its_unit():
    """offset 1 cm beside height 1 mm: both in m, so 3 * (10 mm + 1 mm) crosses the 30.5 mm
    threshold at the step's start_time; 1 N beside 1 mm is an error naming both."""
    step = "c: {type: Step, height: 1 mm, offset: 1 cm, start_time: 0.25 s}"
    text = CHAIN.replace("{end}", "s: {type: ThresholdSensor, threshold: 30.5 mm, direction: rising}") \
        .replace("{port}", "s.u").replace("c: {type: Constant, k: {k}}", step)
    model = loads(text).compile()
    assert [model.units[n] for n in ("c.height", "c.offset", "s.threshold")] == ["m"] * 3
    assert model.simulate(t_end=0.5).events["s.fired"] == pytest.approx(0.25, abs=1e-9)
    with pytest.raises(YamlError, match=r"'c\.height' and 'c\.offset' .* given in m \(length\) and N"):
        loads(text.replace("offset: 1 cm", "offset: 1 N"))


def test_a_quantity_keeps_its_unit_through_copies_and_pickles():
    q = GivenQuantity(0.005, "m")
    for other in (pickle.loads(pickle.dumps(q)), copy.deepcopy(q)):
        assert (type(other), float(other), other.unit) == (GivenQuantity, 0.005, "m")
    assert type(q * 2) is float and q * 2 == 0.01


@pytest.mark.parametrize("text", ["2 * a + b * 0.5", "a * a / b", "sqrt(a * b)", "a**3 / b**2",
                                  "-(a - 1) / 4", "max(a, 2 * a)"])
def test_an_expressions_dimension_on_casadi_symbols_is_that_of_its_text(text):
    """The SX walker against the text's infer_dimension, a in m and b in m (a sum needs one
    dimension) and again with b in N where the expression is a product."""
    for b_unit in ("m", "N"):
        dims = {"a": unit_dimension("m"), "b": unit_dimension(b_unit)}
        try:
            want = infer_dimension(text, dims)
        except DimensionError:
            continue  # a sum of m and N: refused by the text, unknown (None) on SX
        a, b = ca.SX.sym("a"), ca.SX.sym("b")
        expr = eval(text, {"sqrt": ca.sqrt, "max": ca.fmax, "a": a, "b": b})
        got = sx_dimension(expr, lambda name: dims[name])
        assert tuple(got) == tuple(want), (text, b_unit)
    assert sx_dimension(ca.sin(ca.SX.sym("a")), lambda n: unit_dimension("m")) is None


def test_a_misspelt_signal_parameter_is_refused_when_the_class_is_defined():
    from cedecouple.core.component import Component, Parameter
    from cedecouple.core.ports import RealInput
    with pytest.raises(ModelError, match=r"Level\.SIGNAL_PARAMETERS: \('limit', 'u'\) is not a pair "
                                         r"\(parameter, signal port\) of its own \(parameters: lim; "
                                         r"signal ports: u\)"):
        class Level(Component):
            lim = Parameter(0.0, unit="")
            u = RealInput("in")
            SIGNAL_PARAMETERS = (("limit", "u"),)


@pytest.mark.parametrize("threshold_of", [
    lambda s: s.parameter("thr", 0.005),  # Python's default unit: "1"
    lambda s: 2 * s.parameter("frac", 0.25) * s.parameter("stroke", 0.01, unit="m"),
], ids=["default-unit", "dimensionless-times-length"])
def test_a_threshold_bound_to_dimensionless_parameters_is_taken_as_a_number(threshold_of):
    """s.parameter('thr', 0.005) on a position was refused as 'given in 1' (the merge
    refused Python models it had compiled); a dimensionless parameter counts as a bare
    number, SI of u's m: crossed at sqrt(2 * 5 mm) s."""
    model = _python_pushed(threshold_of).compile()
    assert model.units["sensor.threshold"] == "m"
    r = model.simulate(t_end=0.3, rtol=1e-10, atol=1e-12)
    assert r.events["sensor.fired"] == pytest.approx(math.sqrt(2 * 0.005), abs=1e-8)


def test_one_parameter_as_the_threshold_of_a_position_and_of_a_force_is_an_error():
    """thr took m from the first sensor and the second's force threshold silently shared
    it (--set thr=5mm set a force); refused at thr's line, naming both sensors."""
    text = """
name: shared
parameters:
  thr: 0.5
components:
  body: {type: Mass, m: 1 kg}
  pos: {type: PositionSensor}
  fs: {type: ForceSensor}
  s1: {type: ThresholdSensor, threshold: thr}
  s2: {type: ThresholdSensor, threshold: thr}
connections:
  - [body.flange_a, pos.flange]
  - [pos.s, s1.u]
  - [fs.f, s2.u]
"""
    with pytest.raises(YamlError) as info:
        loads(text, "shared.yaml")
    assert (info.value.line, info.value.key) == (4, "parameters.thr")
    assert ("parameter 'thr' is the value of 's1.threshold', in m (length), and of 's2.threshold', "
            "in N (force" in str(info.value))


def test_the_parameters_of_a_signal_of_no_unit_are_dimensionless_as_it_is():
    """A Constant into a ThresholdSensor, no unit anywhere: the signal is '1' and so are k
    and the threshold (they took any quantity: --set s.threshold=5N passed); an input of
    no unit whose value is a threshold on a position still takes m from it."""
    model = _chain("2", "s: {type: ThresholdSensor, threshold: 5}", "s.u").compile()
    assert [model.units[n] for n in ("c.y.u", "s.u.u", "c.k", "s.threshold")] == ["1"] * 4
    with pytest.raises(DimensionError, match=r"'s\.threshold' '5 N' has dimension .*expected 1"):
        model.parameter_value("s.threshold", "5 N")
    model = _python_pushed(lambda s: s.input("thr", 0.005)).compile()
    assert (model.units["thr"], model.units["sensor.threshold"]) == ("m", "m")
    r = model.simulate(t_end=0.3, rtol=1e-10, atol=1e-12)
    assert r.events["sensor.fired"] == pytest.approx(math.sqrt(2 * 0.005), abs=1e-8)


def test_an_input_driving_a_force_and_set_as_a_position_threshold_is_an_error():
    """F, of no unit, is N from the SignalForce it drives: as a position's threshold it
    is refused, naming its signal and the sensor."""
    s = _python_pushed(lambda s: s.input("F", 0.0))
    s.add("force", SignalForce())
    s.connect("F", "force.f")
    s.connect("force.flange", "body.flange_a")
    with pytest.raises(DimensionError, match=r"parameter 'F' is the value of its signal F\.y, in N "
                                             r"\(force.*and of 'sensor\.threshold', in m \(length\)"):
        s.compile()
