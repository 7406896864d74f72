"""Shared by the benchmarks: the paper's four models and hand-written baselines.

* :func:`cedecouple_model` builds one of the four paper models (hydraulic / bi-stable
  effector x small object / fixed obstacle) with the Python API and compiles it.
* :class:`ScipyBaseline` and :class:`CasadiBaseline` are the small-object models written
  by hand, the way a researcher would without cedecouple: the same equations (docs/modelling.md,
  the component docstrings of the library), one right-hand side, the sensor as an event,
  a restart with the braking profile once it fires.
* :func:`metrics_from_states` and :func:`cedecouple_metrics` reduce a run to the six
  quantities the benchmarks compare.

This module is imported by the benchmark scripts (``python benchmarks/<script>.py``); it
is not a benchmark itself.
"""

from __future__ import annotations

import math
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "examples"))

import casadi as ca  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

# ------------------------------------------------------------------- parameters (SI)
ROBOT = dict(m_r=5.2, k_r=2.19e5, c_r=64.7)
SMALL_OBJECT = dict(a=5.0, d=9.0, v_c=1.0, x_p0=0.2, m_p=0.246, m_t=0.048,
                    k_c=0.6e6, chi_c=1.35e6, k_be=1e6, chi_be=3.5e6, k_fe=1e6, c_fe=200.0)
FIXED_OBSTACLE = dict(a=1.0, d=2.0, v_c=0.25, x_p0=0.2, m_t=0.048,    # Tables VI and VII
                      k_c=0.6e5, chi_c=9e4, k_be=2.25e6, chi_be=3.15e7, k_fe=2.25e6, c_fe=235.0)
HYDRAULIC = dict(R_p=0.020, L=0.023, R_o=0.008, rho=864.0, Cd=1.0, V_g0=7.63e-5, p10=1000.0,
                 kappa=1.4, b=0.5)
BISTABLE = dict(N=1.0, k_b=490.0, L0=0.062, H=0.05, C1=0.0235, C=0.047, mu=0.12, v_s=1e-3)
SENSOR = 0.0015     # the sensor fires 1.5 mm behind the forward stop [m]
T_END = {"small_object": 0.55, "fixed_obstacle": 1.6}

KINDS = ("hydraulic", "bistable")
SCENARIOS = ("small_object", "fixed_obstacle")


# ------------------------------------------------------------------- cedecouple models
def fixed_obstacle_scenario(effector, dead_time=0.07):
    """The effector hits a fixed obstacle 0.2 m ahead: v_c 0.25, a 1, d 2 (Table VI),
    the contact and end-stop values of Table VII."""
    import cedecouple as cd
    from cedecouple.library import Fixed, HuntCrossleyContact
    from hydraulic_effector import robot
    fo = FIXED_OBSTACLE
    s = cd.System("fixed_obstacle")
    dt = s.parameter("dead_time", dead_time, unit="s", doc="reaction dead time")
    s.add("robot", robot(a=fo["a"], d=fo["d"], v_cruise=fo["v_c"]), params={"dead_time": dt})
    s.add("effector", effector, params={"forward_stop.k": fo["k_fe"], "forward_stop.c": fo["c_fe"],
                                        "back_stop.k": fo["k_be"], "back_stop.chi": fo["chi_be"]})
    s.add("obstacle", Fixed(s0=fo["x_p0"]))
    s.add("contact", HuntCrossleyContact(k=fo["k_c"], chi=fo["chi_c"]))
    s.connect("robot.flange", "effector.mount")
    s.connect("effector.detect", "robot.trigger")
    s.connect("effector.tool", "contact.flange_a")
    s.connect("contact.flange_b", "obstacle.flange")
    return s


def paper_system(kind: str, scenario: str, dead_time: float = 0.07):
    from bistable_effector import bistable_effector
    from hydraulic_effector import hydraulic_effector, small_object_scenario
    eff = hydraulic_effector() if kind == "hydraulic" else bistable_effector()
    if scenario == "small_object":
        return small_object_scenario(eff, dead_time)
    return fixed_obstacle_scenario(eff, dead_time)


def cedecouple_model(kind: str, scenario: str = "small_object", dead_time: float = 0.07, **compile_opts):
    return paper_system(kind, scenario, dead_time).compile(**compile_opts)


def cedecouple_metrics(r, kind: str) -> dict[str, float]:
    """The six compared quantities from a cedecouple Result."""
    on = r.is_sample  # the output samples, as the baselines have them (not the crossings' sides)
    push = -np.asarray(r["robot.mass.flange_b.f"])[on]  # force of the effector on the flange, push > 0
    out = {
        "t_det": r.events["effector.sensor.fired"],
        "peak_push": float(push.max()),
        "peak_pull": float(max(0.0, -push.min())),
        "max_stroke": float(-np.min(r["effector.stroke.s_rel.u"][on])),
        "v_object": float(r["object.v"][-1]) if "object.v" in r.values else float("nan"),
    }
    out["peak_gas"] = float(np.max(r["effector.gas.port.p"][on])) if kind == "hydraulic" else float("nan")
    return out


# ------------------------------------------------------------------- hand-written equations
# State vector of the hand-written models (the same for both effectors, the bi-stable one
# simply has no gas volume): x_r, v_r (robot flange), x_t, v_t (gripper), x_p, v_p (object)
# and, for the hydraulic effector, V (gas volume).

def drive(t, t_brake, a, d, v_c, if_else=None, fmin=None):
    """Commanded slider position and velocity: accelerate at a to v_c, cruise, brake at d
    from t_brake on and hold. Python floats (if_else None) or CasADi symbols."""
    t1 = v_c / a
    if if_else is None:
        if t <= 0:
            return 0.0, 0.0
        if t < t_brake:
            if t < t1:
                return 0.5 * a * t * t, a * t
            return 0.5 * a * t1 * t1 + v_c * (t - t1), v_c
        # braking: the state at t_brake, then constant deceleration
        if t_brake < t1:
            s_b, v_b = 0.5 * a * t_brake ** 2, a * t_brake
        else:
            s_b, v_b = 0.5 * a * t1 * t1 + v_c * (t_brake - t1), v_c
        tau = t - t_brake
        if tau < v_b / d:
            return s_b + v_b * tau - 0.5 * d * tau * tau, v_b - d * tau
        return s_b + 0.5 * v_b * v_b / d, 0.0

    def free(tt):
        return (if_else(tt < t1, 0.5 * a * tt ** 2, 0.5 * a * t1 ** 2 + v_c * (tt - t1)), fmin(a * tt, v_c))
    s_f, v_f = free(t)
    s_b, v_b = free(t_brake)
    tau = t - t_brake
    s_k = if_else(tau < v_b / d, s_b + v_b * tau - 0.5 * d * tau ** 2, s_b + 0.5 * v_b ** 2 / d)
    v_k = if_else(tau < v_b / d, v_b - d * tau, 0)
    s = if_else(t < t_brake, s_f, s_k)
    v = if_else(t < t_brake, v_f, v_k)
    return if_else(t > 0, s, 0), if_else(t > 0, v, 0)


class _Equations:
    """Right-hand side of the hand-written small-object models, in one place for numpy
    (math on floats) and CasADi (SX), so that both baselines integrate the same law."""

    def __init__(self, kind: str):
        self.kind = kind
        self.P = dict(ROBOT, **SMALL_OBJECT, **(HYDRAULIC if kind == "hydraulic" else BISTABLE))
        self.nx = 7 if kind == "hydraulic" else 6

    def forces(self, t, y, t_brake, ops):
        """(state derivative, force of the effector on the robot flange in +x, gas pressure)."""
        P = self.P
        if_else, fmax, fabs, sqrt, tanh, fmin = ops
        x_r, v_r, x_t, v_t, x_p, v_p = y[0], y[1], y[2], y[3], y[4], y[5]
        x_c, v_c = drive(t, t_brake, P["a"], P["d"], P["v_c"],
                         *((None, None) if if_else is None else (if_else, fmin)))
        # gripper-object contact (Hunt-Crossley, clamped so it never pulls)
        d_c = x_t - x_p
        dd_c = v_t - v_p
        F_c = self.hunt_crossley(d_c, dd_c, P["k_c"], P["chi_c"], ops)
        # forward end-stop (Kelvin-Voigt): gripper ahead of the flange
        d_f = x_t - x_r
        dd_f = v_t - v_r
        if if_else is None:
            F_fe = max(0.0, P["k_fe"] * d_f + P["c_fe"] * dd_f) if d_f > 0 else 0.0
        else:
            F_fe = if_else(d_f > 0, fmax(0, P["k_fe"] * fmax(d_f, 0) + P["c_fe"] * dd_f), 0)
        if self.kind == "hydraulic":
            A_p = math.pi * P["R_p"] ** 2
            A_o = math.pi * P["R_o"] ** 2
            K = P["rho"] / (2 * P["Cd"] ** 2 * A_o ** 2)
            V = y[6]
            Q = A_p * (v_r - v_t)                              # eq. (3)
            p1 = P["p10"] * (P["V_g0"] / V) ** P["kappa"]      # eq. (1)
            p_cyl = p1 + K * Q * fabs(Q)                       # eq. (2)
            F_f = P["b"] * (v_t - v_r)                         # eq. (5), d = 0
            d_b = (x_r - x_t) - P["L"]
            F_be = self.hunt_crossley(d_b, v_r - v_t, P["k_be"], P["chi_be"], ops)
            F_gripper = p_cyl * A_p - F_c - F_f - F_fe + F_be
            F_robot = -p_cyl * A_p + F_f + F_fe - F_be        # eq. (7)
            extra, p_gas = [-Q], p1
        else:
            x = (x_t - x_r) + P["C1"]                          # slider coordinate from neutral
            Ls = sqrt(P["H"] ** 2 + x * x)
            F_b = -P["N"] * P["k_b"] * (P["L0"] - Ls) * x / Ls  # eq. (10), on the housing
            F_n = P["N"] * P["k_b"] * (P["L0"] - Ls) * P["H"] / Ls
            F_f = P["mu"] * fabs(F_n) * tanh((v_t - v_r) / P["v_s"])
            d_b = (x_r - x_t) - P["C"]
            F_be = self.hunt_crossley(d_b, v_r - v_t, P["k_be"], P["chi_be"], ops)
            F_gripper = -F_b - F_f - F_fe + F_be - F_c
            F_robot = F_b + F_f + F_fe - F_be
            extra, p_gas = [], 0.0
        a_r = (P["k_r"] * (x_c - x_r) + P["c_r"] * (v_c - v_r) + F_robot) / P["m_r"]   # eq. (8)
        a_t = F_gripper / P["m_t"]                                                     # eq. (4)
        a_p = F_c / P["m_p"]                                                           # eq. (9)
        return [v_r, a_r, v_t, a_t, v_p, a_p] + extra, F_robot, p_gas

    @staticmethod
    def hunt_crossley(d, dd, k, chi, ops):
        if_else, fmax = ops[0], ops[1]
        if if_else is None:
            if d <= 0:
                return 0.0
            d15 = d * math.sqrt(d)
            return max(0.0, d15 * (k + chi * dd))
        d15 = if_else(d > 0, fmax(d, 1e-300) ** 1.5, 0)
        return fmax(0, d15 * (k + chi * dd))

    def x0(self):
        y = [0.0, 0.0, 0.0, 0.0, self.P["x_p0"], 0.0]
        return np.array(y + ([self.P["V_g0"]] if self.kind == "hydraulic" else []))


NUMPY_OPS = (None, max, abs, math.sqrt, math.tanh, min)
SX_OPS = (ca.if_else, ca.fmax, ca.fabs, ca.sqrt, ca.tanh, ca.fmin)


def metrics_from_outputs(t, Y, F_robot, p_gas, t_det, kind) -> dict[str, float]:
    """The six compared quantities from the states Y (rows: samples), the force of the
    effector on the robot flange (+x) and the gas pressure on the output grid."""
    push = -np.asarray(F_robot)
    return {
        "t_det": t_det,
        "peak_push": float(push.max()),
        "peak_pull": float(max(0.0, -push.min())),
        "max_stroke": float(np.max(Y[:, 0] - Y[:, 2])),
        "v_object": float(Y[-1, 5]),
        "peak_gas": float(np.max(p_gas)) if kind == "hydraulic" else float("nan"),
    }


class Budget(Exception):
    """The right-hand side was evaluated more often than allowed."""


# ------------------------------------------------------------------- scipy baseline
class ScipyBaseline:
    """solve_ivp on a numpy right-hand side; the sensor is a terminal event, after which
    the integration restarts from the event state with the braking profile. The force on
    the robot and the gas pressure are evaluated afterwards on the output grid.

    ``max_step`` is passed to solve_ivp; ``max_fev`` aborts a run (raises :class:`Budget`)
    after that many right-hand side evaluations."""

    def __init__(self, kind: str, dead_time: float = 0.07):
        self.eq = _Equations(kind)
        self.dead_time = dead_time

    def run(self, grid, method="LSODA", rtol=1e-8, atol=1e-10, max_step=np.inf, max_fev=None):
        eq = self.eq
        t_brake = [1e30]
        count = [0, 0.0]

        def rhs(t, y):
            count[0] += 1
            count[1] = t
            if max_fev is not None and count[0] > max_fev:
                raise Budget(f"{count[0] - 1} evaluations, t = {t:.6g} s reached")
            return eq.forces(t, y, t_brake[0], NUMPY_OPS)[0]

        def sensor(t, y):  # push-back of the gripper beyond 1.5 mm
            return (y[0] - y[2]) - SENSOR
        sensor.terminal = True
        sensor.direction = 1

        sol = solve_ivp(rhs, (grid[0], grid[-1]), eq.x0(), method=method, t_eval=grid,
                        events=sensor, rtol=rtol, atol=atol, max_step=max_step)
        T, Y = [sol.t], [sol.y.T]
        t_det = None
        if sol.status == 1:  # the sensor fired: restart with the braking profile
            t_det = float(sol.t_events[0][0])
            t_brake[0] = t_det + self.dead_time
            rest = grid[grid > t_det]
            sol2 = solve_ivp(rhs, (t_det, grid[-1]), sol.y_events[0][0], method=method,
                             t_eval=rest, rtol=rtol, atol=atol, max_step=max_step)
            T.append(sol2.t)
            Y.append(sol2.y.T)
        t_out, Y = np.concatenate(T), np.vstack(Y)
        if len(t_out) != len(grid):
            raise RuntimeError(f"solve_ivp ({method}) stopped early: {sol.message}")
        F, pg = np.zeros(len(t_out)), np.zeros(len(t_out))
        for k, (tk, yk) in enumerate(zip(t_out, Y)):
            _, F[k], pg[k] = eq.forces(float(tk), list(yk), t_brake[0], NUMPY_OPS)
        self.nfev = count[0]
        return metrics_from_outputs(t_out, Y, F, pg, t_det, eq.kind)


# ------------------------------------------------------------------- CasADi baseline
class CasadiBaseline:
    """The same equations as SX, integrated by CVODES on the output grid.

    The run is split at the drive's phase changes (end of the acceleration, start of
    braking, stop) and at the sensor event, so that no step straddles a kink. The sensor
    is checked on the output grid; its crossing is located by Brent's method on a
    time-scaled copy of the integrator (tau in [0, 1], t = t0 + tau T), and the
    integration restarts from the event state. With ``switches=True`` the first touch of
    the forward end-stop (where the Kelvin-Voigt force jumps by c d') is located and
    restarted from in the same way, as cedecouple does. Integrators are built once per
    (start, output times) and reused across runs; the force on the robot and the gas
    pressure come from one mapped CasADi function on the output grid."""

    def __init__(self, kind: str, dead_time: float = 0.07, rtol=1e-8, atol=1e-10, switches=False):
        eq = self.eq = _Equations(kind)
        self.dead_time = dead_time
        self.switches = switches
        x = ca.SX.sym("x", eq.nx)
        t = ca.SX.sym("t")
        tb = ca.SX.sym("t_brake")
        rhs, F_robot, p_gas = eq.forces(t, [x[i] for i in range(eq.nx)], tb, SX_OPS)
        ode = ca.vertcat(*rhs)
        self.dae = {"x": x, "t": t, "p": tb, "ode": ode}
        tau, t0, T = ca.SX.sym("tau"), ca.SX.sym("t0"), ca.SX.sym("T")
        self.bridge_dae = {"x": x, "t": tau, "p": ca.vertcat(tb, t0, T),
                           "ode": T * ca.substitute(ode, t, t0 + tau * T)}
        self.opts = {"reltol": rtol, "abstol": atol, "max_num_steps": 100000}
        self.bridge = ca.integrator("bridge", "cvodes", self.bridge_dae, 0.0, 1.0, self.opts)
        self.f_out = ca.Function("outputs", [t, x, tb], [ca.vertcat(F_robot, p_gas)])
        self.cache = {}
        self.maps = {}
        self.calls = 0

    def integrator(self, t0, tout):
        key = (t0, tuple(tout))
        F = self.cache.get(key)
        if F is None:
            F = self.cache[key] = ca.integrator("F", "cvodes", self.dae, t0, list(tout), self.opts)
        return F

    def conditions(self, X, fired):
        """Rows: sensor (> 0 once the gripper is 1.5 mm behind the stop), forward-stop
        penetration x_t - x_r (touch when it becomes > 0). X: states, one column each."""
        rows = [] if fired else [(X[0] - X[2]) - SENSOR]
        if self.switches:
            rows.append(X[2] - X[0])
        return np.array(rows)

    def run(self, grid):
        P = self.eq.P
        self.calls = 0
        X = np.zeros((len(grid), self.eq.nx))
        X[0] = x = self.eq.x0()
        t_det, t_brake = None, 1e30
        tc = float(grid[0])
        t_end = float(grid[-1])
        while tc < t_end:
            # next phase change of the drive
            kinks = [P["v_c"] / P["a"]]
            if t_det is not None:
                v_b = min(P["v_c"], P["a"] * t_brake)
                kinks += [t_brake, t_brake + v_b / P["d"]]
            kinks = [k for k in kinks if tc + 1e-12 < k < t_end - 1e-12]
            t_stop = min(kinks) if kinks else t_end
            idx = np.flatnonzero((grid > tc + 1e-13) & (grid < t_stop - 1e-13))
            tout = list(grid[idx]) + [t_stop]
            r = self.integrator(tc, tout)(x0=x, p=t_brake)
            self.calls += 1
            xs = np.asarray(r["xf"])
            g_start = self.conditions(x, t_det is not None)
            if len(g_start):
                G = self.conditions(xs, t_det is not None)
                G0 = np.column_stack([g_start, G[:, :-1]])
                cross = (G0 < 0) & (G >= 0)       # both conditions cross upward
                hit = np.flatnonzero(cross.any(axis=0))
                if hit.size:  # locate the crossing between two output points
                    j = int(hit[0])
                    X[idx[:j]] = xs[:, :j].T
                    ta, xa = (tc, x) if j == 0 else (tout[j - 1], xs[:, j - 1])
                    memo = {}

                    def state(T):
                        if T not in memo:
                            self.calls += 1
                            memo[T] = np.asarray(self.bridge(x0=xa, p=[t_brake, ta, T])["xf"]).ravel()
                        return memo[T]
                    best = None
                    for i in np.flatnonzero(cross[:, j]):
                        T = brentq(lambda T: self.conditions(state(T), t_det is not None)[i],
                                   0.0, tout[j] - ta, xtol=1e-13, rtol=1e-15, maxiter=200)
                        if self.conditions(state(T), t_det is not None)[i] <= 0:  # step past it
                            T = min(tout[j] - ta, T + 1e-13)
                        if best is None or T < best[0]:
                            best = (T, i)
                    T, i = best
                    x = state(T)
                    tc = ta + T
                    if t_det is None and i == 0:  # the sensor fired
                        t_det = tc
                        t_brake = t_det + self.dead_time
                    continue
            X[idx] = xs[:, :len(idx)].T
            x, tc = xs[:, -1], t_stop
            X[np.abs(grid - t_stop) < 1e-13] = x  # a phase change on an output point
        n = len(grid)
        fm = self.maps.get(n)
        if fm is None:
            fm = self.maps[n] = self.f_out.map(n)
        out = np.asarray(fm(grid[None, :], X.T, t_brake))
        return metrics_from_outputs(grid, X, out[0], out[1], t_det, self.eq.kind)


# ------------------------------------------------------------------- comparison
METRICS = ("t_det", "peak_push", "peak_pull", "max_stroke", "v_object", "peak_gas")
UNITS = {"t_det": "s", "peak_push": "N", "peak_pull": "N", "max_stroke": "m", "v_object": "m/s",
         "peak_gas": "Pa"}


def rel_dev(a, b):
    if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)):
        return 0.0 if (a is None and b is None) or (a is not None and b is not None
                                                    and not np.isfinite(a) and not np.isfinite(b)) else np.inf
    return abs(a - b) / max(abs(b), 1e-300)


def median_time(fn, repeats: int) -> tuple[float, list[float]]:
    import time
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), ts


# ------------------------------------------------------------------- sweeps
SWEEP_METRICS = {
    "v_object": {"final": "object.v"},
    "peak_gas": {"max": "effector.gas.port.p"},
    "t_det": {"event": "effector.sensor.fired"},
    "min_flange_force": {"min": "robot.mass.flange_b.f"},  # -(peak push on the robot)
}


def sweep_system():
    """The hydraulic small-object System with SWEEP_METRICS declared on it.

    A builder for Dask workers: defined in an importable module, it is pickled by
    reference, so every task of a worker sees the same function (and the worker's cache
    of compiled models, keyed on the builder, hits); a function of the benchmark script
    itself is pickled by value, a new object per task."""
    s = paper_system("hydraulic", "small_object", 0.07)
    s.metrics.update(SWEEP_METRICS)
    return s
