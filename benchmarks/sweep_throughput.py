"""Sweep throughput: design points per second on the hydraulic small-object model.

A grid of orifice radius x gas preload (25 x 40 = 1000 points, ``--quick``: 10 x 10) on
the hydraulic effector hitting the small object (dead time 70 ms, t_end 0.55 s, output
every 1 ms, rtol 1e-8, atol 1e-10), each point reduced to four declared metrics, run
through ``cedecouple.analysis.sweep.sweep`` with

* 1 worker (``workers=1``: sweep runs the points in this process),
* the process backend with 2 workers (forked, each inherits the compiled model),
* the thread backend with 2 threads (one Simulator per thread),
* a Dask LocalCluster (2 worker processes, 1 thread each), started once before the
  timing (its start-up time is reported on its own); each worker compiles the model once
  from the builder ``paper_models.sweep_system``.

The points are split into 4 rounds; every round runs each backend on its quarter of the
points, so that a change of machine load (this machine is shared) hits all backends
alike. Every backend must return the same metrics as the 1-worker run. The table gives
the summed wall time per backend, points per second and the speed-up over one worker.

Usage::

    python benchmarks/sweep_throughput.py          # 1000 points per backend (~2-3 min)
    python benchmarks/sweep_throughput.py --quick  # 100 points per backend, one round (~30 s)
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from paper_models import SWEEP_METRICS, sweep_system  # noqa: E402

from cedecouple.analysis.sweep import grid_points, sweep  # noqa: E402

SIM = dict(t_end=0.55, n_out=551, rtol=1e-8, atol=1e-10)


def design_grid(quick: bool):
    n_r, n_p = (10, 10) if quick else (25, 40)
    return {"effector.orifice_radius": np.linspace(0.005, 0.012, n_r),
            "effector.gas_preload": np.geomspace(500.0, 20000.0, n_p)}


def load():
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def _spin(_):
    s = 0
    for i in range(2_000_000):
        s += i
    return s


def parallel_control() -> float:
    """Speed-up of a pure-Python CPU loop in 2 forked processes over 1 process: how much of
    a second core this (shared) machine gives right now (2.0 on an idle 2-core machine)."""
    import multiprocessing as mp
    t0 = time.perf_counter()
    for k in range(4):
        _spin(k)
    serial = time.perf_counter() - t0
    with mp.get_context("fork").Pool(2) as pool:
        pool.map(_spin, range(2))  # workers up
        t0 = time.perf_counter()
        pool.map(_spin, range(4), chunksize=1)
        par = time.perf_counter() - t0
    return serial / par


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="100 points instead of 1000, one round")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster")
    a = ap.parse_args(argv)
    grid = design_grid(a.quick)
    points = grid_points(grid)
    n = len(points)
    rounds = 1 if a.quick else 4
    chunks = [points[i::rounds] for i in range(rounds)]
    model = sweep_system().compile()
    model.simulate(**SIM)  # integrators built before any timing, in this process
    print(f"sweep throughput: {n} points (orifice radius {grid['effector.orifice_radius'][0] * 1e3:g}-"
          f"{grid['effector.orifice_radius'][-1] * 1e3:g} mm x gas preload {grid['effector.gas_preload'][0]:g}-"
          f"{grid['effector.gas_preload'][-1]:g} Pa) on the hydraulic small-object model, {rounds} "
          f"round(s); nproc {os.cpu_count()}, load {load()}")
    runs = [("1 worker (in process)", dict(workers=1)),
            ("process backend, 2 workers", dict(workers=2, backend="process")),
            ("thread backend, 2 threads", dict(workers=2, backend="thread"))]
    cluster = None
    if not a.no_dask:
        try:
            import dask
            from dask.distributed import LocalCluster
            t0 = time.perf_counter()
            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            t_start = time.perf_counter() - t0
            print(f"Dask {dask.__version__}: LocalCluster with 2 workers started in {t_start:.1f} s")
            runs.append(("Dask LocalCluster, 2 workers",
                         dict(scheduler=cluster.scheduler_address, builder=sweep_system)))
        except ImportError:
            print("Dask is not installed (pip install \"dask[distributed]\"): its row is skipped")
    import resource

    def cpu_now():
        ru_s, ru_c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
        return ru_s.ru_utime + ru_s.ru_stime + ru_c.ru_utime + ru_c.ru_stime
    walls = {label: 0.0 for label, _ in runs}
    cpus = {label: 0.0 for label, _ in runs}
    controls = []
    rows = {label: {} for label, _ in runs}
    failed = {label: 0 for label, _ in runs}
    try:
        for r, chunk in enumerate(chunks):
            controls.append(parallel_control())
            for label, opts in runs:
                c0, t0 = cpu_now(), time.perf_counter()
                res = sweep(model, points=chunk, metrics=list(SWEEP_METRICS), progress=False, **opts, **SIM)
                walls[label] += time.perf_counter() - t0
                cpus[label] += cpu_now() - c0
                failed[label] += len(res.failed)
                for row in res.rows:
                    rows[label][(row["effector.orifice_radius"], row["effector.gas_preload"])] = row
            print(f"  round {r + 1}/{rounds} done (load {load()}; 2-process control speed-up "
                  f"{controls[-1]:.2f})", flush=True)
    finally:
        if cluster is not None:
            cluster.close()
    base_label = runs[0][0]
    base = rows[base_label]
    print()
    head = (f"{'backend':<30} {'points':>6} {'failed':>6} {'wall [s]':>9} {'points/s':>9} "
            f"{'speed-up':>9} {'CPU ms/point':>12} {'same metrics':>12}")
    print(head)
    print("-" * len(head))
    for label, _ in runs:
        same = all(np.allclose([rows[label][k][m] for k in base], [base[k][m] for k in base],
                               rtol=1e-12, atol=0.0, equal_nan=True) for m in SWEEP_METRICS)
        print(f"{label:<30} {len(rows[label]):>6} {failed[label]:>6} {walls[label]:>9.2f} "
              f"{len(rows[label]) / walls[label]:>9.1f} {walls[base_label] / walls[label]:>9.2f} "
              f"{(cpus[label] * 1e3 / len(rows[label]) if 'Dask' not in label else float('nan')):>12.1f} "
              f"{'yes' if same else 'NO':>12}")
    print("CPU ms/point: CPU time of this process and its finished children (the forked workers); "
          "not measurable for the Dask workers (processes of their own). Control: a pure-Python loop "
          f"ran {np.median(controls):.2f}x faster in 2 processes than in 1 (median over the rounds; "
          "2.0 = two free cores)")
    v = np.array([row["v_object"] for row in base.values()])
    print(f"\nobject final velocity over the grid: {np.nanmin(v):.3f} to {np.nanmax(v):.3f} m/s; "
          f"load at the end {load()}")


if __name__ == "__main__":
    main()
