"""Newton's iteration for the root of one condition in a bracket, on the bridge.

The end state of a bridge over a duration T moves with dx/dT = f, so a condition's
slope dg/dT = dg/dx f + dg/dt is exact and cheap: Newton's steps, kept inside the
bracket, from a start interpolated on the bracket's ends (:func:`newton_start`), to a
point just past the root (:func:`past_root`). Used by
:func:`cedecouple.simulate.crossings.locate_crossing`, which binds the bridge.
"""

from __future__ import annotations

import numpy as np

from ..compiler.conditions import Crossing

__all__ = ["hermite_start", "newton_start", "safeguarded_newton", "past_root"]


def hermite_start(ga: float, gb: float, ra: float, rb: float, h: float) -> float | None:
    """The first root in (0, h) [s] of the cubic Hermite interpolant of a condition with
    the values ga, gb and the rates ra, rb [unit of g per s] at the two ends of a bracket
    h long: Newton's start where the condition bends inside the bracket (the secant on the
    values alone started 0.7 ms past a root 0.27 ms into a 1 ms bracket); None where the
    cubic has no root there or a value is not finite."""
    if not np.all(np.isfinite((ga, gb, ra, rb))):
        return None
    a, b = h * ra, h * rb  # the rates in the bracket's scaled time s = T / h
    roots = np.roots([2.0 * ga + a - 2.0 * gb + b, -3.0 * ga - 2.0 * a + 3.0 * gb - b, a, ga])
    s = roots.real[np.abs(roots.imag) <= 1e-9]
    s = s[(s > 0.0) & (s < 1.0)]
    return float(h * s.min()) if s.size else None


def newton_start(ga: float, gb: float, ra: float, rb: float, h: float) -> float | None:
    """Newton's first iterate in a bracket h long [s] from the condition's values ga, gb
    and rates ra, rb at its ends: :func:`hermite_start`, except where the end's rate
    points back to the start side (the condition turned inside the bracket: a contact
    that bounces back, whose far side follows other equations; the cubic through it
    bends the wrong way, 0.13 ms past a root 0.27 ms into the bracket): there the
    Newton step from the start, where it stays inside. None: no start (the secant)."""
    if rb * (gb - ga) < 0 < ra * (gb - ga) and 0.0 < -ga / ra < h:
        return -ga / ra
    return hermite_start(ga, gb, ra, rb, h)


def safeguarded_newton(i, g, state, ga, gb, h, ta, rates, tol=1e-13, g_near=None, start=None,
                        confirm=None, ra=None):
    """Root of condition i in (0, h) [s]: Newton steps with the exact slope dg/dT, kept
    in the bracket (bisection where a step would leave it), from ``start`` (default: the
    secant); None where ``confirm`` says the bridge does not cross. ``g_near``: g for an
    iterate reached by a step below 3 sqrt(tol h) (default ``g``). ``confirm``: where
    ``gb`` is another integration's value at h (the detection's), () -> the bridge's own
    value at h or None where it does not cross; asked only where the iteration leans on
    that end (a step past it, a bisection, a root at it). A longer step is the root of
    the quadratic whose curvature is the secant of the rates with the last point on the
    same side (``ra``: the rate at the start): past a contact's root the condition bends
    far more than before it, and Newton from there halves its distance per step. Where
    the steps shrink quadratically (the next, C s_k^2 with C ~ s_k / s_(k-1)^2, predicted
    below tol), the iterate they lead to is not integrated: the point 2 tol past it is,
    taken where its own Newton step puts it at most 3 tol past the root."""
    g_near = g_near or g
    near = 3.0 * np.sqrt(tol * h)
    lo, hi = 0.0, h
    open_end = confirm is not None  # hi = h, not yet seen past the root by the bridge itself

    def end():  # hi, where the root is found at it (None where the bridge does not cross at h)
        return hi if not open_end or confirm() is not None else None
    if start is None:
        start = h * ga / (ga - gb) if ga != gb else 0.5 * h  # secant on the bracket's ends
    T = min(max(start, 0.01 * h), 0.99 * h)
    prev, predicted = None, False  # the last Newton step's length; T 2 tol past a predicted root
    last = {False: None if ra is None else (0.0, ra), True: None}  # (T, rate) last seen on each side
    for _ in range(100):
        gT = g(T)[i]
        if gT == 0.0:
            return T
        if (gT > 0) == (ga > 0):
            lo = T
        else:
            hi, open_end = T, False
        xT, zT = state(T)
        d = rates(ta + T, xT, zT)[i]
        step = gT / d if d != 0.0 and np.isfinite(d) else np.inf
        side = hi == T
        other, last[side] = last[side], (T, d)
        if other is not None and near < abs(step) < np.inf:  # a long step: the curvature too
            step = _curved_step(gT, d, (d - other[1]) / (T - other[0]), step)
        if predicted and hi == T and abs(step) <= 3.0 * tol:
            return T
        predicted = False
        T_new = T - step
        newton = lo < T_new < hi
        if not newton:
            if open_end:
                gh = confirm()
                if gh is None:
                    return None
                if gh == 0.0:
                    return h
                open_end = False
            T_new = 0.5 * (lo + hi)
        s = abs(T_new - T)
        if s <= tol or hi - lo <= tol:
            # converged: hand back a point just past the root (the far side is at
            # larger T), so the restart state is past the crossing
            past = min(h, max(T, T_new) + 2 * tol)
            if past >= hi:
                return end()
            if (g_near(past)[i] > 0) != (ga > 0):
                return past
            lo, T, prev = past, past, None
            continue
        if newton and prev is not None and s <= near and s ** 3 <= tol * prev ** 2:
            if T_new + 2 * tol >= hi:
                return end()
            T, predicted, prev = T_new + 2 * tol, True, None
            g_near(T)
            continue
        prev = s if newton else None
        if s <= near:
            g_near(T_new)
        T = T_new
    return end()


def _curved_step(g: float, d: float, a: float, step: float) -> float:
    """The step -s to the root s nearest 0 of g + d s + a s^2 / 2 (value, rate and
    curvature of a condition at an iterate); ``step`` (Newton's) where it has none."""
    disc = d * d - 2.0 * a * g
    if not (disc >= 0.0 and np.isfinite(a)):
        return step
    return 2.0 * g / (d + np.copysign(np.sqrt(disc), d))


def past_root(c: Crossing, g, g0, T, h, ta):
    """Step T strictly past the crossing (by at most ~1e-11 s), so that the equations
    after it (a contact force, an event's effect) hold at the restart state itself."""
    bump = 1e-15 * max(1.0, abs(ta))
    while not c.strictly_past(g0, g(T)[c.index]) and bump < 1e-11 and T < h:
        T = min(h, T + bump)
        bump *= 4.0
    return T
