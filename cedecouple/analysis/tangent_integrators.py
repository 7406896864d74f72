"""The sensitivity DAE of a model and its integrators (used by :mod:`.tangents`).

The sensitivity DAE is the model's DAE together with its directional derivatives in ``n``
directions, ``S' = f_x S + f_z S_z + f_q S_q`` (and the same for its quadratures), as one
SX function that plain CVODES/IDAS integrate (the sensitivities are states, so they are
part of the error test; with IDAS, the algebraic states and their tangents are not: see
:func:`tangent_options`). Grid integrators (a segment's output points), time-scaled
bridges and the stretch integrators of a smooth maximum are built once per thread, by
:meth:`Simulator.integrator <cedecouple.simulate.simulator.Simulator.integrator>`: the
parts of the sensitivity DAE that depend on its p alone (the parameters, event times, the
bridge's t0 and T and the parameters' tangents, all constant within a call) are split off
after differentiation and computed once per call (:mod:`cedecouple.simulate.hoist`; with 5
directions a fifth of the right-hand side), the same operations, so the tangents are
bitwise those of the unsplit DAE.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..simulate.smoothmax import exp_dae, exp_options
from ..simulate.watch import Watch

__all__ = ["sensitivity_dae", "Integrators", "forward", "STALL_STEPS", "tangent_options"]

#: steps after which a smooth maximum's stretch with its quadrature tangents in the error
#: test is given up (the whole run takes ~10 000 at rtol 1e-10)
STALL_STEPS = 10000


def tangent_options(sim, options: dict) -> dict:
    """``options`` of a sensitivity integrator of ``sim``; with IDAS (a DAE) the algebraic
    states and their tangents are left out of the error test (``suppress_algebraic``).
    They are functions of the states and theirs (index 1), so their error follows; in the
    test, at atol <= 1e-12 the steps of a gas charged through an orifice stayed ~4 us long
    without failing the test (119 299 steps, IDA_TOO_MUCH_WORK at the default limit;
    122 without; docs/reliability.md, "Tight tolerances")."""
    return dict(options, suppress_algebraic=True) if sim.plugin == "idas" else options


def sensitivity_dae(dae: ca.Function, n: int, active: tuple[int, ...]) -> ca.Function:
    """The DAE ``(t, x, z, q)`` with ``n`` directions: states ``[x; vec(Sx)]``,
    algebraic states ``[z; vec(Sz)]``, parameters ``[q; vec(Sq)]``, quadratures
    ``[y; vec(Sy)]`` (when ``dae`` has some), where ``Sq`` holds the tangents of the
    ``active`` rows of q only (the others are zero in every direction: leaving them out
    keeps the right-hand side and its Jacobian small)."""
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
    quad = out["quad"]
    dquad = ca.jtimes(quad, w, dw) if quad.numel() else ca.SX(0, n)
    empty = ca.SX(0, 1)
    return ca.Function(dae.name() + f"_sens{n}",
                       [t, ca.vertcat(x, ca.vec(Sx)), ca.vertcat(z, ca.vec(Sz)),
                        ca.vertcat(q, ca.vec(Sq)), empty],
                       [ca.vertcat(out["ode"], ca.vec(dode)), ca.vertcat(out["alg"], ca.vec(dalg)),
                        ca.vertcat(quad, ca.vec(dquad)), empty], ca.dyn_in(), ca.dyn_out())


class Integrators:
    """Sensitivity integrators of one simulator, per thread (they hold CVODES memory);
    ``watch``: the integrands integrated along (None: none)."""

    def __init__(self, sim, watch: Watch | None):
        self.sim, self.watch = sim, watch

    def dae(self, kind: str, n: int, active) -> ca.Function:
        dae, bridge = self.sim.dae_functions(self.watch)
        base = bridge if kind == "bridge" else dae
        return self.sim.shared_function(("sensitivity_dae", kind, n, active, self.watch),
                                        lambda: sensitivity_dae(base, n, active))

    def grid(self, t0: float, grid, settings, n: int, active) -> ca.Function:
        cache = self.sim.thread_cache("tangent_integrators")
        key = ("grid", float(t0), tuple(np.round(grid, 15)), settings, n, active, self.watch)
        F = cache.get(key)
        if F is None:
            if len(cache) > 256:
                cache.clear()
            dae = self.dae("grid", n, active)
            opts = tangent_options(self.sim, settings.options(self.watch))
            F = cache[key] = self.sim.integrator("segment_sens", dae, t0, grid, opts, n_hoist=dae.nnz_in(3))
        return F

    def exp(self, integrand, settings, n: int, active, controlled: bool = True) -> ca.Function:
        """The stretch integrator of a smooth maximum (:mod:`cedecouple.simulate.smoothmax`,
        ``integrand`` = (y, s, rho)) with ``n`` directions; ``controlled``: its quadratures
        in the error test (as the run's)."""
        cache = self.sim.thread_cache("tangent_integrators")
        key = ("exp", integrand, settings, n, active, controlled)
        F = cache.get(key)
        if F is None:
            dae = self._exp_dae(integrand, n, active)
            # controlled: a stall is given up after 10 000 steps (the fallback takes over)
            opts = dict(exp_options(settings), max_num_steps=STALL_STEPS) if controlled \
                else settings.scaled_options(settings.stretch_span)
            F = cache[key] = self.sim.integrator("exp_sens", dae, 0.0, [1.0], tangent_options(self.sim, opts),
                                                 n_hoist=dae.nnz_in(3))
        return F

    def exp_scaled(self, integrand, settings, n: int, active) -> ca.Function:
        """The stretch integrator of :meth:`exp` with its quadratures in the error test and
        an extra last parameter ``scale``: the quadratures' tangents are integrated divided
        by it (so the absolute tolerance holds for them times ``scale``)."""
        cache = self.sim.thread_cache("tangent_integrators")
        key = ("exp_scaled", integrand, settings, n, active)
        F = cache.get(key)
        if F is None:
            dae = self.sim.shared_function(("scaled_sensitivity_dae", "exp", integrand, n, active),
                                           lambda: _scaled_quadrature_tangents(self._exp_dae(integrand, n, active)))
            opts = dict(exp_options(settings), max_num_steps=STALL_STEPS)
            F = cache[key] = self.sim.integrator("exp_sens_scaled", dae, 0.0, [1.0], tangent_options(self.sim, opts),
                                                 n_hoist=dae.nnz_in(3))
        return F

    def _exp_dae(self, integrand, n: int, active) -> ca.Function:
        """The sensitivity DAE of a stretch of ``integrand`` = (y, s, rho), n directions."""
        return self.sim.shared_function(("sensitivity_dae", "exp", integrand, n, active),
                                        lambda: sensitivity_dae(exp_dae(self.sim, *integrand), n, active))

    def bridge(self, settings, n: int, active) -> ca.Function:
        cache = self.sim.thread_cache("tangent_integrators")
        key = ("bridge", settings, n, active, self.watch)
        F = cache.get(key)
        if F is None:
            dae = self.dae("bridge", n, active)
            opts = tangent_options(self.sim, settings.scaled_options(settings.bridge_span, self.watch))
            F = cache[key] = self.sim.integrator("bridge_sens", dae, 0.0, [1.0], opts, n_hoist=dae.nnz_in(3))
        return F


def _scaled_quadrature_tangents(dae: ca.Function) -> ca.Function:
    """``dae`` (a :func:`sensitivity_dae` with one quadrature) with a last parameter
    ``scale`` by which the quadrature's tangents are divided."""
    ins = [ca.SX.sym(dae.name_in(k), dae.sparsity_in(k)) for k in range(dae.n_in())]
    i_p, i_q = dae.index_in("p"), dae.index_out("quad")
    p = ca.SX.sym("p", dae.nnz_in(i_p) + 1)
    outs = dae.call(ins[:i_p] + [p[:-1]] + ins[i_p + 1:])
    quad = outs[i_q]
    outs[i_q] = ca.vertcat(quad[0], quad[1:] / p[-1])
    return ca.Function(dae.name() + "_scaled", ins[:i_p] + [p] + ins[i_p + 1:], outs,
                       dae.name_in(), dae.name_out())


def forward(sim, f: ca.Function, n: int) -> ca.Function:
    return sim.shared_function(("forward", f.name(), n), lambda: f.forward(n))
