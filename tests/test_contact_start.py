"""A contact whose bodies start inside each other (a gap of the wrong sign) warns."""

import os
import subprocess
import sys
import textwrap
import warnings

import pytest

import cedecouple as cd
from cedecouple.library import Fixed, HuntCrossleyContact, Mass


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
