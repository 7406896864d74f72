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
maxima) for cvodes, rosenbrock and erk, and cvodes on finer output grids; (2) CPU time
ratios against the hand-written CasADi with and without the switch restarts (and with
rosenbrock in CVODES's place) and against cedecouple, interleaved in one process; (3)
the small cases of native_small_cases.py: the 0.3 ms Hunt-Crossley contact between two
output points 2 ms apart, a bouncing ball against its closed form, excursions shorter
than a step against cedecouple; (4) sensitivities through the events (``ca.jacobian``
and ``nfwd``) against central differences and cedecouple's, and their cost, a value held
at a switch against its closed form, the located push peak at the first touch; (5) what
an indicator that jumps through zero does. docs/performance.md (section 1) has the numbers
and the verdict.

Usage::

    python benchmarks/native_events.py            # full run (~20-40 s)
    python benchmarks/native_events.py --quick    # fewer repetitions (~15-25 s)
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import casadi as ca  # noqa: E402
from paper_models import (METRICS, SENSOR, SX_OPS, CasadiBaseline, _Equations,  # noqa: E402
                          cedecouple_metrics, cedecouple_model, metrics_from_outputs, rel_dev)
from native_small_cases import (PLUGINS, TIGHT_EVENTS, bouncing_ball, discontinuous_indicator,  # noqa: E402
                                kelvin_voigt_held_force, oscillator_excursions, quiet_integrator, quietly,
                                short_contacts)

T_END, DT_OUT, RTOL, ATOL = 0.55, 1e-3, 1e-8, 1e-10
GRID = np.linspace(0.0, T_END, int(round(T_END / DT_OUT)) + 1)
DEAD_TIME = 0.07
NOT_FIRED = 1e30          # t_brake before the sensor fired [s]
#: located metrics of cedecouple, by the names of paper_models.METRICS
LOCATED = {"peak_push": {"min": "robot.mass.flange_b.f"}, "peak_pull": {"max": "robot.mass.flange_b.f"},
           "max_stroke": {"min": "effector.stroke.s_rel.u"}, "peak_gas": {"max": "effector.gas.port.p"}}
LOCATED_SIGN = {"peak_push": -1.0, "peak_pull": 1.0, "max_stroke": -1.0, "peak_gas": 1.0}
PEAKS = ("peak_push", "peak_pull", "max_stroke", "peak_gas")


def load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


class NativeHydraulic:
    """The hand-written hydraulic small-object model as one CasADi integrator with native
    events (see the module docstring).

    State: the 7 of ``_Equations`` (x_r, v_r, x_t, v_t, x_p, v_p, V), then t_brake [s],
    the number of forward-stop touches, and with ``extrema`` the held maxima of push [N],
    pull [N], stroke [m] and gas pressure [Pa]. ``symbolic`` makes (R_o [m], p10 [Pa],
    dead_time [s]) the integrator's parameters instead of numbers written in."""

    N_PHYS = 7

    def __init__(self, plugin="cvodes", grid=GRID, rtol=RTOL, atol=ATOL, switches=True,
                 extrema=False, events=None, symbolic=False, nfwd=0, nadj=0, dead_time=DEAD_TIME):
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
        if nfwd or nadj:
            opts.update(nfwd=nfwd, nadj=nadj)
        self.opts = opts
        self.F = quiet_integrator("native", plugin, self.dae, float(self.grid[0]), list(self.grid[1:]), opts)
        self.f_out = ca.Function("outputs", [t, x, p], [ca.vertcat(F_robot, p_gas)]).map(len(self.grid))
        self.x0 = self.x0_default(n_held)

    @staticmethod
    def x0_default(n_held=2):
        """Initial state: the hand-written model's, no brake, no touch, held values -1e30."""
        return np.array(list(_Equations("hydraulic").x0()) + [NOT_FIRED, 0.0] + [-NOT_FIRED] * n_held)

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
    cvodes_fine_grids(ref)
    return rows, failed


def cvodes_fine_grids(ref, steps=(1e-4, 2e-5)):
    """CVODES's events are located on the output grid: does it work once the grid is fine?"""
    for dt in steps:
        grid = np.linspace(0.0, T_END, int(round(T_END / dt)) + 1)
        for label, ev in (("default events", None), ("tight events", TIGHT_EVENTS)):
            c0 = time.process_time()
            try:
                m = quietly(NativeHydraulic("cvodes", grid=grid, events=ev).run)
            except RuntimeError as err:
                print(f"  cvodes, {label}, output every {dt * 1e6:g} us: FAILED: "
                      f"{str(err).strip().splitlines()[-1][:70]}")
                continue
            print(f"  cvodes, {label}, output every {dt * 1e6:g} us: runs ({(time.process_time() - c0) * 1e3:.0f} ms "
                  f"CPU with the build); t_det {m['t_det']:.10f} s ({rel_dev(m['t_det'], ref['t_det']):.0e}), "
                  f"peak pull on its samples {m['peak_pull']:.6g} N, touches {m['touches']}")


# ----------------------------------------------------------------------------- 2. timing
class PluginBaseline(CasadiBaseline):
    """The hand-written CasADi baseline (restarts, Brent on a time-scaled bridge) with
    another integrator plugin: separates the solver's share of a difference from the
    events' share."""

    def __init__(self, plugin, **kw):
        super().__init__("hydraulic", **kw)
        self.plugin = plugin
        self.bridge = ca.integrator("bridge", plugin, self.bridge_dae, 0.0, 1.0, self.opts)

    def integrator(self, t0, tout):
        key = (t0, tuple(tout))
        if key not in self.cache:
            self.cache[key] = ca.integrator("F", self.plugin, self.dae, t0, list(tout), self.opts)
        return self.cache[key]


def timing(model, reps):
    """CPU time of interleaved runs: the native variants that work, the hand-written
    CasADi with and without the switch restarts (CVODES, and rosenbrock in their place),
    cedecouple (default: indicator states; with ``indicator_states=False``, the indicators
    as quadratures; with the four located peaks)."""
    cas = CasadiBaseline("hydraulic", rtol=RTOL, atol=ATOL)
    cas_sw = CasadiBaseline("hydraulic", rtol=RTOL, atol=ATOL, switches=True)
    ros_sw = PluginBaseline("rosenbrock", rtol=RTOL, atol=ATOL, switches=True)
    impls = {"CasADi by hand +switches": lambda: cas_sw.run(GRID),
             "CasADi by hand": lambda: cas.run(GRID),
             "by hand +switches, rosenbrock": lambda: ros_sw.run(GRID),
             "cedecouple": lambda: cedecouple_metrics(model.simulate(t_eval=GRID, rtol=RTOL, atol=ATOL),
                                                      "hydraulic"),
             "cedecouple, quad. indicators": lambda: cedecouple_metrics(model.simulate(
                 t_eval=GRID, rtol=RTOL, atol=ATOL, indicator_states=False), "hydraulic"),
             "cedecouple + 4 located peaks": lambda: model.simulate(t_eval=GRID, rtol=RTOL, atol=ATOL,
                                                                   metrics=LOCATED).metrics}
    natives = {"rosenbrock, switches": dict(plugin="rosenbrock"),
               "rosenbrock, no switches": dict(plugin="rosenbrock", switches=False),
               "rosenbrock, +3 peaks": dict(plugin="rosenbrock", extrema=("peak_pull", "max_stroke", "peak_gas")),
               "rosenbrock, parameters": dict(plugin="rosenbrock", symbolic=True),
               "erk, switches": dict(plugin="erk"),
               "erk, no switches": dict(plugin="erk", switches=False),
               "erk, +3 peaks": dict(plugin="erk", extrema=("peak_pull", "max_stroke", "peak_gas")),
               "cvodes, switches": dict(plugin="cvodes")}
    steps = {}
    for name, kw in natives.items():
        n = NativeHydraulic(events=TIGHT_EVENTS, **kw)
        try:
            quietly(n.run)
            impls["native " + name] = n.run
            st = n.F.stats()
            steps["native " + name] = f"{st['n_steps']} steps, {st['n_reject']} rejected, {st['n_events']} events"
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
              f"{med[n] / base0:>10.2f} {med[n] / ced:>13.2f}  {steps.get(n, '')}")
    return med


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


def sensitivities(plugins=PLUGINS[1:], rel_h=1e-4):
    """Jacobian of four outputs w.r.t. (R_o, p10, dead_time): native (ca.jacobian and
    nfwd) against central differences of the same native runs (rtol 1e-11) and against
    cedecouple's sensitivities (checked against differences in its own tests)."""
    model = cedecouple_model("hydraulic")
    specs = {"t_det": {"event": "effector.sensor.fired"}, "v_object": {"final": "object.v"},
             "located_peak_pull": LOCATED["peak_pull"], "located_max_stroke": LOCATED["max_stroke"]}
    S = model.sensitivities(metrics=specs, wrt=list(SENS_P), t_eval=GRID, rtol=1e-11, atol=1e-13)
    sign = {"located_max_stroke": -1.0}
    ced = np.array([[sign.get(m, 1.0) * S.gradient[m][p] for p in SENS_P] for m in SENS_OUT])
    print(f"\n== 4. sensitivities through the events, w.r.t. {', '.join(SENS_P)} (rtol 1e-11): native, "
          f"central differences of the native (step {rel_h:g} relative), cedecouple")
    gradient_cost(model, specs)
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


def gradient_cost(model, specs, reps=3):
    """cedecouple's values + gradient of the same four metrics w.r.t. the same three
    parameters, over one simulation with those metrics (CPU, interleaved)."""
    runs = {"plain": lambda: model.simulate(t_eval=GRID, rtol=RTOL, atol=ATOL, metrics=specs),
            "gradient": lambda: model.sensitivities(metrics=specs, wrt=list(SENS_P), t_eval=GRID,
                                                    rtol=RTOL, atol=ATOL)}
    cpu = {k: [] for k in runs}
    for fn in runs.values():
        fn()
    for _ in range(reps):
        for k, fn in runs.items():
            c0 = time.process_time()
            fn()
            cpu[k].append(time.process_time() - c0)
    print(f"  cedecouple at rtol {RTOL:g}: values + gradient w.r.t. 3 parameters cost "
          f"{np.median(cpu['gradient']) / np.median(cpu['plain']):.2f} runs with the same metrics "
          f"({np.median(cpu['gradient']) * 1e3:.0f} ms against {np.median(cpu['plain']) * 1e3:.1f} ms CPU, "
          f"{reps} interleaved)")


def adjoint_seeds(n, outputs=(7, 5, 9, 10)):
    """adj_xf of an integrator with nadj = len(outputs): one seed per direction on the
    last output time (columns: per output time, the directions side by side)."""
    nt = len(n.grid) - 1
    seeds = np.zeros((len(n.x0), nt * len(outputs)))
    for j, row in enumerate(outputs):
        seeds[row, (nt - 1) * len(outputs) + j] = 1.0
    return seeds


def forward_cost(plugin, p0, jac, reps=5):
    """The sensitivities built into the integrator, nfwd = 3 and nadj = 4: the same
    Jacobian as ca.jacobian (at rtol 1e-11)? Their CPU time over one plain run of the same
    integrator at rtol 1e-8, interleaved."""
    kw = dict(symbolic=True, events=TIGHT_EVENTS, extrema=("peak_pull", "max_stroke"))
    x0 = np.hstack([NativeHydraulic.x0_default()[:, None], np.zeros((11, 3))])
    pp = np.hstack([p0[:, None], np.eye(3)])
    shift = np.array([[0, 0, 1.0], [0, 0, 0], [0, 0, 0], [0, 0, 0]])   # t_det = t_brake - dead time
    try:
        tight = NativeHydraulic(plugin, nfwd=3, rtol=1e-11, atol=1e-13, **kw)
        fwd = np.asarray(tight.F(x0=x0, p=pp)["xf"])[:, -4:][[7, 5, 9, 10], 1:] - shift
        tight = NativeHydraulic(plugin, nadj=4, rtol=1e-11, atol=1e-13, **kw)
        adj = np.asarray(quietly(tight.F, x0=tight.x0, p=p0, adj_xf=adjoint_seeds(tight))["adj_p"]).T - shift
        plain, nf, na = (NativeHydraulic(plugin, **kw), NativeHydraulic(plugin, nfwd=3, **kw),
                         NativeHydraulic(plugin, nadj=4, **kw))
    except RuntimeError as err:
        print(f"    nfwd / nadj: FAILED: {str(err).strip().splitlines()[-1][:110]}")
        return
    seeds = adjoint_seeds(na)
    runs = {"plain": lambda: plain.F(x0=plain.x0, p=p0), "nfwd": lambda: nf.F(x0=x0, p=pp),
            "nadj": lambda: na.F(x0=na.x0, p=p0, adj_xf=seeds)}
    cpu = {k: [] for k in runs}
    for _ in range(reps):
        for k, fn in runs.items():
            c0 = time.process_time()
            quietly(fn)
            cpu[k].append(time.process_time() - c0)
    med = {k: float(np.median(v)) for k, v in cpu.items()}
    print(f"    at rtol 1e-11, largest difference to ca.jacobian: nfwd=3 {np.max(np.abs(fwd - jac)):.1e}, nadj=4 "
          f"{max(row_error(adj[k] * p0, jac[k] * p0) for k in range(len(jac))):.1e} (relative, as above); at rtol {RTOL:g} "
          f"values + 3 forward directions cost {med['nfwd'] / med['plain']:.2f} plain runs, values + 4 adjoint "
          f"directions {med['nadj'] / med['plain']:.2f} ({med['nfwd'] * 1e3:.0f} and {med['nadj'] * 1e3:.0f} ms "
          f"against {med['plain'] * 1e3:.1f} ms CPU, {reps} interleaved)")


def push_peak_jump(plugin="erk"):
    """What the located push peak does at the first touch (t = 0.42927 s): erk with and
    without the push-peak indicator, output every 2 us over 0.428-0.4305 s; the largest
    change of the gripper's push-back x_r - x_t between two outputs without it, and the
    first change 3 times larger than that with it."""
    grid = np.concatenate([GRID[GRID < 0.428], np.arange(0.428, 0.4305, 2e-6)])
    fine = grid >= 0.428
    steps = []
    for ex in ((), ("peak_push",)):
        X = quietly(NativeHydraulic(plugin, grid=grid, events=TIGHT_EVENTS, extrema=ex).states)
        steps.append(np.abs(np.diff((X[:, 0] - X[:, 2])[fine])))
    limit = 3 * steps[0].max()
    k = int(np.flatnonzero(steps[1] > limit)[0])
    print(f"\n== 4c. the push-peak indicator at the first touch ({plugin}, output every 2 us from 0.428 s)")
    print(f"  without it the push-back changes by at most {steps[0].max() * 1e6:.3g} um in 2 us; with it by "
          f"{steps[1][k] * 1e6:.3g} um between {grid[fine][k]:.6f} and {grid[fine][k + 1]:.6f} s (the first change "
          f"above {limit * 1e6:.3g} um), then by up to {steps[1].max() * 1e6:.3g} um")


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
    oscillator_excursions()
    sensitivities()
    kelvin_voigt_held_force()
    push_peak_jump()
    discontinuous_indicator()
    print(f"\nload at the end {load()}")


if __name__ == "__main__":
    main()
