"""The initialization system (System.initial / YAML initial:): closed-form equilibria,
named errors for over- and under-specified starts, differentiable start states."""

import re
import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import cedecouple as cd
from cedecouple import System
from cedecouple.errors import InitializationError
from cedecouple.library import ChevronSpring, ConstantForce, Damper, Fixed, Mass, Spring

M, C, L0, G = 0.5, 200.0, 0.3, 9.81


def hanging(**initial) -> System:
    """A mass on a spring (unstretched length L0) from a wall at 0, under its weight in -x;
    it starts at s0 = 1 m, v0 = 0.2 m/s unless the initialization says otherwise."""
    s = System("hanging")
    weight = s.parameter("weight", M * G, unit="N", doc="weight of the mass")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=C, s_rel0=L0))
    s.add("mass", Mass(m=M, s0=1.0, v0=0.2))
    s.add("gravity", ConstantForce(F=-weight))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    s.connect("gravity.flange", "mass.flange_b")
    if initial:
        s.initial(**initial)
    return s


def static_deflection(weight: float) -> float:
    return L0 - weight / C


def test_steady_mass_starts_at_the_static_deflection_and_stays_there():
    model = hanging(steady=["mass"]).compile()
    x0 = dict(zip(model.state_names, model.initial_state()))
    assert x0["mass.s"] == pytest.approx(static_deflection(M * G), abs=1e-12)
    assert x0["mass.v"] == pytest.approx(0.0, abs=1e-12)
    res = model.simulate(t_end=1.0, dt=0.01, rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(res["mass.s"] - static_deflection(M * G))) < 1e-9
    # another weight: the same compiled model, a new equilibrium
    x1 = dict(zip(model.state_names, model.initial_state({"weight": 3.0})))
    assert x1["mass.s"] == pytest.approx(static_deflection(3.0), abs=1e-12)


def test_start_state_is_differentiable_in_the_parameters():
    """d s0 / d weight = -1/c by the implicit function theorem through the rootfinder."""
    model = hanging(steady="all").compile()
    P = ca.MX.sym("p", len(model.parameter_names))
    jac = ca.Function("j", [P], [ca.jacobian(model.f_x0(P), P)])
    p = model.parameter_vector()
    row = model.state_names.index("mass.s")
    col = model.parameter_names.index("weight")
    assert float(jac(p)[row, col]) == pytest.approx(-1.0 / C, rel=1e-10)


def test_initial_equations_with_der_and_free_states():
    """der(mass.v) = 0 with the position released gives the static deflection while the
    velocity keeps its start value 0.2 m/s."""
    model = hanging(equations=["der(mass.v) = 0"], free=["mass.s"]).compile()
    x0 = dict(zip(model.state_names, model.initial_state()))
    assert x0["mass.s"] == pytest.approx(static_deflection(M * G), abs=1e-12)
    assert x0["mass.v"] == pytest.approx(0.2, abs=1e-15)
    # an equation of variables and a parameter: the spring stretched by 1 cm beyond its rest length
    model = hanging(equations=["spring.flange_b.s - spring.flange_a.s = spring.s_rel0 + 0.01"], free=["mass.s"]).compile()
    x0 = dict(zip(model.state_names, model.initial_state()))
    assert x0["mass.s"] == pytest.approx(L0 + 0.01, abs=1e-12)


def test_over_specified_initialization_names_the_equations():
    with pytest.raises(InitializationError, match=r"over-specified.*mass\.s.*mass\.v.*"
                                                   r"spring\.f = 0"):
        hanging(steady=["mass"], equations=["spring.f = 0"]).compile()


def test_under_specified_initialization_names_the_state():
    with pytest.raises(InitializationError, match=r"under-specified.*mass\.v"):
        hanging(free=["mass.s", "mass.v"], equations=["der(mass.v) = 0"]).compile()


def test_unknown_names_are_reported():
    with pytest.raises(InitializationError, match="'mass.x' is not a state"):
        hanging(free=["mass.x"]).compile()
    with pytest.raises(InitializationError, match="no state under"):
        hanging(steady=["wall"]).compile()


PAPER = sorted((Path(__file__).resolve().parents[1] / "models/paper").glob("*.yaml"))


@pytest.mark.parametrize("path", PAPER, ids=lambda p: p.stem)
def test_paper_models_start_at_static_equilibrium(path):
    """The force on the robot at t = 0 vanishes (it used to be p0 A_p: 1.26 N, 125.7 N at
    1e5 Pa, or the chevron's 1.41 N), whatever the gas preload."""
    model = cd.load(path).compile()
    cases = [{}] + ([{"gas_preload": 1e5}] if "gas_preload" in model.parameter_names else [])
    for params in cases:
        p = model.parameter_vector(params)
        x0, z0 = model.f_x0(p), model.f_z0(p)
        y = np.asarray(model.f_out(0.0, x0, z0, p, model.no_events())).ravel()
        assert abs(y[model.out_names.index("push_force")]) <= 1e-6, params
        xdot = np.asarray(model.f_ode(0.0, x0, z0, p, model.no_events())).ravel()
        rows = [i for i, n in enumerate(model.state_names) if n.startswith("effector.gripper.")]
        assert np.max(np.abs(xdot[rows])) <= 1e-6, params


HANGING_YAML = """
name: hanging
parameters:
  weight: {value: 4.905 N, doc: weight of the mass}
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: 200 N/m, s_rel0: 0.3 m}
  mass: {type: Mass, m: 0.5 kg, s0: 1 m}
  gravity: {type: ConstantForce, F: -weight}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, mass.flange_a]
  - [gravity.flange, mass.flange_b]
initial: {steady: [mass]}
"""


def test_yaml_initial_section():
    from cedecouple.io.yamlio import loads
    model = loads(HANGING_YAML).compile()
    x0 = dict(zip(model.state_names, model.initial_state({"weight": 2.0})))
    assert x0["mass.s"] == pytest.approx(static_deflection(2.0), abs=1e-12)
    model = loads(HANGING_YAML.replace("initial: {steady: [mass]}", "initial: steady")).compile()
    assert model.initial_state()[model.state_names.index("mass.s")] == pytest.approx(
        static_deflection(4.905), abs=1e-12)
    with pytest.raises(cd.errors.CedecoupleError, match=r"initial.*stedy"):
        loads(HANGING_YAML.replace("{steady: [mass]}", "{stedy: [mass]}"))


def test_relative_start_of_a_spring():
    """spring.s_rel = s_rel0 + 0.02 at t = 0 with the mass's position released: the spring
    starts stretched 2 cm beyond its rest length (wall at 0), the mass at its declared
    velocity; it then oscillates about the static deflection (closed form)."""
    model = hanging(equations=["spring.s_rel = spring.s_rel0 + 0.02"], free=["mass.s"]).compile()
    x0 = dict(zip(model.state_names, model.initial_state()))
    assert x0["mass.s"] == pytest.approx(L0 + 0.02, abs=1e-12)
    assert x0["mass.v"] == pytest.approx(0.2, abs=1e-15)
    r = model.simulate(t_end=0.5, dt=0.05, rtol=1e-10, atol=1e-12)
    w, s_eq = np.sqrt(C / M), static_deflection(M * G)
    expected = s_eq + (L0 + 0.02 - s_eq) * np.cos(w * r.t) + 0.2 / w * np.sin(w * r.t)
    assert np.max(np.abs(r["mass.s"] - expected)) < 1e-8
    # the relative velocity too: the mass starts at rest relative to the wall
    model = hanging(equations=["spring.v_rel = 0"], free=["mass.v"]).compile()
    assert model.initial_state()[model.state_names.index("mass.v")] == pytest.approx(0.0, abs=1e-15)


def test_relative_start_in_yaml_and_of_a_contact():
    from cedecouple.io.yamlio import loads
    from cedecouple.library import KelvinVoigtStop
    text = HANGING_YAML.replace("initial: {steady: [mass]}",
                                'initial: {equations: ["spring.s_rel = 0.25"], free: [mass.s]}')
    model = loads(text).compile()
    assert model.initial_state()[model.state_names.index("mass.s")] == pytest.approx(0.25, abs=1e-12)
    with pytest.raises(cd.errors.CedecoupleError, match=r"unknown name 'spring\.s_rl'.*'spring\.s_rel'"):
        loads(text.replace("spring.s_rel =", "spring.s_rl =")).compile()
    # a contact: a mass on the -x side of a stop at the wall, 5 cm away from it
    s = System("stop")
    s.add("wall", Fixed())
    s.add("stop", KelvinVoigtStop())
    s.add("mass", Mass(m=M, s0=-1.0))
    s.connect("mass.flange_b", "stop.flange_a")
    s.connect("stop.flange_b", "wall.flange")
    s.initial(equations=["stop.s_rel = 0.05"], free=["mass.s"])
    model = s.compile()
    assert model.initial_state()[model.state_names.index("mass.s")] == pytest.approx(-0.05, abs=1e-12)


def far_hanging(wall: float, **initial) -> System:
    """:func:`hanging` with its wall at ``wall`` [m] and the mass 1 m past it."""
    s = System("far_hanging")
    s.add("wall", Fixed(s0=wall))
    s.add("spring", Spring(c=C, s_rel0=L0))
    s.add("mass", Mass(m=M, s0=wall + 1.0, v0=0.2))
    s.add("gravity", ConstantForce(F=-M * G))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    s.connect("gravity.flange", "mass.flange_b")
    s.initial(**initial)
    return s


@pytest.mark.parametrize("wall", [0.0, 1e2, 1e4, 1e6])
def test_a_steady_start_far_from_the_origin_converges(wall):
    """The residual of der(v) = 0 cannot fall below the rounding of c s / m at s = wall
    (4e-10 m/s^2 at 10 km: above Newton's 1e-12); the start is accepted where Newton's next
    step is below the rounding of the position, and is the static deflection (closed form)."""
    model = far_hanging(wall, steady=["mass"]).compile()
    x0 = dict(zip(model.state_names, model.initial_state()))
    assert x0["mass.s"] - wall == pytest.approx(static_deflection(M * G), abs=1e-12 + 4e-16 * wall)
    assert x0["mass.v"] == 0.0


@pytest.mark.parametrize("name", ["bistable_small_object", "hydraulic_small_object"])
def test_paper_effectors_start_at_rest_wherever_the_robot_stands(name):
    """The whole scene moved 3 m back: the effector's stiff end-stop (1e6 N/m) makes the
    rounding of its residual ~1e-8 m/s^2; the start is the same relative to the flange, and
    so is the run (the robot accelerating the effector) within the integration error."""
    model = cd.load(Path(__file__).resolve().parents[1] / f"models/paper/{name}.yaml").compile()
    moved = {"robot.drive.s0": -3.0, "robot.flange.s0": -3.0, "effector.gripper.s0": -3.0, "object.s0": -2.8}
    x0, x3 = (dict(zip(model.state_names, model.initial_state(p))) for p in ({}, moved))
    assert x3["effector.gripper.s"] + 3.0 == pytest.approx(x0["effector.gripper.s"], abs=1e-15 * 3 * 1e3)
    r0, r3 = (model.simulate(params=p, t_end=0.05, dt=1e-3, rtol=1e-10, atol=1e-12) for p in ({}, moved))
    assert abs(r3["push_force"][0]) <= 1e-6  # at rest on the flange at t = 0
    assert np.max(np.abs(r3["push_force"] - r0["push_force"])) <= 1e-6 * np.max(np.abs(r0["push_force"]))


@pytest.mark.parametrize("equation", ["mass.s * mass.s = -1", "exp(mass.s / spring.s_rel0) = -1"])
def test_an_initialization_without_solution_names_its_equation(equation, capfd):
    model = hanging(equations=[equation], free=["mass.s"]).compile()
    with pytest.raises(InitializationError, match=r"'hanging' did not converge.*mass\.s = 1.*"
                                                  + re.escape(equation)):
        model.simulate(t_end=0.1)
    with pytest.raises(InitializationError, match="did not converge"):
        model.initial_state()
    assert capfd.readouterr().err == ""  # none of CasADi's evaluation warnings


#: start equations that hold for every mass.s: structurally they determine it (the
#: compiler's check passes), numerically their Jacobian is singular in it (a stuck
#: friction's start behaves so: the sticking guide of examples/sticking_guide.py)
#: (the start values, s0 = 1 m and v0 = 0.2 m/s, solve them; Newton does not move there;
#: the exponents are dimensionless, as initial equations are checked)
NOT_UNIQUE = ["exp(mass.s / spring.s_rel0) * exp(-mass.s / spring.s_rel0) * mass.v = 0.2",
              "2 * mass.v = 0.4"]


def test_a_start_that_is_not_unique_runs_from_its_start_values_and_has_no_derivative(capfd):
    """The run starts at the start values through every path (a plain call used to raise
    CasADi's 'Evaluation failed', the buffered one to accept garbage); sensitivities say
    why there is no derivative instead of CasADi's 'Evaluation failed'."""
    model = hanging(free=["mass.s", "mass.v"], equations=NOT_UNIQUE).compile()
    assert list(model.initial_state()) == [1.0, 0.2]
    r = model.simulate(t_end=0.1, dt=0.01)
    assert r["mass.s"][0] == 1.0 and r["mass.v"][0] == 0.2
    with pytest.raises(InitializationError) as err:
        model.sensitivities(metrics={"final": {"final": "mass.s"}}, wrt=["weight"], t_end=0.1)
    text = str(err.value)
    assert "not unique" in text and "leaves mass.s undetermined" in text and "initial" in text
    assert "Evaluation failed" not in capfd.readouterr().err
    unique = hanging(free=["mass.s", "mass.v"], equations=[NOT_UNIQUE[1], "mass.s = 1"]).compile()
    S = unique.sensitivities(metrics={"final": {"final": "mass.s"}}, wrt=["weight"], t_end=0.1)
    assert np.isfinite(S.gradient["final"]["weight"])


def test_a_failed_buffered_evaluation_is_raised_not_returned():
    from cedecouple.simulate.buffers import Evaluator
    J, r = ca.MX.sym("J", 2, 2), ca.MX.sym("r", 2)
    solve = Evaluator(ca.Function("solve", [J, r], [ca.solve(J, r)]))
    assert list(solve(np.array([[2.0, 0.0], [0.0, 4.0]]), np.array([1.0, 1.0])).ravel()) == [0.5, 0.25]
    with pytest.raises(RuntimeError, match="Evaluation failed"):
        solve(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([1.0, 1.0]))


def test_one_released_state_has_sensitivities():
    """One start value released (the spring stretched 2 cm, mass.s free) and no algebraic
    state: the start's z0 is 0 x 1, not CasADi's 1 x 0 slice of a 1 x 1 matrix (which
    broke the tangents: 'cannot reshape array of size 0 into shape (1,n)'). The final
    position s_eq + (s_start - s_eq) cos(w T) + v0/w sin(w T) against central differences
    of that closed form, in the weight and the stiffness."""
    s = hanging(equations=["spring.s_rel = spring.s_rel0 + 0.02"], free=["mass.s"])
    model = s.compile()
    assert model.f_z0.size_out(0) == (0, 1)
    T = 0.5

    def final(weight, c):
        w, s_eq = np.sqrt(c / M), L0 - weight / c
        return s_eq + (L0 + 0.02 - s_eq) * np.cos(w * T) + 0.2 / w * np.sin(w * T)

    S = model.sensitivities(metrics={"x": {"final": "mass.s"}}, wrt=["weight", "spring.c"],
                            t_end=T, rtol=1e-10, atol=1e-12)
    assert S.values["x"] == pytest.approx(final(M * G, C), abs=1e-8)
    h = 1e-6
    d_weight = (final(M * G + h, C) - final(M * G - h, C)) / (2 * h)
    d_c = (final(M * G, C * (1 + h)) - final(M * G, C * (1 - h))) / (2 * h * C)
    assert S.gradient["x"]["weight"] == pytest.approx(d_weight, rel=1e-6)
    assert S.gradient["x"]["spring.c"] == pytest.approx(d_c, rel=1e-6)


def snap_through(s0: float) -> cd.Model:
    """A 0.1 kg slider on a chevron spring (N k_b = 1000 N/m, L0 = 50 mm, H = 40 mm) and a
    1 N s/m damper, started steady from the guess s0: it rests at the neutral point x = 0
    (unstable: stiffness -N k_b (L0 - H) / H = -250 N/m) or at x = sqrt(L0^2 - H^2) = 30 mm."""
    s = System("snap")
    s.add("wall", Fixed())
    s.add("chevron", ChevronSpring(N=1, k_b=1000.0, L0=0.05, H=0.04))
    s.add("slider", Mass(m=0.1, s0=s0))
    s.add("damper", Damper(d=1.0))
    s.connect("wall.flange", "chevron.flange_a")
    s.connect("chevron.flange_b", "slider.flange_a")
    s.connect("wall.flange", "damper.flange_a")
    s.connect("damper.flange_b", "slider.flange_b")
    s.initial(steady=["slider"])
    return s.compile()


def test_a_steady_start_on_an_unstable_rest_warns_with_its_growth_rate():
    """From the guess 0 Newton stays on the neutral point: the warning gives the growth
    rate of m x'' + d x' - 250 x = 0, (-d + sqrt(d^2 + 4 m 250)) / (2 m) = 45.2 1/s."""
    growth = (-1.0 + np.sqrt(1.0 + 4 * 0.1 * 250.0)) / 0.2
    with pytest.warns(cd.errors.StartWarning, match=r"the steady start of slider.s, slider.v is an "
                      rf"unstable rest \(it grows away at {growth:.3g} 1/s\)"):
        r = snap_through(0.0).simulate(t_end=0.01, n_out=3)
    assert r["slider.s"][0] == 0.0


def test_a_steady_start_on_a_stable_rest_is_silent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = snap_through(0.025).simulate(t_end=0.01, n_out=3)
    assert r["slider.s"][0] == pytest.approx(0.03, rel=1e-12)


def test_an_unstable_rest_beside_a_very_stiff_stable_mode_still_warns():
    """A 1 g tip on a 1e14 N/m link to the slider: a stable mode of 3.2e8 1/s beside the
    neutral point's 45 1/s. The growth was compared with 1e-6 of the largest eigenvalue
    (320 1/s), and the warning did not come."""
    s = System("snap_stiff")
    s.add("wall", Fixed())
    s.add("chevron", ChevronSpring(N=1, k_b=1000.0, L0=0.05, H=0.04))
    s.add("slider", Mass(m=0.1, s0=0.0))
    s.add("damper", Damper(d=1.0))
    s.add("link", Spring(c=1e14))
    s.add("tip", Mass(m=1e-3, s0=0.0))
    for a, b in [("wall.flange", "chevron.flange_a"), ("chevron.flange_b", "slider.flange_a"),
                 ("wall.flange", "damper.flange_a"), ("damper.flange_b", "slider.flange_b"),
                 ("slider.flange_b", "link.flange_a"), ("link.flange_b", "tip.flange_a")]:
        s.connect(a, b)
    s.initial(steady=["slider", "tip"])
    growth = (-1.0 + np.sqrt(1.0 + 4 * 0.101 * 250.0)) / (2 * 0.101)  # slider and tip as one body
    with pytest.warns(cd.errors.StartWarning, match=r"unstable rest \(it grows away at") as caught:
        s.compile().simulate(t_end=0.01, n_out=3)
    shown = float(re.search(r"grows away at (\S+) 1/s", str(caught[0].message)).group(1))
    assert shown == pytest.approx(growth, rel=2e-3)  # eigenvalues of a matrix of norm 1e17
