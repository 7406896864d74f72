"""Whether a steady start is a stable rest.

``initial: steady`` makes the derivatives of some states zero at t = 0, and Newton's
method finds a rest from the start values. A bi-stable spring also rests, unstably, at
its neutral point between the two stable ones: a start there (the chevron at x = 0,
23.5 mm behind the stop it was meant to rest on) is a valid solution of the initial
equations and runs without complaint. The linearisation of the steady states' own
derivatives at the start, the other states held, tells the two apart: an eigenvalue
with a positive real part is a rest that a disturbance leaves.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["unstable_rest"]

#: an eigenvalue [1/s] counts as growing above this fraction of the largest one's size
#: (LAPACK balances the matrix: a chevron's 45 1/s beside a 3e9 1/s link comes out within
#: 1 %; at 1e-6 that link hid it) ...
GROWTH = 1e-12
#: ... and where a disturbance grows by more than this fraction over the run (a body held
#: by stiction has a rate of ~1e-8 1/s, its linearisation's rounding, not a rest it leaves)
RUN_GROWTH = 1e-3


def _rates_jacobian(model) -> ca.Function:
    """(t, x, z, p, e) -> d(dx/dt)/dx with the algebraic states following x (A(z) = 0)."""
    ins = model.f_ode.sx_in()
    t, x, z, p, e = ins
    ode, alg = model.f_ode.call(ins)[0], model.f_alg.call(ins)[0]
    J = ca.jacobian(ode, x)
    if z.numel():  # dz/dx = -A_z^-1 A_x
        J = J - ca.mtimes(ca.jacobian(ode, z), ca.solve(ca.jacobian(alg, z), ca.jacobian(alg, x)))
    return ca.Function("rates_jacobian", ins, [J])


def unstable_rest(model, t0: float, x0, z0, p, e0, duration: float) -> tuple[float, list[str]] | None:
    """(the fastest growth rate [1/s], the steady states) where the steady start (t0, x0,
    z0) of ``model`` is an unstable rest that a run of ``duration`` [s] would leave
    noticeably, else None."""
    init = getattr(model, "initialization", None)
    rows = list(getattr(init, "steady_rows", ()))
    if not rows:
        return None
    f = model.simulator.shared_function(("rates_jacobian",), lambda: _rates_jacobian(model))
    J = np.asarray(f(t0, x0, z0, p, e0), dtype=float)[np.ix_(rows, rows)]
    if not np.isfinite(J).all():
        return None
    lam = np.linalg.eigvals(J)
    growth = float(lam.real.max())
    if growth <= GROWTH * float(np.abs(lam).max()) or growth * duration <= RUN_GROWTH:
        return None
    return growth, [model.state_names[r] for r in rows]
