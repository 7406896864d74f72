"""Detecting and locating crossings: state events, invariants and switches.

A crossing is seen as a sign change of a condition between two detection points and
located on the time-scaled bridge integrator from the point before it: Newton steps with
the exact slope dg/dT = dg/dx f + dg/dt, kept inside the bracket, to 1e-13 s, ending just
past the root so that the equations after the crossing hold at the restart state.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..core.component import Event

__all__ = ["CrossingLocator"]


class CrossingLocator:
    """Methods of :class:`~cedecouple.simulate.simulator.Simulator` that find crossings (it
    provides ``model``, ``call_numeric``, ``mapped`` and ``bridge_call``)."""

    def _signs(self, t, x, z, p, e):
        return self.call_numeric(self.model.f_cond, t, x, z, p, e).ravel()

    def _active(self, e):
        m = self.model
        n_ev, n_inv = len(m.event_names), len(m.invariants)
        act = [i for i in range(n_ev) if e[i] >= Event.NOT_FIRED]
        act += list(range(n_ev, n_ev + n_inv + len(m.switches)))
        return act

    def _crossed(self, i, g0, g1):
        m = self.model
        n_ev, n_inv = len(m.event_names), len(m.invariants)
        if n_ev <= i < n_ev + n_inv:  # invariant: must stay > 0
            return g0 > 0 >= g1
        d = m.event_directions[i] if i < n_ev else m.switches[i - n_ev - n_inv][1]
        if d > 0:
            return g0 < 0 <= g1
        if d < 0:
            return g0 > 0 >= g1
        return (g0 < 0 <= g1) or (g0 > 0 >= g1)

    def _strictly_past(self, i, g0, g1):
        return self._crossed(i, g0, g1) and g1 != 0.0

    def _first_crossing(self, tc, x, z, seg, xs, zs, p, e):
        m = self.model
        act = self._active(e)
        if not act:
            return None
        n = len(seg)
        P = np.repeat(p[:, None], n, axis=1)
        E = np.repeat(e[:, None], n, axis=1)
        G = self.call_numeric(self.mapped(m.f_cond, n), seg[None, :], xs, zs, P, E)
        G0 = np.column_stack([self._signs(tc, x, z, p, e), G[:, :-1]])  # value before each point
        first = n
        for i in act:
            hit = np.flatnonzero(self._crossed_vec(i, G0[i], G[i]))
            if hit.size:
                first = min(first, int(hit[0]))
        return None if first == n else first

    def _crossed_vec(self, i, g0, g1):
        """:meth:`_crossed` on arrays of (before, after) values."""
        m = self.model
        n_ev, n_inv = len(m.event_names), len(m.invariants)
        if n_ev <= i < n_ev + n_inv:
            return (g0 > 0) & (g1 <= 0)
        d = m.event_directions[i] if i < n_ev else m.switches[i - n_ev - n_inv][1]
        up, down = (g0 < 0) & (g1 >= 0), (g0 > 0) & (g1 <= 0)
        return up if d > 0 else down if d < 0 else up | down

    def _rates(self, t, x, z, p, e):
        """Time derivatives of the conditions along the trajectory: dg/dx f + dg/dt.

        The end state of a bridge over T moves with dx/dT = f, so this is dg/dT exactly
        for an ODE (for a DAE the algebraic states' own rates are left out, which only
        slows the iteration down; the bracket keeps it safe)."""
        if not hasattr(self, "_f_rates"):
            m = self.model
            g = m.conditions_expr
            rate = ca.mtimes(ca.jacobian(g, m.X), m.ode_expr) + ca.jacobian(g, m.t)
            self._f_rates = ca.Function("condition_rates", [m.t, m.X, m.Z, m.P, m.E], [rate])
        return self.call_numeric(self._f_rates, t, x, z, p, e).ravel()

    def _safeguarded_newton(self, i, g, state, ga, gb, h, ta, p, e, tol=1e-13):
        """Root of condition i in (0, h): Newton steps with the exact slope dg/dT, kept in
        the bracket (bisection where a step would leave it). About 3 integrations per
        crossing where Brent needed 7-13."""
        lo, hi = 0.0, h
        T = h * ga / (ga - gb) if ga != gb else 0.5 * h  # secant on the grid points
        T = min(max(T, 0.01 * h), 0.99 * h)
        for _ in range(100):
            gT = g(T)[i]
            if gT == 0.0:
                return T
            if (gT > 0) == (ga > 0):
                lo = T
            else:
                hi = T
            xT, zT = state(T)
            d = self._rates(ta + T, xT, zT, p, e)[i]
            step = gT / d if d != 0.0 and np.isfinite(d) else np.inf
            T_new = T - step
            if not lo < T_new < hi:
                T_new = 0.5 * (lo + hi)
            if abs(T_new - T) <= tol or hi - lo <= tol:
                # converged: hand back a point just past the root (the far side is at
                # larger T), so the restart state is past the crossing
                past = min(h, max(T, T_new) + 2 * tol)
                if past >= hi or (g(past)[i] > 0) != (ga > 0):
                    return min(past, hi)
                lo, T = past, past
                continue
            T = T_new
        return hi

    def _locate(self, ta, tb, xa, za, p, e, key_opts, stats):
        """Earliest crossing in (ta, tb]: (time, condition index, state, algebraic state)."""
        pe = np.concatenate([p, e])
        memo: dict = {}  # duration T -> (x, z, conditions): one bridge integration per T

        def evaluated(T):
            hit = memo.get(T)
            if hit is None:
                xT, zT = self.bridge_call(xa, za, pe, ta, T, key_opts)
                xT, zT = np.asarray(xT).ravel(), np.asarray(zT).ravel()
                hit = memo[T] = (xT, zT, self._signs(ta + T, xT, zT, p, e))
            return hit

        def state(T):
            return evaluated(T)[:2]

        def g(T):
            return evaluated(T)[2]

        g0 = self._signs(ta, xa, za, p, e)
        memo[0.0] = (np.asarray(xa, dtype=float).ravel(), np.asarray(za, dtype=float).ravel(), g0)
        h = tb - ta
        g1 = g(h)
        best = None
        for i in self._active(e):
            if not self._crossed(i, g0[i], g1[i]):
                continue
            stats["root_findings"] += 1
            if g1[i] == 0:
                T = h
            else:
                T = self._safeguarded_newton(i, g, state, g0[i], g1[i], h, ta, p, e)
                # step strictly past the crossing (by at most ~1e-11 s), so that the
                # equations after it (a contact force, an event's effect) hold at the
                # restart state itself
                bump = 1e-15 * max(1.0, abs(ta))
                while not self._strictly_past(i, g0[i], g(T)[i]) and bump < 1e-11 and T < h:
                    T = min(h, T + bump)
                    bump *= 4.0
            if best is None or T < best[0]:
                best = (T, i)
        if best is None:  # the grid saw a crossing that the bridge does not: take the end point
            best = (h, next(i for i in self._active(e)))
        T, i = best
        xT, zT = state(T)
        return ta + T, i, xT, zT, T
