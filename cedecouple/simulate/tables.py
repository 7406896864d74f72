"""Input tables as CasADi expressions of the time symbol: linear between the points, or
the C1 cubic Hermite spline through the values with given rates; both held constant
outside their range.

The Hermite spline stays an SX expression (no Python in the right-hand side; CasADi's
``bspline`` has no SX evaluation): a linear interpolant of 0..n-1 over the times gives
the fractional index I(t), i = floor(I) the interval and u = I - i in [0, 1] the place in
it; the interval's constants (its end values and its end rates times its length) are a
linear interpolant over the integer grid evaluated at i, where it takes the grid's values.
CasADi differentiates the expression in t as it is (floor's derivative is 0, I's is
1/h), so the rate of the spline is exact: its slopes at the points are the given rates.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["held_time", "linear_table", "hermite_table"]


def held_time(t: ca.SX, start: float, end: float) -> ca.SX:
    """``t`` [s] clamped to [start, end]. At either end its derivative in ``t`` is 1 (that
    of the table inside its range), where ``fmin``/``fmax`` gave 0.5 or 0: the rate of a
    table at its first point (at t = 0, where a run starts) was half or none of its slope."""
    return ca.if_else(t < start, start, ca.if_else(t > end, end, t))


def linear_table(name: str, times: np.ndarray, values: np.ndarray, t: ca.SX) -> ca.SX:
    """The table (``times`` [s], ``values``) interpolated linearly at ``t``."""
    table = ca.interpolant(f"input_{name}", "linear", [times], values)
    return table(held_time(t, times[0], times[-1]))


def hermite_table(name: str, times: np.ndarray, values: np.ndarray, rates: np.ndarray,
                  t: ca.SX) -> ca.SX:
    """The cubic Hermite spline through (``times`` [s], ``values``) whose slopes at the
    points are ``rates`` [value unit/s], at ``t`` (scipy's ``CubicHermiteSpline``)."""
    n = times.size
    index = ca.interpolant(f"input_{name}_index", "linear", [times], np.arange(n, dtype=float))
    at = index(held_time(t, times[0], times[-1]))
    i = ca.fmin(ca.floor(at), n - 2)  # the last point belongs to the last interval
    u = at - i
    h = np.diff(times)
    ends = np.column_stack([values[:-1], values[1:], rates[:-1] * h, rates[1:] * h])
    ends = np.vstack([ends, ends[-1]])  # one row per grid point 0..n-1 (two at least)
    constants = ca.interpolant(f"input_{name}_intervals", "linear",
                               [np.arange(n, dtype=float)], ends.ravel())(i)
    y0, y1, m0, m1 = (constants[k] for k in range(4))
    # y0 h00(u) + m0 h10(u) + y1 h01(u) + m1 h11(u), in Horner form
    return y0 + u * (m0 + u * (3 * (y1 - y0) - 2 * m0 - m1 + u * (2 * (y0 - y1) + m0 + m1)))
