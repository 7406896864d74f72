"""Shared builders, data readers and helpers for the tests (no fixtures with side effects)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cedecouple import System
from cedecouple.analysis.metrics import evaluate_metric, parse_metric
from cedecouple.library import (AdiabaticGasChamber, Damper, Fixed, KelvinVoigtStop, Mass, RelativePositionSensor,
                                Orifice, PressureSource, Spring, SpringDamper, ThresholdSensor,
                                TrapezoidalDrive)

DATA = Path(__file__).parent / "data"


def read_reference(name: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A Modelica reference CSV from tests/data: (time, {signal: values}).

    The reference files repeat the final sample (an event at the stop time); repeated
    times are dropped, keeping the first occurrence.
    """
    path = DATA / f"{name}.csv"
    with open(path, encoding="utf-8") as fh:
        header = [h.strip().strip('"') for h in fh.readline().strip().split(",")]
        data = np.loadtxt(fh, delimiter=",", ndmin=2)
    t = data[:, 0]
    keep = np.concatenate([[True], np.diff(t) > 0])
    return t[keep], {h: data[keep, k] for k, h in enumerate(header) if k > 0}


def mass_spring_chain(n: int, damped: bool = False, name: str = "chain") -> System:
    """wall - spring1 - mass1 - spring2 - mass2 - ... - massN (the last mass free).

    With ``damped`` the springs are SpringDampers. Parameter values are distinct per
    element so a mix-up of indices shows in a comparison.
    """
    s = System(name)
    s.add("wall", Fixed())
    prev = "wall.flange"
    for i in range(1, n + 1):
        elem = SpringDamper(c=100.0 + i, d=0.5 * i) if damped else Spring(c=100.0 + i)
        s.add(f"spring{i}", elem)
        s.add(f"mass{i}", Mass(m=1.0 + 0.1 * i, s0=0.01 * i))
        s.connect(prev, f"spring{i}.flange_a")
        s.connect(f"spring{i}.flange_b", f"mass{i}.flange_a")
        prev = f"mass{i}.flange_b"
    return s


def value_of(result, spec) -> float:
    """A metric spec (a mapping such as ``{"max": "mass.s"}``) evaluated on a Result."""
    return evaluate_metric(parse_metric("metric", spec), result)


def damped_oscillator(k: float = 400.0, m: float = 1.0, d: float = 2.0, s0: float = 0.1) -> System:
    """A mass m [kg] on a spring k [N/m] and a damper to a wall, released at rest from
    s0 [m]; the damping d [N.s/m] is the system's parameter ``d``."""
    s = System("damped")
    damping = s.parameter("d", d, unit="N.s/m")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=k))
    s.add("damper", Damper(d=damping))
    s.add("mass", Mass(m=m, s0=s0))
    for a, b in [("wall.flange", "spring.flange_a"), ("wall.flange", "damper.flange_a"),
                 ("spring.flange_b", "mass.flange_a"), ("damper.flange_b", "mass.flange_a")]:
        s.connect(a, b)
    return s


def damped_touch_system(m: float = 0.5, v0: float = 1.0, d: float = 1.0, c: float = 30.0, k: float = 100.0,
                        gap: float = 0.1) -> System:
    """A body (mass m [kg], the system's parameter ``m``) leaves at v0 [m/s], slowed by a
    damper d [N.s/m] to the ground, and hits a Kelvin-Voigt stop (k [N/m], c [N.s/m])
    ``gap`` [m] ahead: the stop force jumps from 0 to c v at first touch (a switch)."""
    s = System("damped_touch")
    mass = s.parameter("m", m, unit="kg")
    s.add("ground", Fixed())
    s.add("drag", Damper(d=d))
    s.add("body", Mass(m=mass, s0=0.0, v0=v0))
    s.add("stop", KelvinVoigtStop(k=k, c=c))
    s.add("wall", Fixed(s0=gap))
    for a, b in [("ground.flange", "drag.flange_a"), ("drag.flange_b", "body.flange_a"),
                 ("body.flange_b", "stop.flange_a"), ("stop.flange_b", "wall.flange")]:
        s.connect(a, b)
    return s


def triggered_stop_system():
    """A drive pushes a mass through a spring onto a Kelvin-Voigt stop; a sensor on the
    spring deflection triggers the braking. Exercises time events, a state event and a
    switch (the stop's first touch)."""
    s = System("triggered_stop")
    s.parameter("dead_time", 0.02, unit="s")
    s.add("drive", TrapezoidalDrive(a=5.0, d=9.0, v_cruise=1.0,
                                    dead_time=s.parameter_symbols["dead_time"]))
    s.add("spring", Spring(c=400.0))
    s.add("damper", Damper(d=4.0))
    s.add("mass", Mass(m=0.5))
    s.add("stop", KelvinVoigtStop(k=2e4, c=30.0))
    s.add("wall", Fixed(s0=0.12))
    s.add("rel", RelativePositionSensor())
    s.add("sensor", ThresholdSensor(threshold=-0.03, direction="falling"))
    for a, b in [("drive.flange", "spring.flange_a"), ("spring.flange_b", "mass.flange_a"),
                 ("drive.flange", "damper.flange_a"), ("damper.flange_b", "mass.flange_a"),
                 ("mass.flange_b", "stop.flange_a"), ("wall.flange", "stop.flange_b"),
                 ("drive.flange", "rel.flange_a"), ("mass.flange_a", "rel.flange_b"),
                 ("rel.s_rel", "sensor.u"), ("sensor.fired_at", "drive.trigger")]:
        s.connect(a, b)
    return s


def charging_system() -> System:
    """A gas chamber charged through an orifice from a pressure source: a DAE (the
    orifice flow is an algebraic state)."""
    s = System("charge")
    s.add("src", PressureSource(p=2e5))
    s.add("orifice", Orifice(R_o=5e-4))
    s.add("gas", AdiabaticGasChamber(p0=1e5, V0=1e-4))
    s.connect("src.port", "orifice.port_a")
    s.connect("orifice.port_b", "gas.port")
    return s
