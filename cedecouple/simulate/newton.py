"""Newton's iteration for the root of one condition in a bracket, on the bridge.

The end state of a bridge over a duration T moves with dx/dT = f, so a condition's
slope dg/dT = dg/dx f + dg/dt is exact and cheap: Newton's steps, kept inside the
bracket, from a start interpolated on the bracket's ends (:func:`newton_start`), to a
point just past the root (:func:`past_root`); the iteration's steps and state are
:class:`_Iteration`'s. Used by :func:`cedecouple.simulate.crossings.locate_crossing`,
which binds the bridge (:class:`cedecouple.simulate.crossings._Bracket`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..compiler.conditions import Crossing

__all__ = ["hermite_start", "cubic_roots", "newton_start", "safeguarded_newton", "past_root"]


def hermite_start(ga: float, gb: float, ra: float, rb: float, h: float) -> float | None:
    """The first root in (0, h) [s] of the cubic Hermite interpolant of a condition with
    the values ga, gb and the rates ra, rb [unit of g per s] at the two ends of a bracket
    h long: Newton's start where the condition bends inside the bracket (the secant on the
    values alone started 0.7 ms past a root 0.27 ms into a 1 ms bracket); None where the
    cubic has no root there or a value is not finite."""
    if not all(map(math.isfinite, (ga, gb, ra, rb))):
        return None
    a, b = h * ra, h * rb  # the rates in the bracket's scaled time s = T / h
    roots = cubic_roots(2.0 * ga + a - 2.0 * gb + b, -3.0 * ga - 2.0 * a + 3.0 * gb - b, a, ga)
    s = [r.real for r in roots if abs(r.imag) <= 1e-9 and 0.0 < r.real < 1.0]
    return float(h * min(s)) if s else None


def cubic_roots(c3, c2, c1, c0) -> np.ndarray:
    """The roots of c3 s^3 + c2 s^2 + c1 s + c0, those of ``np.roots`` bit for bit: where
    neither c3 nor c0 is zero, computed as np.roots computes them (the eigenvalues of the
    companion matrix) without its checks and trimming, which cost ~80 us of a call made
    right after an integration (their code no longer in the caches), ~15 us otherwise."""
    if c3 == 0.0 or c0 == 0.0:
        return np.roots([c3, c2, c1, c0])
    return np.linalg.eigvals(np.array([[-c2 / c3, -c1 / c3, -c0 / c3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))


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
    iteration = _Iteration(i, g, g_near or g, state, rates, ga, h, ta, tol, confirm, ra)
    if start is None:
        start = h * ga / (ga - gb) if ga != gb else 0.5 * h  # secant on the bracket's ends
    T = min(max(start, 0.01 * h), 0.99 * h)
    for _ in range(100):
        T = iteration.iterate(T)
        if isinstance(T, _Root):
            return T.T
    return iteration.end()


class _Root(NamedTuple):
    """The iteration's answer: the root's duration T [s], or None (no crossing at h)."""

    T: float | None


class _Iteration:
    """Newton's iteration for the root of condition i in the bracket (0, h) [s] of a
    bridge from ta (see :func:`safeguarded_newton` for the arguments), and its state: the
    bracket (lo, hi) [s], whether hi = h is still open (not yet seen past the root by the
    bridge itself), the last (T, rate) seen on each side of the root, the length [s] of
    the last Newton step and whether the current iterate is 2 tol past a predicted root."""

    def __init__(self, i, g, g_near, state, rates, ga, h, ta, tol, confirm, ra):
        self.i, self.g, self.g_near, self.state, self.rates = i, g, g_near, state, rates
        self.ga, self.h, self.ta, self.tol, self.confirm = ga, h, ta, tol, confirm
        self.near = 3.0 * math.sqrt(tol * h)  # a step below this: an iterate near the root
        self.lo, self.hi = 0.0, h
        self.open_end = confirm is not None
        self.prev, self.predicted = None, False
        self.last = {False: None if ra is None else (0.0, ra), True: None}  # (T, rate) last seen: True past the root

    def end(self):
        """hi, where the root is found at it (None where the bridge does not cross at h)."""
        return self.hi if not self.open_end or self.confirm() is not None else None

    def iterate(self, T):
        """One step from the iterate T [s]: the next iterate, or the :class:`_Root`."""
        gT = self.g(T)[self.i]
        if gT == 0.0:
            return _Root(T)
        self.narrow(T, gT)
        step = self.step(T, gT)
        if self.predicted and self.hi == T and abs(step) <= 3.0 * self.tol:
            return _Root(T)  # the point past a predicted root is at most 3 tol past it
        self.predicted = False
        T_new = T - step
        newton = self.lo < T_new < self.hi
        if not newton:
            T_new = self.bisection()
            if isinstance(T_new, _Root):
                return T_new
        s = abs(T_new - T)
        if s <= self.tol or self.hi - self.lo <= self.tol:
            return self.converged(T, T_new)
        if newton and self.prev is not None and s <= self.near and s ** 3 <= self.tol * self.prev ** 2:
            return self.skip_to_predicted(T_new)
        self.prev = s if newton else None
        if s <= self.near:
            self.g_near(T_new)
        return T_new

    def narrow(self, T, gT):
        """Move the bracket's end on the side of g(T) = gT to T [s]."""
        if (gT > 0) == (self.ga > 0):
            self.lo = T
        else:
            self.hi, self.open_end = T, False

    def step(self, T, gT):
        """Newton's step [s] at T, with the exact slope dg/dT (inf where it is 0 or not
        finite); a long one (above ``near``) with the curvature of the rates at T and at
        the last iterate on the same side of the root."""
        xT, zT = self.state(T)
        d = self.rates(self.ta + T, xT, zT)[self.i]
        step = gT / d if d != 0.0 and math.isfinite(d) else np.inf
        side = self.hi == T
        other, self.last[side] = self.last[side], (T, d)
        if other is not None and self.near < abs(step) < np.inf:  # a long step: the curvature too
            step = _curved_step(gT, d, (d - other[1]) / (T - other[0]), step)
        return step

    def bisection(self):
        """The bracket's midpoint [s], where a step would leave it; first, while hi = h is
        open, the bridge's own value at h: the :class:`_Root` where it does not cross
        there (None) or is zero there (h)."""
        if self.open_end:
            gh = self.confirm()
            if gh is None:
                return _Root(None)
            if gh == 0.0:
                return _Root(self.h)
            self.open_end = False
        return 0.5 * (self.lo + self.hi)

    def converged(self, T, T_new):
        """Converged at T or T_new [s]: the point 2 tol past both as the :class:`_Root`
        where it is past the root (so that the restart state is past the crossing), hi
        where it is not inside the bracket, else the next iterate (the new lo)."""
        past = min(self.h, max(T, T_new) + 2 * self.tol)
        if past >= self.hi:
            return _Root(self.end())
        if (self.g_near(past)[self.i] > 0) != (self.ga > 0):
            return _Root(past)
        self.lo, self.prev = past, None
        return past

    def skip_to_predicted(self, T_new):
        """The steps shrink quadratically to below tol: the next iterate [s] is 2 tol past
        T_new, integrated with g_near (hi, as the :class:`_Root`, where it is not inside)."""
        if T_new + 2 * self.tol >= self.hi:
            return _Root(self.end())
        T, self.predicted, self.prev = T_new + 2 * self.tol, True, None
        self.g_near(T)
        return T


def _curved_step(g: float, d: float, a: float, step: float) -> float:
    """The step -s to the root s nearest 0 of g + d s + a s^2 / 2 (value, rate and
    curvature of a condition at an iterate); ``step`` (Newton's) where it has none."""
    disc = d * d - 2.0 * a * g
    if not (disc >= 0.0 and math.isfinite(a)):
        return step
    return 2.0 * g / (d + math.copysign(math.sqrt(disc), d))


def past_root(c: Crossing, g, g0, T, h, ta):
    """Step T strictly past the crossing (by at most ~1e-11 s), so that the equations
    after it (a contact force, an event's effect) hold at the restart state itself."""
    bump = 1e-15 * max(1.0, abs(ta))
    while not c.strictly_past(g0, g(T)[c.index]) and bump < 1e-11 and T < h:
        T = min(h, T + bump)
        bump *= 4.0
    return T
