"""The crossing clock of a segment's stop (cedecouple.simulate.indicators.clock_runs):
once a bounce's condition has come back to its stop, the clock runs on, through contacts
back much shorter than its limit, and the segment stops past that crossing; a contact
resting on its stop is watched for leaving it and coming back
(cedecouple.simulate.segment_stops). The runs are the ones without stops, bit for bit."""

from pathlib import Path

import casadi as ca
import numpy as np

import cedecouple as cd
import cedecouple.simulate.run as run_module
from cedecouple.library import Fixed, Force, KelvinVoigtStop, Mass
from cedecouple.simulate.indicators import SCALE, clock_runs
from test_lookahead import assert_same, run_with_hints
from test_segment_stops import bounces

MODELS = Path(__file__).resolve().parents[1] / "models" / "paper"


def runs(watched):
    """clock_runs as a function of (q, side, w: two rows each; the clock)."""
    q, side, w, clock = ca.SX.sym("q", 2), ca.SX.sym("side", 2), ca.SX.sym("w", 2), ca.SX.sym("clock")
    return ca.Function("runs", [q, side, w, clock], [clock_runs(q, side, w, clock, watched)])


def test_the_clock_runs_on_once_a_bounce_came_back():
    """Row 0 must leave its side first (kind 1), row 1 crosses to its side (kind 0); W is
    both thresholds. The kind-1 row left (q past W) and is back (side <= 0): the clock
    runs; off its side again, it runs on only where it has started (clock > 0); a clock
    started by a trial state while no kind-1 row has left, or with kind-0 rows alone,
    does not keep it running."""
    W, c = SCALE * 1e-12, SCALE * 1e-4
    bounce, both, touch = runs(((0, True),)), runs(((0, True), (1, False))), runs(((1, False),))
    left, off, back = [2 * W, 0.0], [1e-6, -1.0], [-1e-6, -1.0]
    assert bounce(left, back, [W, W], 0.0) and not bounce(left, off, [W, W], 0.0)
    assert bounce(left, off, [W, W], c)  # came back once: runs on, off the stop again
    assert not bounce([0.5 * W, 0.0], off, [W, W], c)  # never left the stop
    assert both([0.0, 2 * W], off, [W, W], 0.0)  # the kind-0 row crossed
    assert not touch([0.0, 0.5 * W], off, [W, W], c)  # kind 0 alone: its q, not the clock


def bouncer():
    """A 10 g body pushed by 0.5 N onto a stiff Kelvin-Voigt stop (k = 1e6 N/m, c = 2 N.s/m)
    5 mm ahead, from 0.5 m/s: it bounces on it every ~33 ms, each contact ~0.3 ms."""
    s = cd.System("bouncer")
    s.add("body", Mass(m=0.01, s0=0.0, v0=0.5))
    s.add("push", Force(F=0.5))
    s.add("stop", KelvinVoigtStop(k=1e6, c=2.0))
    s.add("wall", Fixed(s0=0.005))
    for a, b in [("push.flange", "body.flange_a"), ("body.flange_b", "stop.flange_a"),
                 ("stop.flange_b", "wall.flange")]:
        s.connect(a, b)
    return s.compile()


def test_a_segment_after_a_bounce_stops_past_the_next_touch(monkeypatch):
    """Each segment starts on the stop (the touch, located): its touch is watched for
    coming back, a row that must leave its side first. The next touch's contact (~0.3
    ms) is shorter than the clock's limit (1.5 spacings of 1.5 ms): the clock paused
    with it, and every segment ran on to the run's end through the bounces after it.
    Running on once the body came back, each stops past its next touch: half the steps
    of the run without stops (6478 against 13004; 12899 with the pausing clock)."""
    model = bouncer()
    model.test_grid = np.linspace(0.0, 0.3, 201)
    with monkeypatch.context() as patch:
        patch.setattr(run_module, "segment_stops", lambda run, segment: None)
        plain = run_with_hints(model, ())
        plain.stats.complete()
    stopped = run_with_hints(model, ())
    assert len(bounces(stopped)) == 10  # the touches, every ~33 ms
    assert stopped.stats["nsteps"] < 0.6 * plain.stats["nsteps"]
    assert_same(stopped, plain)


def test_a_contact_resting_on_its_stop_is_not_taken_for_one_leaving_it(monkeypatch):
    """The hydraulic gripper at rtol 1e-5 starts at rest on its forward stop and, after
    its bounces, rests on it again, a few um deep: within ten tolerances of zero, its
    depth relaxing slowly. Taken as leaving the stop (its rate is negative), its touch was
    watched past a crossing on the contact side, whose indicator gathers from the start:
    the first and the last segment stopped 1.5 spacings in without any crossing and were
    integrated three times (two stops without crossing, 3172 steps). Leaving means off
    the side within a spacing at that rate: no stop without crossing, 2694 steps."""
    model = cd.load(MODELS / "hydraulic_small_object.yaml").compile()
    model.test_grid = np.linspace(0.0, 0.55, 551)
    tolerances = dict(rtol=1e-5, atol=1e-7)
    stopped = run_with_hints(model, (), **tolerances)
    assert stopped.stats["stops_without_crossing"] == 0 and stopped.stats["stops_past_crossing"] == 3
    with monkeypatch.context() as patch:
        patch.setattr(run_module, "segment_stops", lambda run, segment: None)
        plain = run_with_hints(model, (), **tolerances)
    assert_same(stopped, plain)
