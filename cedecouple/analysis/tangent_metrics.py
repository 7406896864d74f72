"""The metrics' gradient from a run's tangents (:mod:`cedecouple.analysis.tangents`).

The metric kinds build their symbolic reduction on a
:class:`~cedecouple.analysis.graph.Graph` (:meth:`MetricKind.expression`). Here that graph
is made of free MX symbols (:class:`SampleGraph`): the parameters, the states at the
output samples, the event times and the states just after each fired event, and one
scalar symbol for every point a kind reads between the run's knots (a located extremum's
value, an integral up to a point). The metrics are a small CasADi function of those
symbols, built once per metric structure and cached; its forward derivative, fed with
the tangents of the symbols (computed numerically by the walk of the plan), is the
gradient. No integrator is part of that function.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import SimulationError
from .graph import Graph
from .metric_kinds import metric_constants, metric_expression, metric_structure
from .tangents import Tangents, direction_seeds, run_tangents, variable_row

__all__ = ["SampleGraph", "row_trajectory", "tangent_gradient"]


def row_trajectory(graph, name: str) -> ca.MX:
    """One variable of ``graph`` over its output samples, computed alone (a metric reads
    a few rows; ``Graph.variables`` evaluates them all): a ``Graph`` ``rows`` hook."""
    n = len(graph.t)
    f = variable_row(graph.model, name)
    return f.map(n)(ca.DM(graph.t).T, graph.X, graph.Z, ca.repmat(graph.P, 1, n), graph.E)


class _Constant:
    """An argument of a point that is the metric constant ``index``."""

    __slots__ = ("index",)

    def __init__(self, index: int):
        self.index = index


class SampleGraph:
    """What the metrics read from a run, as free MX symbols: the parameters, the states
    at the output samples, the final event times, the states just after each fired
    event, and the points between knots the kinds ask for (``value_at``,
    ``integral_to``, ``window_integral``: the ``points`` hook of :class:`Graph`, each a
    new scalar symbol, recorded in ``requests``). ``graph``: the :class:`Graph` on these symbols."""

    def __init__(self, model, t_out: np.ndarray, fired: tuple[int, ...]):
        m = model
        nx, nz, ne, n = m.n_states, len(m.alg_names), len(m.no_events()), len(t_out)
        self.P = ca.MX.sym("p", len(m.parameter_names))
        self.X, self.Z, self.E = ca.MX.sym("X", nx, n), ca.MX.sym("Z", nz, n), ca.MX.sym("E", ne, n)
        self.final_e = ca.MX.sym("e", ne)
        self.fired = fired
        self.event_syms = {s: (ca.MX.sym(f"t{s}"), ca.MX.sym(f"x{s}", nx), ca.MX.sym(f"z{s}", nz),
                               ca.MX.sym(f"e{s}", ne)) for s in fired}
        #: (what, arguments) per point symbol, in the order of ``point_syms``; an argument
        #: that is a constant of the metrics (a symbol of theirs) is a :class:`_Constant`
        self.requests: list[tuple[str, list]] = []
        self.point_syms: list[ca.MX] = []
        self.graph = Graph(m, self.P, t_out, self.X, self.Z, self.E, self.event_syms, self.final_e,
                           rows=row_trajectory, points=self)

    def _point(self, what: str, *args) -> ca.MX:
        sym = ca.MX.sym(f"{what}{len(self.point_syms)}")
        self.requests.append((what, list(args)))
        self.point_syms.append(sym)
        return sym

    def value_at(self, ref, tau, name, at=None, left=False):
        return self._point("value", ref, tau, name, at, left)

    def integral_to(self, ref, tau, name, at=None):
        return self._point("integral", ref, tau, name, at)

    def window_integral(self, F, parts, shift, integrand, edges=(None, None)):
        """A smooth maximum's integral: one symbol per stretch, and the window's length
        from the times of its first and last knots (symbols too: they move with a
        crossing), or from the fixed ``edges`` [s] (None: at the knot)."""
        n = len(parts)
        total = sum(self._point("exp", a, ta, b, tb, shift, tuple(integrand),
                                edges[0] if k == 0 else None, edges[1] if k == n - 1 else None)
                    for k, (a, ta, b, tb) in enumerate(parts))
        first = edges[0] if edges[0] is not None else self._point("time", parts[0][0]) + parts[0][1]
        last = edges[1] if edges[1] is not None else self._point("time", parts[-1][2]) + parts[-1][3]
        return total, last - first

    def resolve_constants(self, consts: list) -> None:
        """Mark each argument that is one of the metric constants ``consts`` (by index)."""
        def resolve(arg):
            if not isinstance(arg, ca.MX):
                return arg
            return _Constant(next(k for k, c in enumerate(consts) if c is arg or
                                  (c.is_symbolic() and arg.is_symbolic() and c.name() == arg.name())))
        for _, args in self.requests:
            args[:] = [resolve(a) for a in args]

    def inputs(self) -> list:
        ev = [v for s in self.fired for v in self.event_syms[s]]
        points = ca.vertcat(*self.point_syms) if self.point_syms else ca.MX(0, 1)
        return [self.P, self.X, self.Z, self.E, self.final_e] + ev + [points]

    def integrands(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(args[2] for what, args in self.requests if what == "integral"))

    _GET = {"value": Tangents.value_at, "integral": Tangents.integral_to, "exp": Tangents.exp_integral}

    def values(self, tr: Tangents, plan, out_pos: np.ndarray, c_values: np.ndarray) -> tuple[list, list]:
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
        pv, pd = np.zeros(len(self.requests)), np.zeros((len(self.requests), tr.n))
        for k, (what, args) in enumerate(self.requests):
            args = [c_values[a.index] if isinstance(a, _Constant) else a for a in args]
            if what == "time":
                knot = tr.knot(args[0])
                pv[k], pd[k] = knot.t, knot.dt
            else:
                pv[k], pd[k] = self._GET[what](tr, *args)
        return nominal + [pv], tangents + [pd]


def tangent_gradient(model, result, specs, wrt) -> np.ndarray:
    """d metrics / d wrt (metrics x parameters) from the plan's tangents: the metrics as a
    CasADi function of the sampled states and of the points they read (built once per
    metric structure), its forward derivative evaluated with the tangents of
    :func:`~cedecouple.analysis.tangents.run_tangents`."""
    plan = result.plan
    out_pos = np.flatnonzero(plan.is_out)
    t_out = plan.det[out_pos]
    structure = tuple(metric_structure(result, s) for s in specs)
    fired = tuple(sorted(c.event_slot for c in (st.crossing for st in plan.crossing_steps)
                         if c.event_slot is not None))
    key = ("metric_function", tuple(s.name for s in specs), structure, fired, hash(t_out.tobytes()))

    def build():
        sg = SampleGraph(model, t_out, fired)
        consts: list[ca.MX] = []
        F = ca.vertcat(*[metric_expression(sg.graph, result, s, consts) for s in specs])
        C = ca.vertcat(*consts) if consts else ca.MX(0, 1)
        sg.resolve_constants(consts)
        return sg, ca.Function("metrics", sg.inputs() + [C], [F])
    sg, fn = model.simulator.shared_function(key, build)
    fwd = model.simulator.shared_function(key + (len(wrt),), lambda: fn.forward(len(wrt)))
    dP, scale = direction_seeds(model, wrt, plan.p)
    tr = run_tangents(model, plan, dP, sg.integrands(), result, names=list(wrt))
    if not tr.filled[out_pos].all():
        k = int(out_pos[~tr.filled[out_pos]][0])
        raise SimulationError(f"internal: the plan does not cover output sample {k}")
    c_values = np.array([c for s in specs for c in metric_constants(result, s)], dtype=float)
    nominal, tangents = sg.values(tr, plan, out_pos, c_values)
    F0 = fn(*nominal, c_values)
    dF = fwd(*nominal, c_values, F0, *tangents, np.zeros((len(c_values), len(wrt))))
    return np.asarray(dF).reshape(len(specs), len(wrt)) / scale[None, :]
