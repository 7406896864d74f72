"""Signal ports without a declared unit take the unit of the ports their values equal,
through connections and through blocks whose output has their input's unit (a Gain);
the propagation stops, as docs say, at a block that lists no such link."""

from __future__ import annotations

import pytest

from cedecouple import System
from cedecouple.io.yamlio import loads
from cedecouple.library import (Constant, Fixed, Gain, Mass, PositionSensor, SignalForce, Spring,
                                ThresholdSensor)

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
