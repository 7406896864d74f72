"""A segment without a hint stops just past its first crossing (cedecouple.simulate.
segment_stops): the indicator DAE's own stops end the integration there, and every
number of the run stays that of the run that integrates each segment to its end."""

from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import quad

import cedecouple as cd
import cedecouple.interrupts as interrupts
import cedecouple.simulate.run as run_module
from cedecouple.core.component import Component, Parameter, State, Transition
from cedecouple.simulate.buffers import IntegratorCall
from cedecouple.simulate.plan import ActionStep, CrossingStep
from cedecouple.simulate.simulator import Simulator
from cedecouple.simulate.indicators import SCALE, crossed, crossing_stops, watched_rows
from test_lookahead import CASES, assert_same, dragball, run_with_hints

MODELS = Path(__file__).resolve().parents[1] / "models" / "paper"


@pytest.fixture(scope="module", params=list(CASES) + ["hydraulic_paper"])
def model(request):
    if request.param == "hydraulic_paper":
        m = cd.load(MODELS / "hydraulic_small_object.yaml").compile()
        m.test_grid = np.linspace(0.0, 0.55, 1101)
        return m
    build, grid = CASES[request.param]
    m = (dragball() if request.param == "dragball_dae" else build()).compile()
    m.test_grid = grid
    return m


def without_stops(model, monkeypatch, **options):
    """The run that integrates every segment to its end (no hint, no crossing stops)."""
    with monkeypatch.context() as patch:
        patch.setattr(run_module, "segment_stops", lambda run, segment: None)
        return run_with_hints(model, (), **options)


@pytest.mark.parametrize("metrics", [None, "integrals"])
def test_stops_past_crossings_change_no_number(model, monkeypatch, metrics):
    """Every segment stopped where it can be (past a crossing, or before one with the
    integration again to just past it: a step across a touch from free flight looks
    like a crossing long ago, a bounce is watched for coming back): the same run, bit for
    bit, as the one that integrates each segment to its end."""
    if metrics:
        s, v = model.state_names[:2]
        metrics = {"area": {"integral": v}, "top": {"max": s}, "low": {"min": v}}
    stopped = run_with_hints(model, (), metrics=metrics)
    made = stopped.stats["stops_past_crossing"] + stopped.stats["stops_without_crossing"]
    assert made > 0 and stopped.stats["lookaheads"] == 0
    if model.name == "hydraulic_small_object":  # the sensor, the touch after the lift: past the crossing
        assert stopped.stats["stops_past_crossing"] >= 2
    plain = without_stops(model, monkeypatch, metrics=metrics)
    assert plain.stats["stops_past_crossing"] == plain.stats["stops_without_crossing"] == 0
    assert_same(stopped, plain)
    assert np.array_equal(stopped.knots.Q, plain.knots.Q)


def test_a_ball_bounced_off_the_floor_stops_past_its_next_bounce(monkeypatch):
    """The DAE ball restarts on the floor, rising: its falling crossing is watched on the
    lower side's row, whose indicator is empty, so each later bounce stops past itself;
    the run is the one without stops."""
    build, grid = CASES["dragball_dae"]
    model = dragball().compile()
    model.test_grid = grid
    stopped = run_with_hints(model, ())
    assert stopped.stats["stops_past_crossing"] >= 2 and stopped.stats["stops_without_crossing"] <= 1
    assert_same(stopped, without_stops(model, monkeypatch))


def test_every_stop_of_the_hydraulic_file_lands_past_its_crossing(monkeypatch):
    """The hydraulic gripper touches its forward stop from free flight after the lift and
    bounces on it twice. On a 1 ms grid each of these stops lands past the point past
    its crossing: the clock counts the time since the crossing, which neither a step
    across the touch nor a contact already ending (its side falling while its indicator
    still grows) can overstate. Before the clock, the touch after the lift and the second
    bounce stopped before that point and were integrated again. The run is the one
    without stops, bit for bit."""
    model = cd.load(MODELS / "hydraulic_small_object.yaml").compile()
    model.test_grid = np.linspace(0.0, 0.55, 551)
    stopped = run_with_hints(model, ())
    assert stopped.stats["stops_without_crossing"] == 0
    assert stopped.stats["stops_past_crossing"] >= 4
    assert_same(stopped, without_stops(model, monkeypatch))


def test_start_transitions_are_the_same_with_stops_hints_or_neither(monkeypatch):
    """The stick-slip example fires transitions where they become watched (the slider
    sticks again at once: plan steps without a start of their own) among its located
    crossings: stopped segments, hints and whole segments give the same run."""
    model = cd.load(MODELS.parent / "examples" / "stick_slip.yaml").compile()
    model.test_grid = np.linspace(0.0, 2.0, 401)
    first = run_with_hints(model, ())
    assert any(isinstance(st, ActionStep) for st in first.plan.steps)
    assert first.stats["stops_past_crossing"] + first.stats["stops_without_crossing"] > 0
    assert_same(first, without_stops(model, monkeypatch))
    hinted = run_with_hints(model, bounces(first))
    assert hinted.stats["lookaheads"] > 0
    assert_same(first, hinted)


def conditions(n):
    return SimpleNamespace(conditions_expr=ca.SX.sym("g", n))


def crossing(index, direction):
    return SimpleNamespace(index=index, direction=direction)


@pytest.mark.parametrize("direction,g,rate,row,leaves", [
    (+1, -1.0, 0, 0, False), (+1, 0.0, 0, 3, True), (+1, 2.0, 0, 3, True),    # up: cross to above / come back up
    (-1, 2.0, 0, 3, False), (-1, 0.0, 0, 0, True), (-1, -1.0, 0, 0, True),    # down: cross below / come back down
    (0, -1.0, 0, 0, False), (0, 2.0, 0, 3, False),
    (+1, 0.0, -3.0, 0, False), (-1, 0.0, 4.0, 3, False),  # on zero and leaving the side it crosses to
    (+1, 0.0, 3.0, 3, True), (-1, 0.0, -4.0, 0, True)])   # on zero, going further in: must come back
def test_each_crossing_is_watched_on_the_side_it_crosses_to(direction, g, rate, row, leaves):
    """Three conditions (rows 0-2: the integrals of max(0, g); 3-5: of max(0, -g)); the
    first one watched from g_now (and, on zero, its rate): the row and its kind, the
    threshold carried as SCALE * floor, the clock's limit as SCALE * t_past."""
    stops = crossing_stops(conditions(3), [crossing(0, direction)], [g, 5.0, -5.0], floor=[2e-9, 1, 1],
                           t_past=3e-3, t_stop=0.25, leaving=[rate if g == 0 else np.nan, np.nan, np.nan])
    assert watched_rows(stops) == ((row, leaves),)
    w, kinds, T, t_stop = stops[:6], stops[6:12], stops[12], stops[13]
    assert w[row] == SCALE * 2e-9 and t_stop == 0.25 and T == SCALE * 3e-3
    assert kinds[row] == float(leaves) and np.isinf(np.delete(w, row)).all()


def test_what_is_not_watched():
    """A direction-0 crossing on zero, an inactive crossing, and without t_past nothing
    (the clock would never stop the integration): t_stop alone."""
    assert watched_rows(crossing_stops(conditions(2), [crossing(0, 0)], [0.0, 1.0], t_past=1.0)) == ()
    assert watched_rows(crossing_stops(conditions(2), [], [-1.0, 1.0], t_past=1.0)) == ()
    both = [crossing(0, +1), crossing(1, +1)]
    assert watched_rows(crossing_stops(conditions(2), both, [-1.0, 1.0])) == ()
    assert watched_rows(crossing_stops(conditions(2), both, [-1.0, 1.0], t_past=1.0)) == ((0, False), (3, True))


def test_the_rule_of_a_crossing_and_of_a_crossing_back():
    """g rises from below zero through a brief contact and falls back below: a row
    crossing to its side has crossed once its indicator passes w, and stays crossed after
    the contact ended (its indicator does not fall); a row that must leave its side
    first has crossed back only while the condition is off that side again, never
    before its indicator passed w."""
    q, side, w = (ca.SX.sym(n) for n in ("q", "side", "w"))
    to = ca.Function("to", [q, side, w], [crossed(q, side, w, False)])
    back = ca.Function("back", [q, side, w], [crossed(q, side, w, True)])
    W = SCALE * 1e-12
    assert not to(0.0, 1.0, W) and not to(0.5 * W, 1.0, W) and to(2 * W, 1.0, W)
    assert to(2 * W, -1.0, W)  # the contact has ended: still crossed
    assert back(2 * W, -1e-9, W) and back(2 * W, 0.0, W) and not back(2 * W, 1e-9, W)
    assert not back(0.5 * W, -1.0, W)  # never on this side


class WellBall(Component):
    """A ball falling from h0 into a well whose pull c / h grows without bound at h = 0; a
    trampoline at h = h_t turns it back up (v -> -v) long before. Past the trampoline
    the integration of the falling ball fails (CVODES runs out of steps near h = 0)."""

    g = Parameter(9.81, unit="m/s^2")
    c = Parameter(2.0, unit="m^2/s^2")
    h_t = Parameter(0.5, unit="m")
    h = State(start=1.0, unit="m")
    v = State(start=0.0, unit="m/s")

    def equations(self, x):
        return {"der(h) = v": x.der(x.h) - x.v, "der(v) = -g - c/h": x.der(x.v) + x.g + x.c / x.h}

    def transitions(self, x):
        return {"bounce": Transition(x.h - x.h_t, -1, reset={"v": -x.v})}


@pytest.fixture(scope="module")
def well():
    s = cd.System("well")
    s.add("ball", WellBall())
    m = s.compile()
    m.test_grid = np.linspace(0.0, 1.0, 101)
    return m


def bounces(result):
    return [st.time for st in result.plan.steps if isinstance(st, CrossingStep)]


@pytest.mark.parametrize("options", [{}, {"indicator_states": False}, {"exact_plan": True}])
def test_a_failure_past_the_first_crossing_does_not_end_the_run(well, monkeypatch, options):
    """The whole segment's integration fails past the bounce (the ball would have fallen
    on into the well); a segment that stops past the bounce never gets there. The points
    the failed integration reached are looked at first: the run is the same whether its
    segments stopped, had hints or neither, bit for bit, and the bounces are where the
    energy v^2/2 + g h + c ln h says: the first after the integral of dh / |v| from h_t
    to h0, the second three times as late (the fall, retraced up and down again)."""
    options = dict(options, max_num_steps=2000)  # the fall into the well fails sooner
    first = run_with_hints(well, (), **options)
    plain = without_stops(well, monkeypatch, **options)
    hinted = run_with_hints(well, bounces(first), **options)
    assert_same(first, plain)
    assert_same(first, hinted)
    t1, t2 = bounces(first)
    g, c, h_t = 9.81, 2.0, 0.5
    speed = lambda h: np.sqrt(2 * (g * (1 - h) + c * np.log(1 / h)))
    fall = quad(lambda u: 2 * u / speed(1 - u * u), 0, np.sqrt(1 - h_t), epsabs=1e-14, epsrel=1e-13)[0]
    assert t1 == pytest.approx(fall, rel=1e-6) and t2 == pytest.approx(3 * fall, rel=1e-6)


def test_a_run_that_goes_on_past_a_failed_integration_prints_nothing(well, capfd):
    """The whole segment's integration past the bounce fails (the ball falls on into the
    well) and the run goes on from the bounce: CVODES's messages of that integration
    ("t + h = t", "mxstep steps taken") reached the terminal, a dozen lines for a run
    that succeeded. Integrations keep their messages to themselves; a failure the run
    does not recover from is raised with CVODES's return flag (and prints nothing)."""
    for options in ({}, {"indicator_states": False}, {"exact_plan": True}):
        result = well.simulate(t_eval=well.test_grid, max_num_steps=2000, **options)
        assert len(bounces(result)) == 2
    model = cd.load(MODELS.parent / "examples" / "stick_slip.yaml").compile()
    with pytest.raises(cd.SimulationError, match="CV_TOO_MUCH_WORK"):
        model.simulate(t_eval=np.linspace(0.0, 2.0, 401), max_num_steps=40)
    assert capfd.readouterr().err == ""


def outcome(run):
    try:
        return run()
    except cd.SimulationError as err:
        return str(err)


@pytest.mark.parametrize("name,max_num_steps", [("stick_slip", 5), ("stick_slip", 20), ("stick_slip", 40),
                                                ("dragball_dae", 5), ("dragball_dae", 20)])
def test_an_integration_failure_is_reported_as_without_stops(name, max_num_steps, monkeypatch):
    """A step budget spent (the stick-slip example: before a segment's first crossing, or,
    at 40 steps, past the first segment's; the DAE's bouncing ball, IDAS): the run
    reports the failure word for word as the run without stops and the run with hints
    do, at the same segment."""
    if name == "stick_slip":
        model = cd.load(MODELS.parent / "examples" / "stick_slip.yaml").compile()
        model.test_grid = np.linspace(0.0, 2.0, 401)
    else:
        model = dragball().compile()
        model.test_grid = CASES[name][1]
    first = outcome(lambda: run_with_hints(model, (), max_num_steps=max_num_steps))
    plain = outcome(lambda: without_stops(model, monkeypatch, max_num_steps=max_num_steps))
    assert isinstance(first, str) and "integration failed after t = " in first and "max_num_steps" in first
    assert first == plain
    hints = bounces(run_with_hints(model, ()))
    assert outcome(lambda: run_with_hints(model, hints, max_num_steps=max_num_steps)) == first


def test_ctrl_c_inside_a_stopped_integration_ends_the_run_at_once(monkeypatch):
    """CasADi ends an integration that a Ctrl-C interrupts with an error, which a stopped
    integration takes for its stop: the run must end there with KeyboardInterrupt, not
    integrate its segment again and run on to its end first."""
    model = cd.load(MODELS / "hydraulic_small_object.yaml").compile()
    after, until_stopped, advance = [], IntegratorCall.until_stopped, Simulator.advance

    def interrupted_once(self, x0, z0, p):  # the SIGINT recorded, the call ended by it
        res, n = until_stopped(self, x0, z0, p)
        if not interrupts.interrupted():
            interrupts._pending.set()
            return res, n // 2
        return res, n

    def counted(self, *args, **kwargs):
        if interrupts.interrupted():
            after.append(args[3])
        return advance(self, *args, **kwargs)

    monkeypatch.setattr(IntegratorCall, "until_stopped", interrupted_once)
    monkeypatch.setattr(Simulator, "advance", counted)
    model.simulator.thread_cache("hints")["last"] = ()
    try:
        with pytest.raises(KeyboardInterrupt):
            model.simulate()
    finally:
        interrupts._pending.clear()
    assert after == []  # no segment integrated after the interrupted one


@pytest.mark.parametrize("fraction", [0.0, 0.4, 0.8])
def test_a_stop_anywhere_gives_the_run_without_stops(model, monkeypatch, fraction):
    """A stopping integration may end before its stop (a NaN of the model's own at a
    trial state, which CVODES recovers from where NaN is no error; a failure): every
    stopped integration cut to a fraction of the points it reached, the run is the one
    without stops, bit for bit, with its integral metrics."""
    s, v = model.state_names[:2]
    metrics = {"area": {"integral": v}, "top": {"max": s}}
    plain = without_stops(model, monkeypatch, metrics=metrics)
    until_stopped = IntegratorCall.until_stopped

    def cut(self, x0, z0, p):
        res, n = until_stopped(self, x0, z0, p)
        k = int(fraction * n)
        for out in res.values():
            out[:, k:] = np.nan
        return res, k

    monkeypatch.setattr(IntegratorCall, "until_stopped", cut)
    stopped = run_with_hints(model, (), metrics=metrics)
    assert stopped.stats["stops_without_crossing"] > 0
    assert_same(stopped, plain)
    assert np.array_equal(stopped.knots.Q, plain.knots.Q)


def test_a_failed_bridge_of_a_look_ahead_is_reported_as_without_hints(monkeypatch):
    """The bridge from a crossing to the next point fails (a step budget spent, say): a
    run with hints, whose look-ahead integrates that bridge first, reports it as the
    run without hints does (a SimulationError naming the time reached), not as CasADi's
    RuntimeError."""
    model = cd.load(MODELS / "hydraulic_small_object.yaml").compile()
    model.test_grid = np.linspace(0.0, 0.55, 551)
    hints = bounces(run_with_hints(model, ()))
    bridge = Simulator.bridge

    def failing_past_the_second_crossing(self, x, z, pe, t0, T, *args, **kwargs):
        if isinstance(t0, float) and t0 > hints[1] - 1e-9 and T > 1e-9:  # past the second crossing
            raise RuntimeError('CVode returned "CV_TOO_MUCH_WORK"')
        return bridge(self, x, z, pe, t0, T, *args, **kwargs)

    monkeypatch.setattr(Simulator, "bridge", failing_past_the_second_crossing)
    without = outcome(lambda: run_with_hints(model, ()))
    assert isinstance(without, str) and "integration failed" in without and "CV_TOO_MUCH_WORK" in without
    assert outcome(lambda: run_with_hints(model, hints)) == without


def test_a_failed_idas_integration_prints_only_the_error(capfd):
    """CasADi prints IDAS's error messages whatever disable_internal_warnings says ("At t
    = 0 and h = 5.7e-16, the corrector convergence failed repeatedly", "Newton/Linesearch
    algorithm failed to converge"): the hydraulic effector file on its own (open ports, a
    DAE) fails at its start with the SimulationError alone, IDAS's flag in it."""
    model = cd.load(MODELS.parent / "effectors" / "hydraulic.yaml").compile()
    assert model.simulator.plugin == "idas"
    with pytest.raises(cd.SimulationError, match="IDA_CONV_FAIL"):
        model.simulate(t_end=0.05)
    assert capfd.readouterr().err == ""
