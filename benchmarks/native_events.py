"""CasADi 3.8's native zero-crossing events, measured against cedecouple's own event route.

CasADi 3.8.2's integrators take event indicators (``"zero"`` in the DAE: an event fires
where an indicator goes from > 0 to < 0) and a ``transition`` Function (``event_in``:
index, t, x, z, p, u -> ``event_out``: post_x, post_z) that sets the state after the
event. This script writes the hand-written hydraulic small-object model
(benchmarks/paper_models.py, ``_Equations``) as ONE integrator call over the whole run,
every restart of the hand-written baselines an indicator:

* the sensor (push-back of the gripper past 1.5 mm; latched: it fires once) sets an extra
  state, the braking time t_brake = t + dead_time (a transition cannot change p, so the
  drive's discrete switch is a state with zero derivative);
* the drive's phase changes (end of the acceleration, start and end of braking) are
  indicators of t (time events);
* the forward end-stop's first touches (x_t - x_r crossing zero upward, where the
  Kelvin-Voigt force jumps by c d'), an identity transition that counts them;
* optionally (``extrema``) located maxima: an indicator dq/dt for each peak metric q
  (push, pull, stroke, gas pressure) whose transition keeps the largest value in a held
  state, and the one-sided value just past every touch.

It prints (1) the six metrics against cedecouple at rtol 1e-11 (on-sample values as in
benchmarks/simulation_speed.py, and the located peaks against cedecouple's located
maxima), (2) CPU time ratios against the hand-written CasADi with and without the switch
restarts and against cedecouple, interleaved in one process, (3) the 0.3 ms Hunt-Crossley
contact between two output points 2 ms apart (found or not, its peak against the closed
form), (4) forward sensitivities through the events (``nfwd`` and ``ca.jacobian``)
against central differences.

Usage::

    python benchmarks/native_events.py            # full run (~1-2 min)
    python benchmarks/native_events.py --quick    # fewer repetitions (~30 s)
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import casadi as ca  # noqa: E402
from paper_models import (METRICS, SENSOR, SX_OPS, CasadiBaseline, _Equations,  # noqa: E402
                          cedecouple_metrics, cedecouple_model, metrics_from_outputs, rel_dev)

T_END, DT_OUT, RTOL, ATOL = 0.55, 1e-3, 1e-8, 1e-10
GRID = np.linspace(0.0, T_END, int(round(T_END / DT_OUT)) + 1)
DEAD_TIME = 0.07
NOT_FIRED = 1e30          # t_brake before the sensor fired [s]
PLUGINS = ("cvodes", "rosenbrock", "erk")
#: event location: CasADi's defaults are event_tol 1e-6 s, max_event_iter 3
TIGHT_EVENTS = {"event_tol": 1e-13, "max_event_iter": 60}
#: located metrics of cedecouple, by the names of paper_models.METRICS
LOCATED = {"peak_push": {"min": "robot.mass.flange_b.f"}, "peak_pull": {"max": "robot.mass.flange_b.f"},
           "max_stroke": {"min": "effector.stroke.s_rel.u"}, "peak_gas": {"max": "effector.gas.port.p"}}
LOCATED_SIGN = {"peak_push": -1.0, "peak_pull": 1.0, "max_stroke": -1.0, "peak_gas": 1.0}
PEAKS = ("peak_push", "peak_pull", "max_stroke", "peak_gas")


def load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def quietly(fn, *args, **kw):
    """fn(*args, **kw) with file descriptor 1 sent to /dev/null: CasADi prints its
    "Event support is experimental" warning, and the inputs of a failed integrator call,
    on stdout (CVODES's own messages go to stderr and are left there)."""
    fd = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        sys.stdout.flush()
        os.dup2(null, 1)
        return fn(*args, **kw)
    finally:
        os.dup2(fd, 1)
        os.close(null)
        os.close(fd)


def quiet_integrator(*args):
    """ca.integrator without its warning on stdout."""
    return quietly(ca.integrator, *args)


class NativeHydraulic:
    """The hand-written hydraulic small-object model as one CasADi integrator with native
    events (see the module docstring).

    State: the 7 of ``_Equations`` (x_r, v_r, x_t, v_t, x_p, v_p, V), then t_brake [s],
    the number of forward-stop touches, and with ``extrema`` the held maxima of push [N],
    pull [N], stroke [m] and gas pressure [Pa]. ``symbolic`` makes (R_o [m], p10 [Pa],
    dead_time [s]) the integrator's parameters instead of numbers written in."""

    N_PHYS = 7

    def __init__(self, plugin="cvodes", grid=GRID, rtol=RTOL, atol=ATOL, switches=True,
                 extrema=False, events=None, symbolic=False, nfwd=0, dead_time=DEAD_TIME):
        self.eq = eq = _Equations("hydraulic")
        self.plugin, self.extrema, self.switches = plugin, extrema, switches
        self.grid = np.asarray(grid, float)
        self.dead_time = dead_time
        p = ca.SX.sym("p", 3) if symbolic else ca.SX(0, 1)
        if symbolic:
            eq.P = dict(eq.P, R_o=p[0], p10=p[1])
        numbers = _Equations("hydraulic").P
        self.p_default = [numbers["R_o"], numbers["p10"], dead_time] if symbolic else []
        dt_sym = p[2] if symbolic else dead_time
        self.located = located = tuple(PEAKS if extrema is True else extrema or ())
        n_held = len(located)
        x = ca.SX.sym("x", self.N_PHYS + 2 + n_held)
        t = ca.SX.sym("t")
        tb = x[7]
        rhs, F_robot, p_gas = eq.forces(t, [x[i] for i in range(7)], tb, SX_OPS)
        ode = ca.vertcat(*rhs, ca.SX.zeros(2 + n_held))
        P = eq.P
        stroke = x[0] - x[2]
        fired = tb < 0.5 * NOT_FIRED
        v_b = ca.fmin(P["v_c"], P["a"] * tb)
        zero = [ca.if_else(fired, 1.0, SENSOR - stroke),            # 0: the sensor (once)
                P["v_c"] / P["a"] - t,                               # 1: end of acceleration
                tb - t,                                              # 2: braking starts
                tb + v_b / P["d"] - t]                               # 3: braking ends
        if switches:
            zero.append(x[0] - x[2])                                 # 4: forward-stop touch
        # one-sided force just past a touch: the Kelvin-Voigt term switched on
        d_f, dd_f = x[2] - x[0], x[3] - x[1]
        F_fe = ca.if_else(d_f > 0, ca.fmax(0, P["k_fe"] * ca.fmax(d_f, 0) + P["c_fe"] * dd_f), 0)
        F_robot_on = F_robot - F_fe + ca.fmax(0, P["k_fe"] * ca.fmax(d_f, 0) + P["c_fe"] * dd_f)
        quantity = dict(zip(PEAKS, [-F_robot, F_robot, stroke, p_gas]))
        after_touch = dict(zip(PEAKS, [-F_robot_on, F_robot_on, stroke, p_gas]))
        for name in located:   # dq/dt > 0 rising, < 0 falling: fires at every local max
            q = quantity[name]
            zero.append(ca.jtimes(q, x, ode) + ca.jacobian(q, t))
        idx = ca.SX.sym("index")
        post = [x[i] for i in range(7)]
        post.append(ca.if_else(idx == 0, t + dt_sym, tb))
        post.append(x[8] + (idx == 4) if switches else x[8])
        for k, name in enumerate(located):
            held = ca.fmax(x[9 + k], quantity[name])
            if switches:
                held = ca.if_else(idx == 4, ca.fmax(held, after_touch[name]), held)
            post.append(held)
        empty = ca.SX(0, 1)
        self.transition = ca.Function("transition", [idx, t, x, empty, p, empty],
                                      [ca.vertcat(*post), empty], ca.event_in(), ca.event_out())
        self.dae = {"x": x, "t": t, "p": p, "ode": ode, "zero": ca.vertcat(*zero)}
        self.p_sym = p
        opts = {"transition": self.transition, "reltol": rtol, "abstol": atol, "max_events": 100000,
                "max_num_steps": 100000}
        if events:
            opts.update(events)
        if nfwd:
            opts["nfwd"] = nfwd
        self.opts = opts
        self.F = quiet_integrator("native", plugin, self.dae, float(self.grid[0]), list(self.grid[1:]), opts)
        self.f_out = ca.Function("outputs", [t, x, p], [ca.vertcat(F_robot, p_gas)]).map(len(self.grid))
        x0 = list(_Equations("hydraulic").x0()) + [NOT_FIRED, 0.0] + [-NOT_FIRED] * n_held
        self.x0 = np.array(x0)

    def states(self, p=None):
        """States on the grid (rows: samples, the initial state first)."""
        pv = self.p_default if p is None else p
        xf = np.asarray(self.F(x0=self.x0, p=pv)["xf"])
        return np.vstack([self.x0, xf.T])

    def run(self, p=None):
        """The six metrics of paper_models.METRICS from the samples, plus ``touches``,
        ``events`` (CasADi's count where it reports one) and, with ``extrema``,
        ``located_<metric>``: max of the held value and the samples."""
        pv = self.p_default if p is None else p
        X = self.states(pv)
        out = np.asarray(self.f_out(self.grid[None, :], X.T, pv))
        t_brake = X[-1, 7]
        dead = pv[2] if len(pv) else self.dead_time
        t_det = None if t_brake >= 0.5 * NOT_FIRED else float(t_brake - dead)
        m = metrics_from_outputs(self.grid, X, out[0], out[1], t_det, "hydraulic")
        m["touches"] = int(round(X[-1, 8]))
        m["events"] = self.F.stats().get("n_events")
        for k, name in enumerate(self.located):
                m["located_" + name] = max(float(X[-1, 9 + k]), m[name])
        return m


# ----------------------------------------------------------------------------- 1. agreement
def reference(rtol=1e-11, atol=1e-13):
    """cedecouple at rtol 1e-11: on-sample metrics and its located maxima."""
    model = cedecouple_model("hydraulic")
    r = model.simulate(t_eval=GRID, rtol=rtol, atol=atol, metrics=LOCATED)
    ref = cedecouple_metrics(r, "hydraulic")
    for name in PEAKS:
        ref["located_" + name] = LOCATED_SIGN[name] * r.metrics[name]
    ref["touches"] = r.stats["switches"]
    return model, ref


#: the variants of section 1: name -> NativeHydraulic keywords
VARIANTS = {f"{p}, {label}": dict(plugin=p, events=ev) for p in PLUGINS
            for label, ev in (("default events", None), ("tight events", TIGHT_EVENTS))}
VARIANTS.update({f"{p}, tight, peaks (no push)": dict(plugin=p, events=TIGHT_EVENTS,
                                                       extrema=("peak_pull", "max_stroke", "peak_gas"))
                 for p in PLUGINS[1:]})
VARIANTS.update({f"{p}, tight, push peak": dict(plugin=p, events=TIGHT_EVENTS, extrema=("peak_push",))
                 for p in PLUGINS[1:]})


def agreement(ref):
    """Metrics of every native variant against the reference; which work at all."""
    rows, failed = {}, {}
    for name, kw in VARIANTS.items():
        try:
            rows[name] = quietly(NativeHydraulic(**kw).run)
        except RuntimeError as err:
            failed[name] = str(err).strip().splitlines()[-1][:160]
    print(f"\n== 1. hydraulic small object, metrics (reference: cedecouple at rtol 1e-11, atol 1e-13; "
          f"on-sample values, output every {DT_OUT * 1e3:g} ms; located: the maxima of the continuous "
          f"trajectory; load {load()})")
    names = list(rows)
    w = 26
    print(f"{'metric':<20} {'reference':>16} " + " ".join(f"{n[:w]:>{w}}" for n in names))
    keys = list(METRICS) + ["touches"] + ["located_" + k for k in PEAKS]
    worst = {n: 0.0 for n in names}
    for k in keys:
        vals = []
        for n in names:
            v = rows[n].get(k)
            if v is None:
                vals.append("-" if k.startswith("located") else "None")
                continue
            d = rel_dev(v, ref[k])
            if k in METRICS or k.startswith("located"):
                worst[n] = max(worst[n], d)
            vals.append(f"{v:.9g} ({d:.0e})" if k != "touches" else f"{v}")
        print(f"{k:<20} {ref[k]:>16.10g} " + " ".join(f"{s:>{w}}" for s in vals))
    print(f"{'events (CasADi)':<20} {'':>16} " + " ".join(f"{str(rows[n]['events']):>{w}}" for n in names))
    print(f"{'worst deviation':<20} {'':>16} " + " ".join(f"{worst[n]:>{w}.1e}" for n in names))
    for n, msg in failed.items():
        print(f"  {n}: FAILED: {msg}")
    return rows, failed


# ----------------------------------------------------------------------------- 2. timing
def timing(model, reps):
    """CPU time of interleaved runs: the native variants that work, the hand-written
    CasADi with and without the switch restarts, cedecouple (default, indicator_states)."""
    cas = CasadiBaseline("hydraulic", rtol=RTOL, atol=ATOL)
    cas_sw = CasadiBaseline("hydraulic", rtol=RTOL, atol=ATOL, switches=True)
    impls = {"CasADi by hand +switches": lambda: cas_sw.run(GRID),
             "CasADi by hand": lambda: cas.run(GRID),
             "cedecouple": lambda: cedecouple_metrics(model.simulate(t_eval=GRID, rtol=RTOL, atol=ATOL),
                                                      "hydraulic"),
             "cedecouple, ind. states": lambda: cedecouple_metrics(model.simulate(
                 t_eval=GRID, rtol=RTOL, atol=ATOL, indicator_states=True), "hydraulic")}
    natives = {"rosenbrock, switches": dict(plugin="rosenbrock"),
               "rosenbrock, no switches": dict(plugin="rosenbrock", switches=False),
               "rosenbrock, +3 peaks": dict(plugin="rosenbrock", extrema=("peak_pull", "max_stroke", "peak_gas")),
               "rosenbrock, parameters": dict(plugin="rosenbrock", symbolic=True),
               "erk, switches": dict(plugin="erk"),
               "erk, no switches": dict(plugin="erk", switches=False),
               "cvodes, switches": dict(plugin="cvodes")}
    for name, kw in natives.items():
        n = NativeHydraulic(events=TIGHT_EVENTS, **kw)
        try:
            quietly(n.run)
            impls["native " + name] = n.run
        except RuntimeError:
            print(f"  native {name}: fails (section 1), not timed")
    for fn in impls.values():   # warm-up: integrators built, caches filled
        fn()
    cpu = {n: [] for n in impls}
    for _ in range(reps):
        for n, fn in impls.items():
            c0 = time.process_time()
            fn()
            cpu[n].append(time.process_time() - c0)
    med = {n: float(np.median(v)) for n, v in cpu.items()}
    base, base0, ced = med["CasADi by hand +switches"], med["CasADi by hand"], med["cedecouple"]
    print(f"\n== 2. hydraulic small object: CPU time per simulation, median of {reps} interleaved runs "
          f"(rtol {RTOL:g}, output every {DT_OUT * 1e3:g} ms; load {load()})")
    print(f"{'implementation':<36} {'CPU [ms]':>9} {'min [ms]':>9} {'/ by hand +sw':>14} {'/ by hand':>10} "
          f"{'/ cedecouple':>13}")
    for n in impls:
        print(f"{n:<36} {med[n] * 1e3:>9.2f} {min(cpu[n]) * 1e3:>9.2f} {med[n] / base:>14.2f} "
              f"{med[n] / base0:>10.2f} {med[n] / ced:>13.2f}")
    return med


# ----------------------------------------------------------------------------- 3. short contacts
def wall_integrator(plugin, accel, grid, events=None):
    """A 0.01 kg body onto a Hunt-Crossley wall (k = 1e8 N/m^1.5, no damping), pushed by
    a constant acceleration ``accel`` [m/s^2]. State: s [m], v [m/s], touches, time of the
    first touch [s], held peak force [N]; indicators: the gap (a touch) and dF/dt (a
    force maximum, whose transition holds the largest force)."""
    x, t, p = ca.SX.sym("x", 5), ca.SX.sym("t"), ca.SX.sym("p", 2)   # p: mass [kg], wall [m]
    d = x[0] - p[1]
    F = ca.if_else(d > 0, 1e8 * ca.fmax(d, 1e-300) ** 1.5, 0)
    ode = ca.vertcat(x[1], accel - F / p[0], 0, 0, 0)
    idx = ca.SX.sym("index")
    post = ca.vertcat(x[0], x[1], x[2] + (idx == 0), ca.if_else(ca.logic_and(idx == 0, x[2] == 0), t, x[3]),
                      ca.if_else(idx == 1, ca.fmax(x[4], F), x[4]))
    empty = ca.SX(0, 1)
    tr = ca.Function("transition", [idx, t, x, empty, p, empty], [post, empty], ca.event_in(), ca.event_out())
    opts = {"transition": tr, "reltol": 1e-10, "abstol": 1e-12, "max_events": 10000}
    opts.update(events or {})
    dae = {"x": x, "t": t, "p": p, "ode": ode, "zero": ca.vertcat(p[1] - x[0], ca.jtimes(F, x, ode))}
    return quiet_integrator("wall", plugin, dae, 0.0, list(grid), opts)


def closed_form_peak(m=0.01, v=1.0, k=1e8):
    """Undamped Hunt-Crossley impact at v: m v^2 / 2 = (2/5) k d^2.5 at the deepest point [N]."""
    return k * (5 * m * v ** 2 / (4 * k)) ** 0.6


def short_contacts():
    """The 0.3 ms contact between two output points 2 ms apart: (a) at 1 m/s from 11.3 mm
    (issue 9's case; the approach is uniform, so a linear extrapolation of the gap from
    the last output point predicts the touch), (b) from rest, 0.5 mm from the wall,
    pushed at 1000 m/s^2 (touch at 1 ms at 1 m/s, then bounces every 2 ms; the
    extrapolation from an output point at rest predicts nothing)."""
    grid = np.arange(1, 11) * 2e-3
    print("\n== 3. a 0.01 kg body onto a Hunt-Crossley wall (k = 1e8 N/m^1.5), output every 2 ms, "
          "t_end 20 ms, rtol 1e-10")
    print(f"{'case':<28} {'plugin':<11} {'touches':>8} {'first touch [s]':>17} {'held peak [N]':>15} "
          f"{'peak error':>11} {'v at 20 ms':>12}")
    cases = (("(a) 1 m/s from 11.3 mm", 0.0, [0.0, 1.0], 0.0113, 0.0113, closed_form_peak()),
             ("(b) from rest, 1000 m/s^2", 1000.0, [0.0, 0.0], 0.0005, 1e-3, None))
    for label, accel, x0, wall, t_touch, peak in cases:
        for plugin in PLUGINS:
            try:
                X = np.asarray(quietly(wall_integrator(plugin, accel, grid, TIGHT_EVENTS),
                                       x0=x0 + [0, 0, 0], p=[0.01, wall])["xf"])
            except RuntimeError as err:
                print(f"{label:<28} {plugin:<11} FAILED: {str(err).strip().splitlines()[-1][:90]}")
                continue
            err = f"{abs(X[4, -1] / peak - 1):.1e}" if peak else "-"
            print(f"{label:<28} {plugin:<11} {X[2, -1]:>8.0f} {X[3, -1]:>17.12f} {X[4, -1]:>15.8g} "
                  f"{err:>11} {X[1, -1]:>12.9f}")
        print(f"{'':<28} {'exact':<11} {'':>8} {t_touch:>17.12f} "
              f"{(f'{peak:.8g}' if peak else ''):>15}")


def bouncing_ball(plugins=PLUGINS + ("idas",)):
    """A ball dropped from 1 m (g = 9.81), restitution e: closed-form bounce times and
    state at 2 s, and their derivative with respect to e (ca.jacobian through the
    integrator), output every 0.25 s; events between the outputs."""
    g, h0, e0, T = 9.81, 1.0, 0.8, 2.0
    x, t, e = ca.SX.sym("x", 2), ca.SX.sym("t"), ca.SX.sym("e")
    idx = ca.SX.sym("index")
    empty = ca.SX(0, 1)
    tr = ca.Function("transition", [idx, t, x, empty, e, empty], [ca.vertcat(x[0], -e * x[1]), empty],
                     ca.event_in(), ca.event_out())
    dae = {"x": x, "t": t, "p": e, "ode": ca.vertcat(x[1], -g), "zero": x[0]}
    grid = list(np.arange(1, 9) * 0.25)

    def exact(e):
        """Height and velocity at T, by the bounce times t_k (v just after: e^k v1)."""
        v, tk = math.sqrt(2 * g * h0), math.sqrt(2 * h0 / g)
        while True:
            v *= e
            if tk + 2 * v / g > T:
                tau = T - tk
                return np.array([v * tau - 0.5 * g * tau ** 2, v - g * tau])
            tk += 2 * v / g
    ex = exact(e0)
    dex = (exact(e0 + 1e-7) - exact(e0 - 1e-7)) / 2e-7   # of a closed form: smooth in e
    print(f"\n== 3b. bouncing ball, closed form: height {ex[0]:.10f} m, velocity {ex[1]:.10f} m/s at 2 s; "
          f"d/de {dex[0]:.8f}, {dex[1]:.8f}")
    for plugin in plugins:
        for label, ev in (("default events", None), ("tight events", TIGHT_EVENTS)):
            opts = {"transition": tr, "reltol": 1e-10, "abstol": 1e-12}
            opts.update(ev or {})
            try:
                F = quiet_integrator("ball", plugin, dae, 0.0, grid, opts)
                em = ca.MX.sym("e")
                xf = F(x0=[h0, 0], p=em)["xf"][:, -1]
                J = ca.Function("J", [em], [xf, ca.jacobian(xf, em)])
                v, dv = (np.asarray(a).ravel() for a in quietly(J, e0))
                print(f"  {plugin:<11} {label:<15} state error {np.max(np.abs(v - ex)):.1e}, "
                      f"d/de error {np.max(np.abs(dv - dex) / np.abs(dex)):.1e} (relative)")
            except RuntimeError as err:
                print(f"  {plugin:<11} {label:<15} FAILED: {str(err).strip().splitlines()[-1][:100]}")


# ----------------------------------------------------------------------------- 4. sensitivities
SENS_P = ("effector.orifice_radius", "effector.gas_preload", "dead_time")
SENS_OUT = ("t_det", "v_object", "located_peak_pull", "located_max_stroke")


def native_outputs(n):
    """Function p -> (t_det, final object velocity, held pull peak, held max stroke) of a
    symbolic NativeHydraulic with extrema ("peak_pull", "max_stroke"), and its Jacobian
    by ca.jacobian through the integrator."""
    pm = ca.MX.sym("p", 3)
    xf = n.F(x0=n.x0, p=pm)["xf"]
    out = ca.vertcat(xf[7, -1] - pm[2], xf[5, -1], xf[9, -1], xf[10, -1])
    return ca.Function("J", [pm], [out, ca.jacobian(out, pm)])


def row_error(a, b) -> float:
    """Largest |a - b| / max(|b|, 1e-4 max|b|) over a row of a Jacobian."""
    floor = 1e-4 * np.max(np.abs(b))
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), floor)))


def sensitivities(plugins=PLUGINS[1:], rel_h=1e-5):
    """Jacobian of four outputs w.r.t. (R_o, p10, dead_time): native (ca.jacobian and
    nfwd) against central differences of the same native runs (rtol 1e-11) and against
    cedecouple's sensitivities (checked against differences in its own tests)."""
    model = cedecouple_model("hydraulic")
    specs = {"t_det": {"event": "effector.sensor.fired"}, "v_object": {"final": "object.v"},
             "located_peak_pull": LOCATED["peak_pull"], "located_max_stroke": LOCATED["max_stroke"]}
    S = model.sensitivities(metrics=specs, wrt=list(SENS_P), t_eval=GRID, rtol=1e-11, atol=1e-13)
    sign = {"located_max_stroke": -1.0}
    ced = np.array([[sign.get(m, 1.0) * S.gradient[m][p] for p in SENS_P] for m in SENS_OUT])
    print(f"\n== 4. sensitivities through the events, w.r.t. {', '.join(SENS_P)} (rtol 1e-11); "
          f"relative error of each entry")
    for plugin in plugins:
        n = NativeHydraulic(plugin, symbolic=True, events=TIGHT_EVENTS, rtol=1e-11, atol=1e-13,
                            extrema=("peak_pull", "max_stroke"))
        J = native_outputs(n)
        p0 = np.array(n.p_default)
        c0 = time.process_time()
        val, jac = (np.asarray(a) for a in J(p0))
        cpu = time.process_time() - c0
        fd = np.zeros((len(SENS_OUT), 3))
        for i in range(3):
            step = np.zeros(3)
            step[i] = rel_h * abs(p0[i])
            fd[:, i] = (np.asarray(J(p0 + step)[0]) - np.asarray(J(p0 - step)[0])).ravel() / (2 * step[i])
        print(f"  {plugin}: ca.jacobian {cpu * 1e3:.0f} ms CPU (values and Jacobian)")
        print(f"    {'output':<20} " + " ".join(f"{p:>38}" for p in SENS_P))
        for k, m in enumerate(SENS_OUT):
            cells = [f"{jac[k, i]:.5g} fd {fd[k, i]:.5g} ced {ced[k, i]:.5g}" for i in range(3)]
            print(f"    {m:<20} " + " ".join(f"{c:>38}" for c in cells))
        scale = np.abs(p0)[None, :]     # d out / d ln p: the columns in one unit each
        print("    relative error per output (d out / d ln p; entries below 1e-4 of the row's largest "
              "measured against that floor): " + ", ".join(
                  f"{m} {row_error(jac[k] * scale, fd[k] * scale):.1e} vs differences, "
                  f"{row_error(jac[k] * scale, ced[k] * scale):.1e} vs cedecouple" for k, m in enumerate(SENS_OUT)))
        print("    cedecouple against the differences of the native: " + ", ".join(
            f"{m} {row_error(ced[k] * scale, fd[k] * scale):.1e}" for k, m in enumerate(SENS_OUT)))
        forward_cost(plugin, p0, jac)


def forward_cost(plugin, p0, jac, reps=5):
    """nfwd = 3 (forward sensitivities built into the integrator): the same Jacobian as
    ca.jacobian? Its CPU time over one plain run of the same integrator, interleaved."""
    kw = dict(symbolic=True, events=TIGHT_EVENTS, extrema=("peak_pull", "max_stroke"))
    plain = NativeHydraulic(plugin, **kw)
    try:
        nf = NativeHydraulic(plugin, nfwd=3, **kw)
        x0 = np.hstack([nf.x0[:, None], np.zeros((len(nf.x0), 3))])
        pp = np.hstack([p0[:, None], np.eye(3)])
        tight = NativeHydraulic(plugin, nfwd=3, rtol=1e-11, atol=1e-13, **kw)
        last = np.asarray(tight.F(x0=x0, p=pp)["xf"])[:, -4:]
    except RuntimeError as err:
        print(f"    nfwd=3: FAILED: {str(err).strip().splitlines()[-1][:110]}")
        return
    fwd = last[[7, 5, 9, 10], 1:] - np.array([[0, 0, 1.0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])
    runs = {"plain": lambda: plain.F(x0=plain.x0, p=p0), "nfwd": lambda: nf.F(x0=x0, p=pp)}
    cpu = {k: [] for k in runs}
    for _ in range(reps):
        for k, fn in runs.items():
            c0 = time.process_time()
            fn()
            cpu[k].append(time.process_time() - c0)
    ratio = np.median(cpu["nfwd"]) / np.median(cpu["plain"])
    print(f"    nfwd=3 at rtol 1e-11: largest difference to ca.jacobian {np.max(np.abs(fwd - jac)):.1e}; at rtol "
          f"{RTOL:g} values + 3 directions cost {ratio:.2f} plain runs (CPU, {reps} interleaved)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    a = ap.parse_args(argv)
    print(f"native events: CasADi {ca.__version__}, Python {sys.version.split()[0]}, nproc {os.cpu_count()}, "
          f"load {load()}; t_end {T_END} s, output every {DT_OUT * 1e3:g} ms, rtol {RTOL:g}, atol {ATOL:g}")
    model, ref = reference()
    agreement(ref)
    timing(model, 7 if a.quick else 21)
    short_contacts()
    bouncing_ball()
    sensitivities()
    print(f"\nload at the end {load()}")


if __name__ == "__main__":
    main()
