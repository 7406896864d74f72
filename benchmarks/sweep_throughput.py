"""Sweep throughput: design points per second on the hydraulic small-object model.

A grid of orifice radius x gas preload (25 x 40 = 1000 points, ``--quick``: 10 x 10) on
the hydraulic effector hitting the small object (dead time 70 ms, t_end 0.55 s, output
every 1 ms, rtol 1e-8, atol 1e-10), each point reduced to four metrics, run through
``cedecouple.sweep`` with

* 1 worker (``workers=1``: sweep runs the points in this process),
* the process backend with 2 workers (forked, each inherits the compiled model),
* the thread backend with 2 threads (one Simulator per thread),
* a Dask LocalCluster (2 worker processes, 1 thread each; each worker compiles the model
  once from the builder), started and stopped inside the timed sweep.

Every backend must return the same metrics (checked against the 1-worker run). The
table gives the wall time of each sweep, points per second and the speed-up over one
worker. A single sweep per backend (1000 points are many repetitions already); the order
of the backends is fixed.

Usage::

    python benchmarks/sweep_throughput.py          # 1000 points per backend (~2-3 min)
    python benchmarks/sweep_throughput.py --quick  # 100 points per backend (~30 s)
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
from paper_models import paper_system  # noqa: E402

from cedecouple.sweep import sweep  # noqa: E402

METRICS = {
    "v_object": {"final": "object.v"},
    "peak_gas": {"max": "effector.gas.port.p"},
    "t_det": {"event": "effector.sensor.fired"},
    "min_flange_force": {"min": "robot.mass.flange_b.f"},  # -(peak push on the robot)
}
SIM = dict(t_end=0.55, n_out=551, rtol=1e-8, atol=1e-10)


def build():
    """The System with the metrics declared on it (a Dask worker compiles it once; only
    declared metrics reach the Dask workers: sweep() sends them metric names)."""
    s = paper_system("hydraulic", "small_object", 0.07)
    s.metrics.update(METRICS)
    return s


def design_grid(quick: bool):
    n_r, n_p = (10, 10) if quick else (25, 40)
    return {"effector.orifice_radius": np.linspace(0.005, 0.012, n_r),
            "effector.gas_preload": np.geomspace(500.0, 20000.0, n_p)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="100 points instead of 1000")
    ap.add_argument("--no-dask", action="store_true", help="skip the Dask LocalCluster")
    a = ap.parse_args(argv)
    grid = design_grid(a.quick)
    n = int(np.prod([len(v) for v in grid.values()]))
    model = build().compile()
    model.simulate(**SIM)  # integrators built before any timing, in this process
    print(f"sweep throughput: {n} points (orifice radius {grid['effector.orifice_radius'][0] * 1e3:g}-"
          f"{grid['effector.orifice_radius'][-1] * 1e3:g} mm x gas preload {grid['effector.gas_preload'][0]:g}-"
          f"{grid['effector.gas_preload'][-1]:g} Pa) on the hydraulic small-object model; nproc "
          f"{os.cpu_count()}, load {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    runs = [("1 worker (in process)", dict(workers=1)),
            ("process backend, 2 workers", dict(workers=2, backend="process")),
            ("thread backend, 2 threads", dict(workers=2, backend="thread"))]
    if not a.no_dask:
        try:
            import dask  # noqa: F401
            import distributed  # noqa: F401
            runs.append((f"Dask LocalCluster, 2 workers (dask {dask.__version__})",
                         dict(scheduler="local", builder=build)))
        except ImportError:
            print("Dask is not installed (pip install \"dask[distributed]\"): its row is skipped")
    results = {}
    for label, opts in runs:
        t0 = time.perf_counter()
        res = sweep(model, grid=grid, metrics=list(METRICS), progress=False, **opts, **SIM)
        wall = time.perf_counter() - t0
        results[label] = (wall, res)
        print(f"  {label}: {wall:.1f} s", flush=True)
    base_wall, base = results[runs[0][0]]
    print()
    head = (f"{'backend':<44} {'points':>6} {'failed':>6} {'wall [s]':>9} {'points/s':>9} "
            f"{'speed-up':>9} {'same metrics':>12}")
    print(head)
    print("-" * len(head))
    for label, (wall, res) in results.items():
        same = all(np.allclose(res.column(m), base.column(m), rtol=1e-12, atol=0.0, equal_nan=True)
                   for m in METRICS)
        print(f"{label:<44} {len(res):>6} {len(res.failed):>6} {wall:>9.2f} {len(res) / wall:>9.1f} "
              f"{base_wall / wall:>9.2f} {'yes' if same else 'NO':>12}")
    v = base.column("v_object")
    print(f"\nobject final velocity over the grid: {np.nanmin(v):.3f} to {np.nanmax(v):.3f} m/s; "
          f"load at the end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
