"""A run as CasADi expressions of its free parameters: what the metric kinds reduce.

:class:`Graph` is what :meth:`~cedecouple.analysis.metric_kinds.MetricKind.expression`
reads: the states at the output samples, the event times and the states just after each
event, and the points between the run's knots (``value_at``, ``integral_to``). The replay
(:func:`cedecouple.analysis.sensitivity.build_graph`) fills it with the run's steps on
CasADi MX; the tangent method (:mod:`cedecouple.analysis.tangent_metrics`) with free
symbols whose tangents it computes numerically (``rows`` and ``points`` hooks).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..simulate.smoothmax import knot_moves

__all__ = ["Graph"]


class Graph:
    """A run as MX expressions of the free parameters ``P``.

    ``X``, ``Z``, ``E``: states, algebraic states and event times at the output times
    ``t`` (one column each); ``events[i]`` = (time, x, z, e) just after event i fired.
    """

    def __init__(self, model, P, t, X, Z, E, events, final_e, K=None, k_values=None, rows=None,
                 replay=None, points=None):
        self.model = model
        self.replay = replay  # the run's knots (value_at, integral_to); None on tangents
        self._rows = rows  # (graph, name) -> one trajectory; None: a row of variables()
        # an object with value_at(ref, tau, name) and integral_to(ref, tau, name) that
        # stands in for the replay's knots (the tangent method's symbols); None: the replay
        self._points = points
        self.P, self.t, self.X, self.Z, self.E = P, t, X, Z, E
        # the plan's numeric constants (each crossing's duration, slope and residual), as
        # symbols: the same graph serves every run with the same plan structure
        self.K = ca.MX(0, 1) if K is None else K
        self.k_values = np.zeros(0) if k_values is None else np.asarray(k_values, dtype=float)
        self.events = events
        self.final_e = final_e
        self._V = None

    def function(self, name: str, outputs) -> ca.Function:
        """A CasADi Function of the free parameters alone, with this run's constants K."""
        outputs = outputs if isinstance(outputs, (list, tuple)) else [outputs]
        full = ca.Function(name + "_pk", [self.P, self.K], list(outputs))
        p = ca.MX.sym("p", self.P.numel())
        return ca.Function(name, [p], full.call([p, ca.MX(ca.DM(self.k_values))]))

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

    def trajectory(self, name: str) -> ca.MX:
        """One variable or output over the output samples (1 x n)."""
        if self._rows is not None:
            return self._rows(self, name)
        return self.variables()[self.row(name), :]

    def row(self, name: str) -> int:
        m = self.model
        names = m.var_names + m.out_names
        try:
            return names.index(name)
        except ValueError:
            from ..errors import suggest
            raise KeyError(f"no variable or output '{name}'." + suggest(name, names)) from None

    def at_event(self, i: int, name: str):
        """A variable's value at the state just after event i (exact, not interpolated)."""
        m = self.model
        t_ev, x, z, e = self.events[i]
        k = self.row(name)
        if k < len(m.var_names):
            return m.f_vars(t_ev, x, z, self.P, e)[k]
        return m.f_out(t_ev, x, z, self.P, e)[k - len(m.var_names)]


    def _evaluate(self, name: str, t, x, z, e):
        m = self.model
        k = self.row(name)
        if k < len(m.var_names):
            return m.f_vars(t, x, z, self.P, e)[k]
        return m.f_out(t, x, z, self.P, e)[k - len(m.var_names)]

    def knot(self, ref: tuple):
        """(time, x, z, e, integrals from the start) at a knot of the run
        (:mod:`cedecouple.simulate.knots`)."""
        return self.replay.knot(ref)

    def value_at(self, ref: tuple, tau, name: str, at: float | None = None, left: bool = False):
        """``name`` at a duration tau [s] (a number or MX) from the knot ``ref``; with
        ``at``, at that fixed time [s] instead (a window's edge, tau past the knot in this
        run): the duration is ``at - t_knot``, so the point does not move with the knot
        (a crossing's). ``left``: tau < 0, the left limit at a time event's knot, whose
        state is the one tau before it; at a fixed time it takes the law before the event."""
        if self._points is not None:
            return self._points.value_at(ref, tau, name, at, left)
        t, x, z, e, _ = self.knot(ref)
        if isinstance(tau, (int, float)) and tau == 0 and (at is None or not knot_moves(t, self.P)):
            return self._evaluate(name, t, x, z, e)
        start = t
        if at is not None:  # on a knot that moves: a bridge of length 0 that it does not
            if left:  # from where the state is, by the law before the event
                start = t + tau
            tau = at - t
        xb, zb = self.replay.sim.bridge(x, z, ca.vertcat(self.P, e), start, tau, self.replay.plan.settings)
        return self._evaluate(name, start + tau, xb, zb, e)

    def integral_to(self, ref: tuple, tau, name: str, at: float | None = None):
        """The integral of ``name`` from the start to a duration tau [s] from a knot (with
        ``at``: to that fixed time [s], as :meth:`value_at`)."""
        if self._points is not None:
            return self._points.integral_to(ref, tau, name, at)
        rep = self.replay
        t, x, z, e, q = self.knot(ref)
        row = rep.watch.integral_row(name, len(self.model.crossings))
        if isinstance(tau, (int, float)) and tau == 0 and (at is None or not knot_moves(t, self.P)):
            return q[row]
        if at is not None:
            tau = at - t
        qb = rep.sim.bridge(x, z, ca.vertcat(self.P, e), t, tau, rep.plan.settings, watch=rep.watch)[2]
        return q[row] + qb[row]

    def window_integral(self, F, parts, shift, integrand, edges=(None, None), log_scales=None):
        """(integral, window length [s]) of exp(rho (s y) - shift) over the stretches
        ``parts`` = (knot ref, tau_a, knot ref, tau_b), ``integrand`` = (y, s, rho), ``F``:
        the stretch integrator (:func:`cedecouple.simulate.smoothmax.window_integral`);
        ``edges``: the window's start and end [s] as fixed times (None: moving with its
        knot, an ``after`` event's); ``log_scales``: {stretch index: log S} of the stretches whose value took the
        fallback, integrated divided by S as the value was (the tangents take their own)."""
        if self._points is not None:
            return self._points.window_integral(F, parts, shift, integrand, edges)
        from ..simulate.smoothmax import exp_integrand, window_integral
        rep = self.replay

        def bridge(x, z, e, t, tau):
            return rep.sim.bridge(x, z, ca.vertcat(self.P, e), t, tau, rep.plan.settings)
        refs = [ref for a, _, b, _ in parts for ref in (a, b)]
        flat = [(2 * k, ta, 2 * k + 1, tb) for k, (_, ta, _, tb) in enumerate(parts)]
        g = exp_integrand(rep.sim, *integrand)
        return window_integral(F, flat, lambda k: self.knot(refs[k])[:4], bridge, self.P, shift,
                               ends_before=lambda k: refs[k][0] == "before", integrand=g, edges=edges,
                               log_scales=log_scales)
