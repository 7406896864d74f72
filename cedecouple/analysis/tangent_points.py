"""The tangents a metric asks for at the knots of a run and at points between them
(:class:`~cedecouple.analysis.tangents.Tangents` has them): the values and tangents at a
knot, a variable at a duration past one (a located extremum: the envelope theorem's
dy/dp, one bridge over that duration), an integral to such a point, and a smooth
maximum's stretch.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import SimulationError
from ..simulate.trajectory_points import point_state
from ..simulate.smoothmax import SHORT_OF_CROSSING

__all__ = ["PointTangents", "TangentPoint", "variable_row"]


class TangentPoint:
    """A point of the walk: values (t, x, z, e) and tangents (dt, dx, dz, de, dq)."""

    __slots__ = ("t", "x", "z", "e", "dt", "dx", "dz", "de", "dq")

    def __init__(self, t, x, z, e, dt, dx, dz, de, dq):
        self.t, self.x, self.z, self.e = t, x, z, e
        self.dt, self.dx, self.dz, self.de, self.dq = dt, dx, dz, de, dq


class PointTangents:
    """The knot and point queries of :class:`~cedecouple.analysis.tangents.Tangents`
    (which provides the run, its bridges and the directional derivatives)."""

    def _knot_tangents(self, ref: tuple) -> tuple:
        """(dt, dx, dz, de, dq) at the knot ``ref``; the side before a crossing is
        integrated when first asked for (a bridge from the crossing's start over the
        run's duration to it, a duration that moves with the crossing time)."""
        hit = self.knot_tangents.get(ref)
        if hit is None and ref[0] == "seg":
            dts, DX, DZ, DQ, de = self.blocks[ref[1]]
            k = ref[2]
            hit = (dts[k], DX[k], DZ[k], de, DQ[k])
        elif hit is None and ref[0] == "before":
            start, dT = self.starts[ref[1]]
            _, dx, _, dz, dqb = self.bridge_from(start, float(self.plan.before[ref[1]]), dT)
            hit = self.knot_tangents[ref] = (start.dt + dT, dx, dz, start.de, start.dq + dqb)
        if hit is None:
            raise SimulationError(f"internal: the tangents have no knot {ref}")
        return hit

    def knot(self, ref: tuple) -> TangentPoint:
        """Values (the run's, :attr:`Result.knots`) and tangents at the knot ``ref``."""
        kn = self.result.knots
        if self._knot_index is None:
            self._knot_index = {r: i for i, r in enumerate(kn.refs)}
        i = self._knot_index[ref]
        return TangentPoint(float(kn.t[i]), kn.X[i], kn.Z[i], kn.E[i], *self._knot_tangents(ref))

    def _fixed(self, s: TangentPoint, at: float | None) -> np.ndarray:
        """The tangent of the duration tau [s] from the knot ``s``: zero, or, for a point
        at a fixed time ``at`` [s] (a window's edge), minus the knot's time tangent (the
        point does not move with a crossing's knot)."""
        return np.zeros(self.n) if at is None else -s.dt

    def value_at(self, ref: tuple, tau: float, name: str, at: float | None = None,
                 left: bool = False) -> tuple[float, np.ndarray]:
        """``name`` at a duration tau [s] from the knot ``ref`` and its tangents (with
        ``at``: at that fixed time, tau past the knot; ``left``: tau < 0, the left limit
        at a time event's knot, its state the knot's, at a fixed time by the law before
        the event, as the replay's :meth:`~cedecouple.analysis.graph.Graph.value_at`): at a
        located extremum, the envelope theorem's dy/dp (one bridge over tau for the
        tangents). It is evaluated at the run's own state there (the search's bridge,
        :func:`~cedecouple.simulate.trajectory_points.point_state`), where dy/dt = 0, not at
        the tangent bridge's: the two differ by their integration errors, and a peak just past
        a stiff contact's touch (y = A s - k d^1.5 peaks at d = (A / 1.5 k)^2, 4e-13 m for
        1e8 N/m^1.5) gave the contact's stiffness at the wrong depth, the gradient off by a
        factor 2 to 3 or of the wrong sign."""
        s = self.knot(ref)
        x, dx, z, dz, dt = s.x, s.dx, s.z, s.dz, s.dt
        if tau > 0 or _moves(s, at):  # on a knot that moves: a bridge of length 0
            dT = self._fixed(s, at)
            start = TangentPoint(s.t + tau, s.x, s.z, s.e, s.dt, s.dx, s.dz, s.de, s.dq) if left else s
            _, dx, _, dz, _ = self.bridge_from(start, max(float(tau), 0.0), dT)
            if tau > 0:
                x, z = point_state(self.result, self._knot_index[ref], tau)
            dt = s.dt + dT
        v, dv = self.directional(variable_row(self.model, name), [s.t + tau, x, z, self.p, s.e],
                                 [dt[None, :], dx, dz, self.dP, s.de])
        return float(v[0]), dv[0]

    def integral_to(self, ref: tuple, tau: float, name: str, at: float | None = None) -> tuple[float, np.ndarray]:
        """The integral of ``name`` from the start to a duration tau [s] from the knot
        ``ref`` (with ``at``: to that fixed time, tau past the knot; the run's value, as
        :func:`~cedecouple.simulate.trajectory_points.point_integral`) and its tangents."""
        s = self.knot(ref)
        res = self.result
        run_row = res.watch.integral_row(name, len(self.model.crossings))
        row = self.watch.integrands.index(name)
        value, dv = float(res.knots.Q[self._knot_index[ref], run_row]), s.dq[row]
        if tau > 0 or _moves(s, at):  # on a knot that moves: a bridge of length 0
            dv = dv + self.bridge_from(s, float(tau), self._fixed(s, at))[4][row]
        if tau > 0:
            pe = np.concatenate([self.p, s.e])
            qb = self.sim.bridge(s.x, s.z, pe, s.t, float(tau), self.plan.settings, None, res.watch)[2]
            value += float(np.asarray(qb).ravel()[run_row])
        return value, dv

    def exp_integral(self, a: tuple, tau_a: float, b: tuple, tau_b: float, shift: float,
                     integrand: tuple, at_a: float | None = None,
                     at_b: float | None = None) -> tuple[float, np.ndarray]:
        """A smooth maximum's stretch, from tau_a [s] past knot ``a`` to tau_b [s] past knot
        ``b``: the integral of exp(rho (s y) - shift) (``integrand`` = (y, s, rho)) and its
        tangents (the shift is a constant: it cancels in the aggregate). ``at_a``,
        ``at_b``: the start, the end, at a fixed time [s] (a window's edge, tau past the
        knot), not moving with the knot.

        A stretch that ends on the side before a crossing stops
        :data:`~cedecouple.simulate.smoothmax.SHORT_OF_CROSSING` of its length earlier and
        the rest is a trapezoid, as in the run (``smoothmax.window_integral``)."""
        s = self.knot(a)
        if tau_a > 0 or _moves(s, at_a):  # on a knot that moves: a bridge of length 0
            dTa = self._fixed(s, at_a)
            x, dx, z, dz, _ = self.bridge_from(s, float(tau_a), dTa)
            s = TangentPoint(s.t + tau_a, x, z, s.e, s.dt + dTa, dx, dz, s.de, s.dq)
        end = self.knot(b)
        T, dT = end.t + tau_b - s.t, end.dt - s.dt
        if at_b is not None:  # the end a fixed time, also on a knot that moves
            dT = -s.dt
        short = SHORT_OF_CROSSING * T if (b[0] == "before" and tau_b == 0) else 0.0
        q = np.concatenate([self.p, s.e, [s.t, T - short, shift]])
        dq = np.vstack([self.dP, s.de, s.dt[None, :], dT[None, :], np.zeros((1, self.n))])
        active = self.active + (len(q) - 3, len(q) - 2)
        args = dict(x0=np.concatenate([s.x, s.dx.ravel(order="F")]),
                    z0=np.concatenate([s.z, s.dz.ravel(order="F")]),
                    p=np.concatenate([q, dq[list(active)].ravel(order="F")]))
        # the quadrature and its tangents in the error test, as the run's value. That
        # stalls CVODES where the integrand's tangent jumps (a kink of the variable:
        # max(F, 0) as F turns positive): the tangents are held to the bare absolute
        # tolerance, far below their size; then (remembered for the same stretch of later runs, an
        # optimiser's iterations) on the states' steps, and again with the tangents scaled
        # to the size that integration found (_rescaled; docs/analysis.md)
        stalled = self.sim.thread_cache("stalled_stretches")
        key = (tuple(integrand), a, b, self.plan.settings)
        r = None
        if key not in stalled:
            try:
                r = self.ints.exp(tuple(integrand), self.plan.settings, self.n, active)(**args)
            except RuntimeError:
                stalled[key] = True
        if r is None:
            r = self.ints.exp(tuple(integrand), self.plan.settings, self.n, active, False)(**args)
            r = self._rescaled(r, integrand, active, args)
        Q = np.asarray(r["qf"], dtype=float).ravel()
        value, tangent = float(Q[0]), Q[1:]
        if short:
            X, Z = np.asarray(r["xf"]).ravel(), np.asarray(r["zf"]).ravel()
            nx, nz = self.nx, self.nz
            near = TangentPoint(end.t - short, X[:nx], Z[:nz], s.e, end.dt, X[nx:].reshape(nx, self.n, order="F"),
                          Z[nz:].reshape(nz, self.n, order="F"), s.de, s.dq)
            (g0, dg0), (g1, dg1) = (self._exp_integrand(pt, shift, integrand) for pt in (near, end))
            value += 0.5 * short * (g0 + g1)
            tangent = tangent + 0.5 * short * (dg0 + dg1)
        return value, tangent

    def _rescaled(self, r, integrand, active, args):
        """The stretch again with its quadratures and their tangents in the error test,
        the tangents scaled so that the absolute tolerance holds for them at rtol times
        the size the uncontrolled integration ``r`` found (where the integrand's tangent
        jumps, at a kink of the variable such as max(F, 0) as F turns positive, no step
        meets the bare absolute tolerance, far below their size); ``r`` where that fails too."""
        st = self.plan.settings
        Q = np.abs(np.asarray(r["qf"], dtype=float).ravel())
        scale = max(1.0, st.rtol * float(Q.max()) / st.atol)
        F = self.ints.exp_scaled(tuple(integrand), st, self.n, active)
        try:
            out = F(x0=args["x0"], z0=args["z0"], p=np.append(args["p"], scale))
        except RuntimeError:
            return r
        q = np.asarray(out["qf"], dtype=float).ravel()
        out["qf"] = np.concatenate([q[:1], q[1:] * scale])
        return out

    def _exp_integrand(self, s: TangentPoint, shift: float, integrand: tuple):
        """exp(rho (s y) - shift) at the point ``s`` and its tangents."""
        name, sense, rho = integrand
        y, dy = self.directional(variable_row(self.model, name), [s.t, s.x, s.z, self.p, s.e],
                                 [s.dt[None, :], s.dx, s.dz, self.dP, s.de])
        g = float(np.exp(rho * sense * y[0] - shift))  # as smoothmax.exp_integrand
        return g, rho * sense * g * dy[0]


def variable_row(model, name: str) -> ca.Function:
    """The variable (or output) ``name`` alone, with the inputs of ``model.f_vars``."""
    nv = len(model.var_names)
    names = model.var_names + model.out_names
    k = names.index(name)
    f, i = (model.f_vars, k) if k < nv else (model.f_out, k - nv)

    def build():
        ins = f.sx_in()
        return ca.Function(f"row_{k}", ins, [f.call(ins)[0][i]])
    return model.simulator.shared_function(("variable_row", k), build)


def _moves(s: TangentPoint, at: float | None) -> bool:
    """Is a point at the fixed time ``at`` [s] (None: none) on the knot ``s`` whose time
    moves with the parameters (a time event's, a crossing's)? Its tangents then take a
    bridge of length 0 whose duration's tangent is minus the knot's."""
    return at is not None and bool(np.any(s.dt))
