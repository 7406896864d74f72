"""Stage 6: simulate a compiled model with CasADi's integrators.

CVODES integrates ODE models, IDAS semi-explicit DAE models. Integration is split at
every time event (times known in advance, such as the drive's phase changes), so no step
straddles a kink. State events (sensor triggers) are detected on the output grid (refined
to ``event_dt``) and located on a time-scaled copy of the integrator by Newton steps with
the exact slope dg/dT = dg/dx f + dg/dt, kept inside the bracket, to 1e-13 s; integration then restarts from the exact event state with the event's time
known to the equations. Invariants (a gas volume that must stay positive) are located the
same way and end the simulation with a :class:`~cedecouple.errors.SimulationError`.
"""

from __future__ import annotations

import threading
import time as _time

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from .component import Event
from .errors import ParameterError, SimulationError
from .result import Result

__all__ = ["Simulator", "SIMULATE_OPTIONS"]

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


class Plan:
    """What one run integrated: segments between fixed times, time events and state
    events, with the detection grid and the trajectory. Rebuilt symbolically by
    :mod:`cedecouple.sensitivity`."""

    def __init__(self, steps, det, is_out, p, key_opts, XS, ZS, ES, exact=True):
        self.exact = exact  # the run integrated exactly what the replay integrates
        self.steps = steps
        self.det = det
        self.is_out = is_out
        self.p = p
        self.key_opts = key_opts
        self.XS, self.ZS, self.ES = XS, ZS, ES

    def signature(self) -> tuple:
        """The plan's structure without its numeric values: runs with equal signatures
        are replayed by the same graph (``cedecouple.sensitivity`` caches it)."""
        def ref(r):
            return ("c", r[1]) if r[0] == "c" else tuple(r[:2])

        sig = [self.key_opts, hash((self.det.tobytes(), self.is_out.tobytes()))]
        for st in self.steps:
            if st[0] == "seg":
                sig.append(("seg", ref(st[1]), tuple(st[2][:-1]), ref(st[3])))
            else:
                t_cross = float(st[2][-1]) + float(st[3])
                k = int(np.searchsorted(self.det, t_cross - 1e-13))
                on_grid = k < len(self.det) and abs(self.det[k] - t_cross) <= 1e-13
                sig.append((st[0], st[1], ref(st[2]), k if on_grid else None))
        return tuple(sig)


class Simulator:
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
        # rebuilt as a differentiable CasADi graph (see cedecouple.sensitivity)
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

    # -- state events -------------------------------------------------------------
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
