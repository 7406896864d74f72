"""The named event machinery: Crossing records, typed plan steps, the public run steps."""

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.compiler.conditions import Crossing, CrossingKind
from cedecouple.simulate.plan import CrossingStep, Segment, TimeRef

PAPER = "models/paper/hydraulic_small_object.yaml"


@pytest.fixture(scope="module")
def paper():
    model = cd.load(PAPER).compile()
    return model, model.simulate(t_end=0.55, n_out=551)


def test_every_condition_row_has_one_crossing_record(paper):
    model, r = paper
    assert [c.index for c in model.crossings] == list(range(model.f_cond.size1_out(0)))
    kinds = {c.kind for c in model.crossings}
    assert kinds == {CrossingKind.EVENT, CrossingKind.INVARIANT, CrossingKind.SWITCH}
    for c in model.crossings:
        if c.kind is CrossingKind.EVENT:
            assert model.event_names[c.event_slot] == c.name
        else:
            assert c.event_slot is None
    # the invariant's row is the gas volume, the switch's row the end-stop's gap
    inv = next(c for c in model.crossings if c.kind is CrossingKind.INVARIANT)
    assert inv.owner == "effector.gas" and inv.direction == -1 and "gas volume" in inv.message
    sw = next(c for c in model.crossings if c.kind is CrossingKind.SWITCH)
    assert sw.name == "effector.forward_stop.touch" and sw.owner == "effector.forward_stop"
    plan = r.plan
    k = np.flatnonzero(plan.is_out)[::50]
    g = np.array([model.simulator.conditions(plan.det[i], plan.XS[i], plan.ZS[i], plan.p, plan.ES[i])
                  for i in k])
    samples = r.is_sample  # the output samples (the others: both sides of each crossing)
    np.testing.assert_allclose(g[:, inv.index], r["effector.gas.V"][samples][::50], rtol=1e-14, atol=0)
    np.testing.assert_allclose(g[:, sw.index], r["effector.forward_stop.d"][samples][::50], rtol=1e-14,
                               atol=0)


@pytest.mark.parametrize("direction, expected", [(1, [True, False, False, True]),
                                                 (-1, [False, True, True, False]),
                                                 (0, [True, True, True, True])])
def test_crossed_counts_only_its_direction(direction, expected):
    c = Crossing(0, "c", "owner", CrossingKind.SWITCH, direction)
    g0 = np.array([-1.0, 1.0, 2.0, -0.5])
    g1 = np.array([1.0, -1.0, 0.0, 0.0])  # up, down, down onto zero, up onto zero
    assert list(c.crossed(g0, g1)) == expected
    assert [bool(c.crossed(a, b)) for a, b in zip(g0, g1)] == expected  # floats alike
    assert not c.crossed(1.0, 2.0) and not c.crossed(-1.0, -2.0)
    assert c.strictly_past(-1.0, 1.0) == (direction >= 0) and not c.strictly_past(-1.0, 0.0)


def test_plan_steps_chain_and_end_just_past_each_root(paper):
    model, r = paper
    sim, plan = model.simulator, r.plan
    steps = plan.steps
    assert steps[0].start == TimeRef.fixed(0.0)
    for n in range(1, len(steps)):
        prev = steps[n - 1]
        expected = prev.end if isinstance(prev, Segment) else TimeRef.crossing(n - 1, prev.time)
        assert steps[n].start == expected
    assert steps[-1].end == TimeRef.fixed(0.55)
    crossings = plan.crossing_steps
    fired = [s for s in crossings if s.crossing.kind is CrossingKind.EVENT]
    assert [s.time for s in fired] == [r.events["effector.sensor.fired"]]
    assert len(crossings) - len(fired) == r.stats["switches"] > 0
    for st in crossings:
        assert isinstance(st, CrossingStep) and st.crossing.direction == 1
        pe = np.concatenate([plan.p, st.e0])

        def g(T):
            x, z = sim.bridge(st.x0, st.z0, pe, st.start.t, T, plan.settings)
            return sim.conditions(st.start.t + T, np.asarray(x).ravel(), np.asarray(z).ravel(),
                                  plan.p, st.e0)[st.crossing.index]
        # upward crossings: negative 1 ns before the located time, past zero at it
        assert g(st.duration - 1e-9) < 0 < g(st.duration) or g(st.duration) == 0
