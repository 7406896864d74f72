"""Differentiable simulation: one run rebuilt as a CasADi graph of the parameters.

A numeric run (:mod:`cedecouple.simulate`) records its *plan*: the segments it
integrated, the time events that split them and the state events it located. This module
replays the plan symbolically, with the free parameters ``p`` as an MX symbol:

* a segment between fixed times calls the same CVODES/IDAS integrator on the fixed grid;
* a segment that starts or ends at a time that depends on ``p`` (a time event such as
  ``t_trigger + dead_time``, or a state event) is bridged by the time-scaled integrator,
  whose duration is an input;
* a state event's time is ``t* = T - g(T; p) / g_T`` where ``T`` is the located root,
  ``g`` the event condition after integrating over ``T`` and ``g_T`` its numeric
  derivative in ``T``. At the root ``g = 0``, so the value is the located time and the
  derivative ``dt*/dp = -(dg/dp) / g_T`` is the implicit-function-theorem derivative
  of the event time: sensitivities pass through the event.

CasADi's algorithmic differentiation then runs through the integrators (their forward
sensitivity equations) and through the event times. The graph is exact for the plan it
came from; a parameter change that moves an event to another output interval needs a
new plan (a new numeric run), which :meth:`Model.sensitivities` does automatically.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .errors import SimulationError

__all__ = ["Graph", "build_graph"]


class Graph:
    """A run as MX expressions of the free parameters ``P``.

    ``X``, ``Z``, ``E``: states, algebraic states and event times at the output times
    ``t`` (one column each); ``events[i]`` = (time, x, z, e) just after event i fired.
    """

    def __init__(self, model, P, t, X, Z, E, events, final_e):
        self.model = model
        self.P, self.t, self.X, self.Z, self.E = P, t, X, Z, E
        self.events = events
        self.final_e = final_e
        self._V = None

    def variables(self) -> ca.MX:
        """Every variable and output (rows: ``model.var_names + model.out_names``)."""
        if self._V is None:
            m = self.model
            n = len(self.t)
            Pm = ca.repmat(self.P, 1, n)
            V = m.f_vars.map(n)(ca.DM(self.t).T, self.X, self.Z, Pm, self.E)
            if m.out_names:
                V = ca.vertcat(V, m.f_out.map(n)(ca.DM(self.t).T, self.X, self.Z, Pm, self.E))
            self._V = V
        return self._V

    def row(self, name: str) -> int:
        m = self.model
        names = m.var_names + m.out_names
        try:
            return names.index(name)
        except ValueError:
            from .errors import suggest
            raise KeyError(f"no variable or output '{name}'." + suggest(name, names)) from None

    def at_event(self, i: int, name: str):
        """A variable's value at the state just after event i (exact, not interpolated)."""
        m = self.model
        t_ev, x, z, e = self.events[i]
        k = self.row(name)
        if k < len(m.var_names):
            return m.f_vars(t_ev, x, z, self.P, e)[k]
        return m.f_out(t_ev, x, z, self.P, e)[k - len(m.var_names)]


def _condition_fns(sim, key_opts, i):
    """G(T, x0, z0, p, e, t0) = condition i after bridging over T, and its T-derivative."""
    cache = sim.__dict__.setdefault("_cond_fns", {})
    key = (key_opts, i)
    if key not in cache:
        m = sim.model
        T = ca.MX.sym("T")
        x0 = ca.MX.sym("x0", m.n_states)
        z0 = ca.MX.sym("z0", len(m.alg_names))
        P = ca.MX.sym("p", len(m.parameter_names))
        E = ca.MX.sym("e", len(m.event_names))
        t0 = ca.MX.sym("t0")
        xb, zb = sim.bridge_call(x0, z0, ca.vertcat(P, E), t0, T, key_opts)
        g = m.f_cond(t0 + T, xb, zb, P, E)[i]
        G = ca.Function("G", [T, x0, z0, P, E, t0], [g])
        GT = ca.Function("GT", [T, x0, z0, P, E, t0], [ca.jacobian(g, T)])
        cache[key] = (G, GT)
    return cache[key]


def build_graph(model, plan) -> Graph:
    """Replay ``plan`` (from ``result.plan``) as a differentiable graph of the parameters."""
    if model._simulator is None:
        raise SimulationError("build_graph needs a plan from model.simulate()")
    sim = model._simulator
    m = model
    ko = plan.key_opts
    P = ca.MX.sym("p", len(m.parameter_names))
    E = [ca.MX(v) for v in m.no_events()]
    x = m.f_x0(P)
    z = m.f_z0(P)
    det = plan.det
    rec: dict[int, tuple] = {0: (x, z, ca.vertcat(*E) if E else ca.MX(0, 1))}
    events: dict[int, tuple] = {}

    def Ev():
        return ca.vertcat(*E) if E else ca.MX(0, 1)

    def t_of(ref):
        if ref[0] == "c":
            return float(ref[1])
        if ref[0] == "tev":
            return m.f_time_events(P, Ev())[ref[1]]
        return E[ref[1]]

    def record(t_num, x, z):
        pos = sim._pos(det, t_num)
        if pos is not None:
            rec[pos] = (x, z, Ev())

    for step in plan.steps:
        if step[0] == "seg":
            _, sref, pts, eref = step
            t_a, t_b = t_of(sref), t_of(eref)
            out = sim.advance(x, z, ca.vertcat(P, Ev()), t_a, sref[0] == "c", pts[:-1], t_b,
                              eref[0] == "c", ko)
            for (xk, zk), tk in zip(out, list(pts[:-1]) + [eref[-1]]):
                record(float(tk), xk, zk)
            x, z = out[-1]
        else:
            _, i, fref, T_num = step
            t_a = t_of(fref)
            G, GT = _condition_fns(sim, ko, i)
            # numeric slope at the nominal point (a constant: see the module docstring)
            slope = float(_numeric(GT, plan, model, T_num, x, z, P, Ev(), t_a))
            if slope == 0.0:
                raise SimulationError(f"event '{m.event_names[i]}' is tangential at "
                                      f"t = {fref[-1] + T_num:.9g} s: its time is not differentiable")
            T = T_num - G(T_num, x, z, P, Ev(), t_a) / slope
            x, z = sim.bridge_call(x, z, ca.vertcat(P, Ev()), t_a, T, ko)
            E[i] = t_a + T
            events[i] = (E[i], x, z, Ev())
            record(float(fref[-1]) + float(T_num), x, z)
    out_pos = np.flatnonzero(plan.is_out)
    missing = [int(k) for k in out_pos if int(k) not in rec]
    if missing:
        raise SimulationError(f"internal: the plan does not cover output sample {missing[0]}")
    X = ca.horzcat(*[rec[int(k)][0] for k in out_pos])
    Z = ca.horzcat(*[rec[int(k)][1] for k in out_pos]) if m.alg_names else ca.MX(0, len(out_pos))
    Ecols = ca.horzcat(*[rec[int(k)][2] for k in out_pos]) if E else ca.MX(0, len(out_pos))
    return Graph(model, P, det[out_pos], X, Z, Ecols, events, Ev())


def _numeric(fn, plan, model, T_num, x, z, P, E, t_a):
    """Evaluate fn numerically at the nominal parameters (x, z, E, t_a are MX of P)."""
    args = [ca.MX(T_num), x, z, P, E, ca.MX(t_a) if isinstance(t_a, float) else t_a]
    f = ca.Function("nominal", [P], [fn(*args)])
    return f(plan.p)
