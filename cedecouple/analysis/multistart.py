"""Several starts of one design optimisation, the best design kept.

IPOPT finds a local optimum. Where the feasible set is not convex (two constraints that
bind at a vertex, a metric with several local minima), another start can end at a better
design: :func:`~cedecouple.analysis.optimize.optimize` with ``starts=N`` solves from the
initial design and from N - 1 more, spread over the scaled design space by a scrambled
Halton sequence (seeded, so a run repeats exactly), and returns the result of the best
start: the feasible one with the lowest objective, or where none is feasible the one
closest to feasibility. ``starts`` may also be a list of designs.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import CedecoupleError, ParameterError
from .design_space import unscaled

__all__ = ["start_designs", "best_of_starts", "SEED", "MAX_STARTS"]

#: the Halton sequence's scrambling seed: the same starts in every run
SEED = 20261224
#: most starts of one optimisation (each a whole solve): ``starts=100000000`` (a typo)
#: used to draw its designs for minutes with nothing printed
MAX_STARTS = 10_000


def start_designs(starts, names: list, lo: np.ndarray, hi: np.ndarray, initial: dict | None) -> list:
    """The starting designs, one dict (or None: the model's values) per start: ``initial``
    first, then ``starts - 1`` Halton designs; or, for a list ``starts``, each of its
    designs over ``initial``."""
    if isinstance(starts, (int, np.integer)) and not isinstance(starts, bool):
        if starts < 1:
            raise ParameterError(f"optimize: starts must be a whole number >= 1 or a list of designs, "
                                 f"got {starts!r}")
        if starts > MAX_STARTS:
            raise ParameterError(f"optimize: starts = {starts} is more than MAX_STARTS = {MAX_STARTS} "
                                 "(each start is a whole solve)")
        from scipy.stats import qmc  # here: scipy.stats is a third of the package's import time
        u = qmc.Halton(len(names), scramble=True, seed=SEED).random(int(starts) - 1)
        return [initial] + [dict(zip(names, map(float, unscaled(row, lo, hi)))) for row in u]
    if isinstance(starts, (str, bytes, dict)) or not hasattr(starts, "__iter__"):
        raise ParameterError(f"optimize: starts must be a whole number >= 1 or a list of designs "
                             f"({{name: value}}), got {starts!r}")
    designs = list(starts)
    if not designs:
        raise ParameterError("optimize: starts is an empty list; give at least one design")
    for k, design in enumerate(designs, 1):
        if not isinstance(design, dict):
            raise ParameterError(f"optimize: start {k} must be a design {{name: value}}, got {design!r}")
        unknown = sorted(set(design) - set(names))
        if unknown:
            raise ParameterError(f"optimize: start {k} sets '{unknown[0]}', which is not a design "
                                 f"variable (vary: {', '.join(names)})")
    return [{**(initial or {}), **design} for design in designs]


def best_of_starts(solve_from, designs: list, stream=None, out=None):
    """Solve from every design (``solve_from(design, best=, start=, starts=)`` returns an
    :class:`~cedecouple.analysis.design_report.OptimizationResult`), carrying the best
    feasible point from start to start; the best start's result, with every start's
    summary in ``starts``, written to ``out`` if given. A start after the first whose
    starting design does not simulate (a CedecoupleError: a failed integration, say) is
    summarised as failed and the others go on; the first start's error is raised."""
    wall, summaries, results, best = time.perf_counter(), [], [], None
    for k, design in enumerate(designs, 1):
        if stream is not None:
            where = ", ".join(f"{n} = {v:.6g}" for n, v in design.items()) if design else "the initial design"
            stream.write(f"start {k} of {len(designs)}: {where}\n")
        t = time.perf_counter()
        try:
            res = solve_from(design, best=best, start=k, starts=summaries)
        except CedecoupleError as err:  # its starting design does not simulate
            if k == 1:  # the initial design (or the request): as with one start
                raise
            summaries.append(_failed(k, design, err, time.perf_counter() - t))
            if stream is not None:
                stream.write(f"start {k} failed: {summaries[-1]['status']}\n")
            continue
        summaries.append(_summary(k, res, time.perf_counter() - t))
        results.append(res)
        best = res.best_feasible
    chosen = results[_best(results)]
    for row in summaries:
        row["chosen"] = row["start"] == chosen.start
    chosen.starts, chosen.best_feasible = summaries, best
    chosen.wall_time = time.perf_counter() - wall
    if out is not None:
        chosen.write(out)
    return chosen


def _summary(k: int, res, wall: float) -> dict:
    return {"start": k, "initial": res.initial, "status": res.status, "feasible": res.feasible,
            "objective": res.objective, "worst_violation": worst_violation(res), "optimum": res.optimum,
            "iterations": res.iterations, "evaluations": res.evaluations, "wall_time": wall,
            "history": res.history}


def _failed(k: int, design: dict, err: Exception, wall: float) -> dict:
    """The summary of a start whose starting design could not be evaluated (its
    simulation failed): not solved, infeasible, its objective NaN."""
    return {"start": k, "initial": dict(design), "status": f"start failed: {type(err).__name__}: {err}",
            "feasible": False, "objective": math.nan, "worst_violation": math.inf,
            "optimum": dict(design), "iterations": 0, "evaluations": 0, "wall_time": wall, "history": []}


def worst_violation(res) -> float:
    """The largest relative violation of the result's constraints (0 if feasible)."""
    return max((c["violation"] for c in res.violated_constraints), default=0.0)


def _best(results) -> int:
    """The index of the best result: feasible with the lowest objective, else the least
    violation."""
    def rank(i):  # a NaN objective (or violation) ranks last: min() cannot order NaN
        r = results[i]
        v = r.objective if r.feasible else worst_violation(r)
        return (not r.feasible, math.inf if math.isnan(v) else v)
    return min(range(len(results)), key=rank)
