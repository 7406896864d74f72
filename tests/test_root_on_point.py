"""A crossing whose root lies exactly on a detection point is located once.

A mass flies at v0 = 1 m/s from s0 = -0.1 m to a Kelvin-Voigt stop at 0: the touch at
t* = -s0 / v0 = 0.1 s, on an output point. The flight is integrated exactly to rounding,
so the detection's states at 0.1 s and the root finding's bridge there differ in the
last bits: the detection saw the gap across (+5e-17 m), the bridge not (-9e-18 m).
The run took the crossing at the bracket's end with the bridge's state, restarted short
of the root and located the touch a second time 2e-13 s later (two switches for one
touch; a sensor on the gap fired at one of them and the touch at the other, not at the
same instant). Checked against closed forms: the touch's time, the states in contact
(a damped oscillator from the touch on), the counts of steps and events, and both
sensitivity methods (complex-step derivatives of the closed form).
"""

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.library import Fixed, KelvinVoigtStop, Mass, MassWithStopAndFriction
from cedecouple.simulate.plan import CrossingStep
from conftest import charging_system  # noqa: E402
from test_simultaneous_crossings import add_gap_sensor  # noqa: E402

TOL = dict(rtol=1e-10, atol=1e-12)
METHODS = ["tangents", "replay"]
S0, V0, M, K, C = -0.1, 1.0, 1.0, 1e4, 10.0  # the touch at t* = 0.1 s
T_STAR = -S0 / V0
#: output points 20 ms apart, 0.1 s among them, to 20 ms into the contact (force > 0)
T_EVAL = np.linspace(0.0, 0.12, 7)
#: the runs whose point lands ulps from the root only by their steps take the model's own
#: (the condition indicators as quadratures): with the indicators as states the error
#: test's norm also counts them, and its tolerances are scaled to match, which moves the
#: steps, and that point, by rounding (simulate/indicators.py)
DAE_STEPS = {"indicator_states": False}


def stop_model(sensor: bool = False) -> cd.Model:
    """The mass on the stop (k = 1e4 N/m, c = 10 N s/m); with ``sensor``, a threshold
    sensor on the stop's gap too (rising through 0 at the touch)."""
    s = cd.System("on_point" + ("_sensor" if sensor else ""))
    s.add("mass", Mass(m=M, s0=S0, v0=V0))
    s.add("wall", Fixed(s0=0.0))
    s.add("c", KelvinVoigtStop(k=K, c=C))
    s.connect("mass.flange_b", "c.flange_a")
    s.connect("c.flange_b", "wall.flange")
    if sensor:
        add_gap_sensor(s)
    return s.compile()


def contact(t, s0=S0, v0=V0, m=M, k=K, c=C):
    """(s [m], v [m/s]) at time t [s] in the contact: m d'' + c d' + k d = 0 from d = 0,
    d' = v0 at the touch t* = -s0 / v0 (complex arguments for complex-step derivatives)."""
    wn, zeta = np.sqrt(k / m), c / (2.0 * np.sqrt(k * m))
    wd, tau = wn * np.sqrt(1.0 - zeta ** 2), t + s0 / v0
    decay = np.exp(-zeta * wn * tau)
    s = v0 / wd * decay * np.sin(wd * tau)
    v = v0 * decay * (np.cos(wd * tau) - zeta * wn / wd * np.sin(wd * tau))
    return s, v


def closed_gradient(wrt, t=T_EVAL[-1]):
    """{metric: {param: d metric / d param}} of the touch's time and the final states,
    by complex steps on :func:`contact`."""
    base = dict(s0=S0, v0=V0, m=M, k=K, c=C)
    out = {"t": {}, "s": {}, "v": {}}
    for p in wrt:
        key = p.split(".")[1]
        h = 1e-30 * abs(base[key])
        args = {**base, key: base[key] + 1j * h}
        s, v = contact(t, **args)
        out["s"][p], out["v"][p] = s.imag / h, v.imag / h
        out["t"][p] = (-args["s0"] / args["v0"]).imag / h
    return out


def crossings(result):
    """(name, time [s], cofired) of each crossing step of a run."""
    return [(st.crossing.name, st.time, st.cofired) for st in result.plan.crossing_steps]


@pytest.mark.parametrize("n_out", [5, 9, 11])
def test_a_touch_on_an_output_point_is_located_once(n_out):
    """Outputs every 50, 25 and 20 ms to 0.2 s: one touch at 0.1 s (there were two, the
    first at 0.1 s on the start side, the second 2e-13 s later), past the root."""
    r = stop_model().simulate(t_end=0.2, n_out=n_out, **TOL)
    steps = crossings(r)
    assert [name for name, _, _ in steps] == ["c.touch"]
    assert steps[0][1] == pytest.approx(T_STAR, abs=1e-12)
    assert steps[0][1] > T_STAR  # the restart state is past the root
    assert r.stats["switches"] == 1
    on = r.is_sample
    assert np.all(np.isfinite(r["mass.s"][on])) and np.count_nonzero(on) == n_out
    at = np.flatnonzero(on & (np.abs(r.t - T_STAR) <= 1e-12))
    assert len(at) == 1 and r["mass.v"][at[0]] == pytest.approx(V0, abs=1e-9)  # the far side


def test_the_states_in_contact_match_the_closed_form():
    """On the output points of T_EVAL (0.1 s among them): one touch, and the states
    20 ms into the contact those of the damped oscillator from t* on (to the
    integration's error: 2e-9 m/s at rtol 1e-10)."""
    r = stop_model().simulate(t_eval=T_EVAL, **TOL)
    assert [name for name, _, _ in crossings(r)] == ["c.touch"]
    s, v = contact(T_EVAL[-1])
    assert r["mass.s"][-1] == pytest.approx(s, rel=1e-8)
    assert r["mass.v"][-1] == pytest.approx(v, rel=1e-8)
    on = r.is_sample
    assert np.allclose(r.t[on], T_EVAL, rtol=0, atol=1e-12)


@pytest.mark.parametrize("n_out", [5, 11])
def test_a_sensor_on_the_gap_fires_with_the_touch(n_out):
    """The sensor and the touch have the same condition: both at one instant, the
    touch fired with the sensor (it was located on its own 2e-13 s after the sensor)."""
    r = stop_model(sensor=True).simulate(t_end=0.2, n_out=n_out, **TOL)
    steps = crossings(r)
    assert [(name, cof) for name, _, cof in steps] == [("sensor.fired", None), ("c.touch", "root")]
    assert steps[0][1] == steps[1][1] == pytest.approx(T_STAR, abs=1e-12)
    assert r.events["sensor.fired"] == pytest.approx(T_STAR, abs=1e-12)


#: output points at the start, on the touch and 20 ms into the contact
T_FEW = np.array([0.0, 0.1, 0.12])


def check_gradient(method, t_eval):
    """The metrics' gradients of the sensor model on ``t_eval`` against the closed form
    (the time's to 1e-10, the states' to the integration's error, and two integrals
    through the quadratures: the displacement, of the velocity, and the stop's impulse,
    of a force that jumps to c v0 at the touch)."""
    wrt = ["mass.s0", "mass.v0", "mass.m", "c.k", "c.c"]
    metrics = {"t": {"event": "sensor.fired"}, "s": {"final": "mass.s"}, "v": {"final": "mass.v"},
               "moved": {"integral": "mass.v"}, "impulse": {"integral": "c.F"}}
    S = stop_model(sensor=True).sensitivities(metrics=metrics, wrt=wrt, method=method, t_eval=t_eval, **TOL)
    forms = closed_gradient(wrt)
    # the integral of v is s(t_end) - s0, the impulse m (v0 - v(t_end))
    forms["moved"] = {p: forms["s"][p] - (p == "mass.s0") for p in wrt}
    forms["impulse"] = {p: (p == "mass.m") * (V0 - S.values["v"]) + M * ((p == "mass.v0") - forms["v"][p])
                        for p in wrt}
    assert S.values["moved"] == pytest.approx(S.values["s"] - S0, abs=1e-9)
    assert S.values["impulse"] == pytest.approx(M * (V0 - S.values["v"]), abs=1e-8)
    assert S.values["t"] == pytest.approx(T_STAR, abs=1e-12)
    for p in wrt:
        assert S.gradient["t"][p] == pytest.approx(forms["t"][p], rel=1e-10, abs=1e-12), p
    for m in ("s", "v", "moved", "impulse"):
        scale = max(abs(g) for g in forms[m].values())
        for p in wrt:
            assert S.gradient[m][p] == pytest.approx(forms[m][p], abs=1e-7 * scale), (method, m, p)
    return S


def roots_at_start(S) -> list[int]:
    """The crossing steps of the run behind ``S`` whose bridge starts on their root."""
    plan = S.result.plan
    return [s for s, st in enumerate(plan.steps) if isinstance(st, CrossingStep)
            and plan.root_at_start(s) is not None]


@pytest.mark.parametrize("method", METHODS)
def test_sensitivities_of_a_touch_on_an_output_point(method):
    """The touch's time t* = -s0 / v0 (the sensor's) and the states 20 ms into the
    contact, the touch on an output point: both methods against the closed form."""
    check_gradient(method, T_FEW)


def test_tangents_with_the_touch_on_a_point_of_a_regular_grid():
    """The outputs 20 ms apart (the grid where the touch was located twice)."""
    check_gradient("tangents", T_EVAL)


def test_replay_with_the_touch_on_a_point_of_a_regular_grid():
    """The exact plan's run integrates 0 to 0.1 s again and finds the gap there -2e-17 m
    (not yet across): its bracket starts on the root (within 2e-19 s) and the bridge
    lies past it, its rate in T the one after the touch; the jump of the velocity's
    sensitivity (-c v0 / m dt*) was lost (ds/ds0 -0.333 for -0.4157)."""
    assert roots_at_start(check_gradient("replay", T_EVAL)) == [1]


@pytest.mark.parametrize("method", METHODS)
def test_a_bracket_that_starts_on_the_root(method):
    """The point before the touch lies ulps short of the root: the bracket starts on the
    root (the knot before it 1e-18 s from the start), both methods as on the regular grid."""
    assert roots_at_start(check_gradient(method, np.array([0.0, 0.05, 0.1, 0.12]))) == [1]


def with_charging(system: cd.System) -> cd.System:
    """``system`` and, beside it, a gas chamber charged through an orifice: the orifice's
    flow an algebraic state of the same run."""
    for name, comp in charging_system().components.items():
        system.add(name, comp)
    system.connect("src.port", "orifice.port_a")
    system.connect("orifice.port_b", "gas.port")
    return system


@pytest.mark.parametrize("method", METHODS)
def test_a_bracket_on_the_root_with_an_algebraic_state_beside_it(method):
    """The touch's bracket starts on its root while the run also carries the orifice's
    algebraic flow: the touch's gradients against the closed form, the chamber's against
    the same chamber charged on its own (no crossing there), both methods, on the
    model's own steps (:data:`DAE_STEPS`)."""
    s = cd.System("on_point_dae")
    s.add("mass", Mass(m=M, s0=S0, v0=V0))
    s.add("wall", Fixed(s0=0.0))
    s.add("c", KelvinVoigtStop(k=K, c=C))
    s.connect("mass.flange_b", "c.flange_a")
    s.connect("c.flange_b", "wall.flange")
    model = with_charging(s).compile()
    assert model.alg_names
    wrt = ["mass.s0", "mass.v0", "c.k", "orifice.R_o", "gas.V0"]
    metrics = {"v": {"final": "mass.v"}, "V": {"final": "gas.V"}, "inflow": {"integral": "orifice.q"}}
    t_eval = np.array([0.0, 0.05, 0.1, 0.12])
    S = model.sensitivities(metrics=metrics, wrt=wrt, method=method, t_eval=t_eval, **TOL, **DAE_STEPS)
    assert roots_at_start(S) == [1]
    forms = closed_gradient(["mass.s0", "mass.v0", "c.k"])["v"]
    for p, g in forms.items():
        assert S.gradient["v"][p] == pytest.approx(g, abs=1e-7 * max(map(abs, forms.values()))), p
    alone = charging_system().compile().sensitivities(
        metrics={k: metrics[k] for k in ("V", "inflow")}, wrt=wrt[3:], method=method,
        t_eval=np.array([0.0, 0.07, 0.12]), **TOL)
    for m in ("V", "inflow"):  # two runs of other steps: within their integration error
        scale = max(abs(g) for g in alone.gradient[m].values())
        assert S.values[m] == pytest.approx(alone.values[m], rel=1e-7)
        for p in wrt[3:]:
            assert S.gradient[m][p] == pytest.approx(alone.gradient[m][p], abs=1e-5 * scale), (m, p)
        for p in ("mass.s0", "mass.v0", "c.k"):
            assert abs(S.gradient[m][p]) <= 1e-9 * scale, (m, p)


def sliding() -> cd.Model:
    """A body sliding at v0 = 1 m/s against a Coulomb friction of 10 N (1 kg): it sticks
    at t = 0.1 s exactly (a transition on an output point)."""
    s = cd.System("sticks_on_point")
    s.add("m", MassWithStopAndFriction(m=1, L=0, s0=0, v0=1.0, smin=-10, smax=10, F_prop=0,
                                       F_Coulomb=10, F_Stribeck=0, fexp=2))
    return s.compile()


@pytest.mark.parametrize("n_out", [5, 9, 11, 21])
def test_sticking_on_an_output_point(n_out):
    """The stick transition, located once at 0.1 s; the body at rest at s = 0.05 m."""
    r = sliding().simulate(t_end=0.2, n_out=n_out, **TOL)
    steps = crossings(r)
    assert [name for name, _, _ in steps] == ["m.stick_forward"]
    assert steps[0][1] == pytest.approx(0.1, abs=1e-12)
    assert r["m.v"][-1] == 0.0 and r["m.s"][-1] == pytest.approx(0.05, abs=1e-9)


@pytest.mark.parametrize("n_out", [11, 21])
def test_an_output_point_just_past_the_stick(n_out):
    """An output point 1e-13 s past the located stick (0.1 s): it was neither integrated
    to (the run stepped over points within tc + 1e-13 of the restart) nor the restart's
    sample (matched only within 1e-13 s): "not computed". Now its sample is the body at
    rest at s = 0.05 m (closed form, to the integration's error) and, bit for bit, the
    state the run without that point ends with. Both runs take the model's own steps
    (:data:`DAE_STEPS`)."""
    plain = sliding().simulate(t_end=0.2, n_out=n_out, **TOL, **DAE_STEPS)
    t_root = crossings(plain)[0][1]
    t_eval = np.sort(np.append(np.linspace(0.0, 0.2, n_out), t_root + 1e-13))
    r = sliding().simulate(t_eval=t_eval, **TOL, **DAE_STEPS)
    assert [name for name, _, _ in crossings(r)] == ["m.stick_forward"]
    on = np.flatnonzero(r.is_sample)
    assert len(on) == n_out + 1
    k = on[np.argmin(np.abs(r.t[on] - (t_root + 1e-13)))]
    assert r.t[k] == pytest.approx(t_root + 1e-13, abs=1e-15)
    assert r["m.v"][k] == 0.0 and r["m.s"][k] == pytest.approx(0.05, abs=1e-10)
    assert r["m.s"][k] == plain["m.s"][-1]


@pytest.mark.parametrize("d", np.linspace(0.8e-13, 1.2e-13, 41))
def test_a_point_near_a_restart_is_integrated_to_or_its_sample(d):
    """Each point past a restart t0 by d [s] is either integrated to (points_between) or
    the restart's sample (grid_index), never neither nor both."""
    from cedecouple.simulate.plan import grid_index, points_between
    for t0 in (0.1, 0.3, 1.7):
        grid = np.array([0.0, t0 - 0.05, t0 + d, t0 + 0.05])
        inner = points_between(grid, t0, grid[-1])
        assert (grid[2] in inner) != (grid_index(grid, t0) == 2), (t0, d)


def test_grid_index_is_grid_positions_of_one_time():
    """grid_index's scalar arithmetic gives grid_positions' answer for every time: on the
    points, TIME_MATCH and a little more either side, ties between two points 5e-14 s
    apart, random times and times outside the grid."""
    from cedecouple.simulate.plan import TIME_MATCH, grid_index, grid_positions
    rng = np.random.default_rng(1)
    base = np.linspace(0.0, 1.0, 101)
    grid = np.sort(np.concatenate([base, base[1:-1] + 5e-14, [0.5 + 1e-13, 0.7 - 0.9e-13]]))
    ts = np.concatenate([grid + d for d in (0.0, TIME_MATCH, -TIME_MATCH, 0.9e-13, -1.1e-13, 2.5e-14)]
                        + [rng.uniform(-0.1, 1.1, 500), [-1.0, 2.0]])
    for t in ts:
        k, same = grid_positions(grid, t)
        assert grid_index(grid, t) == (int(k) if same else None), t


def test_a_segment_s_points_are_stored_where_grid_positions_puts_them():
    """Trajectory.store_many stores a run of the grid's own points as one slice and its
    last time by grid_index's arithmetic: the positions, flags and stored rows of the
    vectorised grid_positions (kept for any other times), for segments ending on a
    point, within TIME_MATCH of one, between two, past the grid; without inner points;
    and times that are not the grid's points one after another."""
    from cedecouple.simulate.plan import TIME_MATCH, Trajectory, grid_positions
    rng = np.random.default_rng(2)
    grid = np.linspace(0.0, 0.1, 101)

    def stored(ts, xs, general: bool):
        traj = Trajectory(grid, 2, 1, 1)
        if general:
            kc, ok = grid_positions(grid, ts)
            pos = kc[ok]
            traj.X[pos], traj.Z[pos], traj.E[pos], traj.filled[pos] = xs[:2, ok].T, xs[2:, ok].T, 7.0, True
        else:
            kc, ok = traj.store_many(ts, xs[:2], xs[2:], np.array([7.0]))
        return kc, ok, traj.X, traj.Z, traj.E, traj.filled

    cases = []
    for i, m in [(0, 0), (3, 0), (5, 4), (0, 30), (90, 9), (96, 4)]:
        for end in (grid[min(i + m, 100)], grid[min(i + m, 100)] + 0.8 * TIME_MATCH, grid[min(i + m, 100)] - 3e-13,
                    grid[min(i + m, 100)] + 0.37e-3, 0.2):
            if end > (grid[i + m - 1] if m else -1.0):
                cases.append(np.append(grid[i:i + m], end))
    cases += [np.array([0.0105, 0.02, 0.03]), np.array([0.01, 0.0205, 0.03]), np.sort(rng.uniform(0, 0.1, 7))]
    for ts in cases:
        xs = rng.normal(size=(3, len(ts)))
        for a, b in zip(stored(ts, xs, False), stored(ts, xs, True)):
            assert a.dtype == b.dtype and np.array_equal(a, b), ts
