"""A contact whose bodies start inside each other (a gap of the wrong sign) warns, and so
does a threshold sensor that starts past its threshold (it would never fire)."""

import os
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.library import (Fixed, HuntCrossleyContact, Mass, PositionSensor, Spring,
                                ThresholdSensor)


def _body_at_wall(gap):
    """A 1 kg body at x = 0 against a wall surface; ``gap`` as the user wrote it."""
    s = cd.System("wall")
    s.add("wall", Fixed())
    s.add("c", HuntCrossleyContact(k=0.6e6, chi=0.0, gap=gap))
    s.add("body", Mass(m=1.0))
    s.connect("body.flange_b", "c.flange_a")      # the body on the -x side
    s.connect("c.flange_b", "wall.flange")
    return s.compile()


def test_a_contact_that_starts_penetrated_warns_with_the_force_and_the_fix():
    with pytest.warns(cd.errors.StartWarning, match=r"contact 'c' starts with its bodies 10 mm inside "
                      r"each other \(force 600 N at t = 0\): check the sign of its gap"):
        r = _body_at_wall(-0.01).simulate(t_end=0.01, n_out=11)
    assert r["c.F"][0] == pytest.approx(0.6e6 * 0.01 ** 1.5, rel=1e-12)   # k d^1.5


def test_a_contact_that_starts_apart_or_just_touching_is_silent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _body_at_wall(0.01).simulate(t_end=0.01, n_out=11)        # 10 mm clearance
        _body_at_wall(-5e-6).simulate(t_end=0.01, n_out=11)       # within the tolerance


def test_the_command_line_prints_the_warning(tmp_path):
    model = tmp_path / "wall.yaml"
    model.write_text(textwrap.dedent("""\
        components:
          wall: {type: Fixed}
          c: {type: HuntCrossleyContact, gap: -10 mm}
          body: {type: Mass, m: 1 kg}
        connections:
          - [body.flange_b, c.flange_a]
          - [c.flange_b, wall.flange]
        simulation: {t_end: 10 ms, dt: 1 ms}
        """))
    done = subprocess.run([sys.executable, "-m", "cedecouple", "simulate", str(model), "-q"],
                          capture_output=True, text=True, env=dict(os.environ, MPLBACKEND="Agg"),
                          timeout=300)
    assert done.returncode == 0, done.stderr
    assert "cedecouple: warning: contact 'c' starts with its bodies 10 mm inside each other" in done.stderr


def _sensed_oscillator(threshold, direction="rising", steady=False):
    """A 1 kg body on a 100 N/m spring from s = 10 mm (or, ``steady``, at rest at s = 0 by
    the initial equations, from the guess 10 mm), a position sensor on it."""
    s = cd.System("sensed")
    s.add("wall", Fixed())
    s.add("k", Spring(c=100.0))
    s.add("body", Mass(m=1.0, s0=0.01))
    s.add("pos", PositionSensor())
    s.add("sensor", ThresholdSensor(threshold=threshold, direction=direction))
    s.connect("wall.flange", "k.flange_a")
    s.connect("k.flange_b", "body.flange_a")
    s.connect("body.flange_b", "pos.flange")
    s.connect("pos.s", "sensor.u")
    if steady:
        s.initial(steady=["body"])
    return s.compile()


@pytest.mark.parametrize("steady", [False, True])
def test_a_sensor_that_starts_past_its_threshold_warns_that_it_will_not_fire(steady):
    """Rising through 5 mm: the body starts at 10 mm (or rests at 0 with -5 mm), past
    it, and never fires; a solved start warns too (a steady start that found the wrong
    rest made a sensor that never fired, silently)."""
    threshold = -0.005 if steady else 0.005
    with pytest.warns(cd.errors.StartWarning, match=r"sensor 'sensor' starts past its threshold \(u = "
                      + ("0 at" if steady else "0.01 at") + r" t = 0, threshold " + f"{threshold:g}"
                      + r", rising\): it fires only after u has come back below it"):
        r = _sensed_oscillator(threshold, steady=steady).simulate(t_end=0.1, n_out=11)
    assert r.events["sensor.fired"] is None


def test_a_sensor_before_its_threshold_is_silent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = _sensed_oscillator(0.005, direction="falling").simulate(t_end=1.0, n_out=101, rtol=1e-10, atol=1e-12)
    assert r.events["sensor.fired"] == pytest.approx(np.arccos(0.5) / 10.0, abs=1e-9)  # s = 10 mm cos(10 t)
