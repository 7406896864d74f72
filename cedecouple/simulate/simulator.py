"""Stage 6: simulate a compiled model with CasADi's integrators.

CVODES integrates ODE models, IDAS semi-explicit DAE models. Integration is split at
every time event (times known in advance, such as the drive's phase changes), so no step
straddles a kink. State events (sensor triggers) are detected on the output grid (refined
to ``event_dt``) and located on a time-scaled copy of the integrator
(:mod:`cedecouple.simulate.crossings`); integration then restarts from the exact event state with
the event's time known to the equations. Invariants (a gas volume that must stay positive) are located the
same way and end the simulation with a :class:`~cedecouple.errors.SimulationError`.
"""

from __future__ import annotations

import threading
import time as _time

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from ..core.component import Event
from .crossings import CrossingLocator
from ..errors import ParameterError, SimulationError
from .plan import Plan
from .result import Result

__all__ = ["Simulator", "SIMULATE_OPTIONS", "Plan"]

#: Keyword options of Model.simulate beyond params, t_end, t_eval, rtol, atol.
SIMULATE_OPTIONS = {
    "n_out": "number of output points when t_eval is not given (default 501)",
    "dt": "output step [s] when t_eval is not given (instead of n_out)",
    "event_dt": "largest spacing [s] of the points on which state events are detected "
                "(default: the output spacing, at most 1 ms)",
    "max_step": "largest integrator step [s] (default: unlimited)",
    "max_num_steps": "largest number of integrator steps between two output points (default 100000)",
    "exact_plan": "integrate again up to each located crossing, so that the run and its "
                  "differentiable replay are bitwise equal (default False; "
                  "Model.sensitivities sets it)",
}

_STAT_KEYS = ("nsteps", "nfevals", "nlinsetups", "netfails", "nniters", "nncfails")


class Simulator(CrossingLocator):
    """Integrates one Model; holds its integrators so repeated runs do not rebuild them."""

    def __init__(self, model):
        self.model = model
        self.plugin = "idas" if model.is_dae else "cvodes"
        m = model
        tau, t0, T = ca.SX.sym("tau"), ca.SX.sym("t0"), ca.SX.sym("T")
        t_of_tau = t0 + tau * T
        ode = ca.substitute(m.ode_expr, m.t, t_of_tau)
        alg = ca.substitute(m.alg_expr, m.t, t_of_tau)
        self.bridge_dae = {"x": m.X, "z": m.Z, "p": ca.vertcat(m.P, m.E, t0, T), "t": tau,
                           "ode": T * ode, "alg": alg}
        u = ca.SX(0, 1)
        empty = ca.SX(0, 1)
        self._dae_fn = ca.Function("dae", [m.t, m.X, m.Z, ca.vertcat(m.P, m.E), u],
                                   [m.ode_expr, m.alg_expr, empty, empty], ca.dyn_in(), ca.dyn_out())
        self._bridge_fn = ca.Function("bridge_dae", [tau, m.X, m.Z, self.bridge_dae["p"], u],
                                      [T * ode, alg, empty, empty], ca.dyn_in(), ca.dyn_out())
        self._grid_cache: dict = {}
        self._bridge_cache: dict = {}

    def _run_static(self, grid, p, rtol, atol, wall) -> Result:
        """A model without states: every variable is a function of time (and of the
        algebraic states, solved at each sample). State events are located on time."""
        m = self.model
        e = m.no_events()
        Z = np.zeros((len(grid), len(m.alg_names)))
        E = np.zeros((len(grid), len(e)))
        z = np.asarray(m.f_z0(p)).ravel()
        x = np.zeros(0)
        g_prev = None
        for k, tk in enumerate(grid):
            z = self.consistent_z(float(tk), x, z, p, e)
            g = np.asarray(m.f_cond(tk, x, z, p, e)).ravel()
            if g_prev is not None:
                for i in range(len(m.event_names)):
                    if e[i] >= Event.NOT_FIRED and self._crossed(i, g_prev[i], g[i]):
                        zk = z
                        e = e.copy()
                        e[i] = brentq(lambda s: float(m.f_cond(s, x, self.consistent_z(s, x, zk, p, e),
                                                               p, e)[i]), grid[k - 1], tk, xtol=1e-13)
                        g = np.asarray(m.f_cond(tk, x, z, p, e)).ravel()
            Z[k], E[k] = z, e
            g_prev = g
        values = self.evaluate(grid, np.zeros((len(grid), 0)), Z, p, E)
        events = {name: (float(e[i]) if e[i] < Event.NOT_FIRED else None)
                  for i, name in enumerate(m.event_names)}
        stats = {"integrator": "none (no states)", "rtol": rtol, "atol": atol,
                 "wall_time": _time.perf_counter() - wall}
        return Result(grid, values, events, m.all_parameters(p), stats, model_name=m.name)

    def consistent_z(self, t0, x, z_guess, p, e):
        """Algebraic states that satisfy the algebraic equations at (t0, x).

        Levenberg-Marquardt from the declared starts (robust where Newton's Jacobian is
        singular, e.g. an orifice law at zero flow); the guess is kept if it fails."""
        from scipy.optimize import root
        m = self.model
        if not len(z_guess):
            return z_guess
        if not hasattr(self, "_z_fun"):
            zs = ca.SX.sym("z", len(z_guess))
            args = ca.SX.sym("a", 1 + m.n_states + len(m.parameter_names) + len(m.event_names))
            t_, x_ = args[0], args[1:1 + m.n_states]
            p_ = args[1 + m.n_states:1 + m.n_states + len(m.parameter_names)]
            e_ = args[1 + m.n_states + len(m.parameter_names):]
            g = m.f_alg(t_, x_, zs, p_, e_)
            self._z_fun = ca.Function("g", [zs, args], [g, ca.jacobian(g, zs)])
        a = np.concatenate([[t0], x, p, e])

        def fun(z):
            g, J = self._z_fun(z, a)
            return np.asarray(g).ravel(), np.asarray(J)

        guess = np.asarray(z_guess, dtype=float)
        best, best_res = guess, np.inf
        # a singular Jacobian at the guess (q|q| at q = 0) stalls the solver: try nearby starts
        for delta in (0.0, 1e-6, -1e-6, 1e-3, -1e-3, 1.0, -1.0):
            start = guess + delta * np.maximum(1.0, np.abs(guess))
            with np.errstate(all="ignore"):
                sol = root(fun, start, jac=True, method="lm", options={"xtol": 1e-15, "ftol": 1e-15})
                z = np.asarray(sol.x).ravel()
                res = np.max(np.abs(fun(z)[0])) if np.all(np.isfinite(z)) else np.inf
            if res < best_res:
                best, best_res = z, res
            if best_res <= 1e-10 * max(1.0, float(np.max(np.abs(fun(guess)[0])))):
                break
        return best if np.isfinite(best_res) else guess

    # -- integrators ----------------------------------------------------------------
    def _opts(self, rtol, atol, max_step, max_num_steps):
        # forward sensitivities are not part of the error test: across a contact switch
        # they can be large while the states are smooth, and including them stalls the
        # step size (CV_TOO_MUCH_WORK); their accuracy is checked against differences
        o = {"abstol": atol, "reltol": rtol, "max_num_steps": int(max_num_steps),
             "fsens_err_con": False}
        if max_step:
            o["max_step_size"] = float(max_step)
        return o

    def grid_integrator(self, t0, grid, key_opts):
        key = (float(t0), tuple(np.round(grid, 15)), key_opts)
        f = self._grid_cache.get(key)
        if f is None:
            if len(self._grid_cache) > 256:
                self._grid_cache.clear()
            f = ca.integrator("segment", self.plugin, self._dae_fn, float(t0), list(map(float, grid)),
                              self._opts(*key_opts))
            self._grid_cache[key] = f
        return f

    def bridge(self, key_opts):
        """Integrator from t0 over a duration T (both inputs), in scaled time tau in [0, 1]."""
        f = self._bridge_cache.get(key_opts)
        if f is None:
            f = ca.integrator("bridge", self.plugin, self._bridge_fn, 0.0, [1.0], self._opts(*key_opts))
            self._bridge_cache[key_opts] = f
        return f

    # -- one run ----------------------------------------------------------------------
    def run(self, params, t_end, t_eval, rtol, atol, n_out=501, event_dt=None, max_step=None,
            max_num_steps=100000, exact_plan=False, dt=None) -> Result:
        m = self.model
        wall = _time.perf_counter()
        if t_eval is None:
            if t_end is None or not t_end > 0:
                raise ParameterError("simulate needs t_end > 0 [s] or an output grid t_eval")
            if dt is not None:
                if not dt > 0:
                    raise ParameterError(f"dt must be positive, got {dt}")
                n_out = int(round(float(t_end) / float(dt))) + 1
            grid = np.linspace(0.0, float(t_end), int(n_out))
        else:
            grid = np.asarray(t_eval, dtype=float).ravel()
            if grid.size < 2 or np.any(np.diff(grid) <= 0):
                raise ParameterError("t_eval must hold at least two strictly increasing times [s]")
        if not (rtol > 0 and atol > 0):
            raise ParameterError(f"tolerances must be positive, got rtol={rtol}, atol={atol}")
        p = m.parameter_vector(params)
        m.warn_start_mismatch(p)
        key_opts = (float(rtol), float(atol), max_step, max_num_steps)
        # detection points: output grid refined to event_dt where there are conditions
        n_cond = len(m.event_names) + len(m.invariants) + len(m.switches)
        if event_dt is None:
            event_dt = min(float(np.max(np.diff(grid))), 1e-3)
        det = grid
        if n_cond and np.max(np.diff(grid)) > event_dt:
            n_fine = int(np.ceil((grid[-1] - grid[0]) / event_dt)) + 1
            fine = np.linspace(grid[0], grid[-1], n_fine)
            k = np.clip(np.searchsorted(grid, fine), 1, len(grid) - 1)
            gap = np.minimum(np.abs(fine - grid[k - 1]), np.abs(fine - grid[k]))
            det = np.union1d(grid, fine[gap > 1e-9 * (grid[-1] - grid[0])])
        is_out = np.isin(det, grid)

        nx, nz = m.n_states, len(m.alg_names)
        if nx == 0:
            return self._run_static(grid, p, rtol, atol, wall)
        e = m.no_events()
        x = np.asarray(m.f_x0(p)).ravel()
        z = self.consistent_z(float(det[0]), x, np.asarray(m.f_z0(p)).ravel(), p, e)
        if not np.all(np.isfinite(x)):
            raise SimulationError(f"initial state of '{m.name}' is not finite: "
                                  + ", ".join(f"{n}={v}" for n, v in zip(m.state_names, x)))
        n = len(det)
        XS, ZS, ES = np.zeros((n, nx)), np.zeros((n, nz)), np.zeros((n, len(e)))
        XS[0], ZS[0], ES[0] = x, z, e
        self._filled = np.zeros(n, dtype=bool)
        self._filled[0] = True
        stats = {k: 0 for k in _STAT_KEYS}
        stats.update(segments=0, integrator_calls=0, root_findings=0, switches=0)
        tc, t_final = det[0], det[-1]
        # the plan records what was integrated, so that the same simulation can be
        # rebuilt as a differentiable CasADi graph (see cedecouple.analysis.sensitivity)
        plan: list[tuple] = []
        event_values: dict[str, dict] = {}
        tc_ref: tuple = ("c", float(tc))
        while tc < t_final:
            te_all = np.asarray(m.f_time_events(p, e)).ravel()
            ok = (te_all > tc + 1e-12) & (te_all < t_final - 1e-12)
            if ok.any():
                k_te = int(np.flatnonzero(ok)[np.argmin(te_all[ok])])
                t_stop = float(te_all[k_te])
                end_ref = ("tev", k_te, t_stop)
            else:
                t_stop = t_final
                end_ref = ("c", float(t_final))
            # detection points strictly inside, then the segment's end (which may be a
            # time event that depends on the parameters)
            inner = det[(det > tc + 1e-13) & (det < t_stop - 1e-13)]
            seg = np.append(inner, t_stop)
            xs, zs = self._advance_numeric(x, z, p, e, tc_ref, inner, end_ref, key_opts, stats)
            # state events and invariants on the segment's points
            hit = self._first_crossing(tc, x, z, seg, xs, zs, p, e)
            if hit is not None:
                j = hit
                if j > 0:
                    # the replay integrates up to the last point before the crossing (past
                    # it, CVODES's sensitivities stall on the discontinuity); CVODES
                    # interpolates inner points, so the first pass differs from that by
                    # ~1e-10. exact_plan integrates again to be bitwise equal.
                    end_j = ("c", float(seg[j - 1]))
                    if exact_plan:
                        xs, zs = self._advance_numeric(x, z, p, e, tc_ref, seg[:j - 1], end_j,
                                                       key_opts, stats)
                    plan.append(("seg", tc_ref, seg[:j].copy(), end_j))
                    tc_ref = end_j
                    self._store_many(det, seg[:j], xs[:, :j], zs[:, :j], e, XS, ZS, ES)
                    x_prev, z_prev, t_prev = xs[:, j - 1], zs[:, j - 1], float(seg[j - 1])
                else:
                    x_prev, z_prev, t_prev = x, z, tc
                # T: the duration from t_prev, exactly as integrated ((t_prev + T) - t_prev
                # may differ from T in the last bit, and stiff contacts amplify that)
                t_ev, which, x_ev, z_ev, T_ev = self._locate(t_prev, seg[j], x_prev, z_prev, p, e,
                                                             key_opts, stats)
                n_ev, n_inv = len(m.event_names), len(m.invariants)
                if n_ev <= which < n_ev + n_inv:
                    owner, message = m.invariants[which - n_ev][:2]
                    raise SimulationError(f"{owner}: {message} at t = {t_ev:.9g} s; the simulation "
                                          "stops there")
                at = (x_prev.copy(), z_prev.copy(), e.copy(), t_prev)  # numeric start of the search
                if which >= n_ev + n_inv:  # a switch: restart there, nothing else changes
                    plan.append(("switch", which, tc_ref, T_ev, at))
                    tc_ref = ("step", len(plan) - 1, t_ev)
                    x, z, tc = x_ev, z_ev, t_ev
                    stats["switches"] += 1
                    self._store(det, t_ev, x, z, e, XS, ZS, ES)
                    continue
                plan.append(("event", which, tc_ref, T_ev, at))
                tc_ref = ("ev", which, t_ev)
                e = e.copy()
                e[which] = t_ev
                x, z, tc = x_ev, z_ev, t_ev
                event_values[m.event_names[which]] = self.evaluate(
                    np.array([t_ev]), x[None, :], z[None, :], p, e[None, :])
                self._store(det, t_ev, x, z, e, XS, ZS, ES)
                continue
            self._store_many(det, seg, xs, zs, e, XS, ZS, ES)
            plan.append(("seg", tc_ref, seg.copy(), end_ref))
            tc_ref = end_ref
            x, z, tc = xs[:, -1], zs[:, -1], float(seg[-1])
            stats["segments"] += 1
        out = is_out
        if not self._filled[out].all():  # never hand back samples that were not computed
            missing = det[out][~self._filled[out]]
            raise SimulationError(f"internal: output samples at t = {missing[:3]} s were not computed")
        t_out = det[out]
        Xo, Zo, Eo = XS[out], ZS[out], ES[out]
        values = self.evaluate(t_out, Xo, Zo, p, Eo)
        events = {name: (float(e[i]) if e[i] < Event.NOT_FIRED else None)
                  for i, name in enumerate(m.event_names)}
        stats["wall_time"] = _time.perf_counter() - wall
        stats["integrator"] = self.plugin
        stats["rtol"], stats["atol"] = rtol, atol
        result = Result(t_out, values, events, m.all_parameters(p), stats, model_name=m.name)
        result.plan = Plan(plan, det, is_out, p, key_opts, XS, ZS, ES, exact=bool(exact_plan))
        result.event_values = {k: {n: float(v[0]) for n, v in vals.items()}
                               for k, vals in event_values.items()}
        return result

    @staticmethod
    def _pos(det, ti):
        k = int(np.searchsorted(det, ti - 1e-13))
        if k < len(det) and abs(det[k] - ti) <= 1e-13:
            return k
        return None

    def mapped(self, f, n: int):
        """``f.map(n)``, built once per (function, n)."""
        key = (f.name(), n)
        cache = self.__dict__.setdefault("_maps", {})
        if key not in cache:
            cache[key] = f.map(n)
        return cache[key]

    def call_numeric(self, f, *args) -> np.ndarray:
        """The first output of ``f`` as a numpy array. Dense inputs and output go through
        ``Function.buffer`` (numpy memory in and out, no DM conversion; the buffer and the
        shapes are kept per function and per thread); anything else through an ordinary
        call."""
        cache = self.__dict__.setdefault("_buffers", {})
        key = (id(f), threading.get_ident())
        entry = cache.get(key)
        if entry is None or entry[0] is not f:
            dense = f.sparsity_out(0).is_dense() and all(f.sparsity_in(i).is_dense()
                                                         for i in range(f.n_in()))
            buf, run = f.buffer() if dense else (None, None)
            entry = cache[key] = (f, dense, [f.size_in(i) for i in range(f.n_in())],
                                    f.size_out(0), buf, run)
        _, dense, sizes, size_out, buf, run = entry
        arrs = [np.asarray(a, dtype=float) for a in args]
        if not dense or any(a.size != sz[0] * sz[1] for a, sz in zip(arrs, sizes)):
            return np.asarray(f(*args) if f.n_out() == 1 else f(*args)[0])
        keep = []  # the buffer holds pointers: keep the arrays alive until run()
        for i, (a, sz) in enumerate(zip(arrs, sizes)):
            a = np.ascontiguousarray(a.reshape(sz).ravel(order="F"))
            keep.append(a)
            buf.set_arg(i, memoryview(a))
        out = np.empty(size_out[0] * size_out[1])
        buf.set_res(0, memoryview(out))
        run()
        return out.reshape(size_out, order="F")

    def evaluate(self, t, X, Z, p, E) -> dict[str, np.ndarray]:
        """Every variable and output on the samples (rows of X, Z, E at times t)."""
        m = self.model
        n = len(t)
        P = np.repeat(p[:, None], n, axis=1)
        V = self.call_numeric(self.mapped(m.f_vars, n), t[None, :], X.T, Z.T, P, E.T)
        values = {name: V[i] for i, name in enumerate(m.var_names)}
        if m.out_names:
            Y = self.call_numeric(self.mapped(m.f_out, n), t[None, :], X.T, Z.T, P, E.T)
            values.update({name: Y[i] for i, name in enumerate(m.out_names)})
        return values

    def advance(self, x, z, pe, t_a, a_fixed: bool, inner, t_b, b_fixed: bool, key_opts, stats=None):
        """Integrate from t_a over the fixed times ``inner`` to t_b; states at each point.

        A start or end that is not fixed (an event time, a time event that depends on the
        parameters) is bridged by the time-scaled integrator; fixed points go through one
        grid integrator. Works on numbers and on CasADi MX alike (the replay uses it).
        Returns the states and algebraic states at the points, one column each."""
        xb, zb = [], []
        pts = [float(v) for v in inner] + ([float(t_b)] if b_fixed else [])
        cur, fixed = t_a, a_fixed
        if pts and not fixed:
            x, z = self.bridge_call(x, z, pe, cur, pts[0] - cur, key_opts, stats)
            xb.append(x)
            zb.append(z)
            cur, fixed, pts = pts[0], True, pts[1:]
        if pts:
            F = self.grid_integrator(cur, pts, key_opts)
            r = F(x0=x, z0=z, p=pe)
            if stats is not None:
                self._count(F, stats)
            xb.append(r["xf"])
            zb.append(r["zf"])
            x, z = r["xf"][:, -1], r["zf"][:, -1]
            cur = pts[-1]
        if not b_fixed:
            x, z = self.bridge_call(x, z, pe, cur, t_b - cur, key_opts, stats)
            xb.append(x)
            zb.append(z)
        if isinstance(x, ca.MX):
            return ca.horzcat(*xb), ca.horzcat(*zb)
        nx, nz = self.model.n_states, len(self.model.alg_names)
        xs = np.hstack([np.asarray(b).reshape(nx, -1) for b in xb])
        zs = (np.hstack([np.asarray(b).reshape(nz, -1) for b in zb]) if nz
              else np.zeros((0, xs.shape[1])))
        return xs, zs

    def bridge_call(self, x, z, pe, t0, T, key_opts, stats=None):
        B = self.bridge(key_opts)
        if isinstance(pe, np.ndarray) and isinstance(t0, float) and isinstance(T, float):
            pp = np.concatenate([pe, [t0, T]])
        else:
            pp = ca.vertcat(pe, t0, T)
        r = B(x0=x, z0=z, p=pp)
        if stats is not None:
            self._count(B, stats)
        return r["xf"], r["zf"]

    def _advance_numeric(self, x, z, p, e, start_ref, inner, end_ref, key_opts, stats):
        t_a, t_b = float(start_ref[-1]), float(end_ref[-1])
        pe = np.concatenate([p, e])
        try:
            xs, zs = self.advance(x, z, pe, t_a, start_ref[0] == "c", inner, t_b, end_ref[0] == "c",
                                  key_opts, stats)
        except RuntimeError as err:
            seg = np.append(inner, t_b)
            raise self._failure(t_a, seg, x, z, p, e, key_opts, err) from None
        if not np.all(np.isfinite(xs)):
            bad = np.flatnonzero(~np.all(np.isfinite(xs), axis=0))[0]
            seg = np.append(inner, t_b)
            raise SimulationError(f"'{self.model.name}': the state became NaN or infinite near "
                                  f"t = {seg[bad]:.6g} s; a quantity left its valid range "
                                  "(negative volume or gap, unbounded force?)")
        return xs, zs

    def _store_many(self, det, ts, xs, zs, e, XS, ZS, ES):
        """:meth:`_store` for the columns of xs, zs at the times ts (vectorised)."""
        ts = np.asarray(ts, dtype=float)
        k = np.searchsorted(det, ts - 1e-13)
        kc = np.minimum(k, len(det) - 1)
        ok = (k < len(det)) & (np.abs(det[kc] - ts) <= 1e-13)
        pos = kc[ok]
        XS[pos], ZS[pos], ES[pos] = xs[:, ok].T, zs[:, ok].T, e
        self._filled[pos] = True

    def _store(self, det, ti, x, z, e, XS, ZS, ES):
        pos = self._pos(det, ti)
        if pos is not None:
            XS[pos], ZS[pos], ES[pos] = x, z, e
            self._filled[pos] = True

    def _count(self, F, stats):
        stats["integrator_calls"] += 1
        try:
            st = F.stats()
        except RuntimeError:
            return
        for k in _STAT_KEYS:
            if k in st:
                stats[k] += int(st[k])

    def _failure(self, t0, seg, x, z, p, e, key_opts, err) -> SimulationError:
        """Step through the segment point by point to report the time reached."""
        m = self.model
        reached, xr, zr = t0, x, z
        for t1 in seg:
            try:
                F = self.grid_integrator(reached, [t1], key_opts)
                r = F(x0=xr, z0=zr, p=np.concatenate([p, e]))
            except RuntimeError:
                break
            reached, xr = float(t1), np.asarray(r["xf"]).ravel()
            zr = np.asarray(r["zf"]).ravel()
        # invariants at the last good state
        if m.invariants:
            g = np.asarray(m.f_cond(reached, xr, zr, p, e)).ravel()[len(m.event_names):]
            for (owner, message, *_), gi in zip(m.invariants, g):
                if gi <= 0:
                    return SimulationError(f"{owner}: {message} at t = {reached:.6g} s")
        msg = str(err).strip().splitlines()[-1][:300]
        return SimulationError(
            f"'{m.name}': integration failed after t = {reached:.6g} s (segment {t0:.6g} to "
            f"{seg[-1]:.6g} s). Likely cause: a very stiff or discontinuous force (contact "
            "stiffness, end-stop) or a quantity leaving its valid range; try a smaller max_step "
            f"or different tolerances. Integrator said: {msg}")
