"""Parameter sweeps: one compiled model evaluated over many parameter sets.

Every point is an ordinary :meth:`Model.simulate` with the parameters as numbers, on the
model compiled once. Workers hold the compiled model: ``backend="process"`` forks
worker processes that inherit it (CasADi keeps Python's global interpreter lock while it
integrates, so threads barely overlap; processes scale with the cores),
``backend="thread"`` uses a thread pool, ``"serial"`` runs in this process, and
``scheduler=`` sends the points to a Dask cluster (``"local"`` starts a LocalCluster),
whose workers compile the model once each from its YAML file or a ``builder``.

Rows are appended to the CSV as points finish, so an interrupted sweep keeps its
finished points; ``resume=True`` computes only the points missing from the file (or
failed there), after checking that the file holds the same study
(:mod:`cedecouple.analysis.sweepfile`). A point that fails is recorded with its error and
does not stop the sweep; Ctrl-C stops it (never recorded as a failed point).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import sys
import time
from typing import Any, Callable, Iterator, Mapping

import numpy as np

from ..core.unitformat import unit_quotient
from ..core.quantities import parse_quantity
from ..core.units import UnitError
from ..errors import CedecoupleError, Interrupted, ParameterError
from ..interrupts import ignore_in_worker, interrupted, watch
from ..simulate.settings import count
from .sweepfile import RowFile, fingerprint, model_digest
from .sweepresult import SweepResult

__all__ = ["sweep", "SweepResult", "grid_points", "parse_range", "MAX_SWEEP_POINTS"]

#: most points one sweep takes: the points and the CSV's fingerprint of them are built
#: before the first run (a million: about 12 s and 640 MB on the oscillator example, so a
#: typo such as N = 100000000 is refused at once instead of filling the memory)
MAX_SWEEP_POINTS = 1_000_000


def _has_unit(text: str) -> bool | None:
    """Whether the quantity ``text`` has a unit (None: it is not a quantity)."""
    try:
        return parse_quantity(text)[1] is not None
    except UnitError:
        return None


def _list_given(text: str, name: str, items: list[str]) -> str:
    """The message for a list where a range belongs: the equivalent range where it is
    unambiguous (every item with a unit, or none: ``4,8,12mm`` would read 4 as 4 m)."""
    unit = [_has_unit(v) for v in items]
    hint = (f" ('{name}={items[0]}:{items[-1]}:{len(items)}' for evenly spaced values)"
            if len(items) > 1 and None not in unit and len(set(unit)) == 1 else " (each end a number in the parameter's unit "
            "or a quantity such as 8mm)")
    return (f"'{text}': a sweep takes a range, not a list of values: write NAME=START:STOP:N{hint}; "
            f"a list of values goes in sweep(grid=...) in Python")


def parse_range(text: str, convert: Callable | None = None) -> tuple[str, np.ndarray]:
    """``NAME=START:STOP:N[:log]`` -> (name, values).

    ``convert(name, text, what)`` turns START and STOP into numbers (the command line
    converts quantities such as ``4mm``); by default they must be plain numbers."""
    name, sep, spec = text.partition("=")
    name = name.strip()
    parts = spec.split(":")
    if sep and "," in spec:
        raise ParameterError(_list_given(text, name, [v.strip() for v in spec.split(",") if v.strip()]))
    if not sep or len(parts) not in (3, 4) or (len(parts) == 4 and parts[3] != "log"):
        raise ParameterError(f"'{text}': write NAME=START:STOP:N or NAME=START:STOP:N:log")
    try:
        n = int(parts[2])
        if convert is None:
            start, stop = float(parts[0]), float(parts[1])
    except ValueError:
        raise ParameterError(f"'{text}': START and STOP must be numbers and N an integer") from None
    if convert is not None:  # its own error names the value: '4mm' where N/m belongs
        start = convert(name, parts[0], f"{name} START")
        stop = convert(name, parts[1], f"{name} STOP")
    if n < 1:
        raise ParameterError(f"'{text}': N must be at least 1")
    if n > MAX_SWEEP_POINTS:
        raise ParameterError(f"'{text}': N = {n} is more than MAX_SWEEP_POINTS = {MAX_SWEEP_POINTS} "
                             "points")
    if len(parts) == 4:
        if start <= 0 or stop <= 0:
            raise ParameterError(f"'{text}': a log range needs positive START and STOP")
        return name, np.geomspace(start, stop, n)
    return name, np.linspace(start, stop, n)


def grid_points(grid: dict[str, Any]) -> list[dict[str, float]]:
    """Cartesian product of ``{name: values}``; the first name varies slowest."""
    names = list(grid)
    return [dict(zip(names, map(float, combo)))
            for combo in itertools.product(*[np.atleast_1d(grid[n]) for n in names])]


# -------------------------------------------------------------------- workers

_WORKER: dict[str, Any] = {}


def gradient_column(metric: str, param: str) -> str:
    """The sweep column of d metric / d param."""
    return f"d({metric})/d({param})"


def _columns(specs, wrt) -> list[str]:
    """The metric columns, then the gradient columns (with ``wrt``)."""
    return list(specs) + [gradient_column(n, p) for n in specs for p in (wrt or ())]


def _evaluate(model, specs, point, sim_options) -> dict:
    """One point: its metrics, and with ``sim_options["wrt"]`` their gradients by
    :meth:`Model.sensitivities` (one run and its tangents)."""
    options = dict(sim_options)
    wrt = options.pop("wrt", None)
    try:
        if wrt:
            S = model.sensitivities(metrics=specs, wrt=list(wrt), params=point, **options)
            vals = dict(S.values)
            vals.update({gradient_column(n, p): S.gradient[n][p] for n in specs for p in wrt})
        else:
            r = model.simulate(params=point, metrics=specs, **options)
            vals = {n: r.metrics[n] for n in specs}
        return {"metrics": vals, "error": ""}
    except (CedecoupleError, RuntimeError, ValueError, ArithmeticError, SystemError) as err:
        if interrupted():  # Ctrl-C inside CasADi: not a failed point
            raise KeyboardInterrupt from None
        return {"metrics": {n: float("nan") for n in _columns(specs, wrt)},
                "error": f"{type(err).__name__}: {err}"}


def _forked(args):
    index, point = args
    out = _evaluate(_WORKER["model"], _WORKER["specs"], point, _WORKER["options"])
    return index, out


def _dask_task(recipe, index, point, specs, sim_options):
    """Runs on a Dask worker: compile once per worker process, then simulate.

    ``recipe``: (builder, compile options, the digest of the sweep's model). ``specs``
    are the parsed Metric objects (ad-hoc ones included); the cache key names the builder
    by module, qualified name and bound arguments (a YAML file's builder is ``load`` bound
    to its path), so a builder defined in a script is compiled once per worker too; it is
    compiled again when a sweep brings another model's digest (a cluster kept running
    while its file was edited). A model compiled here that differs from the sweep's (a
    system changed after it was loaded, whose builder makes the file's) is refused, not
    simulated."""
    builder, options, digest = recipe
    func = getattr(builder, "func", builder)
    key = (getattr(func, "__module__", ""), getattr(func, "__qualname__", repr(func)),
           repr(getattr(builder, "args", ())), repr(sorted(options.items())))
    cache = _WORKER.setdefault("dask", {})
    if cache.get(key, (None,))[0] != digest:  # first, or a sweep of another model since
        model = builder().compile(**options)
        cache[key] = (digest, model, model_digest(model))
    _, model, built = cache[key]
    if built != digest:
        raise ParameterError(f"model '{model.name}': the model the Dask workers compile from its "
                             "file (or builder) differs from the one given to sweep (a system "
                             "changed after it was loaded: a parameter value, a component); "
                             "sweep it with the process or thread backend, or pass builder= a "
                             "function that returns the system as it was compiled")
    return index, _evaluate(model, specs, point, sim_options)


class _Progress:
    def __init__(self, total, enabled, stream=None):
        self.total, self.enabled = total, enabled
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()
        self.done = 0
        self.last = 0.0

    def step(self, n=1, force=False):
        self.done += n
        now = time.perf_counter()
        if not self.enabled or (now - self.last < 0.2 and not force and self.done < self.total):
            return
        self.last = now
        el = now - self.t0
        rate = self.done / el if el > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        width = 30
        fill = int(width * self.done / max(self.total, 1))
        eta = "--:--" if not math.isfinite(left) else f"{int(left) // 60:02d}:{int(left) % 60:02d}"
        self.stream.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} "
                          f"{rate:6.1f} pts/s  left {eta}")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def sweep(model, grid: dict | None = None, points: list[dict] | None = None, metrics=None, *,
          fixed: dict | None = None, workers: int = 1, backend: str = "process", scheduler: str | None = None,
          builder: Callable | None = None, out=None, resume: bool = False, force: bool = False,
          files=(), progress: bool | None = None, **sim_options) -> SweepResult:
    """Simulate ``model`` at every point and reduce each run to its metrics.

    grid: ``{name: values}`` (Cartesian product) or points: a list of ``{name: value}``;
    fixed: ``{name: value}`` set at every point (columns of the CSV and of the rows, not
    axes of the grid). metrics: names of the model's metrics (default: all) or
    ``{name: spec}``. workers,
    backend ("process", "thread", "serial") or scheduler (Dask: "local" or an address).
    out: CSV path written row by row, with its fingerprint and what
    :meth:`SweepResult.read` needs beside it (:mod:`cedecouple.analysis.sweepfile`); resume: keep the good rows of ``out`` if it
    holds the same study (else an error naming what differs); force: replace an existing
    ``out``; files: the model's source files, part of the fingerprint. sim_options:
    t_end, n_out, rtol, atol, ... as for :meth:`Model.simulate`, and ``wrt``: parameter
    names whose gradients every point adds (columns ``d(metric)/d(param)``, from
    :meth:`Model.sensitivities`). Ctrl-C raises
    :class:`~cedecouple.errors.Interrupted` saying what was kept.
    """
    grid, pts, params, specs, sim_options, metric_names = _sweep_study(
        model, grid, points, fixed, metrics, backend, workers, sim_options)
    _check_dask(model, scheduler)
    if progress is None:
        progress = sys.stderr.isatty()
    study = fingerprint(model, pts, specs, sim_options, files) if out is not None else None
    units = _sweep_units(model, params, specs, sim_options)
    described = {"model": model.name, "parameters": params, "metrics": metric_names,
                 "units": units, "grid": grid}
    csv_out = RowFile(out, params, metric_names, resume, force, study, described)
    rows = csv_out.open()
    todo = [(i, p) for i, p in enumerate(pts) if i not in rows]
    bar = _Progress(len(todo), progress)
    wall = time.perf_counter()

    def accept(index, res):
        row = {"index": index, **pts[index], **res["metrics"], "error": res["error"]}
        rows[index] = row
        csv_out.write(row)
        bar.step()

    try:
        with watch(), model.quiet_atypical(params):
            _run(model, workers, backend, scheduler, builder, todo, specs, sim_options, accept)
    except KeyboardInterrupt:
        csv_out.interrupted({"wall_time": time.perf_counter() - wall, "computed": bar.done})
        raise _interrupted(rows, len(pts), out) from None
    finally:
        csv_out.close()
    runs = csv_out.earlier_runs + [{"wall_time": time.perf_counter() - wall, "computed": len(todo)}]
    # complete: the rows in grid order, not completion order; the runs' wall times beside them
    csv_out.rewrite_in_order(rows, runs)
    return SweepResult(params, metric_names, list(rows.values()), grid,
                       sum(r["wall_time"] for r in runs), computed=len(todo), units=units,
                       model_name=model.name, runs=runs)


def _sweep_study(model, grid, points, fixed, metrics, backend, workers, sim_options):
    """The study of a sweep, checked before any work: (the grid and the points with
    values in the parameters' units, the parameter names they set, the metric specs, the
    simulation settings with the file's own, the metric columns with any gradient ones)."""
    from .metrics import resolve_metrics
    grid, points = _in_units(model, grid, points)
    if fixed:
        if not isinstance(fixed, Mapping):
            raise ParameterError(f"sweep: fixed must map parameter names to values, got "
                                 f"{type(fixed).__name__} {fixed!r:.60}")
        fixed = _in_units(model, None, [dict(fixed)])[1][0]
    pts, params = _sweep_points(grid, points, fixed)
    model.check_free_parameters(params)  # before any work
    model.warn_atypical_points(pts)  # once for the study, not in each run
    model.warn_unused(params)  # here, not in each worker
    wrt = sim_options.pop("wrt", None)
    sim_options = model.checked_settings(**sim_options)  # the file's settings, as simulate
    specs = resolve_metrics(model, metrics)
    model.check_metric_windows(specs, sim_options)  # here, not in each worker
    if wrt:
        from .sensitivity import wrt_names
        sim_options["wrt"] = wrt_names(model, wrt)
    metric_names = _columns(specs, sim_options.get("wrt"))
    count("sweep: workers", workers, 1)
    if backend not in ("process", "thread", "serial"):
        raise ParameterError(f"sweep: backend must be 'process', 'thread' or 'serial', got {backend!r}")
    return grid, pts, params, specs, sim_options, metric_names


def _interrupted(rows: dict, total: int, out) -> Interrupted:
    """The error of a sweep stopped by Ctrl-C, saying how many points were kept and where."""
    kept = sum(1 for r in rows.values() if not r.get("error"))
    return Interrupted(f"{kept} of {total} points done" + (
        f" and kept in {out}; run the same sweep with --resume (resume=True) to compute the "
        "rest" if out is not None else " (nothing written: no out file)"))


def _sweep_units(model, params, specs, sim_options) -> dict[str, str]:
    """The unit of every column: the parameters', the metrics', and a gradient column's
    metric unit per parameter unit (``d(peak_force)/d(radius)`` in N/m)."""
    from .metrics import metric_unit
    units = {**{p: model.units.get(p, "") for p in params},
             **{m: metric_unit(specs[m], model.units) for m in specs}}
    for m in specs:  # gradient columns: metric unit per parameter unit
        for p in sim_options.get("wrt") or ():
            units[gradient_column(m, p)] = unit_quotient(units[m], model.units.get(p, ""))
    return units


def _in_units(model, grid, points):
    """Grid values and point values as numbers: quantities such as ``"4 mm"`` converted to
    the parameter's unit; a grid entry may also be a range text ``"4mm:12mm:9[:log]"``."""
    def number(name, value):
        if isinstance(value, str):
            model.check_free_parameters([name])
            return model.parameter_value(name, value)
        try:
            return float(value)
        except (TypeError, ValueError, OverflowError):
            raise ParameterError(f"sweep: parameter '{name}': expected a number or a quantity "
                                 f"such as '4 mm', got {value!r}") from None

    if grid is not None:
        if not isinstance(grid, Mapping):
            raise ParameterError(f"sweep: grid must map parameter names to values, e.g. "
                                 f"{{'k': [100, 200]}}, got {type(grid).__name__} {grid!r:.60}")
        converted = {}
        for name, values in grid.items():
            if isinstance(values, str) and ":" in values:
                converted[name] = parse_range(f"{name}={values}",
                                              lambda n, v, what: float(number(n, v)))[1]
            else:
                values = np.atleast_1d(np.asarray(values, dtype=object))
                if values.ndim != 1:
                    raise ParameterError(f"sweep: grid '{name}' must be one list of values, got "
                                         f"an array of shape {values.shape}")
                converted[name] = [number(name, v) for v in values]
        grid = converted
    if points is not None:
        if isinstance(points, (dict, str)) or not all(isinstance(p, dict) for p in points):
            raise ParameterError("sweep: points must be a list of {name: value} mappings, "
                                 f"got {str(points)[:80]}")
        points = [{n: number(n, v) for n, v in p.items()} for p in points]
    return grid, points


def _run(model, workers, backend, scheduler, builder, todo, specs, sim_options, accept):
    """Evaluate the points ``todo`` on the chosen workers, ``accept`` each as it finishes."""
    if scheduler is not None:
        _run_dask(model, builder, scheduler, todo, specs, sim_options, accept)
    elif backend == "serial" or workers <= 1 or len(todo) <= 1:
        for i, p in todo:
            accept(i, _evaluate(model, specs, p, sim_options))
    elif backend == "thread":
        _run_threads(model, workers, todo, specs, sim_options, accept)
    else:
        _run_processes(model, workers, todo, specs, sim_options, accept)


def _sweep_points(grid, points, fixed=None) -> tuple[list[dict[str, float]], list[str]]:
    """The points of a sweep, each with the ``fixed`` values (first), and the names they
    set (the same in every point)."""
    if (grid is None) == (points is None):
        raise ParameterError("sweep needs either grid={name: values} or points=[{name: value}, ...]")
    n = math.prod(np.size(v) for v in grid.values()) if grid is not None else len(points)
    if n > MAX_SWEEP_POINTS:
        sizes = " x ".join(f"{np.size(v)} {k}" for k, v in grid.items()) if grid is not None else "points"
        raise ParameterError(f"sweep: {n} points ({sizes}) are more than MAX_SWEEP_POINTS = "
                             f"{MAX_SWEEP_POINTS}; sweep fewer values, or split the study")
    pts = grid_points(grid) if grid is not None else [dict(p) for p in points]
    pts = [{**(fixed or {}), **p} for p in pts]
    if not pts:
        empty = [n for n in (grid or {}) if np.size(grid[n]) == 0]
        raise ParameterError(f"sweep: grid '{empty[0]}' has no values (give it at least one)" if empty
                             else "sweep: no points (points=[] is empty)")
    params = list(pts[0])
    for p in pts:
        if list(p) != params:
            raise ParameterError("sweep: every point must set the same parameters")
    return pts, params


def _run_threads(model, workers, todo, specs, sim_options, accept):
    """A thread pool sharing the model (thread-safe: each thread builds its own
    integrators on its first point); on Ctrl-C the points not started are cancelled and
    the running ones end with their current simulation."""
    from concurrent.futures import ThreadPoolExecutor

    def run(item):
        i, p = item
        return i, _evaluate(model, specs, p, sim_options)

    ex = ThreadPoolExecutor(workers)
    try:
        for i, res in ex.map(run, todo):
            accept(i, res)
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


@contextlib.contextmanager
def forked_pool(workers: int, **state) -> Iterator:
    """A ``multiprocessing`` pool of ``workers`` forked processes that inherit the caller's
    compiled models and ``state`` (module-level ``_WORKER[key]`` in the workers), so
    nothing is compiled or pickled per task; Ctrl-C is left to the parent, which ends the
    pool. A normal exit lets the workers finish (their CPU time is then counted in
    ``os.times()``'s children); an error terminates them. Sweeps and
    :func:`~cedecouple.analysis.optimize.optimize` (``workers=``) share it."""
    import multiprocessing as mp
    if "fork" not in mp.get_all_start_methods():
        raise ParameterError("worker processes need fork (Linux, macOS); use 1 worker (or threads)")
    _WORKER.update(state)
    pool = mp.get_context("fork").Pool(workers, initializer=ignore_in_worker)
    try:
        yield pool
    except BaseException:
        pool.terminate()
        raise
    else:
        pool.close()
    finally:
        pool.join()
        for key in state:
            _WORKER.pop(key, None)


def _run_processes(model, workers, todo, specs, sim_options, accept):
    """Forked worker processes that inherit the compiled model."""
    chunk = max(1, len(todo) // (workers * 8))
    with forked_pool(workers, model=model, specs=specs, options=sim_options) as pool:
        for i, res in pool.imap_unordered(_forked, todo, chunksize=chunk):
            accept(i, res)


def _check_dask(model, scheduler) -> None:
    """Before any work: a model whose inputs follow signals cannot go to Dask."""
    if scheduler is None:
        return
    bound = sorted(getattr(model, "bound_inputs", None) or ())
    if bound:  # the workers compile the file or builder anew: the signals would be lost
        raise ParameterError(f"model '{model.name}': its inputs {', '.join(bound)} follow signals "
                             "(with_inputs), which the Dask workers, compiling the model from "
                             "its file or builder, would not have; sweep it with the process "
                             "or thread backend")


def _run_dask(model, builder, scheduler, todo, specs, sim_options, accept):
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ParameterError("the Dask scheduler needs the optional extra: "
                             "pip install \"cedecouple[dask]\"") from None
    builder = builder or model.flat.builder
    if builder is None:
        raise ParameterError("a Dask sweep needs the model's YAML file or builder=<function "
                             "returning the System>, so that each worker compiles it once")
    cluster = None
    if scheduler == "local":
        cluster = LocalCluster(n_workers=min(2, os.cpu_count() or 1), threads_per_worker=1,
                               processes=True, dashboard_address=":0")
        client = Client(cluster)
    else:
        client = Client(scheduler)
    try:
        recipe = (builder, dict(getattr(model, "compile_options", {})), model_digest(model))
        futures = [client.submit(_dask_task, recipe, i, p, specs, sim_options, pure=False)
                   for i, p in todo]
        for fut in as_completed(futures):
            i, res = fut.result()
            accept(i, res)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
