"""The scaled design space of :func:`cedecouple.analysis.optimize.optimize`: each design
variable maps its bounds to [0, 1], linearly, or logarithmically where the bounds span
two decades or more (a gas preload from 500 Pa to 400 kPa)."""

from __future__ import annotations

import numpy as np

__all__ = ["log_scaled", "unscaled", "scaled", "d_unscaled"]


def log_scaled(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Which variables are scaled logarithmically: positive bounds two decades apart."""
    return (lo > 0) & (hi >= 100 * lo)


def unscaled(u, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The design (the parameters' units) at the scaled design ``u`` in [0, 1], within
    [lo, hi] and exactly ``lo`` at 0 and ``hi`` at 1: ``lo + 1 (hi - lo)`` rounds past
    ``hi`` for about one pair of bounds in 80 (0.3 and 0.9), which a parameter whose
    declared ``max`` is that bound refuses."""
    u = np.asarray(u, dtype=float).ravel()
    lin = lo + u * (hi - lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        log = lo * (hi / lo) ** u
    x = np.clip(np.where(log_scaled(lo, hi), log, lin), lo, hi)
    return np.where(u >= 1.0, hi, np.where(u <= 0.0, lo, x))


def scaled(x, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The scaled design in [0, 1] of the design ``x`` (clipped to the bounds)."""
    x = np.asarray(x, dtype=float)
    lin = (x - lo) / (hi - lo)
    with np.errstate(divide="ignore", invalid="ignore"):
        log = np.log(x / lo) / np.log(hi / lo)
    return np.clip(np.where(log_scaled(lo, hi), log, lin), 0.0, 1.0)


def d_unscaled(x, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """d design / d scaled design at the design ``x``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(log_scaled(lo, hi), x * np.log(hi / lo), hi - lo)
