"""The condition indicators as extra states of the grid integrator (the default).

The indicators (:mod:`cedecouple.simulate.watch`: the integrals of max(0, g) and
max(0, -g) of every condition) could be CVODES quadratures. A quadrature costs one
more function call per integrator step, and CasADi times every call it makes inside an
integrator with two CPU-clock reads (system calls, ~0.4 us each on the benchmark
machine): ~1 us per step, 25-30 % of the paper models' runs. As states of the ODE,
dq/dt = SCALE * [max(0, g); max(0, -g)], the indicators are evaluated with the
right-hand side at no extra call.

Scaled by :data:`SCALE`, their contribution to the error test's weighted RMS norm is
below rounding; the norm averages over all states, so the tolerances are tightened by
sqrt(n / (n + k)) (:func:`state_tolerances`) to keep the states' own error test that of
the user's tolerances. The steps are then no longer bitwise those of a run without
indicators: the results differ from a run with quadrature indicators within the
integration error (up to ~6e-7 relative on the small-object paper models' metrics,
1.8e-5 on the 0.04 N pull peak of the fixed obstacle, against an rtol 1e-12 reference as
close as before). ``simulate(..., indicator_states=False)`` takes quadratures; so does
every run with ``exact_plan`` (which its differentiable replay, integrating the model's
DAE alone, must reproduce bitwise). The bridges (segment ends at parameter-dependent
times, probes) keep quadratures too: they are short. :func:`condition_tolerance` gives
the conditions' tolerances that set the noise floor of the excursion test
(:func:`~cedecouple.simulate.crossings.noise_floor`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["SCALE", "indicator_dae", "state_tolerances", "n_indicators", "condition_tolerance"]

#: factor of the indicator states' rates: their local errors stay ~1e-30 of the states'
SCALE = 1e-30


def n_indicators(model) -> int:
    """Number of indicator rows: two per condition."""
    return 2 * int(model.conditions_expr.numel())


def indicator_dae(sim, watch_rest) -> ca.Function:
    """The DAE (t, [x; q], z, [p; e], u) -> (ode with the indicator rates appended, alg,
    the quadratures of ``watch_rest`` (variations, no indicators), -), shared by every
    thread."""
    def build():
        from .watch import quadrature_expression
        m = sim.model
        g = m.conditions_expr
        q = ca.SX.sym("indicators", n_indicators(m))
        ode, alg = sim.dae_function(m.t, m.X, m.Z, ca.vertcat(m.P, m.E), ca.SX(0, 1))[:2]
        rates = SCALE * ca.vertcat(ca.fmax(0, g), ca.fmax(0, -g))
        quad = quadrature_expression(m, watch_rest) if watch_rest is not None else ca.SX(0, 1)
        return ca.Function("dae_ind", [m.t, ca.vertcat(m.X, q), m.Z, ca.vertcat(m.P, m.E), ca.SX(0, 1)],
                           [ca.vertcat(ode, rates), alg, quad, ca.SX(0, 1)], ca.dyn_in(), ca.dyn_out())
    return sim.shared_function(("dae_ind", watch_rest), build)


def state_tolerances(options: dict, n_states: int, n_extra: int) -> dict:
    """``options`` with rtol and atol scaled by sqrt(n / (n + k)): the weighted RMS
    norm over n states and k negligible indicators is that over the n states alone."""
    f = float(np.sqrt(n_states / (n_states + n_extra)))
    return dict(options, reltol=options["reltol"] * f, abstol=options["abstol"] * f)


def condition_tolerance(sim, t, x, z, p, e, rtol: float, atol: float) -> np.ndarray:
    """How far each condition may be off where the states are off by their tolerances
    (atol + rtol |x| each, as the integrator's error test takes them): |dg/dx| (atol +
    rtol |x|) + |dg/dz| (atol + rtol |z|) at one point [unit of g]."""
    def build():
        m = sim.model
        g = m.conditions_expr
        tx, tz = ca.SX.sym("tol_x", m.X.numel()), ca.SX.sym("tol_z", m.Z.numel())
        eps = ca.mtimes(ca.fabs(ca.jacobian(g, m.X)), tx)
        if m.Z.numel():
            eps = eps + ca.mtimes(ca.fabs(ca.jacobian(g, m.Z)), tz)
        return ca.Function("condition_tolerance", [m.t, m.X, m.Z, m.P, m.E, tx, tz], [eps])
    x, z = np.asarray(x, dtype=float).ravel(), np.asarray(z, dtype=float).ravel()
    f = sim.shared_function("condition_tolerance", build)
    return sim.call_numeric(f, t, x, z, p, e, atol + rtol * np.abs(x), atol + rtol * np.abs(z)).ravel()
