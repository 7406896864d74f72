"""The time integral behind the smooth maximum: the integral of exp(rho (s y - c)) over a
window of a run, with error control, for ``ks_max`` / ``ks_min``.

The Kreisselmeier-Steinhauser aggregate of a variable y over [t0, t1] is
``s (c + (1/rho) log((1/T) int exp(rho (s y - c)) dt))``, T = t1 - t0, s = +1 (max) or -1
(min). It is the same number for every shift c; the kinds take c from the located
extremum of s y over the window minus :data:`MARGIN` / rho, so that the integrand stays
below exp(MARGIN) (no overflow) and the integral is far above the integrator's absolute
tolerance (an integral of a peak 1e-8 s wide is still 1e4).

The window is cut into *stretches* at every crossing (an event or switch: the variable
may jump there) and at every time event (a kink of the drive), so that no integration
runs over one. Each stretch is one bridge integration (the time-scaled integrator of
:class:`~cedecouple.simulate.simulator.Simulator`) from a knot of the run with the
integrand as its only quadrature, in the error test. The integral does not accumulate
from the start of the run (an integral before the window would set the error test's
scale), and a stretch is given as knots and durations from them, so the differentiable
replay integrates the same stretches (:func:`window_integral` takes numbers or MX). A
stretch whose integration fails is integrated again with its integrand divided by a scale
(:func:`stretch_rescue`), which the replay then takes too.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .plan import time_event_ends
from .watch import variable_expression

__all__ = ["MARGIN", "Stretch", "stretches", "window_integral", "exp_integrator", "exp_dae",
           "exp_options", "exp_integrand", "SHORT_OF_CROSSING", "stretch_rescue",
           "RESCUE_SHARE", "knot_moves"]

#: log of the largest value of the integrand (see the module docstring)
MARGIN = 12 * math.log(10.0)


class Stretch(tuple):
    """(a, tau_a, b, tau_b): from tau_a [s] past knot a to tau_b [s] past knot b, with no
    crossing or time event between (tau_b < 0: that far before a time event's knot b)."""

    __slots__ = ()


def _cuts(result) -> tuple[np.ndarray, np.ndarray]:
    """Knot indices j with a crossing between knots j - 1 and j, and of the ends of the
    segments that stop at a time event (kept on the result)."""
    cached = result.__dict__.get("_stretch_cuts")
    if cached is None:
        kn, plan = result.knots, result.plan
        events = np.array([k for k, _ in time_event_ends(plan.steps, kn.refs)], dtype=int)
        cached = result.__dict__["_stretch_cuts"] = (np.flatnonzero(~kn.joins_arr), events)
    return cached


def stretches(result, t0: float, t1: float) -> list[Stretch]:
    """The stretches that cover [t0, t1] [s] (see the module docstring)."""
    kn = result.knots
    a = kn.index_after(t0)
    tau_a = float(t0 - kn.t[a]) if t0 - kn.t[a] > 1e-13 else 0.0
    b = kn.index_after(t1)
    tau_b = float(t1 - kn.t[b]) if t1 - kn.t[b] > 1e-13 else 0.0
    crossings, events = _cuts(result)
    cuts = sorted([(int(j), True) for j in crossings[(crossings > a) & (crossings <= b)]]
                  + [(int(j), False) for j in events[(events > a) & (events < b)]])
    out: list[Stretch] = []
    start, tau_start = a, tau_a
    for j, crossing in cuts:
        # a crossing between knot j - 1 (before) and j (after); or j ends at a time event
        out.append(Stretch((start, tau_start, j - 1 if crossing else j, 0.0)))
        start, tau_start = j, 0.0
    out.append(Stretch((start, tau_start, b, tau_b)))
    t = kn.t
    return [_short_of_event(result, s) for s in out if (t[s[2]] + s[3]) - (t[s[0]] + s[1]) > 1e-13]


def _short_of_event(result, s: Stretch) -> Stretch:
    """The stretch ``s``, ending just before its end knot where that is a time event
    (tau_b < 0: :meth:`~cedecouple.simulate.plan.Segment.end_gap`, where the run's own
    integration to it ended), so that no step of it sees the law switched on there."""
    a, tau_a, b, tau_b = s
    if tau_b != 0 or b not in _cuts(result)[1]:
        return s
    gap = result.plan.steps[result.knots.refs[b][1]].end_gap()
    return s if gap == 0 else Stretch((a, tau_a, b, -gap))


def exp_dae(sim, name: str, sense: float, rho: float) -> ca.Function:
    """The time-scaled DAE (tau, x, z, p = [P; E; t0; T; c]) whose one quadrature is
    exp(rho (s y) - c) (shared by every thread)."""
    def build():
        m = sim.model
        tau, t0, T, c = ca.SX.sym("tau"), ca.SX.sym("t0"), ca.SX.sym("T"), ca.SX.sym("c")
        t_of_tau = t0 + tau * T
        ode, alg = sim.dae_function(m.t, m.X, m.Z, ca.vertcat(m.P, m.E), ca.SX(0, 1))[:2]
        q = ca.exp(rho * (sense * variable_expression(m, name)) - c)
        sub = lambda ex: ca.substitute(ex, m.t, t_of_tau)
        return ca.Function("exp_bridge_dae", [tau, m.X, m.Z, ca.vertcat(m.P, m.E, t0, T, c), ca.SX(0, 1)],
                           [T * sub(ode), sub(alg), T * sub(q), ca.SX(0, 1)], ca.dyn_in(), ca.dyn_out())
    return sim.shared_function(("exp_dae", name, float(sense), float(rho)), build)


def exp_integrator(sim, name: str, sense: float, rho: float, settings,
                   controlled: bool = True) -> ca.Function:
    """The bridge integrator (x0, z0, p = [P; E; t0; T; c]) whose one quadrature is the
    integral of exp(rho (s y - c)) over [t0, t0 + T], error-controlled (``controlled``
    False: on the states' steps alone), built once per thread, variable, sense, rho,
    settings and control."""
    cache = sim.thread_cache("exp_integrators")
    key = (name, float(sense), float(rho), settings, bool(controlled))
    f = cache.get(key)
    if f is None:
        f = cache[key] = sim.integrator("exp_bridge" if controlled else "exp_bridge_free",
                                        exp_dae(sim, name, sense, rho), 0.0, [1.0],
                                        dict(exp_options(settings), quad_err_con=bool(controlled)))
    return f


def exp_options(settings) -> dict:
    """The integrator options of a stretch (in scaled time): the run's, with the
    quadrature in the error test."""
    return dict(settings.scaled_options(settings.stretch_span), quad_err_con=True)


def _is_zero(tau) -> bool:
    return isinstance(tau, (int, float)) and tau == 0


def knot_moves(t, p) -> bool:
    """Does the knot time t (MX, in the differentiable replay) move with the parameters
    p? A fixed time on it (a window's edge) is then reached by a bridge of length 0 in
    this run, whose derivative is what the fixed time does not move; False for numbers."""
    return isinstance(t, ca.MX) and isinstance(p, ca.MX) and ca.depends_on(t, p)


def exp_integrand(sim, name: str, sense: float, rho: float) -> ca.Function:
    """(t, x, z, p, e, c) -> exp(rho (s y) - c), the stretch integrand (numbers or MX)."""
    def build():
        m = sim.model
        c = ca.SX.sym("c")
        g = ca.exp(rho * (sense * variable_expression(m, name)) - c)
        return ca.Function("exp_integrand", [m.t, m.X, m.Z, m.P, m.E, c], [g])
    return sim.shared_function(("exp_integrand", name, float(sense), float(rho)), build)


#: the fraction of a stretch that ends just before a crossing left to a trapezoid
SHORT_OF_CROSSING = 1e-6


def window_integral(F, parts, knot, bridge, p, shift, ends_before=None, integrand=None,
                    edges=(None, None), log_scales=None, rescue=None):
    """The sum over stretches of the integral of exp(rho (s y) - shift) (numbers or MX).

    ``parts``: (start knot, tau_a, end knot, tau_b) per stretch, where a knot is what
    ``knot(k)`` returns, (t, x, z, e); ``bridge(x, z, e, t, tau)``: the states a duration
    tau later; ``F``: :func:`exp_integrator`; ``shift``: rho c (a number or a symbol).
    ``ends_before(k)``: knot k is the side just before a crossing (1e-13 s before its
    root, closer than a second integration follows the run's trajectory: past the root the
    integrand can jump by a factor the exponential makes enormous, and CVODES stalls
    there); such a stretch stops :data:`SHORT_OF_CROSSING` of its length earlier and the
    rest is a trapezoid with ``integrand`` (:func:`exp_integrand`) at both ends.
    ``edges``: the window's start and end [s] as fixed times (the first stretch starts,
    the last ends, there, not a fixed duration from a knot that moves with a crossing or
    a time event, even where they fall on that knot; None: tau past the knot, moving with
    it, as the edge at an ``after`` event does).
    ``log_scales``: {stretch index: log S} of the stretches integrated with their
    quadrature divided by S (the shift raised by log S: :func:`stretch_rescue`); with a
    ``rescue(x, z, head, shift)`` (numbers only) a stretch whose integration fails is
    given its log S there and integrated again (the dict is filled: the replay reads it).
    Returns (integral, window length: the end of the last stretch minus the start of the
    first)."""
    total, first, last = 0.0, None, None
    for k, (a, tau_a, b, tau_b) in enumerate(parts):
        t, x, z, e = knot(a)
        fixed_start = k == 0 and edges[0] is not None
        if not _is_zero(tau_a) or (fixed_start and knot_moves(t, p)):
            start = edges[0] if fixed_start else t + tau_a
            x, z = bridge(x, z, e, t, start - t)
            t = start
        tb, xb, zb, eb = knot(b)
        fixed_end = k == len(parts) - 1 and edges[1] is not None and (not _is_zero(tau_b) or knot_moves(tb, p))
        t_end = edges[1] if fixed_end else tb + tau_b
        short_of_crossing = ends_before is not None and ends_before(b) and _is_zero(tau_b)
        short = SHORT_OF_CROSSING * (t_end - t) if short_of_crossing else 0.0
        head = ca.vertcat(p, e, t, t_end - t - short)
        try:
            r, q = _stretch_call(F, x, z, head, shift, 0.0 if log_scales is None else log_scales.get(k, 0.0))
        except RuntimeError:
            if rescue is None or log_scales is None or k in log_scales:
                raise
            log_scales[k] = rescue(x, z, head, shift)
            r, q = _stretch_call(F, x, z, head, shift, log_scales[k])
        total = total + q
        if short_of_crossing:
            g_near = integrand(t_end - short, r["xf"], r["zf"], p, e, shift)
            total = total + 0.5 * short * (g_near + integrand(tb, xb, zb, p, eb, shift))
        first = t if first is None else first
        last = t_end
    return total, last - first


def _stretch_call(F, x, z, head, shift, log_scale):
    """(F's result, its integral) of one stretch, ``head`` = [P; E; t0; T]: with a
    ``log_scale`` log S != 0, the integrand divided by S (the shift raised by log S) and
    the integral multiplied by it."""
    if _is_zero(log_scale):
        r = F(x0=x, z0=z, p=ca.vertcat(head, shift))
        return r, r["qf"]
    r = F(x0=x, z0=z, p=ca.vertcat(head, shift + log_scale))
    scale = ca.exp(log_scale) if isinstance(log_scale, ca.MX) else math.exp(log_scale)
    return r, scale * r["qf"]


#: a stalled stretch's integral is held to rtol / RESCUE_SHARE of its size per step
#: (:func:`stretch_rescue`; 1 gave 8e-9 of the stretch at rtol 1e-10, 100 gives 1e-9, the
#: controlled integration's own error there: docs/analysis.md)
RESCUE_SHARE = 100.0


def stretch_rescue(sim, name: str, sense: float, rho: float, settings):
    """The value's fallback for a stretch whose error-controlled integration fails
    (``rescue`` of :func:`window_integral`, numbers): the log of the scale S = rtol Q /
    (:data:`RESCUE_SHARE` atol), Q the stretch's integral on the states' steps alone (its
    quadrature out of the error test). Integrated again divided by S, the integral's
    absolute tolerance is rtol Q / RESCUE_SHARE instead of atol: where it starts, near
    0, the bare atol held a step across a jump of the integrand (a law that flips with
    the rounding of a state that leaves a switch tangentially: a body chattering on a
    stiff stop) to atol / jump, and CVODES stalled (docs/analysis.md, "A stretch whose
    value stalls")."""
    free = exp_integrator(sim, name, sense, rho, settings, controlled=False)

    def rescue(x, z, head, shift):
        q = float(np.asarray(free(x0=x, z0=z, p=ca.vertcat(head, shift))["qf"]).ravel()[0])
        scale = settings.rtol * q / (RESCUE_SHARE * settings.atol)
        if not scale > 1:  # nothing to lift: the stall is not the absolute tolerance's
            raise RuntimeError("the stretch's integral on the states' steps is below atol / rtol")
        return math.log(scale)
    return rescue
