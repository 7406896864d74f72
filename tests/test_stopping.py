"""The stopping integration of the look-ahead (cedecouple.simulate.stopping): its DAE is
the model's bit for bit up to t_stop, it ends at the first step past t_stop with the
outputs before it those of the whole integration, and CasADi's message for that end
reaches nobody's stderr, while other threads still write theirs."""

import io
import sys
import threading

import numpy as np

from cedecouple.simulate.plan import IntegratorSettings
from cedecouple.simulate.stopping import _Filter, quiet_stderr, stopping_dae
from conftest import charging_system, damped_touch_system

SETTINGS = IntegratorSettings(1e-8, 1e-10, None, 100000)


def _dae_args(model, f, t, rng):
    return [np.array([t]), rng.normal(size=f.nnz_in(1)), rng.normal(size=f.nnz_in(2)),
            np.concatenate([model.parameter_vector(), model.no_events()]), np.zeros(f.nnz_in(4))]


def test_the_stopping_dae_is_the_models_up_to_t_stop_and_nan_past_it():
    """Values and the Jacobian in x at random points: equal bit for bit for t <= t_stop;
    past t_stop the first equation is NaN, the rest and the Jacobian unchanged (ODE and
    the charging DAE)."""
    rng = np.random.default_rng(3)
    for build in (damped_touch_system, charging_system):
        model = build().compile()
        dae = model.simulator.dae_function
        stop = stopping_dae(dae)
        jac = lambda f: f.factory("j", f.name_in(), ["jac:ode:x"])
        for t, t_stop in ((0.1, 0.2), (0.2, 0.2), (0.3, 0.2)):
            args = _dae_args(model, dae, t, rng)
            want = [np.asarray(v) for v in dae.call(args)]
            got = [np.asarray(v) for v in stop.call(args[:3] + [np.append(args[3], t_stop)] + args[4:])]
            if t <= t_stop:
                assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(got, want))
            else:
                assert np.isnan(got[0][0]) and np.array_equal(got[0][1:], want[0][1:], equal_nan=True)
                assert all(np.array_equal(a, b, equal_nan=True) for a, b in zip(got[1:], want[1:]))
            J0 = jac(dae).call(args)[0]
            J1 = jac(stop).call(args[:3] + [np.append(args[3], t_stop)] + args[4:])[0]
            assert J0.sparsity() == J1.sparsity() and np.array_equal(np.asarray(J0), np.asarray(J1), equal_nan=True)


def test_a_stopping_integration_ends_past_t_stop_with_the_whole_integrations_outputs():
    """Over 200 output points, t_stop at the 80th: the points before it are the whole
    integration's bit for bit, the call ends within a point of t_stop, and one
    integrator serves every t_stop (no build for the second)."""
    model = damped_touch_system().compile()
    sim = model.simulator
    grid = np.linspace(0.0015, 0.3, 200)
    whole = sim.create_integrator(0.0, grid, SETTINGS)
    stopping = sim.create_integrator(0.0, grid, SETTINGS, stopping=True)
    x0 = np.asarray(model.f_x0(model.parameter_vector())).ravel()
    pe = np.concatenate([model.parameter_vector(), model.no_events()])
    want = sim.integrator_call(whole)(x0, np.zeros(0), pe)["xf"]
    for k in (80, 150):
        with quiet_stderr():
            res, n = sim.integrator_call(stopping).until_stopped(x0, np.zeros(0), np.append(pe, grid[k]))
        assert k - 1 <= n <= k
        assert np.array_equal(res["xf"][:, :n], want[:, :n]) and np.isnan(res["xf"][:, n:]).all()
        assert sim.create_integrator(0.0, grid, SETTINGS, stopping=True) is stopping


def test_quiet_stderr_drops_the_calling_threads_writes_only():
    """Inside the block the calling thread's writes are dropped, another thread's pass;
    nested blocks work; sys.stderr is the original object again after the block."""
    original, sink = sys.stderr, io.StringIO()
    sys.stderr = sink
    try:
        with quiet_stderr():
            print("dropped", file=sys.stderr)
            with quiet_stderr():
                print("dropped too", file=sys.stderr)
            print("still dropped", file=sys.stderr)
            other = threading.Thread(target=lambda: print("from another thread", file=sys.stderr))
            other.start()
            other.join()
        assert sys.stderr is sink
        print("after", file=sys.stderr)
    finally:
        sys.stderr = original
    assert sink.getvalue() == "from another thread\nafter\n"


def test_a_look_ahead_writes_nothing_on_stderr(capfd):
    """The repeated run makes look-aheads that end on the NaN: no message, from the main
    thread or a worker thread, on the Python stream or the file descriptor."""
    model = damped_touch_system().compile()
    grid = np.linspace(0.0, 0.3, 601)

    made = []

    def runs():
        model.simulate(t_eval=grid)
        made.append(model.simulate(t_eval=grid).stats["lookaheads"])
    runs()
    worker = threading.Thread(target=runs)
    worker.start()
    worker.join()
    out, err = capfd.readouterr()
    assert len(made) == 2 and min(made) > 0
    assert err == "" and not isinstance(sys.stderr, _Filter)


def test_without_casadis_gil_release_a_worker_thread_makes_no_look_ahead(monkeypatch):
    """A CasADi that writes from other threads than the main one to the C stream (built
    without CASADI_WITH_PYTHON_GIL_RELEASE): the main thread still looks ahead, a worker
    thread does not, and its run is the same bit for bit."""
    import cedecouple.simulate.stopping as stopping
    monkeypatch.setattr(stopping, "WRITES_THROUGH_PYTHON", False)
    model = damped_touch_system().compile()
    grid = np.linspace(0.0, 0.3, 601)
    model.simulate(t_eval=grid)
    main = model.simulate(t_eval=grid)
    assert main.stats["lookaheads"] > 0
    done = []

    def worker():
        model.simulate(t_eval=grid)
        done.append(model.simulate(t_eval=grid))
    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert done[0].stats["lookaheads"] == 0
    assert all(np.array_equal(main[k], done[0][k]) for k in main.values) and main.metrics == done[0].metrics


def test_a_nan_at_a_trial_state_that_the_integrator_recovers_from_prints_nothing(capsys):
    """The driven hydraulic effector with its mount at 0.6 m/s from t = 0: a step attempt
    of the exact plan's run evaluates the ODE where it is NaN, CVODES retries with a
    smaller step, and CasADi printed 'segment:daeF failed: NaN detected for output ode'
    as a WARNING line. Now nothing, and the gradient agrees with the tangents'."""
    from pathlib import Path
    import cedecouple as cd
    model = cd.load(Path(__file__).resolve().parents[1] / "models" / "examples" /
                    "hydraulic_effector_driven.yaml").compile()
    model = model.with_inputs({"mount_s": lambda t: 0.6 * t, "mount_v": 0.6})
    params = {"orifice_radius": 0.005, "gas_preload": 2e4}
    replay = model.sensitivities(wrt=["orifice_radius"], params=params, method="replay")
    assert "NaN detected" not in capsys.readouterr().err
    tangents = model.sensitivities(wrt=["orifice_radius"], params=params)
    for name, row in replay.gradient.items():
        if np.isnan(replay.values[name]):  # the sensor does not fire in this run
            continue
        scale = max(abs(g) for g in tangents.gradient[name].values()) or 1.0
        assert abs(row["orifice_radius"] - tangents.gradient[name]["orifice_radius"]) <= 1e-3 * scale, name
