"""How accurate the two sensitivity methods are, against tight-tolerance references.

On the paper's small-object models (file settings, the files' own metrics, including the
located maxima), the gradients with respect to 5 parameters are computed

* by the tangents (the default) and by the replay at the files' tolerances (rtol 1e-8),
* by the tangents at rtol 1e-12, atol 1e-15 (the reference), and by the replay there (the
  two methods at the same tight tolerance: how far they agree once both integrate well),
* by central differences of runs at rtol 1e-12, atol 1e-15 with relative steps h = 1e-4
  and 2e-4 (their difference bounds the finite differences' own error).

Errors are relative to the largest gradient of the metric over the 5 parameters (the
scale at which a gradient entry matters). Prints, per model, the worst and the median
error of each method against the reference, the reference against the central
differences, and the two methods against each other.

    python benchmarks/gradient_accuracy.py [--quick]     # ~2 min (--quick: hydraulic only)
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

import cedecouple as cd
from cedecouple.io.yamlio import simulation_options

PAPER = Path(__file__).resolve().parent.parent / "models" / "paper"
WRT = {"hydraulic": ["orifice_radius", "gas_preload", "dead_time", "robot.k_r", "object.m"],
       "bistable": ["effector.k_b", "effector.mu", "dead_time", "robot.k_r", "object.m"]}
TIGHT = dict(rtol=1e-12, atol=1e-15)


def gradients(S, metrics, wrt) -> np.ndarray:
    return np.array([[S.gradient[m][p] for p in wrt] for m in metrics])


def central(model, opts, wrt, metrics, rel) -> np.ndarray:
    """Central differences of the metrics (rows) w.r.t. ``wrt`` (columns), tight runs."""
    out = np.zeros((len(metrics), len(wrt)))
    for j, p in enumerate(wrt):
        p0 = model.defaults[p]
        h = rel * abs(p0)
        vals = [model.simulate(params={p: p0 + s * h}, **opts).metrics for s in (+1, -1)]
        out[:, j] = [(vals[0][m] - vals[1][m]) / (2 * h) for m in metrics]
    return out


def relative(A, ref) -> np.ndarray:
    scale = np.maximum(np.max(np.abs(ref), axis=1, keepdims=True), 1e-300)
    return np.abs(A - ref) / scale


def measure(kind: str):
    system = cd.load(PAPER / f"{kind}_small_object.yaml")
    model = system.compile()
    wrt = WRT[kind]
    base = simulation_options(system)
    tight = dict(base, **TIGHT)
    tangents = model.sensitivities(None, wrt, **base)
    metrics = list(tangents.values)
    G = {"tangents rtol 1e-8": gradients(tangents, metrics, wrt),
         "replay rtol 1e-8": gradients(model.sensitivities(None, wrt, method="replay", **base), metrics, wrt),
         "tangents rtol 1e-12": gradients(model.sensitivities(None, wrt, **tight), metrics, wrt),
         "replay rtol 1e-12": gradients(model.sensitivities(None, wrt, method="replay", **tight), metrics, wrt)}
    fd1, fd2 = central(model, tight, wrt, metrics, 1e-4), central(model, tight, wrt, metrics, 2e-4)
    G["central differences"] = fd1
    ref = G["tangents rtol 1e-12"]
    rows = [(name, relative(A, ref)) for name, A in G.items() if name != "tangents rtol 1e-12"]
    rows.append(("central h vs 2h", relative(fd1, fd2)))
    rows.append(("tangents vs replay, rtol 1e-8", relative(G["tangents rtol 1e-8"], G["replay rtol 1e-8"])))
    return metrics, wrt, rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    kinds = ["hydraulic"] if a.quick else ["hydraulic", "bistable"]
    print(f"gradient accuracy; nproc {os.cpu_count()}, load {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    print("errors relative to the largest gradient of each metric; reference: tangents at rtol 1e-12\n")
    for kind in kinds:
        metrics, wrt, rows = measure(kind)
        print(f"{kind}: {len(metrics)} metrics x {len(wrt)} parameters")
        print(f"  {'compared':<32} {'worst':>8} {'median':>8}  worst at")
        for name, E in rows:
            i, j = np.unravel_index(np.argmax(E), E.shape)
            print(f"  {name:<32} {E.max():>8.1e} {np.median(E):>8.1e}  {metrics[i]} / {wrt[j]}")
        print()


if __name__ == "__main__":
    main()
