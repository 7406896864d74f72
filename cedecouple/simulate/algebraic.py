"""Consistent algebraic states of a DAE model: the algebraic equations solved for z at
given (t, x), where a run starts and where it restarts after an event or a switch."""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..compiler.initialization import RETRY_OFFSETS

__all__ = ["consistent_z", "algebraic_residual"]

#: relative offsets of the starts tried when the guess's Jacobian is singular: those of
#: the initialization's Newton (and the FMU's), then a whole unit either way
_STARTS = (0.0, *RETRY_OFFSETS, 1.0, -1.0)


def consistent_z(sim, t0, x, z_guess, p, e):
    """Algebraic states that satisfy the algebraic equations of ``sim``'s model at
    (t0 [s], x), with parameters p and event times e.

    Levenberg-Marquardt from the declared starts (robust where Newton's Jacobian is
    singular, e.g. an orifice law at zero flow); the guess is kept if it fails."""
    from scipy.optimize import root
    if not len(z_guess):
        return z_guess
    z_fun = sim.shared_function("consistent_z", lambda: algebraic_residual(sim.model, len(z_guess)))
    a = np.concatenate([[t0], x, p, e])

    def fun(z):
        g, J = z_fun(z, a)
        return np.asarray(g).ravel(), np.asarray(J)

    guess = np.asarray(z_guess, dtype=float)
    best, best_res = guess, np.inf
    # a singular Jacobian at the guess (q|q| at q = 0) stalls the solver: try nearby starts
    for delta in _STARTS:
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


def algebraic_residual(model, nz: int) -> ca.Function:
    """(z, [t; x; p; e]) -> (algebraic residual of ``model``, its Jacobian in z)."""
    m = model
    zs = ca.SX.sym("z", nz)
    args = ca.SX.sym("a", 1 + m.n_states + len(m.parameter_names) + len(m.discrete_names))
    t_, x_ = args[0], args[1:1 + m.n_states]
    p_ = args[1 + m.n_states:1 + m.n_states + len(m.parameter_names)]
    e_ = args[1 + m.n_states + len(m.parameter_names):]
    g = m.f_alg(t_, x_, zs, p_, e_)
    return ca.Function("g", [zs, args], [g, ca.jacobian(g, zs)])
