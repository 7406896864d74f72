"""Small cases for benchmarks/native_events.py: CasADi 3.8.2's native zero-crossing
events (``"zero"`` in the DAE, the ``transition`` option) where a closed form or a
tight reference says what is right.

* :func:`short_contacts`: a 0.3 ms Hunt-Crossley contact between two output points;
* :func:`bouncing_ball`: bounce times and the state's derivative w.r.t. the restitution;
* :func:`oscillator_excursions`: excursions shorter than an integrator step, against a
  cedecouple switch on the same condition;
* :func:`discontinuous_indicator`: an indicator that jumps through zero.

Also the helpers shared with native_events.py (:func:`quietly`, :func:`quiet_integrator`).
Imported by native_events.py; not a benchmark by itself.
"""

from __future__ import annotations

import math
import os
import sys

import casadi as ca
import numpy as np

PLUGINS = ("cvodes", "rosenbrock", "erk")
#: event location: CasADi's defaults are event_tol 1e-6 s, max_event_iter 3
TIGHT_EVENTS = {"event_tol": 1e-13, "max_event_iter": 60}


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


def oscillator_excursions(depths=(1e-2, 1e-4, 1e-6, 1e-8)):
    """Excursions shorter than a step: x'' = -(2 pi)^2 x from x = 1 m at rest (1 Hz), the
    condition x > 1 - depth, crossed upward at t = 1, 2 and 3 s (output every 0.1 s to
    3.5 s, rtol 1e-8); each excursion lasts 2 sqrt(2 depth) / (2 pi) s. Native
    indicator (1 - depth) - x against a cedecouple switch on the same condition."""
    import cedecouple as cd
    from cedecouple import Component, Parameter, State

    class Oscillator(Component):
        """x'' = -w^2 x, w = 2 pi rad/s; a switch (no jump: a probe) where x rises past
        1 - depth [m]."""
        depth = Parameter(1e-2, unit="m", doc="how far below the amplitude the condition is")
        x = State(unit="m", start=1.0, doc="position")
        v = State(unit="m/s", start=0.0, doc="velocity")

        def equations(self, x):
            return {"der(x) = v": x.der(x.x) - x.v,
                    "der(v) = -w^2 x": x.der(x.v) + (2 * math.pi) ** 2 * x.x}

        def switches(self, x):
            return {"top": (x.x - (1 - x.depth), +1)}

    s = cd.System("oscillator")
    s.add("osc", Oscillator())
    model = s.compile()
    xs, t, depth = ca.SX.sym("x", 3), ca.SX.sym("t"), ca.SX.sym("depth")
    idx, empty = ca.SX.sym("index"), ca.SX(0, 1)
    tr = ca.Function("transition", [idx, t, xs, empty, depth, empty],
                     [ca.vertcat(xs[0], xs[1], xs[2] + 1), empty], ca.event_in(), ca.event_out())
    dae = {"x": xs, "t": t, "p": depth, "ode": ca.vertcat(xs[1], -(2 * math.pi) ** 2 * xs[0], 0),
           "zero": (1 - depth) - xs[0]}
    grid = list(np.arange(1, 36) * 0.1)
    natives = {p: quiet_integrator("osc", p, dae, 0.0, grid, {"transition": tr, "reltol": 1e-8, "abstol": 1e-10})
               for p in PLUGINS[1:]}
    print("\n== 3c. excursions shorter than a step: a 1 Hz oscillator, amplitude 1 m, condition x > 1 m - depth "
          "(3 excursions), output every 0.1 s, rtol 1e-8")
    for d in depths:
        found = {p: int(np.asarray(quietly(F, x0=[1, 0, 0], p=d)["xf"])[2, -1]) for p, F in natives.items()}
        steps = {p: F.stats()["n_steps"] for p, F in natives.items()}
        r = model.simulate(params={"osc.depth": d}, t_end=3.5, dt=0.1, rtol=1e-8, atol=1e-10)
        print(f"  depth {d:g} m (excursions of {2 * math.sqrt(2 * d) / (2 * math.pi) * 1e3:.3g} ms): found "
              + ", ".join(f"{p} {found[p]} of 3 ({steps[p]} steps)" for p in natives)
              + f", cedecouple {r.stats['switches']} of 3 ({r.stats['nsteps']} steps)")


# ----------------------------------------------------------------------------- 5. indicator jumps
def discontinuous_indicator(jumps=(0.0, 1e-3, 1e-2)):
    """A body at 1 m/s onto a spring-damper wall at x = 0.5 m; the indicator 0.5 - x, plus a
    jump of +-J where the wall's force switches on (an indicator such as the rate of a
    force, which jumps at a contact's first touch). Largest state error against CVODES
    without events (rtol 1e-12), and the position at 0.5 s (the touch: 0.5 m)."""
    x, t = ca.SX.sym("x", 3), ca.SX.sym("t")
    ode = ca.vertcat(x[1], ca.if_else(x[0] > 0.5, -1e4 * (x[0] - 0.5) - 50 * x[1], 0), 0)
    grid = list(np.linspace(0.1, 1.0, 10))
    ref = np.asarray(ca.integrator("ref", "cvodes", {"x": x, "t": t, "ode": ode}, 0.0, grid,
                                   {"reltol": 1e-12, "abstol": 1e-14})(x0=[0, 1, 0])["xf"])
    idx, empty = ca.SX.sym("index"), ca.SX(0, 1)
    tr = ca.Function("transition", [idx, t, x, empty, empty, empty], [ca.vertcat(x[0], x[1], x[2] + 1), empty],
                     ca.event_in(), ca.event_out())
    print("\n== 5. an indicator that jumps through zero (identity transition; a body onto a wall at 0.5 m, "
          "rtol 1e-10)")
    for J in jumps:
        zero = ca.if_else(x[0] > 0.5, -J, J) + (0.5 - x[0])
        for plugin in PLUGINS[1:]:
            F = quiet_integrator("jump", plugin, {"x": x, "t": t, "ode": ode, "zero": zero}, 0.0, grid,
                                 {"transition": tr, "reltol": 1e-10, "abstol": 1e-12, **TIGHT_EVENTS})
            try:
                X = np.asarray(quietly(F, x0=[0, 1, 0])["xf"])
            except RuntimeError as err:
                print(f"  jump {J:g}, {plugin}: FAILED: {str(err).strip().splitlines()[-1][:80]}")
                continue
            print(f"  jump {J:g}, {plugin:<10}: {X[2, -1]:.0f} events, largest state error {np.max(np.abs(X[:2] - ref[:2])):.1e}, "
                  f"x(0.5 s) = {X[0, 4]:.9f} m")


def kelvin_voigt_held_force(a0=10.0):
    """The derivative of a value held at a switch: a 0.1 kg body pushed from rest at a
    [m/s^2] onto a Kelvin-Voigt wall 10 mm ahead (k 1e4 N/m, c 50 N s/m: the force jumps
    to c v at the touch); the transition holds the one-sided force c v. Exact: c v =
    c sqrt(2 a w), d/da = c w / sqrt(2 a w). Run with and without an extra constant
    state (the same model otherwise), rtol 1e-11."""
    k, c, m, w = 1e4, 50.0, 0.1, 0.01
    exact = c * w / math.sqrt(2 * a0 * w)
    print(f"\n== 4b. a value held at a switch: d(c v at the touch)/da, exact {exact:.10f}")
    for extra in (0, 1):
        x, t, a = ca.SX.sym("x", 3 + extra), ca.SX.sym("t"), ca.SX.sym("a")
        d = x[0] - w
        force = ca.if_else(d > 0, ca.fmax(0, k * d + c * x[1]), 0)
        ode = ca.vertcat(x[1], a - force / m, ca.SX.zeros(1 + extra))
        idx, empty = ca.SX.sym("index"), ca.SX(0, 1)
        held = ca.fmax(x[2], ca.fmax(0, k * ca.fmax(d, 0) + c * x[1]))
        post = ca.vertcat(x[0], x[1], held, *[x[3 + i] for i in range(extra)])
        tr = ca.Function("transition", [idx, t, x, empty, a, empty], [post, empty], ca.event_in(), ca.event_out())
        for plugin in PLUGINS[1:]:
            F = quiet_integrator("kv", plugin, {"x": x, "t": t, "p": a, "ode": ode, "zero": w - x[0]}, 0.0,
                                 [0.05, 0.1], {"transition": tr, "reltol": 1e-11, "abstol": 1e-13, **TIGHT_EVENTS})
            am = ca.MX.sym("a")
            out = F(x0=[0.0] * (3 + extra), p=am)["xf"][2, -1]
            J = ca.Function("J", [am], [out, ca.jacobian(out, am)])
            value, deriv = (float(v) for v in quietly(J, a0))
            print(f"  {3 + extra} states, {plugin:<10}: held {value:.8f} N (exact {c * math.sqrt(2 * a0 * w):.8f}), "
                  f"d/da {deriv:.10f} (error {deriv / exact - 1:.1e})")
