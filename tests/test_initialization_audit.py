"""The initialization and index-reduction audit (docs/reliability.md, "Initialization,
audited"): starts against closed forms, their parameter derivatives by both methods, a
body driven rigidly through the trapezoidal drive's kinks, and the errors of an
``initial:`` section that names a state the compiler did not keep."""

import re

import casadi as ca
import numpy as np
import pytest

from cedecouple import System
from cedecouple.errors import InitializationError
from cedecouple.library import (AdiabaticGasChamber, Constant, ConstantForce, Fixed,
                                HydraulicCylinder, Mass, Position, Rod, Spring, TrapezoidalDrive)

TIGHT = {"rtol": 1e-11, "atol": 1e-14}
F, K, L0 = 20.0, 400.0, 0.1                     # N, N/m, m
P0, V0, R, LOAD = 2e5, 1e-4, 0.01, 50.0         # Pa, m^3, m, N
AREA = np.pi * R ** 2


def spring_mass(**initial) -> System:
    """wall - spring (K, L0) - mass (2 kg, from 0.5 m at 0.3 m/s) - force F in +x, and
    a 5 N step at 0.2 s so that the run moves; steady: s = L0 + F / K."""
    s = System("spring_mass")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=K, s_rel0=L0))
    s.add("mass", Mass(m=2.0, s0=0.5, v0=0.3))
    s.add("push", ConstantForce(F=F))
    s.add("kick", ConstantForce(function=lambda t: 5.0 * (t >= 0.2)))
    for a, b in (("wall.flange", "spring.flange_a"), ("spring.flange_b", "mass.flange_a"),
                 ("push.flange", "mass.flange_b"), ("kick.flange", "mass.flange_b")):
        s.connect(a, b)
    s.initial(**initial)
    return s


def gas_spring() -> System:
    """A piston (0.5 kg) on a gas chamber (preload P0 at V0) loaded by LOAD in -x; the gas
    volume follows the piston (V = V0 at s = 0). At rest p A = LOAD:
    V = V0 (P0 A / LOAD)^(1 / 1.4), s = (V - V0) / A."""
    s = System("gas_spring")
    s.add("wall", Fixed())
    s.add("cyl", HydraulicCylinder(R_p=R))
    s.add("gas", AdiabaticGasChamber(p0=P0, V0=V0))
    s.add("piston", Mass(m=0.5))
    s.add("load", ConstantForce(F=-LOAD))
    for a, b in (("wall.flange", "cyl.flange_a"), ("cyl.flange_b", "piston.flange_a"),
                 ("cyl.port", "gas.port"), ("load.flange", "piston.flange_b")):
        s.connect(a, b)
    s.initial(steady=["piston"], free=["gas.V"], equations=["gas.V = gas.V0 + pi * cyl.R_p**2 * piston.s"])
    return s


def gas_rest(p0: float) -> float:
    return V0 * ((p0 * AREA / LOAD) ** (1 / 1.4) - 1.0) / AREA


def test_a_preloaded_spring_and_a_gas_spring_start_at_their_closed_form_rests():
    """x0 = L0 + F / K and the gas spring's p A = LOAD, with d x0 / dp by the
    rootfinder's implicit derivative; the steady rows of f_ode vanish to rounding."""
    model = spring_mass(steady=["mass"]).compile()
    p = model.parameter_vector()
    x0 = np.asarray(model.f_x0(p)).ravel()
    assert x0 == pytest.approx([L0 + F / K, 0.0], abs=1e-15)
    assert np.max(np.abs(np.asarray(model.f_ode(0.0, x0, model.f_z0(p), p, model.no_events())))) <= 1e-14
    P = ca.MX.sym("p", p.size)
    J = np.asarray(ca.Function("j", [P], [ca.jacobian(model.f_x0(P), P)])(p))[0]
    col = model.parameter_names.index
    assert J[col("push.F")] == pytest.approx(1 / K, rel=1e-13)
    assert J[col("spring.c")] == pytest.approx(-F / K ** 2, rel=1e-13)
    assert J[col("spring.s_rel0")] == pytest.approx(1.0, rel=1e-13)
    gas = gas_spring().compile()
    x = dict(zip(gas.state_names, gas.initial_state()))
    assert x["piston.s"] == pytest.approx(gas_rest(P0), rel=1e-13)
    assert x["gas.V"] == pytest.approx(V0 + AREA * gas_rest(P0), rel=1e-14)
    assert x["piston.v"] == 0.0


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_metrics_of_a_start_that_moves_with_the_parameters_match_their_closed_forms(method):
    """d/dp of initial, final and max of the position where the preload, the stiffness and
    the rest length move the start: max = L0 + (F + 2 dF) / K (the 5 N step overshoots
    twice its static deflection), final = L0 + F/K + dF/K (1 - cos w (t - 0.2)); the gas
    spring's start d s0 / d p0 = V / (1.4 p0 A) and its initial pressure LOAD / A."""
    model = spring_mass(steady=["mass"]).compile()
    metrics = {"x0": {"initial": "mass.s"}, "x_max": {"max": "mass.s"}, "x_end": {"final": "mass.s"}}
    g = model.sensitivities(metrics=metrics, wrt=["push.F", "spring.c", "spring.s_rel0", "mass.m"],
                            t_end=1.0, method=method, **TIGHT).gradient
    w, m, T = np.sqrt(K / 2.0), 2.0, 0.8
    assert g["x0"]["push.F"] == pytest.approx(1 / K, rel=1e-10)
    assert g["x0"]["spring.c"] == pytest.approx(-F / K ** 2, rel=1e-10)
    assert abs(g["x0"]["mass.m"]) <= 1e-15
    assert g["x_max"]["spring.c"] == pytest.approx(-(F + 10.0) / K ** 2, rel=1e-8)
    assert g["x_max"]["spring.s_rel0"] == pytest.approx(1.0, rel=1e-10)
    # final: d/dm of dF/K (1 - cos(sqrt(K/m) T)) = -dF/K sin(w T) w T / (2 m)
    assert g["x_end"]["mass.m"] == pytest.approx(-5.0 / K * np.sin(w * T) * w * T / (2 * m), rel=1e-7)
    gas = gas_spring().compile()
    metrics = {"s0": {"initial": "piston.s"}, "p_start": {"initial": "gas.port.p"}, "s_end": {"final": "piston.s"}}
    g = gas.sensitivities(metrics=metrics, wrt=["gas.p0", "load.F"], t_end=0.2, method=method, **TIGHT).gradient
    V = V0 + AREA * gas_rest(P0)
    assert g["s0"]["gas.p0"] == pytest.approx(V / (1.4 * P0 * AREA), rel=1e-10)
    assert g["s_end"]["gas.p0"] == pytest.approx(V / (1.4 * P0 * AREA), rel=1e-8)
    assert g["p_start"]["load.F"] == pytest.approx(-1 / AREA, rel=1e-12)
    assert abs(g["p_start"]["gas.p0"]) <= 1e-12


A, D, V_C, TRIGGER, DEAD, M = 5.0, 9.0, 1.0, 0.3, 0.07, 2.0


def driven_mass() -> System:
    """A 2 kg mass rigidly on the trapezoidal drive (triggered at 0.3 s): its reaction
    force is m a(t) of the profile."""
    s = System("driven")
    s.add("trigger", Constant(k=TRIGGER))
    s.add("drive", TrapezoidalDrive(a=A, d=D, v_cruise=V_C, dead_time=DEAD))
    s.add("mass", Mass(m=M))
    s.connect("trigger.y", "drive.trigger")
    s.connect("drive.flange", "mass.flange_a")
    return s


def test_a_body_driven_rigidly_takes_the_phase_that_starts_at_each_kink():
    """At the drive's time events (end of the acceleration, braking, stop) the sample is
    the right limit, as for every ODE's sample at a time event: m a = 0, -m d, 0. The
    velocity's fmin(a t, v_c) gave m a / 2 = 5 N at the end of the acceleration (its
    derivative at the tie), and the stop's test on tau = t - t_brake rounded to the
    braking side (-18 N)."""
    t1, t_brake = V_C / A, TRIGGER + DEAD
    t_stop = t_brake + V_C / D
    t_eval = np.sort([0.0, 0.1, 0.15, t1, 0.3, t_brake, 0.42, t_stop, 0.55, 0.6])
    r = driven_mass().compile().simulate(t_end=0.6, t_eval=t_eval, **TIGHT)
    a = np.where(r.t < t1, A, np.where(r.t < t_brake, 0.0, np.where(r.t < t_stop, -D, 0.0))) * (r.t > 0)
    assert np.max(np.abs(r["mass.flange_a.f"] - M * a)) <= 1e-12
    for t, force in ((t1, 0.0), (t_brake, -M * D), (t_stop, 0.0)):
        assert r["mass.flange_a.f"][np.flatnonzero(r.t == t)[0]] == pytest.approx(force, abs=1e-12)


def rod_pair(**initial) -> System:
    """wall - spring - m1 = rod = m2 - 3 N: m2's position is merged into m1's, its velocity
    demoted by the index reduction."""
    s = System("rod")
    s.add("wall", Fixed())
    s.add("k", Spring(c=10.0))
    s.add("m1", Mass(m=1.0))
    s.add("rod", Rod(L=0.1))
    s.add("m2", Mass(m=2.0, s0=0.1))
    s.add("push", ConstantForce(F=3.0))
    for a, b in (("wall.flange", "k.flange_a"), ("k.flange_b", "m1.flange_a"), ("m1.flange_b", "rod.flange_a"),
                 ("rod.flange_b", "m2.flange_a"), ("push.flange", "m2.flange_b")):
        s.connect(a, b)
    s.initial(**initial)
    return s


def position_driven(**initial) -> System:
    s = System("shaken")
    s.add("src", Position(function=lambda t: 0.1 * ca.sin(3 * t)))
    s.add("mass", Mass(m=2.0))
    s.connect("src.flange", "mass.flange_a")
    s.initial(**initial)
    return s


@pytest.mark.parametrize("build,initial,message", [
    (rod_pair, {"steady": ["m2"]}, r"steady 'm2': no state under this path \(the compiler kept none of its "
                                   r"states: 'm2\.s' is joined rigidly to 'm1\.s'.*'m2\.v' is an algebraic "
                                   r"variable after index reduction.*make the component whose states are kept steady"),
    (rod_pair, {"free": ["m2.s"], "equations": ["m2.s = 0.3"]},
     r"free 'm2\.s' is joined rigidly to 'm1\.s'.*release 'm1\.s' instead \(an initial equation may still name 'm2\.s'\)"),
    (rod_pair, {"steady": "all", "guess": {"m2.s": 0.2}}, r"guess 'm2\.s' is joined rigidly to 'm1\.s'"),
    (position_driven, {"steady": ["mass"]}, r"'mass\.s' is fixed by the model \(a position source"),
    (position_driven, {"free": ["mass.s"], "equations": ["mass.s = 0"]},
     r"free 'mass\.s' is fixed by the model.*drop it from the initial section"),
])
def test_a_state_the_compiler_did_not_keep_is_named_with_what_to_release_instead(build, initial, message):
    """steady / free / guess on a body whose states were merged into another's, demoted by
    the index reduction or fixed by a source: the error says so (it said "no state under
    this path" and "'m2.s' is not a state. Did you mean 'm1.s'?")."""
    with pytest.raises(InitializationError, match=message):
        build(**initial).compile()


def test_the_kept_state_released_instead_starts_the_rod_pair_at_its_closed_form_rest():
    """What the error says to do works: steady on m1 (the state kept), and an initial
    equation of m2's merged position with m1.s released."""
    x0 = rod_pair(steady=["m1"]).compile().initial_state()
    assert x0 == pytest.approx([3.0 / 10.0, 0.0], abs=1e-14)
    x0 = rod_pair(free=["m1.s"], equations=["m2.s = 0.3"]).compile().initial_state()
    assert x0[0] == pytest.approx(0.2, abs=1e-15)


SPRING_MASS_YAML = """
name: spring_mass
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: 400 N/m, s_rel0: 0.1 m}
  mass: {type: Mass, m: 2 kg, s0: 0.5 m}
  push: {type: ConstantForce, F: 20 N}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, mass.flange_a]
  - [push.flange, mass.flange_b]
initial:
  INITIAL
"""


@pytest.mark.parametrize("initial,message", [
    ("steady: [mass]\n  equations: ['spring.f = 20']", "over-specified"),
    ("free: [mass.s, mass.v]\n  equations: ['der(mass.v) = 0']", "under-specified.*no equation determines mass.v"),
])
def test_an_initial_section_that_counts_wrong_is_reported_at_its_line(initial, message):
    """An over- or under-specified initialization of a file is an error at its initial
    section, as the command line reports it (it was reported at line 1 of the file)."""
    from cedecouple.io.yamlio import loads, locate_error
    system = loads(SPRING_MASS_YAML.replace("INITIAL", initial))
    with pytest.raises(InitializationError) as err:
        system.compile()
    assert re.search(rf":13: initial: initialization {message}", str(locate_error(system, err.value)))
    assert loads(SPRING_MASS_YAML.replace("INITIAL", "steady: [mass]")).compile().initial_state() == \
        pytest.approx([0.15, 0.0], abs=1e-15)
