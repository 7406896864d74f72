"""The parameter-only subexpressions hoisted out of the integrators' DAE
(cedecouple/simulate/hoist.py): the same numbers bit for bit, fewer instructions per
evaluation, and the parameters still inputs (a new value builds no integrator)."""

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import cedecouple as cd
from cedecouple.simulate.hoist import HoistedIntegrator, hoisted_dae
from cedecouple.simulate.plan import IntegratorSettings
from conftest import charging_system, triggered_stop_system

HYDRAULIC = Path(__file__).resolve().parent.parent / "models" / "paper" / "hydraulic_small_object.yaml"
SETTINGS = IntegratorSettings(1e-8, 1e-10, None, 100000)


def _model(hoist=True, source=None):
    model = cd.load(HYDRAULIC).compile() if source is None else source().compile()
    model.simulator.hoist = hoist
    return model


def _outputs_and_jacobians(dae, n_hoist, extend=None):
    """(t, x, z, p) -> the DAE's outputs and their Jacobians in x and z, as one function of
    the DAE's own p (a hoisted DAE is evaluated at [p; extend(p)])."""
    ins = [dae.sx_in(i) for i in range(dae.n_in())]
    out = dae.call(ins)
    x, z = ins[1], ins[2]
    rows = [o for o in out if o.numel()]
    rows += [ca.jacobian(o, v) for o in out if o.numel() for v in (x, z) if v.numel()]
    f = ca.Function("f", ins, rows)
    return lambda t, xv, zv, pv: [np.asarray(r) for r in
                                  f(t, xv, zv, pv if extend is None else extend(pv), ca.DM(0, 1))]


@pytest.mark.parametrize("which", ["grid", "bridge", "indicators"])
def test_the_hoisted_dae_evaluates_bitwise_the_dae_and_its_jacobians(which):
    """At random points and parameters, the hoisted DAE (given D from the extender) and
    its Jacobians in x and z are bitwise those of the DAE, with fewer instructions."""
    from cedecouple.simulate.indicators import indicator_dae
    model = _model()
    sim = model.simulator
    dae = {"grid": sim.dae_function, "bridge": sim.bridge_function,
           "indicators": indicator_dae(sim, None, watched=((0, False), (1, True)))}[which]
    n_pe = model.P.numel() + model.E.numel()
    hoisted, extender = hoisted_dae(dae, n_pe)
    assert extender is not None and extender.nnz_out(0) >= 10
    assert hoisted.n_instructions() <= dae.n_instructions() - extender.nnz_out(0)
    extend = lambda p: np.concatenate([p, np.asarray(extender(p[:n_pe])).ravel()])
    plain, split = _outputs_and_jacobians(dae, n_pe), _outputs_and_jacobians(hoisted, n_pe, extend)
    rng = np.random.default_rng(3)
    p0 = np.concatenate([model.parameter_vector(), np.full(model.E.numel(), 0.05)])  # events at 50 ms
    for _ in range(20):
        t = rng.uniform(0, 0.5)
        x = rng.normal(size=dae.nnz_in(1)) * 1e-2
        p = p0 * rng.uniform(0.5, 2.0, size=p0.size)
        if which != "grid":  # the bridge's t0 and T; the indicators' stops (some of them NaN)
            p = np.concatenate([p, rng.uniform(0, 0.5, size=dae.nnz_in(3) - p0.size)])
        for a, b in zip(plain(t, x, np.zeros(0), p), split(t, x, np.zeros(0), p)):
            assert np.array_equal(a, b, equal_nan=True)


@pytest.mark.parametrize("source", [None, charging_system, triggered_stop_system],
                         ids=["hydraulic", "dae", "triggered_stop"])
def test_runs_are_bitwise_those_of_the_unhoisted_dae_at_new_parameters(source):
    """Runs at the defaults and then at other parameters (a sweep's second point, on the
    same simulator: D is computed from each call's p) equal the runs of a simulator
    without hoisting bit for bit (CVODES, and IDAS for the charging DAE)."""
    hoisted, plain = _model(True, source), _model(False, source)
    name = {None: "orifice_radius", charging_system: "orifice.R_o",
            triggered_stop_system: "dead_time"}[source]
    default = hoisted.parameter_vector()[hoisted.parameter_names.index(name)]
    for value in (default, 1.3 * default):
        options = dict(params={name: value}, t_end=0.3, n_out=301)
        a, b = hoisted.simulate(**options), plain.simulate(**options)
        assert a.events == b.events and a.stats["nsteps"] == b.stats["nsteps"]
        for k in b.values:
            assert np.array_equal(a.values[k], b.values[k], equal_nan=True), k
        assert np.array_equal(a.plan.XS, b.plan.XS)
    calls = hoisted.simulator.thread_cache("integrator_calls").values()
    assert calls and all(isinstance(c.F, HoistedIntegrator) for c in calls)
    assert not any(isinstance(c.F, HoistedIntegrator) for c in plain.simulator.thread_cache("integrator_calls").values())


def test_a_new_parameter_value_builds_no_integrator(monkeypatch):
    """The hoisted integrator takes the parameters as input: called with a second
    parameter vector it is the same integrator (no build) and gives the unhoisted
    integrator's numbers for that vector, through the buffer and through an ordinary call."""
    hoisted, plain = _model(True), _model(False)
    builds = []
    original = ca.integrator
    monkeypatch.setattr(ca, "integrator", lambda *a: builds.append(a[0]) or original(*a))
    grid = np.linspace(0.01, 0.1, 10)
    F = hoisted.simulator.create_integrator(0.0, grid, SETTINGS)
    G = plain.simulator.create_integrator(0.0, grid, SETTINGS)
    assert builds == ["segment", "segment"] and isinstance(F, HoistedIntegrator)
    x0 = np.asarray(hoisted.f_x0(hoisted.parameter_vector())).ravel()
    i = hoisted.parameter_names.index("orifice_radius")
    ends = []
    for scale in (1.0, 0.7, 1.4):
        p = hoisted.parameter_vector().copy()
        p[i] *= scale
        pe = np.concatenate([p, hoisted.no_events()])
        assert hoisted.simulator.create_integrator(0.0, grid, SETTINGS) is F
        want = np.asarray(G(x0=x0, p=pe)["xf"])
        got = hoisted.simulator.integrator_call(F)(x0, np.zeros(0), pe)["xf"]
        assert np.array_equal(got, want) and np.array_equal(np.asarray(F(x0=x0, p=pe)["xf"]), want)
        ends.append(want[:, -1])
    assert len(builds) == 2
    # the parameter matters: a D left from the first call would have repeated its numbers
    assert not np.array_equal(ends[0], ends[1]) and not np.array_equal(ends[1], ends[2])


def test_a_symbolic_call_extends_p_symbolically():
    """Called on MX (the differentiable replay), the hoisted integrator appends D(p) to
    the graph: its value is the numeric call's bit for bit, its derivative in p the
    unhoisted integrator's to 1e-9 and the central difference's to 1e-3 (the charging
    DAE, IDAS; the orifice's area is hoisted)."""
    hoisted, plain = _model(True, charging_system), _model(False, charging_system)
    grid = [0.002, 0.005]
    F = hoisted.simulator.create_integrator(0.0, grid, SETTINGS)
    G = plain.simulator.create_integrator(0.0, grid, SETTINGS)
    assert isinstance(F, HoistedIntegrator) and not isinstance(G, HoistedIntegrator)
    P = ca.MX.sym("p", hoisted.P.numel() + hoisted.E.numel())
    x0 = np.asarray(hoisted.f_x0(hoisted.parameter_vector())).ravel()
    z0 = np.array([hoisted.simulate(t_end=0.01, n_out=2)["src.port.q"][0]])
    pe = np.concatenate([hoisted.parameter_vector(), hoisted.no_events()])
    i = hoisted.parameter_names.index("orifice.R_o")
    (v, dv), (r, dr) = [[np.asarray(o) for o in ca.Function("f", [P], [xf, ca.jacobian(xf[:, -1], P)[:, i]])(pe)]
                        for xf in (F(x0=x0, z0=z0, p=P)["xf"], G(x0=x0, z0=z0, p=P)["xf"])]
    assert np.array_equal(v, hoisted.simulator.integrator_call(F)(x0, z0, pe)["xf"])
    assert np.array_equal(v, r) and abs(dv[0, 0]) > 0
    assert np.allclose(dv, dr, rtol=1e-9, atol=0)
    h = 1e-5 * pe[i]
    up, down = pe.copy(), pe.copy()
    up[i] += h
    down[i] -= h
    fd = (np.asarray(G(x0=x0, z0=z0, p=up)["xf"])[0, -1] - np.asarray(G(x0=x0, z0=z0, p=down)["xf"])[0, -1]) / (2 * h)
    assert np.isclose(dv[0, 0], fd, rtol=1e-3, atol=0)


def test_a_compiled_or_parameter_free_dae_is_left_alone():
    """Nothing to hoist: a DAE without parameter-only parts, or one that is not an SX
    function, is integrated as it is."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x"), ca.SX.sym("p")
    dae = ca.Function("dae", [t, x, ca.SX(0, 1), p, ca.SX(0, 1)], [-p * x, ca.SX(0, 1), ca.SX(0, 1), ca.SX(0, 1)],
                      ca.dyn_in(), ca.dyn_out())
    assert hoisted_dae(dae, 1) == (dae, None)
    mx = ca.MX.sym("x")
    wrapped = ca.Function("w", [mx], [2 * mx])
    assert hoisted_dae(wrapped, 1)[1] is None


@pytest.mark.parametrize("source", [charging_system, triggered_stop_system], ids=["dae", "triggered_stop"])
def test_tangent_gradients_are_bitwise_those_of_the_unhoisted_sensitivity_dae(source):
    """The tangent walk's sensitivity integrators (grid, bridges, a smooth maximum's
    stretches) are hoisted after differentiation: the gradients and values are those of
    the unsplit sensitivity DAE bit for bit (tests/test_tangents.py checks them against
    central differences and the replay)."""
    from test_sensitivity import SPECS
    hoisted, plain = _model(True, source), _model(False, source)
    if source is charging_system:
        metrics = {"V_end": {"final": "gas.V"}, "inflow": {"integral": "orifice.q", "window": [0.0, 0.2]},
                   "q_max": {"ks_max": "orifice.q", "sharpness": 0.05}}
        wrt = ["orifice.R_o", "gas.V0"]
    else:  # to 0.5 s: x_late's window [0.3, 0.5] s within the run
        metrics, wrt = SPECS, ["dead_time", "spring.c", "stop.c"]
    t_end = 0.3 if source is charging_system else 0.5
    options = dict(metrics=metrics, wrt=wrt, t_end=t_end, n_out=int(1000 * t_end) + 1, rtol=1e-10,
                   atol=1e-12)
    a, b = hoisted.sensitivities(**options), plain.sensitivities(**options)
    assert set(a.gradient) == set(metrics) and a.gradient == b.gradient and a.values == b.values
    ints = hoisted.simulator.thread_cache("tangent_integrators").values()
    names = {F.name() for F in ints}
    assert {"segment_sens", "bridge_sens", "exp_sens"} <= names or source is charging_system
    assert ints and all(isinstance(F, HoistedIntegrator) for F in ints)
