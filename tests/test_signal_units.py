"""Signal ports without a declared unit take the unit of the ports their values equal,
through connections and through blocks whose output has their input's unit (a Gain);
the propagation stops, as docs say, at a block that lists no such link."""

from __future__ import annotations

import pytest

from cedecouple import System
from cedecouple.core.units import DimensionError
from cedecouple.io.yamlio import YamlError, loads
from cedecouple.library import (Constant, Fixed, Gain, Mass, PositionSensor, PrescribedMotion,
                                SignalForce, Spring, ThresholdSensor)

CHAIN_YAML = """
name: chain
components:
  c: {type: Constant, k: 2}
  g1: {type: Gain, k: 3}
  g2: {type: Gain, k: 0.5}
  f: {type: SignalForce}
  body: {type: Mass, m: 1 kg}
connections:
  - [c.y, g1.u]
  - [g1.y, g2.u]
  - [g2.y, f.f]
  - [f.flange, body.flange_a]
outputs:
  push: {expr: g1.y.u, unit: N}
"""


def test_a_chain_of_gains_carries_the_newtons_of_the_force_it_drives_back_to_its_source():
    """Constant -> Gain -> Gain -> SignalForce [N]: every signal is a force (the first gain's
    output declared in N used to be a DimensionError: dimensionless against N), and the
    run is the closed form s = F t^2 / (2 m) with F = 2 * 3 * 0.5 N."""
    model = loads(CHAIN_YAML).compile()
    signals = ["c.y.u", "g1.u.u", "g1.y.u", "g2.u.u", "g2.y.u", "f.f.u", "push"]
    assert [model.units[n] for n in signals] == ["N"] * len(signals)
    r = model.simulate(t_end=1.0, n_out=5)
    assert r["body.s"][-1] == pytest.approx(0.5 * 3.0 * 1.0 ** 2, rel=1e-9)
    assert r["push"][-1] == pytest.approx(6.0, rel=1e-12)


def _sensed(chain_end):
    """A spring-mass measured by a PositionSensor [m] through two gains into ``chain_end``."""
    s = System("sensed")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=100.0))
    s.add("body", Mass(m=1.0, s0=0.01))
    s.add("sensor", PositionSensor())
    s.add("g1", Gain(k=2.0))
    s.add("g2", Gain(k=0.5))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "body.flange_a")
    s.connect("body.flange_b", "sensor.flange")
    s.connect("sensor.s", "g1.u")
    s.connect("g1.y", "g2.u")
    s.add("end", chain_end)
    s.connect("g2.y", "end." + ("u" if isinstance(chain_end, ThresholdSensor) else "f"))
    if isinstance(chain_end, SignalForce):
        s.connect("end.flange", "body.flange_b")
    return s.compile()


def test_a_measured_position_reaches_a_sensor_through_gains_and_stops_there():
    """PositionSensor [m] -> Gain -> Gain -> ThresholdSensor.u: metres down the chain; the
    sensor's outputs keep their own units (its fired_at s, its active dimensionless), since
    a threshold sensor's output does not follow its input."""
    model = _sensed(ThresholdSensor(threshold=0.005, direction="falling"))
    assert [model.units[n] for n in ("g1.u.u", "g1.y.u", "g2.y.u", "end.u.u")] == ["m"] * 4
    assert (model.units["end.fired_at.u"], model.units["end.active.u"]) == ("s", "1")


def test_a_gain_between_two_units_takes_each_side_from_its_own_connection():
    """m on one side, N on the other (a position fed back as a force through gains of no
    unit): the class of equal-valued ports declares two units, so each connection takes
    the unit of its own declared port, as a connection alone does."""
    model = _sensed(SignalForce())
    units = [model.units[n] for n in ("sensor.s.u", "g1.u.u", "g1.y.u", "g2.u.u", "g2.y.u", "end.f.u")]
    assert units == ["m", "m", "1", "1", "N", "N"]


def test_a_chain_of_undeclared_ports_stays_dimensionless():
    s = System("loose")
    s.add("c", Constant(k=1.0))
    s.add("g", Gain(k=2.0))
    s.add("sensor", ThresholdSensor(threshold=1.0, direction="rising"))
    s.connect("c.y", "g.u")
    s.connect("g.y", "sensor.u")
    model = s.compile()
    assert [model.units[n] for n in ("c.y.u", "g.u.u", "g.y.u", "sensor.u.u")] == ["1"] * 4


def test_a_components_unit_declarations_name_its_own_ports_and_parameters():
    """A misspelt SIGNAL_UNIT_LINKS port crashed the flattening with KeyError 'g.out', a
    misspelt UNIT_SETTERS parameter was ignored: both are a ModelError when the class is
    defined, naming it."""
    from cedecouple.core.component import Component, Parameter
    from cedecouple.core.ports import RealInput, RealOutput
    from cedecouple.errors import ModelError
    with pytest.raises(ModelError, match=r"Scale\.SIGNAL_UNIT_LINKS: \('u', 'out'\) is not a pair of "
                                         r"its signal ports \(u, y\)"):
        class Scale(Component):
            u, y = RealInput("in"), RealOutput("out")
            SIGNAL_UNIT_LINKS = (("u", "out"),)
    with pytest.raises(ModelError, match=r"Law\.UNIT_SETTERS: 'exponent' is not one of its "
                                         r"parameters\. Did you mean 'exponent_n'"):
        class Law(Component):
            exponent_n = Parameter(1.0)
            UNIT_SETTERS = ("exponent",)


def _input_driven(unit, end):
    """A top-level input F through a Gain (k = 2) into ``end``: a SignalForce pushing a
    1 kg body, or a ThresholdSensor rising through 3."""
    s = System("driven")
    s.input("F", 0.0, unit=unit)
    s.add("g", Gain(k=2.0))
    s.connect("F", "g.u")
    if end == "force":
        s.add("force", SignalForce())
        s.add("body", Mass(m=1.0))
        s.connect("g.y", "force.f")
        s.connect("force.flange", "body.flange_a")
    else:
        s.add("sensor", ThresholdSensor(threshold=3.0, direction="rising"))
        s.connect("g.y", "sensor.u")
    return s.compile()


@pytest.mark.parametrize("unit", ["N", None])
def test_an_input_through_a_gain_into_a_force_is_in_newtons(unit):
    """Declared or not, the input is in N, as the signals of the chain: the body pushed by
    2 F with F = 1.5 N is at 2 F t^2 / 2 after t."""
    model = _input_driven(unit, "force")
    assert [model.units[n] for n in ("F", "F.y.u", "g.u.u", "g.y.u", "force.f.u")] == ["N"] * 5
    r = model.simulate(t_end=0.4, inputs={"F": 1.5}, rtol=1e-10, atol=1e-12)
    assert r["body.s"][-1] == pytest.approx(2 * 1.5 * 0.4 ** 2 / 2, rel=1e-9)


def test_an_inputs_declared_unit_reaches_a_chain_that_declares_none():
    """F in N through a Gain into a ThresholdSensor (no unit anywhere downstream) was '1'
    all along, the threshold too; now N. The sensor fires where 2 F = 3 N: with F = t N/s
    at 1.5 s. An input without a unit that nothing gives one stays dimensionless."""
    model = _input_driven("N", "sensor")
    assert [model.units[n] for n in ("F", "F.y.u", "g.u.u", "g.y.u", "sensor.u.u",
                                     "sensor.threshold")] == ["N"] * 6
    assert model.parameter_value("sensor.threshold", "2 kN") == pytest.approx(2000.0, rel=1e-15)
    r = model.simulate(t_end=2.0, inputs={"F": lambda t: t}, rtol=1e-10, atol=1e-12)
    assert r.events["sensor.fired"] == pytest.approx(1.5, abs=1e-8)
    loose = _input_driven(None, "sensor")
    assert [loose.units[n] for n in ("F", "g.y.u", "sensor.u.u")] == ["1"] * 3


def test_an_input_connected_to_a_port_of_another_unit_is_an_error():
    """Refused where they are connected, with the unit the input needs."""
    s = System("direct")
    s.input("F", 0.0, unit="m")
    s.add("force", SignalForce())
    with pytest.raises(DimensionError, match=r"system 'direct': input 'F', in m \(length\), is connected "
                                             r"to port 'force\.f' \(SignalForce\), in N \(force.*; declare "
                                             r"input 'F' in N \(or without a unit"):
        s.connect("F", "force.f")
    assert s.connections == []


INPUT_YAML = """
name: pushed
inputs:
  F: {start: 0, unit: UNIT}
components:
  g: {type: Gain, k: 2}
  force: {type: SignalForce}
  body: {type: Mass, m: 1 kg}
connections:
  - [F, WHERE]
  - [force.flange, body.flange_a]
"""


def test_a_yaml_inputs_unit_reaches_its_port_or_is_refused_at_the_connection():
    chain = INPUT_YAML.replace("WHERE", "g.u") + "  - [g.y, force.f]\n"
    model = loads(chain.replace("UNIT", "kN")).compile()
    assert [model.units[n] for n in ("F", "F.y.u", "g.u.u", "g.y.u")] == ["N"] * 4
    with pytest.raises(YamlError) as info:
        loads(INPUT_YAML.replace("UNIT", "m").replace("WHERE", "force.f")
              .replace("  g: {type: Gain, k: 2}\n", ""), "pushed.yaml")
    assert (info.value.file, info.value.line, info.value.key) == ("pushed.yaml", 9, "connections[0]")
    assert "input 'F', in m (length), is connected to port 'force.f' (SignalForce)" in str(info.value)


def test_two_ports_of_one_connection_declaring_different_units_are_an_error():
    """A position wired straight into a force was accepted (each port kept its unit)."""
    s = System("crossed")
    s.add("body", Mass(m=1.0))
    s.add("sensor", PositionSensor())
    s.add("force", SignalForce())
    s.connect("body.flange_a", "sensor.flange")
    s.connect("body.flange_b", "force.flange")
    with pytest.raises(DimensionError, match=r"port 'sensor\.s' \(PositionSensor\), in m .* is connected "
                                             r"to port 'force\.f' \(SignalForce\), in N .*; pass the "
                                             r"signal through a Gain"):
        s.connect("sensor.s", "force.f")


CROSSED_YAML = """
name: crossed
components:
  body: {type: Mass, m: 1 kg}
  sensor: {type: PositionSensor}
  force: {type: SignalForce}
connections:
  - [body.flange_a, sensor.flange]
  - [body.flange_b, force.flange]
  - [sensor.s, force.f]
"""


def test_two_ports_declaring_different_units_are_refused_at_their_connections_line():
    """It was reported at the line of the SignalForce, which the file does not get wrong."""
    with pytest.raises(YamlError) as info:
        loads(CROSSED_YAML, "crossed.yaml")
    assert (info.value.line, info.value.key) == (10, "connections[2]")
    assert str(info.value).startswith("crossed.yaml:10: connections[2]: port 'sensor.s' (PositionSensor), in m")


def test_two_ports_joined_through_an_output_of_no_unit_are_an_error_at_flattening():
    """A Constant driving a force and a position: each connection is fine alone."""
    s = System("forked")
    s.add("c", Constant(k=1.0))
    s.add("force", SignalForce())
    s.add("motion", PrescribedMotion())
    s.add("v", Constant(k=0.0))
    s.add("body", Mass(m=1.0))
    s.connect("c.y", "force.f")
    s.connect("c.y", "motion.s")
    s.connect("v.y", "motion.v")
    s.connect("force.flange", "body.flange_a")
    s.connect("motion.flange", "body.flange_b")
    with pytest.raises(DimensionError, match=r"port 'force\.f' \(SignalForce\), in N .* is connected to "
                                             r"port 'motion\.s' \(PrescribedMotion\), in m .*: the ports of "
                                             r"one connection \(c\.y, force\.f, motion\.s\) carry one value"):
        s.flatten()


def test_a_yaml_input_without_a_unit_takes_that_of_its_first_use():
    """An input of no unit used as a Force's F was refused (dimensionless against N), as
    a top-level parameter of no unit is not: it is in N, and pushes 1 kg to F t^2 / 2."""
    model = loads("""
name: pushed
inputs:
  push: 0
components:
  mass: {type: Mass, m: 1 kg}
  force: {type: Force, F: push}
connections:
  - [force.flange, mass.flange_a]
""").compile()
    assert model.units["push"] == "N"
    r = model.simulate(t_end=1.0, inputs={"push": 2.0}, rtol=1e-10, atol=1e-12)
    assert r["mass.s"][-1] == pytest.approx(2.0 / 2, rel=1e-9)
