"""The paper models against hand calculations: every force along the simulated
trajectories is recomputed from the paper's equations (1)-(14) with the tables' numbers
written out here (not read from the library), and the extrema and initial states are
compared with their closed forms."""

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

import cedecouple
from cedecouple import System
from cedecouple.io.yamlio import simulation_options
from cedecouple.library import ChevronSpring, Fixed, Mass, Position

PAPER = Path(__file__).resolve().parent.parent / "models" / "paper"
A_P = math.pi * 0.020 ** 2          # piston area, R_p = 20 mm (Table IV)
P10, V_G0, KAPPA = 1000.0, 7.63e-5, 1.4
C_V = 16875.0                        # Table IV's C, coefficient of the squared velocity
K_B, L0, H, MU, C1 = 490.0, 0.062, 0.05, 0.12, 0.0235
# (k_c, chi_c, k_be, chi_be, k_fe, c_fe): Table III (small object), Table VII (obstacle)
CONTACTS = {"small_object": (0.6e6, 1.35e6, 1e6, 3.5e6, 1e6, 200.0),
            "fixed_obstacle": (0.6e5, 9e4, 2.25e6, 3.15e7, 2.25e6, 235.0)}
# (a_c, d_c, v_c): Tables I and VI
DRIVE = {"small_object": (5.0, 9.0, 1.0), "fixed_obstacle": (1.0, 2.0, 0.25)}


def run(name, **params):
    system = cedecouple.load(PAPER / f"{name}.yaml")
    return system.compile().simulate(params=params or None, **simulation_options(system))


def close(actual, expected, rtol):
    actual, expected = np.asarray(actual, float), np.asarray(expected, float)
    scale = max(float(np.max(np.abs(expected))), 1e-300)
    assert float(np.max(np.abs(actual - expected))) <= rtol * scale


def hunt_crossley(d, d_dot, k, chi):
    dp = np.maximum(d, 0.0)
    return np.where(d > 0, np.maximum(0.0, dp ** 1.5 * (k + chi * d_dot)), 0.0)


def kelvin_voigt(d, d_dot, k, c):
    return np.where(d > 0, np.maximum(0.0, k * d + c * d_dot), 0.0)


def check_contacts(r, scenario, v_r, v_t, stroke_len):
    k_c, chi_c, k_be, chi_be, k_fe, c_fe = CONTACTS[scenario]
    x_t, x_r = r["effector.gripper.s"], r["robot.flange.s"]
    v_p = r["object.v"] if scenario == "small_object" else 0.0 * v_t
    x_p = r["object.s"] if scenario == "small_object" else 0.2 + 0.0 * x_t
    close(r["contact.F"], hunt_crossley(x_t - x_p, v_t - v_p, k_c, chi_c), 1e-9)
    close(r["effector.forward_stop.F"], kelvin_voigt(x_t - x_r, v_t - v_r, k_fe, c_fe), 1e-9)
    F_be = hunt_crossley(x_r - x_t - stroke_len, v_r - v_t, k_be, chi_be)
    close(r["effector.back_stop.F"], F_be, 1e-9)
    return r["contact.F"], r["effector.forward_stop.F"], F_be


def check_drive_and_robot(r, scenario, dead_time):
    a, d, v_c = DRIVE[scenario]
    t, v_cmd, x_c = r.t, r["robot.commanded_velocity"], r["robot.drive.flange.s"]
    t_b = r.metrics["detection_time"] + dead_time
    accel, cruise = t < v_c / a, (t > v_c / a) & (t < t_b)
    close(v_cmd[accel], a * t[accel], 1e-12)
    close(x_c[accel], 0.5 * a * t[accel] ** 2, 1e-12)
    close(v_cmd[cruise], v_c, 1e-12)
    close(x_c[cruise], v_c ** 2 / (2 * a) + v_c * (t[cruise] - v_c / a), 1e-12)
    braking, held = (t > t_b) & (t < t_b + v_c / d), t > t_b + v_c / d
    assert braking.sum() > 10 and held.sum() > 10
    close(v_cmd[braking], v_c - d * (t[braking] - t_b), 1e-9)
    assert float(np.max(np.abs(v_cmd[held]))) <= 1e-12
    x_stop = v_c ** 2 / (2 * a) + v_c * (t_b - v_c / a) + v_c ** 2 / (2 * d)
    close(x_c[held], x_stop, 1e-12)
    # eq. (8): m_r x_r'' = c_r (x_c' - x_r') + k_r (x_c - x_r) + F_r
    v_r, x_r = r["robot.flange.v"], r["robot.flange.s"]
    rhs = 64.7 * (v_cmd - v_r) + 2.19e5 * (x_c - x_r) + r["robot.flange.f"]
    close(5.2 * r["robot.flange.a"], rhs, 1e-9)


@pytest.mark.parametrize("scenario", ["small_object", "fixed_obstacle"])
@pytest.mark.parametrize("dead_time", [0.07, 0.01])
def test_hydraulic_model_follows_eqs_1_to_9(scenario, dead_time):
    r = run(f"hydraulic_{scenario}", dead_time=dead_time)
    v_r, v_t = r["robot.flange.v"], r["effector.gripper.v"]
    stroke = r["robot.flange.s"] - r["effector.gripper.s"]
    close(r["effector.stroke"], stroke, 1e-12)
    # eq. (1), adiabatic: the gas volume shrinks by A_p times the push-back
    p1 = P10 * (V_G0 / (V_G0 - A_P * stroke)) ** KAPPA
    close(r["effector.gas_pressure"], p1, 1e-9)
    # eqs. (2)-(3): dp = C (x_r' - x_t') |x_r' - x_t'|, the oil flowing out while the robot is faster
    u = v_r - v_t
    dp = C_V * u * np.abs(u)
    close(r["effector.oil_pressure"] - r["effector.gas_pressure"], dp, 1e-9)
    close(r["effector.orifice.q"], A_P * u, 1e-12)
    F_c, F_fe, F_be = check_contacts(r, scenario, v_r, v_t, 0.023)
    F_f = 0.5 * (v_t - v_r)  # eq. (5), d = 0
    # eq. (4): the back stop pushes the gripper forward (+x), the forward stop back
    close(0.048 * r["effector.gripper.a"], (p1 + dp) * A_P - F_c - F_f - F_fe + F_be, 1e-9)
    # eq. (7): the force on the robot (in the equations' sign)
    close(r["robot.flange.f"], -(p1 + dp) * A_P + F_f + F_fe - F_be, 1e-9)
    # the peak gas pressure is the gas law at the largest stroke
    p_max = P10 * (V_G0 / (V_G0 - A_P * r.metrics["max_stroke"])) ** KAPPA
    assert r.metrics["peak_gas_pressure"] == pytest.approx(p_max, rel=1e-9)
    check_drive_and_robot(r, scenario, dead_time)


@pytest.mark.parametrize("scenario", ["small_object", "fixed_obstacle"])
@pytest.mark.parametrize("dead_time", [0.07, 0.01])
def test_bistable_model_follows_eqs_10_to_14(scenario, dead_time):
    r = run(f"bistable_{scenario}", dead_time=dead_time)
    v_r, v_t = r["robot.flange.v"], r["effector.gripper.v"]
    x = r["effector.gripper.s"] - r["robot.flange.s"] + C1  # x = C1 on the forward stop
    close(r["effector.slider_x"], x, 1e-12)
    L = np.sqrt(H ** 2 + x ** 2)
    F_b = -K_B * (L0 - L) * x / L                          # eq. (10)-(11), N = 1
    close(r["effector.chevron.f"], F_b, 1e-9)
    F_g = MU * np.abs(K_B * (L0 - L) * H / L) * np.tanh((v_t - v_r) / 1e-3)
    F_c, F_fe, F_be = check_contacts(r, scenario, v_r, v_t, 2 * C1)
    # eq. (13) and eq. (12), with the guide friction of NOTES (on the slider: -F_g)
    close(0.048 * r["effector.gripper.a"], -F_b - F_c - F_fe + F_be - F_g, 1e-9)
    close(r["robot.flange.f"], F_b + F_fe - F_be + F_g, 1e-9)
    if scenario == "small_object":
        close(0.246 * r["object.a"], F_c, 1e-9)            # eq. (14)
    check_drive_and_robot(r, scenario, dead_time)


@pytest.mark.parametrize("name, k_fe", [("hydraulic_small_object", 1e6),
                                        ("hydraulic_fixed_obstacle", 2.25e6)])
def test_hydraulic_rest_state_and_sensor(name, k_fe):
    """At rest the gas preload p10 A_p presses the gripper on the forward stop (k_fe d0 =
    p1 A_p, with p1 a hair below p10 since the gas expands by A_p d0); the sensor fires
    at 1.5 mm of push-back; the force on the robot is zero at t = 0."""
    r = run(name, gas_preload="2 kPa")
    d0 = 2000.0 * A_P / k_fe
    d0 = d0 * (1 + A_P * d0 / V_G0) ** -KAPPA  # one fixed-point step: converged to 1e-9
    assert r["effector.forward_stop.d"][0] == pytest.approx(d0, rel=1e-8)
    assert abs(r["robot.flange.f"][0]) < 1e-9
    t_det = r.metrics["detection_time"]
    assert np.interp(t_det, r.t, r["effector.stroke"]) == pytest.approx(1.5e-3, rel=1e-6)
    assert r["effector.sensor.fired_at.u"][-1] == pytest.approx(t_det, abs=1e-12)


@pytest.mark.parametrize("R_o", [0.004, 0.012])
def test_orifice_radius_scales_the_pressure_drop_as_the_fourth_power(R_o):
    """dp = rho / (2 A_o^2) Q|Q|: with R_o the coefficient of the squared relative
    velocity is 16875 (8 mm / R_o)^4."""
    r = run("hydraulic_small_object", orifice_radius=R_o)
    u = r["robot.flange.v"] - r["effector.gripper.v"]
    dp = C_V * (0.008 / R_o) ** 4 * u * np.abs(u)
    close(r["effector.oil_pressure"] - r["effector.gas_pressure"], dp, 1e-9)


def test_bistable_rest_state_and_sensor():
    r = run("bistable_small_object")
    L = math.hypot(H, C1)
    F_s = K_B * (L0 - L) * C1 / L                          # 1.40747 N on the slider, +x
    assert F_s == pytest.approx(1.40747, rel=1e-5)
    # the stop's compression shifts x by 1.4 um: the spring force there is F_s to 1e-4
    assert r["effector.forward_stop.d"][0] == pytest.approx(F_s / 1e6, rel=1e-4)
    assert abs(r["robot.flange.f"][0]) < 1e-9
    t_det = r.metrics["detection_time"]
    assert np.interp(t_det, r.t, r["effector.slider_x"]) == pytest.approx(C1 - 1.5e-3, rel=1e-7)


def test_chevron_force_extremum_closed_form():
    """|F_b| = k_b x (L0 / L - 1) is largest where L^3 = L0 H^2: x* = 19.634 mm,
    F* = 1.48352 N (inside the forward half-stroke C1); the compiled spring there and
    1 mm either side."""
    L_star = (L0 * H ** 2) ** (1 / 3)
    x_star = math.sqrt(L_star ** 2 - H ** 2)
    F_star = K_B * x_star * (L0 / L_star - 1)
    assert (x_star, F_star) == pytest.approx((0.0196342, 1.483519), rel=1e-5)
    xs = [x_star - 1e-3, x_star, x_star + 1e-3]
    s = System("extremum")
    s.add("housing", Fixed(s0=0.1))
    s.add("spring", ChevronSpring(x_offset=-C1))
    s.add("slider", Position(function=lambda t: 0.1 - C1 + xs[0] + 1e-3 * t))
    s.add("dummy", Mass())  # a model needs a state to be simulated
    s.connect("housing.flange", "spring.flange_a")
    s.connect("spring.flange_b", "slider.flange")
    r = s.compile().simulate(t_eval=[0.0, 1.0, 2.0], rtol=1e-10, atol=1e-12)
    f = r["spring.f"]
    assert f[1] == pytest.approx(-F_star, rel=1e-12)
    assert abs(f[0]) < F_star and abs(f[2]) < F_star
    # the curvature at the extremum: F'' = -3 k_b L0 H^2 x* / L*^5 (for -F_b)
    curv = 3 * K_B * L0 * H ** 2 * x_star / L_star ** 5
    assert (f[0] + f[2] - 2 * f[1]) / 1e-6 == pytest.approx(curv, rel=1e-3)


def test_bistable_push_on_the_robot_before_any_end_stop_impact():
    """Obstacle, 10 ms: the slider slides back from C1 to 2.8 mm without reaching the
    back stop, so the largest push is max over x of k_b (L0 / L - 1)(x + mu H) (spring
    plus guide friction at full slip): 1.96199 N at x = 17.45 mm."""
    def push(x):
        return K_B * (L0 / math.hypot(H, x) - 1) * (x + MU * H)
    best = minimize_scalar(lambda x: -push(x), bounds=(0.0, C1), method="bounded",
                           options={"xatol": 1e-12})
    assert best.x == pytest.approx(0.0174465, rel=1e-4)
    r = run("bistable_fixed_obstacle", dead_time=0.01)
    assert r.metrics["min_slider_x"] < best.x
    assert r.metrics["peak_push_force"] == pytest.approx(push(best.x), rel=1e-5)


def hydraulic_energy_terms(r):
    """(drive work, stored energy change, dissipated energy) [J] along a run of
    hydraulic_small_object, each recomputed from the paper's laws: kinetic energy of the
    three bodies, the robot spring, the contacts' elastic energies (k d^2.5 / 2.5,
    k d^2 / 2) and the gas's p0 V0^k (V^(1-k) - V(0)^(1-k)) / (k - 1); dissipation in
    c_r, the orifice (K |q|^3), the piston friction (b v_rel^2) and the contacts (the
    work of their forces beyond their elastic energies)."""
    from scipy.integrate import cumulative_trapezoid

    def integral(y):
        return cumulative_trapezoid(y, r.t, initial=0.0)

    k_c, chi_c, k_be, chi_be, k_fe, _ = CONTACTS["small_object"]
    v_r, v_t, v_p = r["robot.flange.v"], r["effector.gripper.v"], r["object.v"]
    stretch, slip = r["robot.drive.flange.s"] - r["robot.flange.s"], r["robot.drive.flange.v"] - v_r
    work = integral((2.19e5 * stretch + 64.7 * slip) * r["robot.drive.flange.v"])
    V = r["effector.gas.V"]
    stored = (0.5 * (5.2 * v_r ** 2 + 0.048 * v_t ** 2 + 0.246 * v_p ** 2) + 0.5 * 2.19e5 * stretch ** 2
              + P10 * V_G0 ** KAPPA / (KAPPA - 1) * (V ** (1 - KAPPA) - V[0] ** (1 - KAPPA)))
    K_o = 864.0 / (2 * (math.pi * 0.008 ** 2) ** 2)
    lost = integral(64.7 * slip ** 2 + K_o * np.abs(r["effector.orifice.q"]) ** 3 + 0.5 * (v_t - v_r) ** 2)
    for name, elastic in [("contact", lambda d: k_c * d ** 2.5 / 2.5),
                          ("effector.back_stop", lambda d: k_be * d ** 2.5 / 2.5),
                          ("effector.forward_stop", lambda d: 0.5 * k_fe * d ** 2)]:
        U = elastic(np.maximum(r[f"{name}.d"], 0.0))
        rate = r[f"{name}.flange_a.v"] - r[f"{name}.flange_b.v"]
        stored = stored + U
        lost = lost + integral(r[f"{name}.F"] * rate) - (U - U[0])
    return work, stored - stored[0], lost


def test_hydraulic_small_object_energy_balance_closes():
    """Drive work = stored energy + dissipation along the whole run (rtol 1e-11, 10 us
    output): the balance closes to 1.8e-6 of the drive's work, the trapezoid rule's error
    on the output grid (1e-7 with 2.5 us output); the piston friction alone dissipates
    1.7e-2 of it, so a term wrong by 2e-4 of itself would show. Nothing creates energy."""
    system = cedecouple.load(PAPER / "hydraulic_small_object.yaml")
    r = system.compile().simulate(t_end=0.55, n_out=55001, rtol=1e-11, atol=1e-13)
    work, stored, lost = hydraulic_energy_terms(r)
    assert 0.0 < lost[-1] < work[-1]  # the drive's work partly dissipated, partly still stored
    assert np.max(np.abs(work - stored - lost)) < 3e-6 * work[-1]
    assert np.min(np.diff(lost)) > -1e-12  # nothing creates energy
