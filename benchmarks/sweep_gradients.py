"""A sweep that asks for gradients at every point, against the same sweep without them.

Hydraulic small-object model (file settings), a grid of orifice radius x gas preload,
four metrics, serial backend. Each round runs the sweep without gradients, then with the
gradients of every metric with respect to orifice radius and gas preload
(``sweep(..., wrt=[...])``: one run and its tangents per point), so that the machine's
load hits both alike. The ratio (median over the rounds) is the cost of a point with
gradients in simulations; issue 15 asks for the same relative cost as a single
``Model.sensitivities`` call (at most 2.5 simulations for 2 parameters).

    python benchmarks/sweep_gradients.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import cedecouple as cd
from cedecouple.analysis.sweep import sweep

MODEL = Path(__file__).resolve().parent.parent / "models" / "paper" / "hydraulic_small_object.yaml"
METRICS = ["detection_time", "peak_push_force", "object_final_velocity", "peak_gas_pressure"]
WRT = ["orifice_radius", "gas_preload"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    rounds, n_r, n_p = (2, 2, 2) if a.quick else (3, 3, 3)
    model = cd.load(MODEL).compile()
    grid = {"orifice_radius": np.linspace(6e-3, 10e-3, n_r),
            "gas_preload": np.geomspace(800.0, 2000.0, n_p)}
    n_points = n_r * n_p
    print(f"sweep with gradients: {n_points} points x {rounds} rounds, serial; nproc {os.cpu_count()}, "
          f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    sweep(model, grid=grid, metrics=METRICS, backend="serial", progress=False)  # warm-up
    sweep(model, grid=grid, metrics=METRICS, wrt=WRT, backend="serial", progress=False)
    plain, grads = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        sweep(model, grid=grid, metrics=METRICS, backend="serial", progress=False)
        t1 = time.perf_counter()
        res = sweep(model, grid=grid, metrics=METRICS, wrt=WRT, backend="serial", progress=False)
        t2 = time.perf_counter()
        plain.append((t1 - t0) / n_points)
        grads.append((t2 - t1) / n_points)
        assert not res.failed, res.failed
    tp, tg = float(np.median(plain)), float(np.median(grads))
    print(f"per point: metrics {tp * 1e3:.1f} ms, metrics + gradient (2 parameters) {tg * 1e3:.1f} ms, "
          f"ratio {tg / tp:.2f} (goal: at most 2.5)")


if __name__ == "__main__":
    main()
