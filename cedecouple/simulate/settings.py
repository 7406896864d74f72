"""Simulation settings: a model's defaults (a YAML file's ``simulation`` section)
merged with the keyword arguments of one call.

The rule, the same for Python and the command line: start from the defaults, let every
argument that is given (not None) replace its default, and keep the output grid
consistent: ``dt`` [s] replaces a default ``n_out`` and the other way round, and an
explicit ``t_eval`` replaces ``t_end``, ``dt`` and ``n_out``.

>>> merge_settings({"t_end": 0.55, "dt": 5e-4, "rtol": 1e-8}, t_end=0.3)
{'t_end': 0.3, 'dt': 0.0005, 'rtol': 1e-08}
>>> merge_settings({"t_end": 1.0, "dt": 0.01}, n_out=11)
{'t_end': 1.0, 'n_out': 11}

Checks of the simulation settings, before any work: every setting finite and in its
range, and the work and memory a run asks for bounded by named limits.

:func:`check_settings` is called by ``Model.simulate``, by the YAML ``simulation``
section and by the command line, so that a bad setting is an error naming the setting
(and the limit), never a crash, a hang or a silently wrong result.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..errors import ParameterError

__all__ = ["merge_settings", "GRID_KEYS", "check_settings", "as_numbers", "count", "MAX_OUTPUT_POINTS",
           "MAX_DETECTION_POINTS", "MAX_RTOL", "MAX_ATOL", "MIN_RTOL", "DEFAULT_N_OUT", "MAX_NUM_STEPS", "DEFAULT_EVENT_DT"]

#: output samples of a run given t_end alone
DEFAULT_N_OUT = 501
#: most output samples one run stores (n_out, t_end / dt, or len(t_eval))
MAX_OUTPUT_POINTS = 500_000
#: most points on which state events are also checked when event_dt is given
#: (t_end / event_dt, plus the outputs); 300,000 of them take about 1.1 GB on the
#: hydraulic paper model (t_end 300 s, dt 1 s)
MAX_DETECTION_POINTS = 300_000
#: loosest relative tolerance accepted: above it the contact peaks are wrong (rtol 0.5:
#: a pull peak of 63.5 N instead of 57.0 N on the hydraulic model, output every 0.1 ms)
MAX_RTOL = 1e-3
#: loosest absolute tolerance accepted (SI units of the states): the hydraulic paper
#: model's pull peak is off by 6 % with atol 1e-3, by 37 % with 1e-2, and 65 times too
#: large with 1 (rtol 1e-8, output every 0.1 ms)
MAX_ATOL = 1e-3
#: tightest relative tolerance accepted, 100 machine epsilons: below it CVODES's steps
#: fall under the rounding of t (rtol 1e-15 on the hydraulic model: h ~ 1e-17 s at
#: t = 0.43 s, "t + h = t" printed again and again, then the integration fails)
MIN_RTOL = 100 * 2.0 ** -52
#: largest max_num_steps (integrator steps between two output points)
MAX_NUM_STEPS = 10**9
#: the detection spacing [s] the simulator once used when event_dt was not given (kept
#: for reference: crossings are now found between any two points, simulate/watch.py)
DEFAULT_EVENT_DT = 1e-3

#: the settings that define the output grid
GRID_KEYS = ("t_end", "dt", "n_out", "t_eval")

_REPLACES = {"dt": ("n_out",), "n_out": ("dt",), "t_eval": ("t_end", "dt", "n_out")}


def merge_settings(defaults: dict[str, Any] | None, **given: Any) -> dict[str, Any]:
    """``defaults`` updated by the ``given`` settings that are not None (see the module)."""
    out = dict(defaults or {})
    for key, value in given.items():
        if value is None:
            continue
        for other in _REPLACES.get(key, ()):
            if other not in given or given[other] is None:
                out.pop(other, None)
        out[key] = value
    return out


def _positive(name: str, value, unit: str = " [s]") -> float:
    try:
        if isinstance(value, bool):  # float(True) is 1.0: a slip, not a time
            raise TypeError
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or not v > 0:
        raise ParameterError(f"{name} must be a positive finite number{unit}, got {value!r}")
    return v


def count(name: str, value, low: int) -> int:
    """``value`` as an int, where it is a whole number of an integer type (not a bool) and
    at least ``low``; else a ParameterError naming ``name`` (workers, iterations)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ParameterError(f"{name} must be a whole number >= {low}, got {value!r}")
    return int(value)


def _whole(name: str, value, low: int, high: int, limit: str) -> int:
    try:
        if isinstance(value, bool):
            raise TypeError
        v = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ParameterError(f"{name} must be a whole number, got {value!r}") from None
    if not math.isfinite(v) or v != int(v) or not low <= v:
        raise ParameterError(f"{name} must be a whole number >= {low}, got {value!r}")
    if v > high:  # 1e300 shown as such, not as its 301 digits
        shown = int(v) if v < 1e15 else f"{v:.6g}"
        raise ParameterError(f"{name} = {shown} is above the limit {limit} = {high}")
    return int(v)


def coarser_step(t_end: float) -> float:
    """The smallest output step [s] of 1, 2 or 5 times a power of ten whose grid over
    [0, t_end] [s] has at most MAX_OUTPUT_POINTS samples (0.5 s for 1e5 s: 0.2 s gives
    one sample too many).

    >>> coarser_step(1e5), coarser_step(0.55), coarser_step(3e6)
    (0.5, 2e-06, 10.0)
    """
    power = math.floor(math.log10(t_end / MAX_OUTPUT_POINTS))
    steps = (float(f"{m}e{p}") for p in range(power, power + 3) for m in (1, 2, 5))
    return next(step for step in steps if t_end / step + 1 <= MAX_OUTPUT_POINTS)


def _output_grid(t_end, t_eval, n_out, dt):
    """(start, end, number of samples, largest spacing) of the output grid."""
    if t_eval is not None:
        try:
            grid = np.asarray(t_eval, dtype=float).ravel()
        except (TypeError, ValueError):
            raise ParameterError("t_eval must be a list of times [s]") from None
        if grid.size > MAX_OUTPUT_POINTS:
            raise ParameterError(f"t_eval has {grid.size} times, more than MAX_OUTPUT_POINTS = "
                                 f"{MAX_OUTPUT_POINTS}")
        if not np.isfinite(grid).all():
            raise ParameterError("t_eval holds NaN or infinite times")
        steps = np.diff(grid)
        if grid.size < 2 or (steps <= 0).any():
            raise ParameterError("t_eval must hold at least two strictly increasing times [s]")
        return float(grid[0]), float(grid[-1]), int(grid.size), float(steps.max())
    if t_end is None:
        raise ParameterError("simulate needs t_end > 0 [s] or an output grid t_eval")
    t_end = _positive("t_end", t_end)
    if dt is not None and n_out is not None:  # one would be ignored
        raise ParameterError(f"give dt (the output step) or n_out (the number of samples), not "
                             f"both: dt = {dt!r}, n_out = {n_out!r}")
    if dt is not None:
        dt = _positive("dt", dt)
        if dt > t_end:
            raise ParameterError(f"dt = {dt:g} s is larger than t_end = {t_end:g} s")
        n = t_end / dt + 1
        if n > MAX_OUTPUT_POINTS:
            raise ParameterError(f"t_end / dt = {t_end:g} s / {dt:g} s asks for {n:.3g} output "
                                 f"samples, more than MAX_OUTPUT_POINTS = {MAX_OUTPUT_POINTS}: give "
                                 f"a dt of at least {coarser_step(t_end):g} s, or a shorter t_end")
        n_out = int(round(n))
    else:
        n_out = _whole("n_out", DEFAULT_N_OUT if n_out is None else n_out, 2, MAX_OUTPUT_POINTS,
                       "MAX_OUTPUT_POINTS")
    return 0.0, t_end, n_out, t_end / (n_out - 1)


def check_settings(t_end=None, t_eval=None, rtol=1e-8, atol=1e-10, *, has_conditions=True,
                   n_out=None, dt=None, event_dt=None, max_step=None, max_num_steps=None,
                   **_other) -> None:
    """Raise a :class:`~cedecouple.errors.ParameterError` naming the first bad setting.

    t_end, dt, event_dt, max_step [s]; n_out, max_num_steps counts; rtol, atol
    tolerances. ``has_conditions``: the model has state events, invariants or switches,
    so that detection points are counted against MAX_DETECTION_POINTS. Other keywords
    (checked by their users) are ignored.
    """
    start, end, n, spacing = _output_grid(t_end, t_eval, n_out, dt)
    for name, value in (("rtol", rtol), ("atol", atol)):
        _positive(name, value, unit="")
    if float(rtol) > MAX_RTOL:
        raise ParameterError(f"rtol = {rtol:g} is above the loosest accepted tolerance "
                             f"MAX_RTOL = {MAX_RTOL:g}: contact forces would be wrong "
                             "(use 1e-6 for a quick run)")
    if float(atol) > MAX_ATOL:
        raise ParameterError(f"atol = {atol:g} is above the loosest accepted tolerance "
                             f"MAX_ATOL = {MAX_ATOL:g} (in the SI units of the states): positions "
                             "and contact forces would be wrong (use 1e-8 for a quick run)")
    if float(rtol) < MIN_RTOL:
        raise ParameterError(f"rtol = {rtol:g} is below the tightest accepted tolerance "
                             f"MIN_RTOL = {MIN_RTOL:.3g} (100 machine epsilons): the integrator's "
                             "steps would fall under the rounding of the time (use 1e-12 for a "
                             "reference run)")
    if max_step is not None:
        _positive("max_step", max_step)
    if max_num_steps is not None:
        _whole("max_num_steps", max_num_steps, 1, MAX_NUM_STEPS, "MAX_NUM_STEPS")
    if event_dt is not None:
        event_dt = _positive("event_dt", event_dt)
    if not has_conditions or event_dt is None:
        return  # crossings are found between any two points without extra ones
    step = event_dt
    if spacing > step:
        n_det = (end - start) / step + n
        if n_det > MAX_DETECTION_POINTS:
            raise ParameterError(
                f"the run would look for state events on {n_det:.3g} points (t_end / event_dt "
                f"= {end - start:g} s / {step:g} s), more than MAX_DETECTION_POINTS = "
                f"{MAX_DETECTION_POINTS}; shorten t_end or give a larger event_dt")


def as_numbers(settings: dict[str, Any]) -> dict[str, Any]:
    """Settings that :func:`check_settings` accepted, their values as the numbers they
    stand for (floats; ints for the counts; ``t_eval`` a flat float array), so that text
    such as ``"1e-6"`` or a nested list ``[[0, 1]]`` reaches the integrators as a number."""
    out = dict(settings)
    for key, value in settings.items():
        if value is None or isinstance(value, bool):
            continue
        if key in ("t_end", "rtol", "atol", "dt", "event_dt", "max_step"):
            out[key] = float(value)
        elif key in ("n_out", "max_num_steps"):
            out[key] = int(float(value))
        elif key == "t_eval":
            out[key] = np.asarray(value, dtype=float).ravel()
    return out
