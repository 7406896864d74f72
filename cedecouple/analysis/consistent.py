"""Algebraic states made consistent after a reset, as a differentiable CasADi expression.

A transition's reset changes states x of a DAE; its algebraic states z must then solve
the algebraic equations A(t, x+, z, p, e) = 0 again. The numeric run re-solves them
(:meth:`~cedecouple.simulate.simulator.Simulator.consistent_z`); the sensitivity replay
does the same with a CasADi Newton rootfinder, whose derivative is the implicit-function
one, dz+/dw = -(dA/dz)^-1 dA/dw for w = t, x+, p, e, so the sensitivities of z jump with
the reset as those of x do.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["consistent_z_expression", "run_z_after"]


def _solver(model) -> ca.Function:
    """(z guess, [t; x; p; e]) -> z with A(t, x, z, p, e) = 0 (Newton, to 1e-14)."""
    m = model
    nz, nx, n_p = len(m.alg_names), m.n_states, len(m.parameter_names)
    z = ca.SX.sym("z", nz)
    a = ca.SX.sym("a", 1 + nx + n_p + len(m.discrete_names))
    residual = m.f_alg(a[0], a[1:1 + nx], z, a[1 + nx:1 + nx + n_p], a[1 + nx + n_p:])
    A = ca.Function("algebraic", [z, a], [residual])
    return ca.rootfinder("consistent_z", "newton", A, {"abstol": 1e-14, "max_iter": 50})


def consistent_z_expression(model, t, x, z_guess, P, e):
    """The algebraic states at (t, x) with parameters P and discrete variables e (MX),
    found by Newton's method from ``z_guess`` (a number array: the run's own consistent
    values make it converge at once); differentiable in t, x, P and e."""
    if not len(model.alg_names):
        return ca.MX(0, 1)
    solve = model.simulator.shared_function(("consistent_z_rootfinder",), lambda: _solver(model))
    return solve(ca.DM(np.asarray(z_guess, dtype=float)), ca.vertcat(t, x, P, e))


def run_z_after(plan, step_no: int):
    """The run's algebraic states just after step ``step_no`` of ``plan``: the start of
    the next step records them; without one, those the step started from (a guess)."""
    follows = plan.steps[step_no + 1] if step_no + 1 < len(plan.steps) else None
    z = getattr(follows, "z0", None)
    return z if z is not None else plan.steps[step_no].z0
