"""FMI 2.0 Model Exchange export, checked with FMPy: the FMUs validate, and FMPy's CVode
runs reproduce cedecouple's own runs on the same output grid (metrics of the paper
models, with changed start values too; the end-effector driven through its inputs by
the mount motion of the full model). Each FMU is built once per module."""

import subprocess
import zipfile
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.interpolate import CubicHermiteSpline

import cedecouple as cd
from cedecouple.cli import main
from cedecouple.core.component import Component, Mode, Parameter, State, Transition, Variable
from cedecouple.errors import ExportError, InitializationError
from cedecouple.export.csource import find_compiler
from cedecouple.library import (AdiabaticGasChamber, Fixed, HydraulicCylinder, Orifice, Position,
                                PressureSource)

fmpy = pytest.importorskip("fmpy", reason="FMPy is needed to check the FMUs (pip install -e '.[test]')")
from fmpy import extract, instantiate_fmu, read_model_description  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from test_transitions import Toggle, ball_closed_form, ball_model  # noqa: E402

from fmu_support import needs_cc  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER = ["hydraulic_small_object", "hydraulic_fixed_obstacle", "bistable_small_object",
         "bistable_fixed_obstacle"]
DRIVEN = ROOT / "models/examples/hydraulic_effector_driven.yaml"



@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """name -> (model, FMU path), each model compiled and exported once."""
    out_dir = tmp_path_factory.mktemp("fmus")
    cache = {}

    def get(name):
        if name not in cache:
            path = DRIVEN if name == "driven" else ROOT / "models/paper" / f"{name}.yaml"
            model = cd.load(path).compile()
            cache[name] = (model, model.export_fmu(out_dir / f"{name}.fmu"))
        return cache[name]
    return get


@needs_cc
@pytest.mark.parametrize("name", PAPER + ["driven"])
def test_fmpy_finds_no_problem(built, name):
    _, fmu = built(name)
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    model, _ = built(name)
    assert md.numberOfEventIndicators == len(model.crossings) >= 2  # the sensor, a contact switch
    assert [v.name for v in md.modelVariables if v.derivative is not None] == \
        [f"der({n})" for n in model.state_names]
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name[model.state_names[0]].unit == "m"
    params = [v for v in md.modelVariables if v.causality == "parameter"]
    assert len(params) == len(model.parameter_names) - len(model.input_names)
    # the start values (s0, v0 of the bodies) are fixed, every parameter the equations use tunable
    fixed = {v.name for v in params if v.variability == "fixed"}
    assert fixed and all(n.endswith((".s0", ".v0", ".p_amb")) for n in fixed), fixed
    assert all(v.variability == "tunable" for v in params if v.name not in fixed)


def _fmpy_run(fmu, start_values):
    md = read_model_description(str(fmu))
    out = ["effector.stroke", "effector.sensor.fired", "push_force_nonneg"]
    if any(v.name == "object.v" for v in md.modelVariables):
        out.append("object.v")
    # FMPy's defaults: the tolerance and stop time of the FMU's default experiment
    return fmpy.simulate_fmu(str(fmu), output_interval=5e-4, output=out, start_values=start_values)


def _metrics(t_final, stroke, fired, force, velocity):
    m = {"max_stroke": np.max(stroke), "detection_time": fired, "peak_push_force": np.max(force)}
    if velocity is not None:
        m["object_final_velocity"] = velocity[-1]
    return m, t_final


@needs_cc
@pytest.mark.parametrize("name,params", [(n, {}) for n in PAPER]
                         + [("hydraulic_small_object", {"orifice_radius": 0.006}),
                            ("hydraulic_fixed_obstacle", {"orifice_radius": 0.006}),
                            ("bistable_small_object", {"dead_time": 0.01})])
def test_fmpy_reproduces_the_paper_metrics(built, name, params):
    """Object's final velocity, maximum stroke and detection time to 1e-3 relative, peak
    force on the robot to 1e-2, against cedecouple on FMPy's output grid."""
    model, fmu = built(name)
    r = _fmpy_run(fmu, params)
    grid = np.unique(r["time"])
    ref = model.simulate(params=params, t_eval=grid)
    got, t_got = _metrics(r["time"][-1], r["effector.stroke"], r["effector.sensor.fired"][-1],
                          r["push_force_nonneg"], r["object.v"] if "object.v" in r.dtype.names else None)
    want, t_want = _metrics(ref.t[-1], ref["effector.stroke"], ref.events["effector.sensor.fired"],
                            ref["push_force_nonneg"], ref["object.v"] if "object.v" in ref else None)
    assert t_got == pytest.approx(t_want, abs=1e-12)
    assert set(got) == set(want)
    for key in got:
        rel = 1e-2 if key == "peak_push_force" else 1e-3
        assert got[key] == pytest.approx(want[key], rel=rel), key
    assert 0.1 < want["detection_time"] < t_want and want["max_stroke"] > 1e-3  # a real impact


def _drive_on_set_time(fmu, md, signals):
    """FMPy 0.3 sets a Model Exchange FMU's inputs in its root function and after steps,
    not in the right-hand side; inputs that are stiffly coupled (a position through an
    end-stop) then stall CVode. Applying them on every fmi2SetTime gives CVode the input
    at the time it evaluates. ``signals``: input name -> function of time."""
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    refs, functions = [vrs[n] for n in signals], list(signals.values())
    set_time = fmu.setTime

    def set_time_and_inputs(time):
        set_time(time)
        fmu.setReal(refs, [float(f(time)) for f in functions])
    fmu.setTime = set_time_and_inputs


@needs_cc
def test_the_driven_end_effector_fmu_reproduces_the_full_model(built):
    """The end-effector FMU, driven by FMPy with the robot flange's motion from a run of
    the full paper model, gives that run's force on the mount to 1e-2 of its peak. The
    motion is interpolated smoothly (cubic Hermite: the position with the velocity as its
    slope), so that CVode need not stop at every sample's kink."""
    _, fmu = built("driven")
    full = cd.load(ROOT / "models/paper/hydraulic_small_object.yaml").compile()
    run = full.simulate(t_end=0.55, dt=1e-4)
    s, v = run["robot.flange.s"], run["robot.flange.v"]
    md = read_model_description(str(fmu))
    instance = instantiate_fmu(extract(str(fmu)), md, "ModelExchange")
    _drive_on_set_time(instance, md, {"mount_s": CubicHermiteSpline(run.t, s, v),
                                      "mount_v": CubicHermiteSpline(run.t, v, np.gradient(v, run.t))})
    r = fmpy.simulate_fmu(str(fmu), model_description=md, fmu_instance=instance, stop_time=0.55,
                          output_interval=1e-4, output=["flange_force", "effector.sensor.fired"])
    instance.freeInstance()
    t, first = np.unique(r["time"], return_index=True)
    on_grid = np.isin(t, run.t)
    want = np.interp(t[on_grid], run.t, run["flange_force"])
    peak = np.max(np.abs(run["flange_force"]))
    assert np.max(np.abs(r["flange_force"][first][on_grid] - want)) < 1e-2 * peak
    assert r["effector.sensor.fired"][-1] == pytest.approx(run.events["effector.sensor.fired"], rel=1e-6)


@needs_cc
def test_export_command_sets_start_values_and_declares_inputs(tmp_path, capsys):
    out = tmp_path / "driven.fmu"
    assert main(["export", str(DRIVEN), "--fmu", str(out), "--set", "orifice_radius=6mm"]) == 0
    assert "2 inputs" in capsys.readouterr().out
    md = read_model_description(str(out))
    by_name = {v.name: v for v in md.modelVariables}
    assert float(by_name["orifice_radius"].start) == pytest.approx(0.006)
    assert by_name["orifice_radius"].unit == "m" and by_name["orifice_radius"].description
    assert {v.name for v in md.modelVariables if v.causality == "input"} == {"mount_s", "mount_v"}
    assert by_name["flange_force"].causality == "output" and by_name["flange_force"].unit == "N"
    assert float(md.defaultExperiment.stopTime) == pytest.approx(0.55)
    assert main(["export", str(DRIVEN), "--fmu", str(out), "--set", "nothing=1"]) == 1
    assert "no parameter 'nothing'" in capsys.readouterr().err


@needs_cc
def test_the_fmi_functions_match_the_standard_headers(built, tmp_path):
    """fmu.c compiled against the FMI 2.0 headers shipped with FMPy: every function has
    the standard's signature."""
    _, fmu = built("bistable_fixed_obstacle")
    with zipfile.ZipFile(fmu) as zf:
        zf.extractall(tmp_path)
    headers = Path(fmpy.__file__).parent / "c-code"
    proc = subprocess.run(find_compiler().split() + ["-fsyntax-only", "-Wall", "-Werror",
                                                     "-DCDC_USE_FMI_HEADERS", f"-I{headers}", "fmu.c"],
                          cwd=tmp_path / "sources", capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


@needs_cc
def test_an_invariant_ends_the_fmu_run_with_an_error_naming_it(tmp_path):
    """The gas chamber squeezed to zero volume: cedecouple stops with an error there, so
    does the FMU (its logger names the chamber and the time)."""
    u = 0.5
    s = cd.System("squeezed")
    s.add("drive", Position(function=lambda t: u * t))
    s.add("cyl", HydraulicCylinder(R_p=0.02))
    s.add("ground", Fixed())
    s.add("orifice", Orifice())
    s.add("gas", AdiabaticGasChamber())
    s.connect("drive.flange", "cyl.flange_a")
    s.connect("cyl.flange_b", "ground.flange")
    s.connect("cyl.port", "orifice.port_a")
    s.connect("orifice.port_b", "gas.port")
    model = s.compile()
    t_zero = 7.63e-5 / (np.pi * 0.02 ** 2 * u)
    fmu = model.export_fmu(tmp_path / "squeezed.fmu", experiment={"t_end": 0.2, "rtol": 1e-10})
    messages = []
    with pytest.raises(Exception, match="fmi2NewDiscreteStates"):
        fmpy.simulate_fmu(str(fmu), output_interval=1e-3,
                          logger=lambda env, name, status, category, msg: messages.append(msg.decode()))
    text = " ".join(messages)
    assert "gas: gas volume V reached zero" in text
    assert float(text.split("t = ")[1].split(" s")[0]) == pytest.approx(t_zero, rel=1e-6)


class CubicLoop(Component):
    """y^3 + y = x, der(x) = -y: a nonlinear loop the compiler keeps as an algebraic state."""

    x = State(start=2.0)
    y = Variable(start=1.0)

    def equations(self, x):
        return {"y^3 + y = x": x.y ** 3 + x.y - x.x, "der(x) = -y": x.der(x.x) + x.y}


@needs_cc
def test_algebraic_states_are_solved_in_the_fmu(tmp_path):
    s = cd.System("loop")
    s.add("c", CubicLoop())
    model = s.compile()
    assert model.alg_names == ["c.y"]
    fmu = model.export_fmu(tmp_path / "loop.fmu", experiment={"t_end": 3.0, "rtol": 1e-10})
    assert validate_fmu(str(fmu)) == []
    r = fmpy.simulate_fmu(str(fmu), output_interval=0.01, output=["c.x", "c.y"])
    np.testing.assert_allclose(r["c.y"] ** 3 + r["c.y"], r["c.x"], rtol=0, atol=1e-12)
    ref = model.simulate(t_eval=r["time"], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(r["c.x"], ref["c.x"], rtol=0, atol=1e-7)


@needs_cc
@pytest.mark.parametrize("q_lam", [0.0, 2e-6])
def test_an_orifice_loop_is_solved_in_the_fmu(tmp_path, q_lam):
    """A pressure source charges a gas chamber through an orifice: the flow is an
    algebraic state (its law is singular at zero flow for q_lam = 0, where the solve
    starts); the gas volume follows the closed-form flow law."""
    p_src, p0, V0, R_o, kappa = 2e5, 1e5, 1e-4, 5e-4, 1.4
    s = cd.System("charge")
    s.add("src", PressureSource(p=p_src))
    s.add("orifice", Orifice(R_o=R_o, q_lam=q_lam))
    s.add("gas", AdiabaticGasChamber(p0=p0, V0=V0))
    s.connect("src.port", "orifice.port_a")
    s.connect("orifice.port_b", "gas.port")
    model = s.compile()
    assert len(model.alg_names) == 1
    fmu = model.export_fmu(tmp_path / "charge.fmu", experiment={"t_end": 0.5, "rtol": 1e-10})
    r = fmpy.simulate_fmu(str(fmu), output_interval=2.5e-3, output=["gas.V", "orifice.q"])
    K = 864.0 / (2 * (np.pi * R_o ** 2) ** 2)

    def rhs(t, y):  # dV/dt = -q, K q (q + q_lam) = p_src - p0 (V0/V)^kappa
        dp = p_src - p0 * (V0 / y[0]) ** kappa
        return [-(-q_lam + np.sqrt(q_lam ** 2 + 4 * dp / K)) / 2]

    ref = solve_ivp(rhs, (0, 0.5), [V0], t_eval=r["time"], rtol=1e-12, atol=1e-16, method="LSODA")
    np.testing.assert_allclose(r["gas.V"], ref.y[0], rtol=1e-7)
    assert np.all(r["orifice.q"][1:] > 0)


class Relay(Component):
    """x rises at 1/s while heating, falls at 1/s otherwise; heating stops at x = 1 and
    starts again at x = 0: a triangle wave of period 2 s."""

    x = State(start=0.0)
    heating = Mode(1.0, doc="1 while heating")

    def equations(self, x):
        return {"rate set by the mode": x.der(x.x) - (2 * x.heating - 1)}

    def transitions(self, x):
        return {"off": Transition(x.x - 1.0, 1, when={"heating": 1}, set={"heating": 0}),
                "on": Transition(x.x, -1, when={"heating": 0}, set={"heating": 1})}


@needs_cc
def test_transitions_set_modes_and_reset_states_in_the_fmu(tmp_path):
    """The bouncing ball (a reset of the velocity at each bounce) against its closed form,
    and a relay whose guarded transitions make a triangle wave."""
    ball = ball_model()
    fmu = ball.export_fmu(tmp_path / "ball.fmu", experiment={"t_end": 2.0, "rtol": 1e-10})
    assert validate_fmu(str(fmu)) == []
    r = fmpy.simulate_fmu(str(fmu), output_interval=5e-3, output=["ball.h", "ball.bounces"])
    expected = np.array([ball_closed_form(t)[0] for t in r["time"]])
    assert np.max(np.abs(r["ball.h"] - expected)) < 1e-7
    assert r["ball.bounces"][-1] == ball_closed_form(2.0)[1] == 3
    s = cd.System("relay")
    s.add("relay", Relay())
    fmu = s.compile().export_fmu(tmp_path / "relay.fmu", experiment={"t_end": 5.0, "rtol": 1e-10})
    r = fmpy.simulate_fmu(str(fmu), output_interval=0.01, output=["relay.x", "relay.heating"])
    triangle = 1 - np.abs(np.mod(r["time"], 2.0) - 1)
    assert np.max(np.abs(r["relay.x"] - triangle)) < 1e-8
    assert set(np.unique(r["relay.heating"])) == {0.0, 1.0}


@needs_cc
def test_chattering_transitions_end_the_fmu_run(tmp_path):
    s = cd.System("toggle")
    s.add("t", Toggle())
    fmu = s.compile().export_fmu(tmp_path / "toggle.fmu", experiment={"t_end": 1.0})
    messages = []
    with pytest.raises(Exception, match="fmi2NewDiscreteStates"):
        fmpy.simulate_fmu(str(fmu), logger=lambda *args: messages.append(args[-1].decode()))
    assert any("transitions chatter at t = 0 s" in m for m in messages)


def test_a_missing_c_compiler_is_named(tmp_path, monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    s = cd.System("one")
    from cedecouple.library import Mass
    s.add("m", Mass(m=1.0))
    with pytest.raises(ExportError, match=r"no C compiler found \(looked for \$CC, cc, gcc and clang"):
        s.compile().export_fmu(tmp_path / "one.fmu")
    monkeypatch.setenv("CC", "no-such-cc")
    with pytest.raises(ExportError, match=r"CC \('no-such-cc'\) was not found"):
        find_compiler()
    assert not (tmp_path / "one.fmu").exists()


def test_a_crossing_kind_the_fmu_does_not_know_is_refused_by_name(tmp_path, monkeypatch):
    # docs/architecture.md: the FMU export refuses kinds it does not know, by name
    from cedecouple.export import layout
    model = cd.load(Path(__file__).resolve().parents[1] / "models" / "paper" / "hydraulic_small_object.yaml").compile()
    assert any(c.kind.value == "switch" for c in model.crossings)
    monkeypatch.delitem(layout.KIND_CODES, "switch")
    with pytest.raises(ExportError, match=r"does not know the crossing kind 'switch' \(of [\w.]+\)"):
        layout.layout_of(model)


def _fmu_start(fmu, names, start_values):
    """The FMU's states at t = 0 after its initialization, by FMPy."""
    r = fmpy.simulate_fmu(str(fmu), stop_time=1e-6, output_interval=1e-6, output=list(names),
                          start_values=start_values)
    return np.array([r[n][0] for n in names])


@needs_cc
@pytest.mark.parametrize("preload", [1e5, 1e6])
def test_an_fmu_with_a_gas_preload_starts_where_the_model_does(built, preload):
    """The exported paper model solves its initialization (static equilibrium on the
    forward stop, compressed by p0 A_p) at a preload it was not exported with: the same
    start state as Model.simulate to 1e-9, the stop's deflection as the closed form."""
    model, fmu = built("hydraulic_small_object")
    got = _fmu_start(fmu, model.state_names, {"gas_preload": preload})
    ref = model.simulate(params={"gas_preload": preload}, t_end=1e-3, n_out=2)
    want = np.array([ref[n][0] for n in model.state_names])
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-15)
    # the closed form: k_fe d = p0 (V0 / (V0 + A_p d))^kappa A_p (the gas expands by A_p d)
    A_p, V0 = np.pi * 0.02 ** 2, 7.63e-5
    d = brentq(lambda d: 1e6 * d - preload * (V0 / (V0 + A_p * d)) ** 1.4 * A_p, 0.0, 1e-2, xtol=1e-16)
    assert got[model.state_names.index("effector.gripper.s")] == pytest.approx(d, rel=1e-12)


class Hardening(Component):
    """der(y) = a - y^9: steady at y = a^(1/9); from a start far above it, Newton takes
    about 8/9 of y per step (about 65 steps from y = 1000)."""

    y0 = Parameter(1000.0)
    a = Parameter(1.0)
    y = State(start="y0")

    def equations(self, x):
        return {"der(y) = a - y^9": x.der(x.y) - (x.a - x.y ** 9)}


@needs_cc
def test_the_fmu_iterates_its_initialization_to_convergence_or_refuses_to_start(tmp_path):
    """A steady start that Newton reaches in about 65 steps (more than the 40 steps the
    generated code used to write out): the FMU starts at y = a^(1/9) for any a; from a
    start 1e8 (about 160 steps) it refuses to start, as Model.simulate does."""
    s = cd.System("hard")
    s.add("h", Hardening())
    s.initial(steady="all")
    model = s.compile()
    fmu = model.export_fmu(tmp_path / "hard.fmu", experiment={"t_end": 1.0})
    for a in (1.0, 2.0, 512.0):
        got = _fmu_start(fmu, ["h.y"], {"h.a": a})[0]
        assert got == pytest.approx(a ** (1 / 9), rel=1e-12)
        assert got == pytest.approx(model.simulate(params={"h.a": a}, t_end=1.0)["h.y"][0], rel=1e-12)
    with pytest.raises(InitializationError, match=r"'hard' did not converge.*h\.y = 1e\+08"):
        model.simulate(params={"h.y0": 1e8}, t_end=1.0)
    messages = []  # (FMPy's default logger crashed here after other FMUs in the process)
    with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
        fmpy.simulate_fmu(str(fmu), stop_time=1e-6, output_interval=1e-6, start_values={"h.y0": 1e8},
                          logger=lambda env, name, status, category, msg: messages.append(msg.decode()))
    assert "initialization system (h.y) did not converge in 100 Newton steps" in " ".join(messages)


class Rebound(Component):
    """w = sin(2 pi t); at the start a transition arms the mode (0 -> 1), and the armed
    mode ends when w crosses downward (at 0.5 s): a condition watched from t = 0 on zero,
    as the sticking guide's slider that breaks away at t = 0 and sticks again."""

    w = State(start=0.0)
    phase = Mode(0.0)

    def equations(self, x):
        return {"der(w) = 2 pi cos(2 pi t)": x.der(x.w) - 2 * ca.pi * ca.cos(2 * ca.pi * x.time)}

    def transitions(self, x):
        return {"arm": Transition(1.0, +1, when={"phase": 0}, set={"phase": 1}),
                "fall": Transition(x.w, -1, when={"phase": 1}, set={"phase": 2})}


@needs_cc
def test_a_downward_crossing_of_a_condition_that_starts_on_zero_fires_in_the_fmu(tmp_path):
    """The FMU ends the armed phase at 0.5 s, as cedecouple's simulator does (it missed
    it: the condition was on zero when the start's event iteration ended)."""
    s = cd.System("rebound")
    s.add("r", Rebound())
    model = s.compile()
    ref = model.simulate(t_end=1.0, n_out=101, rtol=1e-10, atol=1e-12)
    assert ref["r.phase"][-1] == 2 and ref.t[np.argmax(ref["r.phase"] == 2)] == pytest.approx(0.5, abs=1e-8)
    fmu = model.export_fmu(tmp_path / "rebound.fmu", experiment={"t_end": 1.0, "rtol": 1e-10})
    r = fmpy.simulate_fmu(str(fmu), output_interval=0.01, output=["r.phase", "r.w"])
    assert r["r.phase"][-1] == 2
    assert r["time"][np.argmax(r["r.phase"] == 2)] == pytest.approx(0.5, abs=1e-8)


@needs_cc
def test_an_fmu_retries_newton_from_nearby_as_the_model_does(tmp_path):
    """The charging DAE with an initial equation: its orifice's zero flow makes Newton's
    Jacobian singular at the start values, and the model starts by a retry from nearby;
    the FMU's C Newton retries from the same offsets (fmi2_initial.c's INIT_OFFSETS, the
    exporter's INIT_OFFSETS) and starts where the model does, at another gas volume too."""
    import re
    from conftest import charging_system
    from cedecouple.export import layout
    from cedecouple.export.csource import INITIAL
    offsets = re.search(r"INIT_OFFSETS\[\] = \{([^}]*)\}", INITIAL.read_text()).group(1)
    assert tuple(float(v) for v in offsets.split(",")) == layout.INIT_OFFSETS
    system = charging_system()
    system.initial(free=["gas.V"], equations=["gas.V = gas.V0 * 1.1"])
    model = system.compile()
    fmu = model.export_fmu(tmp_path / "charge.fmu")
    for V0 in (1e-4, 3e-4):
        got = _fmu_start(fmu, model.state_names, {"gas.V0": V0})
        ref = model.simulate(params={"gas.V0": V0}, t_end=1e-3, n_out=2)
        np.testing.assert_allclose(got, [ref[n][0] for n in model.state_names], rtol=1e-9, atol=1e-15)
        assert got[model.state_names.index("gas.V")] == pytest.approx(1.1 * V0, rel=1e-12)
