"""Wall time, iterations and simulations of the design optimisation of the paper's
hydraulic model (``examples/optimise_hydraulic.py``: 2 design variables, 4 scenarios).

Runs the example's problem exactly as the example states it (its scenarios, bounds,
objective and constraint, imported from the example), without the plot, and reports
IPOPT's iterations, the evaluations (one simulation with its tangents per scenario
each), the simulations, the wall and CPU time, and one plain round of the 4 scenarios
measured in the same run (the time of one evaluation without gradients). Issue 15 asks
for under 10 s on this 2-core machine.

    python benchmarks/optimisation_cost.py [--profile]
"""

from __future__ import annotations

import argparse
import cProfile
import importlib.util
import os
import pstats
import time
from pathlib import Path

import numpy as np

from cedecouple.analysis.optimize import optimize

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "optimise_hydraulic.py"


def load_example():
    spec = importlib.util.spec_from_file_location("optimise_hydraulic", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class Counter:
    """Counts the simulations of the scenarios' models."""

    def __init__(self, models):
        self.models, self.count = models, 0

    def __enter__(self):
        for m in self.models:
            orig = m.simulate

            def counted(*a, _orig=orig, **kw):
                self.count += 1
                return _orig(*a, **kw)
            m.simulate = counted
        return self

    def __exit__(self, *exc):
        for m in self.models:
            del m.simulate


def run(ex, scenarios):
    """The example's own optimisation (``solve``: its metrics, bounds and constraint)."""
    return optimize(scenarios, vary=ex.VARY, minimize="peak_push", subject_to=[f"peak_pull <= {ex.PULL_LIMIT}"],
                    max_iter=40, worst_case=ex.WORST_CASE, progress=False)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", action="store_true", help="cProfile the optimisation")
    a = ap.parse_args(argv)
    ex = load_example()
    scenarios = ex.scenarios()
    models = list({id(s.model): s.model for s in scenarios}.values())
    print(f"optimisation cost; nproc {os.cpu_count()}, load {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for s in scenarios:  # warm-up: integrators of the plain runs
        s.model.simulate(params=s.params, **s.options)
    rounds, rounds_cpu = [], []
    for _ in range(3):
        t0, c0 = time.perf_counter(), time.process_time()
        for s in scenarios:
            s.model.simulate(params=s.params, **s.options)
        rounds.append(time.perf_counter() - t0)
        rounds_cpu.append(time.process_time() - c0)
    prof = cProfile.Profile(time.process_time) if a.profile else None
    with Counter(models) as c:
        w0, c0 = time.perf_counter(), time.process_time()
        if prof:
            prof.enable()
        res = run(ex, scenarios)
        if prof:
            prof.disable()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    plain, plain_cpu = float(np.median(rounds)), float(np.median(rounds_cpu))
    print(f"status {res.status}, iterations {res.iterations}, evaluations {res.evaluations} "
          f"(each: every scenario once, with gradients), simulations {c.count}")
    print(f"optimum: " + ", ".join(f"{k} = {v:.6g}" for k, v in res.optimum.items())
          + f"; objective {res.objective:.6g}")
    print(f"wall {wall:.1f} s, CPU {cpu:.1f} s (goal: < 10 s); one plain round of the {len(scenarios)} "
          f"scenarios {plain:.2f} s wall, {plain_cpu:.2f} s CPU, so the optimisation costs "
          f"{wall / plain:.1f} rounds (wall), {cpu / plain_cpu:.1f} (CPU)")
    if prof:
        pstats.Stats(prof).sort_stats("cumulative").print_stats(40)


if __name__ == "__main__":
    main()
