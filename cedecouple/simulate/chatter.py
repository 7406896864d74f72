"""A switch that chatters: the diagnosis of a run whose integrator ran out of steps.

A switch's condition g whose motion points back to g = 0 from both sides (its rate
dg/dt < 0 just above, > 0 just below) holds the state on the switch: a sliding mode. The
integration then crosses the switch again and again, each crossing a jump of the law that
it steps over with ever smaller steps, and the tighter the tolerance the closer and more
often (docs/reliability.md, "Tight tolerances"). :func:`chattering_switch` finds such a
switch at a state, for :func:`~cedecouple.simulate.failure.integration_failure` to name.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..compiler.conditions import CrossingKind

__all__ = ["chattering_switch", "chatter_cause"]

#: how far from the switch [in condition tolerances, as the error test takes the states]
#: the two sides' rates are taken
SIDE = 10.0


def _rate_function(sim) -> ca.Function:
    """(t, x, z, p, e) -> (g, dg/dx, rate, rate of the rate): the conditions, their
    gradient, and their first and second derivatives in time along the right-hand side."""
    def build():
        m = sim.model
        g = m.conditions_expr
        f = m.f_ode(m.t, m.X, m.Z, m.P, m.E)
        jac = ca.jacobian(g, m.X)
        rate = ca.mtimes(jac, f) + ca.jacobian(g, m.t)
        second = ca.mtimes(ca.jacobian(rate, m.X), f) + ca.jacobian(rate, m.t)
        return ca.Function("condition_rates", [m.t, m.X, m.Z, m.P, m.E], [g, jac, rate, second])
    return sim.shared_function(("chatter", "condition_rates"), build)


def chattering_switch(sim, t: float, x, z, p, e, tolerances, horizon: float):
    """(crossing, rate above, rate below) of the first switch of ``sim`` that holds the
    state (t [s], x, z) in a sliding mode, else None. The condition's rate [unit of g / s]
    taken ``SIDE`` ``tolerances`` above and below it (the state moved along its gradient)
    points back to it on both sides, the condition within reach of zero in ``horizon``
    [s]; or, where the law's jump shows only in the condition's second derivative (a
    force on a position: the rate is the same on both sides), that second derivative
    [unit of g / s^2] does, the condition and its rate within reach of zero."""
    m = sim.model
    f = _rate_function(sim)
    x = np.asarray(x, dtype=float).ravel()
    g, jac, rate, _ = (np.asarray(v, dtype=float) for v in f(t, x, z, p, e))
    g, rate = g.ravel(), rate.ravel()
    for c in m.crossings:
        grad = jac[c.index]
        norm = float(grad @ grad)
        if c.kind is not CrossingKind.SWITCH or not norm > 0:
            continue
        i = c.index
        side = max(SIDE * float(tolerances[i]), 2.0 * abs(g[i]))
        sides = [[np.asarray(v, dtype=float).ravel()[i] for v in f(t, x + (target - g[i]) / norm * grad, z, p, e)[2:]]
                 for target in (side, -side)]
        (r_above, a_above), (r_below, a_below) = sides
        if r_above < 0 < r_below and abs(g[i]) <= horizon * min(-r_above, r_below):
            return c, r_above, r_below
        reach = min(-a_above, a_below)
        if a_above < 0 < a_below and abs(rate[i]) <= horizon * reach and abs(g[i]) <= horizon ** 2 * reach:
            return c, a_above, a_below
    return None


def chatter_cause(sim, t: float, x, z, p, e, tolerances, horizon: float) -> str | None:
    """The "Likely cause" text for a chattering switch at (t, x, z), or None."""
    found = chattering_switch(sim, t, x, z, p, e, tolerances, horizon)
    if found is None:
        return None
    c, above, below = found
    return (f"Likely cause: the switch '{c.name}' chatters at t = {t:.6g} s: on both sides of "
            f"it the motion points back to it (its condition's rate, or rate of its rate, is "
            f"{above:.3g} just above and {below:.3g} just below, SI units), a sliding mode the "
            "integrator crosses again "
            "and again, the more often the tighter the tolerance; more steps or a tighter rtol "
            "will not get through it. Look for what holds the state there: inputs that "
            "disagree (a velocity table that is not the slope of its position table: linear "
            "tables of both differ by up to half a velocity step within each interval: give the "
            "position its rates, (times, values, rates), and the velocity rate_of(position)), or a "
            "law that jumps at the switch (a damping force at first touch; a continuous law "
            "instead).")
