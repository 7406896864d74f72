"""Inputs found by fuzzing (mutated model files, signal chains, command lines and saved
results) that reached the user as something else than a project error naming the
offender, or were accepted with a wrong number: each now has its closed form or its
message, file, line and key."""

from __future__ import annotations

import pytest

from cedecouple.io.yamlio import loads

CONSTANT_OUTPUTS = """\
name: osc
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: 100 N/m}
  body: {type: Mass, m: 1.5 kg, s0: 0.1 m}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, body.flange_a]
outputs:
  five: "5"
  twice_mass: 2 * body.m
metrics:
  peak_five: {max: five}
  low_five: {min: five, window: [10 ms, 50 ms]}
  smooth_five: {ks_max: five}
  peak_twice_mass: {max: twice_mass}
simulation: {t_end: 0.1 s, dt: 1 ms}
"""


def test_extrema_of_a_constant_output_are_its_value_and_its_derivative():
    """A max, min or ks_max of an output of no state (a number, a parameter's multiple):
    its rate is structurally zero, and the quadrature locating its extrema was a sparse
    column that CVODES refused: 'integration failed ... DAE outputs must be dense',
    blamed on a stiff force. Now the extremum is the constant, d/d body.m of 2 body.m is 2."""
    model = loads(CONSTANT_OUTPUTS, "osc.yaml").compile()
    metrics = model.simulate().metrics
    assert metrics["peak_five"] == metrics["low_five"] == 5.0
    assert metrics["smooth_five"] == pytest.approx(5.0, abs=1e-12)
    assert metrics["peak_twice_mass"] == pytest.approx(3.0, abs=1e-15)
    sens = model.sensitivities(metrics=["peak_five", "peak_twice_mass", "smooth_five"],
                               wrt=["body.m", "spring.c"])
    assert sens.gradient["peak_twice_mass"]["body.m"] == pytest.approx(2.0, abs=1e-12)
    assert sens.gradient["peak_five"]["body.m"] == 0.0
    assert sens.gradient["smooth_five"]["spring.c"] == pytest.approx(0.0, abs=1e-12)
