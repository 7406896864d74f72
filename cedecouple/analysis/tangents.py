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

Integral metrics add their integrands as quadratures (and the quadratures' tangents,
``dq' = y_x S + y_z S_z + y_q S_q``, in the error test as in the run). The tangents are
kept at every knot of the run (:mod:`cedecouple.simulate.knots`), so a located extremum
or an integral reached at a duration tau from a knot is differentiated by one bridge
over tau from there (:meth:`Tangents.value_at`, :meth:`Tangents.integral_to`): the envelope theorem's dy/dp at the
located time, and the tangent of the quadrature.

The tangent directions are scaled by the parameter's magnitude (d/d ln p), so that the
integrator's error control, which includes the sensitivities, works on numbers of the
size of the states. The metrics are then differentiated by a small CasADi function of
the sampled states alone (:mod:`cedecouple.analysis.tangent_metrics`): no integrator is
part of any graph, so nothing is rebuilt per plan except the integrators for new grids,
which the run needs too.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import SimulationError
from ..simulate.plan import TIME_MATCH, CrossingStep, Segment, grid_index
from ..simulate.stopping import quiet_stderr
from ..simulate.watch import Watch
from .consistent import run_z_after
from .plan_walk import walk_plan
from .simultaneous import check_together
from .tangent_integrators import Integrators, forward
from .tangent_points import PointTangents, TangentPoint, variable_row

__all__ = ["Tangents", "run_tangents", "direction_seeds", "variable_row"]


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


class Tangents(PointTangents):
    """The plan's steps on numbers with ``n`` tangent directions.

    After :func:`run_tangents`: ``DX``, ``DZ``, ``DE`` (detection points x rows x
    directions) hold the tangents of the states, algebraic states and event times at the
    detection points that ``filled`` marks (their values are the run's ``plan.XS``, ...);
    ``events[slot]`` = (t, dt, x, z, e, dx, dz, de) just after the event in that slot;
    :meth:`knot` gives the tangents at any knot of the run, :meth:`value_at` and
    :meth:`integral_to` at a duration from one. Tangents are per unit of the scaled directions (see :func:`direction_seeds`).
    ``integrands``: the variables whose integrals (and their tangents) are carried;
    ``names``: the parameters of the directions (for messages)."""

    def __init__(self, model, plan, dP: np.ndarray, integrands=(), result=None, names=None):
        self.model, self.plan, self.sim, self.names = model, plan, model.simulator, names
        self.watch = Watch(False, (), tuple(integrands)) if integrands else None
        self.ints = Integrators(self.sim, self.watch)
        self.p, self.dP, self.n = plan.p, dP, dP.shape[1]
        self.nq = len(integrands)
        self.result = result
        m = model
        # rows of q = [p; e] whose tangents can be nonzero: the seeded parameters, e
        self.active = tuple(int(i) for i in np.flatnonzero(np.any(dP != 0, axis=1))) + \
            tuple(range(len(plan.p), len(plan.p) + len(m.no_events())))
        self.nx, self.nz = m.n_states, len(m.alg_names)
        self.e = m.no_events().astype(float)
        self.de = np.zeros((len(self.e), self.n))
        self.dq = np.zeros((self.nq, self.n))
        f_x0, f_z0 = m.start_functions(self.p, self.sim.call_numeric)
        self.x, self.dx = self.directional(f_x0, [self.p], [dP])
        z0, self.dz = self.directional(f_z0, [self.p], [dP])
        self.z = plan.ZS[0] if plan.ZS is not None else z0
        if self.nz:  # the run's z at the start is consistent; f_z0 may be only its guess
            self.dz = self._consistent_dz(float(plan.det[0]), np.zeros(self.n))
        n_det, ne = len(plan.det), len(self.e)
        self.DX = np.zeros((n_det, self.nx, self.n))
        self.DZ = np.zeros((n_det, self.nz, self.n))
        self.DE = np.zeros((n_det, ne, self.n))
        self.filled = np.zeros(n_det, dtype=bool)
        self.store(0)
        self.events: dict[int, tuple] = {}
        self.crossing_times: dict[int, tuple] = {}
        # tangents at the knots: (dt, dx, dz, de, dq) by reference; a segment's columns as
        # one block (dts, DX, DZ, de, DQ); a crossing's start, for its 'before' knot
        zero = np.zeros(self.n)
        self.last = ("start",)
        self.knot_tangents: dict[tuple, tuple] = {self.last: (zero, self.dx, self.dz, self.de, self.dq)}
        self.blocks: dict[int, tuple] = {}
        self.starts: dict[int, tuple] = {}
        self._knot_index: dict[tuple, int] | None = None

    # -- helpers --------------------------------------------------------------------------
    def directional(self, f, args, seeds):
        """The first output of ``f`` and its tangents (rows x n) for input tangents ``seeds``."""
        rows = f.size1_out(0)
        nominal = self.sim.call_numeric(f, *args)
        fwd = forward(self.sim, f, self.n)(*args, nominal, *seeds)
        fwd = fwd[0] if isinstance(fwd, (list, tuple)) else fwd
        return np.asarray(nominal, dtype=float).ravel(), np.asarray(fwd, dtype=float).reshape(rows, self.n)

    def directional_all(self, f, args, seeds) -> list[tuple[np.ndarray, np.ndarray]]:
        """Every output of ``f`` (a vector each) with its tangents (rows x n)."""
        nominal = f(*args)
        nominal = list(nominal) if isinstance(nominal, (list, tuple)) else [nominal]
        fwd = forward(self.sim, f, self.n)(*args, *nominal, *seeds)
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
    def _integrate(self, F, x, z, q, dq, dx, dz, n_out):
        """Call a sensitivity integrator from (x, z): (x, dx, z, dz, dquad) at each of its
        n_out points (``dq``: the tangents of q's active rows; dquad: the tangents of the
        quadratures from the start, nq x n x n_out)."""
        n = dx.shape[1]
        r = F(x0=np.concatenate([x, dx.ravel(order="F")]),
              z0=np.concatenate([z, dz.ravel(order="F")]),
              p=np.concatenate([q, dq.ravel(order="F")]))
        X = np.asarray(r["xf"]).reshape(self.nx * (1 + n), n_out, order="F")
        Z = np.asarray(r["zf"]).reshape(self.nz * (1 + n), n_out, order="F")
        nx, nz, nq = self.nx, self.nz, self.nq
        if nq:
            Q = np.asarray(r["qf"]).reshape(nq * (1 + n), n_out, order="F")[nq:]
            dQ = Q.reshape(nq, n, n_out, order="F")
        else:
            dQ = np.zeros((0, n, n_out))
        return (X[:nx], X[nx:].reshape(nx, n, n_out, order="F"),
                Z[:nz], Z[nz:].reshape(nz, n, n_out, order="F"), dQ)

    def _call(self, build, x, z, q, dq, dx, dz, n_out, active):
        """All directions in one integration; one at a time if that fails (the combined
        error control can stall right after a switch where each direction alone passes).
        Returns (x, dx, z, dz, dquad, together): ``together`` is False where the directions
        were integrated one at a time, each along its own trajectory (x, z: the first's)."""
        dq = dq[list(active)]
        with quiet_stderr():  # CasADi's dump of a failing integrator's inputs (~200 lines)
            try:
                return self._integrate(build(dx.shape[1]), x, z, q, dq, dx, dz, n_out) + (True,)
            except RuntimeError as err:
                failed = err
            try:
                parts = [] if dx.shape[1] == 1 else [
                    self._integrate(build(1), x, z, q, dq[:, j:j + 1], dx[:, j:j + 1], dz[:, j:j + 1], n_out)
                    for j in range(dx.shape[1])]
            except RuntimeError as err:
                failed = err
                parts = []
        if not parts:
            said = str(failed).strip().splitlines()[-1][:200]
            raise SimulationError(
                f"'{self.model.name}': the tangents' sensitivity integration failed (d/d "
                f"{', '.join(self.names or ())}; the integrator said: {said}); the run itself "
                "succeeded: a tighter rtol, a smaller max_step or method='replay' may pass")
        return (parts[0][0], np.concatenate([pt[1] for pt in parts], axis=1),
                parts[0][2], np.concatenate([pt[3] for pt in parts], axis=1),
                np.concatenate([pt[4] for pt in parts], axis=1), len(parts) == 1)

    def bridge_from(self, s: TangentPoint, T: float, dT, extra_T: bool = False):
        """Bridge over a duration T from the point ``s`` (tangents ``s.dt``, ``dT``);
        with ``extra_T`` one more direction: the derivative in T itself (last column).
        Returns (x, dx, z, dz, dquad) at the end (dquad: of the quadratures over T)."""
        return self._bridge(s, T, dT, extra_T)[:5]

    def _bridge(self, s: TangentPoint, T: float, dT, extra_T: bool = False):
        """:meth:`bridge_from` and whether its directions were integrated together
        (:meth:`_call`)."""
        dq = np.vstack([self.dP, s.de, s.dt[None, :], dT[None, :]])
        dx, dz = s.dx, s.dz
        if extra_T:
            unit = np.zeros((dq.shape[0], 1))
            unit[-1] = 1.0
            dq = np.hstack([dq, unit])
            dx = np.hstack([dx, np.zeros((self.nx, 1))])
            dz = np.hstack([dz, np.zeros((self.nz, 1))])
        q = np.concatenate([self.p, s.e, [s.t, T]])
        active = self.active + (len(q) - 2, len(q) - 1)
        x, dxs, z, dzs, dQ, together = self._call(lambda n: self.ints.bridge(self.plan.settings, n, active),
                                                  s.x, s.z, q, dq, dx, dz, 1, active)
        return x[:, 0], dxs[:, :, 0], z[:, 0], dzs[:, :, 0], dQ[:, :, 0], together

    def bridge(self, t0, dt0, T, dT, extra_T: bool = False):
        """:meth:`bridge_from` the current point at time t0 (tangent dt0)."""
        here = TangentPoint(t0, self.x, self.z, self.e, dt0, self.dx, self.dz, self.de, self.dq)
        return self.bridge_from(here, T, dT, extra_T)

    def segment(self, step_no: int, seg: Segment) -> None:
        """One segment: the same pieces as :meth:`Simulator.advance`."""
        self.restart(seg.x0, seg.z0)
        ta, dta = self.time(seg.start)
        tb, dtb = self.time(seg.end)
        pts = [float(v) for v in seg.inner] + ([tb] if seg.end.is_fixed else [])
        cur, dcur = ta, dta
        cols = []  # (dt, dx, dz, dq) at each column of seg.times, in blocks
        if pts and not seg.start.is_fixed:
            self.x, self.dx, self.z, self.dz, dqb = self.bridge(cur, dcur, pts[0] - cur, -dcur)
            self.dq = self.dq + dqb
            cols.append((np.zeros((1, self.n)), self.dx[None], self.dz[None], self.dq[None]))
            self.at_detection_point(pts[0])
            cur, dcur, pts = pts[0], np.zeros(self.n), pts[1:]
        if pts:
            F = lambda n: self.ints.grid(cur, pts, self.plan.settings, n, self.active)  # noqa: E731
            q, dq = np.concatenate([self.p, self.e]), np.vstack([self.dP, self.de])
            X, dX, Z, dZ, dQ, _ = self._call(F, self.x, self.z, q, dq, self.dx, self.dz, len(pts),
                                             self.active)
            pos = np.searchsorted(self.plan.det, np.asarray(pts) - TIME_MATCH)
            self.DX[pos], self.DZ[pos] = dX.transpose(2, 0, 1), dZ.transpose(2, 0, 1)
            self.DE[pos] = self.de
            self.filled[pos] = True
            DQ = self.dq[None] + dQ.transpose(2, 0, 1)
            cols.append((np.zeros((len(pts), self.n)), dX.transpose(2, 0, 1), dZ.transpose(2, 0, 1), DQ))
            self.dx, self.dz, self.dq = dX[:, :, -1], dZ[:, :, -1], DQ[-1]
            self.x, self.z = self.plan.XS[pos[-1]], self.plan.ZS[pos[-1]]
            cur, dcur = pts[-1], np.zeros(self.n)
        if not seg.end.is_fixed:
            T = seg.to_end(cur, tb)  # as Simulator.advance
            self.x, self.dx, self.z, self.dz, dqb = self.bridge(cur, dcur, T, dtb - dcur)
            self.dq = self.dq + dqb
            cols.append((dtb[None], self.dx[None], self.dz[None], self.dq[None]))
            self.at_detection_point(tb)
        self.blocks[step_no] = tuple(np.concatenate(c) for c in zip(*cols)) + (self.de,)
        self.last = ("seg", step_no, len(seg.times) - 1)

    def crossing(self, step_no: int, st: CrossingStep) -> None:
        """A located crossing: the derivative of its time (:meth:`_root_time` or
        :meth:`_time_event_time`), the state just after it, the event time it sets."""
        self.restart(st.x0, st.z0)
        ta, dta = self.time(st.start)
        start = TangentPoint(ta, self.x, self.z, self.e, dta, self.dx, self.dz, self.de, self.dq)
        timing = (self._time_event_time if st.time_event is not None else
                  self._jump_time if st.cofired == "jump" else
                  lambda *a: self._root_time(*a, on_root=self.plan.root_at_start(step_no)))
        self.x, self.dx, self.z, self.dz, dqs, dT = timing(st, start)
        self.starts[step_no] = (start, dT)
        for dqb in dqs:  # the quadratures' tangents over the bridge, in order
            self.dq = self.dq + dqb
        t_cross, dt_cross = ta + float(st.duration), dta + dT
        self.crossing_times[step_no] = (t_cross, dt_cross)
        slot = st.crossing.event_slot
        if slot is not None:
            self.e, self.de = self.e.copy(), self.de.copy()
            self.e[slot], self.de[slot] = t_cross, dt_cross
            self.events[slot] = (t_cross, dt_cross) + self.snapshot()
        if getattr(st.crossing, "action", None) is not None:
            self.act(st.crossing, t_cross, dt_cross, step_no)
        pos = grid_index(self.plan.det, t_cross)
        if pos is not None:
            self.store(pos)
        self.last = ("after", step_no)
        self.knot_tangents[self.last] = (dt_cross, self.dx, self.dz, self.de, self.dq)

    def _root_time(self, st: CrossingStep, start: TangentPoint, on_root: float | None = None) -> tuple:
        """A smooth root at ``t* = t_a + T``: ``dT = -(dg/dp at fixed T) / (dg/dT)``, from
        the bridge with one more direction (T itself); (x, dx, z, dz, dquad, dT) just past
        it (dquad: the quadratures' tangents' terms). ``on_root``: :meth:`Plan.root_at_start`,
        the rates in T then the bridge's to the knot before the root (before the switch).

        Where that bridge's directions had to be integrated one at a time (:meth:`_call`),
        each ends on its own trajectory, within the tolerance of the root but on either side
        of the switch, so dx/dp and dx/dT do not fit together; the state's tangents are then
        those of one more bridge whose duration moves by dT (:meth:`_moving_end`)."""
        ta, T = start.t, float(st.duration)
        xb, dxb, zb, dzb, dqb, together = self._bridge(start, T, np.zeros(self.n), extra_T=True)
        rates = (xb, dxb, zb, dzb, dqb) if on_root is None else self.bridge_from(start, on_root, np.zeros(self.n), True)
        sx, sz, sq = (d[:, -1:] for d in rates[1::2] + rates[4:])
        seeds = [np.append(start.dt, 1.0)[None, :], dxb, dzb,
                 np.hstack([self.dP, np.zeros((len(self.p), 1))]),
                 np.hstack([self.de, np.zeros((len(self.e), 1))])]
        saved, self.n = self.n, self.n + 1
        try:
            _, dg = self.directional(self.model.f_cond, [ta + T, xb, zb, self.p, self.e], seeds)
        finally:
            self.n = saved
        i = st.crossing.index
        slope = dg[i, -1]
        if st.cofired == "root":  # a root at the instant of the step before it
            check_together(self.plan, st, dg[i, :-1], slope, start.dt, self.names)
        if slope == 0.0 or not np.isfinite(slope):
            raise SimulationError(f"{st.crossing.kind.value} '{st.crossing.name}' is tangential at "
                                  f"t = {st.time:.9g} s: its time is not differentiable")
        dT = -dg[i, :-1] / slope
        if not together and on_root is None:
            return self._moving_end(start, T, dT)
        return (xb, dxb[:, :-1] + sx @ dT[None, :], zb, dzb[:, :-1] + sz @ dT[None, :],
                (dqb[:, :-1], sq @ dT[None, :]), dT)

    def _moving_end(self, start: TangentPoint, T: float, dT: np.ndarray) -> tuple:
        """The state just past a root at ``start.t + T`` [s] from one bridge whose duration
        moves by ``dT`` (tangents), so that each direction's dx/dp and its move with the root
        come from one trajectory; (x, dx, z, dz, dquad, dT). Moving with the root, the
        condition's tangent at the end is 0: the switch stays at the bridge's end in every
        direction. A graze of a 1e6 N/m stop 1 um deep (tests/test_excursion_floor.py) had
        d/dp of the split bridge end 1.1e-12 m before the wall and d/dT 2.6e-12 m past it:
        its spring made the rate in T 2.6e-4 m/s^2 too large, which times |dT| = 2.1 s put the
        velocity just past the touch, and the peak force's gradient, 2.4e-4 off."""
        x, dx, z, dz, dqb = self.bridge_from(start, T, dT)
        return x, dx, z, dz, (dqb,), dT

    def _time_event_time(self, st: CrossingStep, start: TangentPoint) -> tuple:
        """A crossing fired by the jump of time event ``st.time_event``: its time is the
        time event's, ``dT = dt_e - dt_a``; the bridge to it takes that tangent of its
        duration (as a segment's bridge to a time event); (x, dx, z, dz, dquad, dT)."""
        _, dte = self.time(st.time_event_ref())
        dT = dte - start.dt
        x, dx, z, dz, dqb = self.bridge_from(start, float(st.duration), dT)
        return x, dx, z, dz, (dqb,), dT

    def _jump_time(self, st: CrossingStep, start: TangentPoint) -> tuple:
        """Its condition jumped across zero at the step before it: that step's time, dT = 0."""
        return start.x, start.dx, start.z, start.dz, (), np.zeros(self.n)

    def act(self, crossing, t: float, dt: np.ndarray, step_no: int) -> None:
        """A transition's action x+, e+ = h(t, x, z, p, e) with its tangents (the next
        segment starts at t, so the change of the rate enters through dt as in the
        replay); the algebraic states are the run's after the reset, with the
        implicit-function tangents dz+ = -A_z^-1 (A_t dt + A_x dx+ + A_p dp + A_e de+)."""
        f = self.model.f_actions[crossing.action]
        (x, dx), (e, de) = self.directional_all(
            f, [t, self.x, self.z, self.p, self.e], [dt[None, :], self.dx, self.dz, self.dP, self.de])
        self.x, self.dx, self.e, self.de = x, dx, e, de
        if self.nz:
            self.z = np.asarray(run_z_after(self.plan, step_no), dtype=float)
            self.dz = self._consistent_dz(t, dt)

    def _consistent_dz(self, t: float, dt: np.ndarray) -> np.ndarray:
        """The tangents of the algebraic states (the run's, consistent) at time t [s] with
        the current x, p, e and their tangents: dz = -A_z^-1 (A_t dt + A_x dx + A_p dp + A_e de)."""
        args = [t, self.x, self.z, self.p, self.e]
        _, dA = self.directional(self.model.f_alg, args, [dt[None, :], self.dx,
                                                          np.zeros((self.nz, self.n)), self.dP, self.de])
        return -np.linalg.solve(self._alg_jacobian(*args), dA)

    def _alg_jacobian(self, *args) -> np.ndarray:
        """dA/dz of the algebraic equations at (t, x, z, p, e)."""
        m = self.model

        def build():
            ins = m.f_alg.sx_in()
            return ca.Function("alg_jac_z", ins, [ca.jacobian(m.f_alg.call(ins)[0], ins[2])])
        return np.asarray(self.sim.shared_function(("alg_jacobian_z",), build)(*args), dtype=float)

    def action(self, step_no: int, st) -> None:
        """A transition that held where it became watched (an ActionStep)."""
        self.restart(st.x0, st.z0)
        self.e = np.asarray(st.e0, dtype=float)
        t, dt = self.time(st.at)
        self.act(st.crossing, t, dt, step_no)
        pos = grid_index(self.plan.det, t)
        if pos is not None:
            self.store(pos)
        # the run keeps the state after the actions at its latest knot
        self.knot_tangents[self.last] = (self._knot_tangents(self.last)[0], self.dx, self.dz,
                                         self.de, self.dq)


def run_tangents(model, plan, dP: np.ndarray, integrands=(), result=None, names=None) -> Tangents:
    """Walk ``plan`` with the tangent directions ``dP`` (parameters x directions, of the
    parameters ``names``), with the integrals of ``integrands``; ``result``: the run (its
    knots, for the points between them: :meth:`Tangents.value_at`, :meth:`Tangents.integral_to`)."""
    return walk_plan(plan, Tangents(model, plan, dP, integrands, result, names))
