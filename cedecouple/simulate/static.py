"""A model without states: every variable is a function of time (and of the algebraic
states, solved at each sample); its state events are located on time by Brent's method."""

from __future__ import annotations

import time as _time

import numpy as np
from scipy.optimize import brentq

from ..compiler.conditions import CrossingKind
from ..core.component import Event
from .result import Result, fired_events

__all__ = ["run_static"]


def run_static(sim, grid, p, rtol, atol, wall) -> Result:
    """A model without states: every variable is a function of time (and of the
    algebraic states, solved at each sample). State events are located on time."""
    m = sim.model
    e = m.no_events()
    Z = np.zeros((len(grid), len(m.alg_names)))
    E = np.zeros((len(grid), len(e)))
    z = m.start_state(m.start_vector(p), p)[1]
    x = np.zeros(0)
    events = [c for c in m.crossings if c.kind is CrossingKind.EVENT]
    g_prev = None
    for k, tk in enumerate(grid):
        z = sim.consistent_z(float(tk), x, z, p, e)
        g = np.asarray(m.f_cond(tk, x, z, p, e)).ravel()
        if g_prev is not None:
            for c in events:
                i = c.index
                if e[c.event_slot] >= Event.NOT_FIRED and c.crossed(g_prev[i], g[i]):
                    zk = z
                    e = e.copy()
                    e[c.event_slot] = brentq(
                        lambda s: float(m.f_cond(s, x, sim.consistent_z(s, x, zk, p, e), p, e)[i]),
                        grid[k - 1], tk, xtol=1e-13)
                    g = np.asarray(m.f_cond(tk, x, z, p, e)).ravel()
        Z[k], E[k] = z, e
        g_prev = g
    values = sim.evaluate(grid, np.zeros((len(grid), 0)), Z, p, E)
    stats = {"integrator": "none (no states)", "rtol": rtol, "atol": atol,
             "wall_time": _time.perf_counter() - wall}
    return Result(grid, values, fired_events(m, e), m.all_parameters(p), stats, model_name=m.name)
