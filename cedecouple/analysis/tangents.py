"""Forward sensitivities of a run, step by step on numbers (no graph of the whole run).

The numeric run records its plan (:mod:`cedecouple.simulate.plan`) and the states at the
start of every step. This module walks the same steps as the symbolic replay
(:mod:`cedecouple.analysis.sensitivity`), but numerically, carrying ``n`` tangent
directions (one per parameter in ``wrt``) next to the states:

* a segment integrates the *sensitivity DAE* (the model's DAE together with its
  directional derivatives, ``S' = f_x S + f_z S_z + f_q S_q``) from the run's own state
  at the step's start, on the same grid as the run;
* a start or end at a time that depends on the parameters (a time event, a crossing)
  enters the time-scaled bridge through the tangents of its ``t0`` and duration ``T``;
* a crossing located at ``t* = t_a + T`` has the implicit-function derivative
  ``dT = -(dg/dp at fixed T) / (dg/dT)``; the bridge integrates one extra direction
  (``T`` itself) that gives both the slope dg/dT and the move of the end state, so the
  state just after the crossing gets ``dx = S dp + (dx/dT) dT``.

The tangent directions are scaled by the parameter's magnitude (d/d ln p), so that the
integrator's error control, which includes the sensitivities, works on numbers of the
size of the states. The metrics are then differentiated by a small CasADi function of
the sampled states alone (:class:`SampleGraph`, built once per metric structure and
cached): no integrator is part of any graph, so nothing is rebuilt per plan except the
integrators for new grids, which the run needs too.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import SimulationError
from ..simulate.plan import TIME_MATCH, CrossingStep, Segment, grid_index

__all__ = ["Tangents", "run_tangents", "direction_seeds", "SampleGraph", "row_trajectory"]


def direction_seeds(model, wrt, p) -> tuple[np.ndarray, np.ndarray]:
    """The parameter seeds (one column per name in ``wrt``) and their scales: direction
    j moves parameter j by ``scale[j]`` (its magnitude, 1 where it is 0)."""
    seeds = np.zeros((len(model.parameter_names), len(wrt)))
    scale = np.ones(len(wrt))
    for j, name in enumerate(wrt):
        k = model.parameter_names.index(name)
        scale[j] = abs(float(p[k])) or 1.0
        seeds[k, j] = scale[j]
    return seeds, scale


def _sensitivity_dae(dae: ca.Function, n: int, active: tuple[int, ...]) -> ca.Function:
    """The DAE ``(t, x, z, q)`` with ``n`` directions: states ``[x; vec(Sx)]``,
    algebraic states ``[z; vec(Sz)]``, parameters ``[q; vec(Sq)]``, where ``Sq`` holds the
    tangents of the ``active`` rows of q only (the others are zero in every direction:
    leaving them out keeps the right-hand side and its Jacobian small)."""
    t = ca.SX.sym("t")
    nx, nz, nq = dae.size1_in(1), dae.size1_in(2), dae.size1_in(3)
    x, z, q = ca.SX.sym("x", nx), ca.SX.sym("z", nz), ca.SX.sym("q", nq)
    Sx, Sz, Sq = ca.SX.sym("Sx", nx, n), ca.SX.sym("Sz", nz, n), ca.SX.sym("Sq", len(active), n)
    Sq_all = ca.SX(nq, n)
    for k, i in enumerate(active):
        Sq_all[i, :] = Sq[k, :]
    out = dae(t=t, x=x, z=z, p=q, u=ca.SX(0, 1))
    w, dw = ca.vertcat(x, z, q), ca.vertcat(Sx, Sz, Sq_all)
    dode = ca.jtimes(out["ode"], w, dw) if nx else ca.SX(0, n)
    dalg = ca.jtimes(out["alg"], w, dw) if nz else ca.SX(0, n)
    empty = ca.SX(0, 1)
    return ca.Function(dae.name() + f"_sens{n}",
                       [t, ca.vertcat(x, ca.vec(Sx)), ca.vertcat(z, ca.vec(Sz)),
                        ca.vertcat(q, ca.vec(Sq)), empty],
                       [ca.vertcat(out["ode"], ca.vec(dode)), ca.vertcat(out["alg"], ca.vec(dalg)),
                        empty, empty], ca.dyn_in(), ca.dyn_out())


class _Integrators:
    """Sensitivity integrators of one simulator, per thread (they hold CVODES memory)."""

    def __init__(self, sim):
        self.sim = sim

    def dae(self, kind: str, n: int, active) -> ca.Function:
        base = self.sim.bridge_function if kind == "bridge" else self.sim.dae_function
        return self.sim.shared_function(("sensitivity_dae", kind, n, active),
                                        lambda: _sensitivity_dae(base, n, active))

    def grid(self, t0: float, grid, settings, n: int, active) -> ca.Function:
        cache = self.sim.thread_cache("tangent_integrators")
        key = ("grid", float(t0), tuple(np.round(grid, 15)), settings, n, active)
        F = cache.get(key)
        if F is None:
            if len(cache) > 256:
                cache.clear()
            F = cache[key] = ca.integrator("segment_sens", self.sim.plugin, self.dae("grid", n, active),
                                           float(t0), [float(v) for v in grid], settings.options())
        return F

    def bridge(self, settings, n: int, active) -> ca.Function:
        cache = self.sim.thread_cache("tangent_integrators")
        key = ("bridge", settings, n, active)
        F = cache.get(key)
        if F is None:
            F = cache[key] = ca.integrator("bridge_sens", self.sim.plugin, self.dae("bridge", n, active),
                                           0.0, [1.0], settings.options())
        return F


def _forward(sim, f: ca.Function, n: int) -> ca.Function:
    return sim.shared_function(("forward", f.name(), n), lambda: f.forward(n))


class Tangents:
    """The plan's steps on numbers with ``n`` tangent directions.

    After :func:`run_tangents`: ``DX``, ``DZ``, ``DE`` (detection points x rows x
    directions) hold the tangents of the states, algebraic states and event times at the
    detection points that ``filled`` marks (their values are the run's ``plan.XS``, ...);
    ``events[slot]`` = (t, dt, x, z, e, dx, dz, de) just after the event in that slot.
    Tangents are per unit of the scaled directions (see :func:`direction_seeds`)."""

    def __init__(self, model, plan, dP: np.ndarray):
        self.model, self.plan, self.sim = model, plan, model.simulator
        self.ints = _Integrators(self.sim)
        self.p, self.dP, self.n = plan.p, dP, dP.shape[1]
        m = model
        # rows of q = [p; e] whose tangents can be nonzero: the seeded parameters, e
        self.active = tuple(int(i) for i in np.flatnonzero(np.any(dP != 0, axis=1))) + \
            tuple(range(len(plan.p), len(plan.p) + len(m.no_events())))
        self.nx, self.nz = m.n_states, len(m.alg_names)
        self.e = m.no_events().astype(float)
        self.de = np.zeros((len(self.e), self.n))
        self.x, self.dx = self.directional(m.f_x0, [self.p], [dP])
        z0, self.dz = self.directional(m.f_z0, [self.p], [dP])
        self.z = plan.ZS[0] if plan.ZS is not None else z0
        n_det, ne = len(plan.det), len(self.e)
        self.DX = np.zeros((n_det, self.nx, self.n))
        self.DZ = np.zeros((n_det, self.nz, self.n))
        self.DE = np.zeros((n_det, ne, self.n))
        self.filled = np.zeros(n_det, dtype=bool)
        self.store(0)
        self.events: dict[int, tuple] = {}
        self.crossing_times: dict[int, tuple] = {}

    # -- helpers --------------------------------------------------------------------------
    def directional(self, f, args, seeds):
        """The first output of ``f`` and its tangents (rows x n) for input tangents ``seeds``."""
        rows = f.size1_out(0)
        nominal = self.sim.call_numeric(f, *args)
        fwd = _forward(self.sim, f, self.n)(*args, nominal, *seeds)
        fwd = fwd[0] if isinstance(fwd, (list, tuple)) else fwd
        return np.asarray(nominal, dtype=float).ravel(), np.asarray(fwd, dtype=float).reshape(rows, self.n)

    def directional_all(self, f, args, seeds) -> list[tuple[np.ndarray, np.ndarray]]:
        """Every output of ``f`` (a vector each) with its tangents (rows x n)."""
        nominal = f(*args)
        nominal = list(nominal) if isinstance(nominal, (list, tuple)) else [nominal]
        fwd = _forward(self.sim, f, self.n)(*args, *nominal, *seeds)
        fwd = list(fwd) if isinstance(fwd, (list, tuple)) else [fwd]
        return [(np.asarray(v, dtype=float).ravel(),
                 np.asarray(d, dtype=float).reshape(f.size1_out(k), self.n))
                for k, (v, d) in enumerate(zip(nominal, fwd))]

    def snapshot(self) -> tuple:
        return (self.x.copy(), self.z.copy(), self.e.copy(), self.dx.copy(), self.dz.copy(),
                self.de.copy())

    def time(self, ref):
        """A time reference's value [s] and tangents."""
        if ref.is_fixed:
            return float(ref.t), np.zeros(self.n)
        if ref.kind == "time_event":
            te, dte = self.directional(self.model.f_time_events, [self.p, self.e],
                                       [self.dP, self.de])
            return float(te[ref.index]), dte[ref.index]
        return self.crossing_times[ref.index]

    def store(self, pos: int) -> None:
        """Record the current tangents at detection point ``pos``."""
        self.DX[pos], self.DZ[pos], self.DE[pos] = self.dx, self.dz, self.de
        self.filled[pos] = True

    def at_detection_point(self, t: float) -> None:
        """Take the run's states where ``t`` is a detection point, and record the tangents."""
        pos = grid_index(self.plan.det, t)
        if pos is not None:
            self.x, self.z = self.plan.XS[pos], self.plan.ZS[pos]
            self.store(pos)

    def restart(self, x0, z0) -> None:
        """Take the run's states at a step's start (when the plan recorded them)."""
        if x0 is not None:
            self.x, self.z = np.asarray(x0, dtype=float), np.asarray(z0, dtype=float)

    # -- integration ----------------------------------------------------------------------
    def _integrate(self, F, q, dq, dx, dz, n_out):
        """Call a sensitivity integrator: (x, dx, z, dz) at each of its n_out points
        (``dq``: the tangents of q's active rows)."""
        n = dx.shape[1]
        r = F(x0=np.concatenate([self.x, dx.ravel(order="F")]),
              z0=np.concatenate([self.z, dz.ravel(order="F")]),
              p=np.concatenate([q, dq.ravel(order="F")]))
        X = np.asarray(r["xf"]).reshape(self.nx * (1 + n), n_out, order="F")
        Z = np.asarray(r["zf"]).reshape(self.nz * (1 + n), n_out, order="F")
        nx, nz = self.nx, self.nz
        return (X[:nx], X[nx:].reshape(nx, n, n_out, order="F"),
                Z[:nz], Z[nz:].reshape(nz, n, n_out, order="F"))

    def _call(self, build, q, dq, dx, dz, n_out, active):
        """All directions in one integration; one at a time if that fails (the combined
        error control can stall right after a switch where each direction alone passes)."""
        dq = dq[list(active)]
        try:
            return self._integrate(build(dx.shape[1]), q, dq, dx, dz, n_out)
        except RuntimeError:
            if dx.shape[1] == 1:
                raise
        parts = [self._integrate(build(1), q, dq[:, j:j + 1], dx[:, j:j + 1], dz[:, j:j + 1], n_out)
                 for j in range(dx.shape[1])]
        return (parts[0][0], np.concatenate([pt[1] for pt in parts], axis=1),
                parts[0][2], np.concatenate([pt[3] for pt in parts], axis=1))

    def bridge(self, t0, dt0, T, dT, extra_T: bool = False):
        """Bridge over a duration T from t0 (with tangents dt0, dT); with ``extra_T`` one
        more direction: the derivative in T itself (last column)."""
        dq = np.vstack([self.dP, self.de, dt0[None, :], dT[None, :]])
        dx, dz = self.dx, self.dz
        if extra_T:
            unit = np.zeros((dq.shape[0], 1))
            unit[-1] = 1.0
            dq = np.hstack([dq, unit])
            dx = np.hstack([dx, np.zeros((self.nx, 1))])
            dz = np.hstack([dz, np.zeros((self.nz, 1))])
        q = np.concatenate([self.p, self.e, [t0, T]])
        active = self.active + (len(q) - 2, len(q) - 1)
        x, dxs, z, dzs = self._call(lambda n: self.ints.bridge(self.plan.settings, n, active),
                                    q, dq, dx, dz, 1, active)
        return x[:, 0], dxs[:, :, 0], z[:, 0], dzs[:, :, 0]

    def segment(self, seg: Segment) -> None:
        """One segment: the same pieces as :meth:`Simulator.advance`."""
        self.restart(seg.x0, seg.z0)
        ta, dta = self.time(seg.start)
        tb, dtb = self.time(seg.end)
        pts = [float(v) for v in seg.inner] + ([tb] if seg.end.is_fixed else [])
        cur, dcur = ta, dta
        if pts and not seg.start.is_fixed:
            self.x, self.dx, self.z, self.dz = self.bridge(cur, dcur, pts[0] - cur, -dcur)
            self.at_detection_point(pts[0])
            cur, dcur, pts = pts[0], np.zeros(self.n), pts[1:]
        if pts:
            F = lambda n: self.ints.grid(cur, pts, self.plan.settings, n, self.active)  # noqa: E731
            q, dq = np.concatenate([self.p, self.e]), np.vstack([self.dP, self.de])
            X, dX, Z, dZ = self._call(F, q, dq, self.dx, self.dz, len(pts), self.active)
            pos = np.searchsorted(self.plan.det, np.asarray(pts) - TIME_MATCH)
            self.DX[pos], self.DZ[pos] = dX.transpose(2, 0, 1), dZ.transpose(2, 0, 1)
            self.DE[pos] = self.de
            self.filled[pos] = True
            self.dx, self.dz = dX[:, :, -1], dZ[:, :, -1]
            self.x, self.z = self.plan.XS[pos[-1]], self.plan.ZS[pos[-1]]
            cur, dcur = pts[-1], np.zeros(self.n)
        if not seg.end.is_fixed:
            self.x, self.dx, self.z, self.dz = self.bridge(cur, dcur, tb - cur, dtb - dcur)
            self.at_detection_point(tb)

    def crossing(self, step_no: int, st: CrossingStep) -> None:
        """A located crossing: the implicit-function derivative of its time, the state
        just after it, the event time it sets."""
        self.restart(st.x0, st.z0)
        ta, dta = self.time(st.start)
        T = float(st.duration)
        xb, dxb, zb, dzb = self.bridge(ta, dta, T, np.zeros(self.n), extra_T=True)
        sx, sz = dxb[:, -1:], dzb[:, -1:]
        m = self.model
        seeds = [np.append(dta, 1.0)[None, :], dxb, dzb,
                 np.hstack([self.dP, np.zeros((len(self.p), 1))]),
                 np.hstack([self.de, np.zeros((len(self.e), 1))])]
        saved, self.n = self.n, self.n + 1
        try:
            _, dg = self.directional(m.f_cond, [ta + T, xb, zb, self.p, self.e], seeds)
        finally:
            self.n = saved
        i = st.crossing.index
        slope = dg[i, -1]
        if slope == 0.0 or not np.isfinite(slope):
            raise SimulationError(f"{st.crossing.kind.value} '{st.crossing.name}' is tangential at "
                                  f"t = {st.time:.9g} s: its time is not differentiable")
        dT = -dg[i, :-1] / slope
        self.x, self.z = xb, zb
        self.dx = dxb[:, :-1] + sx @ dT[None, :]
        self.dz = dzb[:, :-1] + sz @ dT[None, :]
        t_cross, dt_cross = ta + T, dta + dT
        self.crossing_times[step_no] = (t_cross, dt_cross)
        slot = st.crossing.event_slot
        if slot is not None:
            self.e, self.de = self.e.copy(), self.de.copy()
            self.e[slot], self.de[slot] = t_cross, dt_cross
            self.events[slot] = (t_cross, dt_cross) + self.snapshot()
        if getattr(st.crossing, "action", None) is not None:
            self.act(st.crossing, t_cross, dt_cross)
        pos = grid_index(self.plan.det, t_cross)
        if pos is not None:
            self.store(pos)

    def act(self, crossing, t: float, dt: np.ndarray) -> None:
        """A transition's action x+, e+ = h(t, x, z, p, e) with its tangents (the next
        segment starts at t, so the change of the rate enters through dt as in the
        replay); the algebraic states keep their tangents, as in the replay."""
        f = self.model.f_actions[crossing.action]
        (x, dx), (e, de) = self.directional_all(
            f, [t, self.x, self.z, self.p, self.e], [dt[None, :], self.dx, self.dz, self.dP, self.de])
        self.x, self.dx, self.e, self.de = x, dx, e, de

    def action(self, st) -> None:
        """A transition that held where it became watched (an ActionStep)."""
        self.restart(st.x0, st.z0)
        self.e = np.asarray(st.e0, dtype=float)
        t, dt = self.time(st.at)
        self.act(st.crossing, t, dt)
        pos = grid_index(self.plan.det, t)
        if pos is not None:
            self.store(pos)


def run_tangents(model, plan, dP: np.ndarray) -> Tangents:
    """Walk ``plan`` with the tangent directions ``dP`` (parameters x directions)."""
    tr = Tangents(model, plan, dP)
    for step_no, step in enumerate(plan.steps):
        if isinstance(step, Segment):
            tr.segment(step)
        elif isinstance(step, CrossingStep):
            tr.crossing(step_no, step)
        else:  # an ActionStep
            tr.action(step)
    return tr


def _variable_row(model, k: int) -> ca.Function:
    """Variable (or output) row k of ``model.f_vars`` / ``f_out`` alone, same inputs."""
    nv = len(model.var_names)
    f, i = (model.f_vars, k) if k < nv else (model.f_out, k - nv)

    def build():
        ins = f.sx_in()
        return ca.Function(f"row_{k}", ins, [f.call(ins)[0][i]])
    return model.simulator.shared_function(("variable_row", k), build)


def row_trajectory(graph, name: str) -> ca.MX:
    """One variable of ``graph`` over its output samples, computed alone (a metric reads
    a few rows; ``Graph.variables`` evaluates them all): a ``Graph`` ``rows`` hook."""
    n = len(graph.t)
    f = _variable_row(graph.model, graph.row(name))
    return f.map(n)(ca.DM(graph.t).T, graph.X, graph.Z, ca.repmat(graph.P, 1, n), graph.E)


class SampleGraph:
    """What the metrics read from a run, as free MX symbols: the parameters, the states
    at the output samples, the final event times and the states just after each fired
    event. A :class:`~cedecouple.analysis.sensitivity.Graph` built on these symbols
    (``graph``) serves the metric kinds' symbolic reductions unchanged; the metrics as a
    function of the symbols are differentiated numerically with the tangents.
    ``graph_args``: the arguments of a ``Graph`` on these symbols."""

    def __init__(self, model, t_out: np.ndarray, fired: tuple[int, ...]):
        m = model
        nx, nz, ne, n = m.n_states, len(m.alg_names), len(m.no_events()), len(t_out)
        self.P = ca.MX.sym("p", len(m.parameter_names))
        self.X, self.Z, self.E = ca.MX.sym("X", nx, n), ca.MX.sym("Z", nz, n), ca.MX.sym("E", ne, n)
        self.final_e = ca.MX.sym("e", ne)
        self.fired = fired
        self.event_syms = {s: (ca.MX.sym(f"t{s}"), ca.MX.sym(f"x{s}", nx), ca.MX.sym(f"z{s}", nz),
                               ca.MX.sym(f"e{s}", ne)) for s in fired}
        self.graph_args = (m, self.P, t_out, self.X, self.Z, self.E, self.event_syms, self.final_e)

    def inputs(self) -> list:
        ev = [v for s in self.fired for v in self.event_syms[s]]
        return [self.P, self.X, self.Z, self.E, self.final_e] + ev

    def values(self, tr: Tangents, plan, out_pos: np.ndarray) -> tuple[list, list]:
        """Numeric inputs and their tangents (CasADi forward-seed layout), in the order
        of :meth:`inputs`."""
        def tangent(D):  # (points x rows x n) -> (rows x n_out*n), direction-major columns
            return D[out_pos].transpose(1, 0, 2).reshape(D.shape[1], len(out_pos) * tr.n, order="F")
        X, Z, E = plan.XS[out_pos].T, plan.ZS[out_pos].T, plan.ES[out_pos].T
        dX, dZ, dE = tangent(tr.DX), tangent(tr.DZ), tangent(tr.DE)
        nominal = [plan.p, X, Z, E, tr.e]
        tangents = [tr.dP, dX, dZ, dE, tr.de]
        for s in self.fired:
            t, dt, x, z, e, dx, dz, de = tr.events[s]
            nominal += [t, x, z, e]
            tangents += [dt[None, :], dx, dz, de]
        return nominal, tangents
