"""Wall time, iterations and simulations of the design optimisation of the paper's
hydraulic model (``examples/optimise_hydraulic.py``: 2 design variables, 4 scenarios).

Runs the example's problem as the example states it (its scenarios, bounds, objective,
constraint, solver and workers, imported from the example), without the plot, once with
the scenarios in this process (``workers=1``) and once on the example's worker processes,
interleaved (``--pairs N``: N of each, alternating; ``--solver sqp ipopt``: each solver
in every pair), and reports for each the solver's iterations, the evaluations (every
scenario once, with gradients), the simulations (counted in the workers too), the wall
time, the CPU time (this process and its workers), the load average before and after,
and the ratio to one plain round of the 4 scenarios measured in the same run (the time
of an evaluation without gradients). A pure-Python control measures how much of the
second core the shared machine gives (2.0 when it is free). Issue 15 asks for under
10 s on this 2-core machine.

    python benchmarks/optimisation_cost.py [--pairs N] [--rtol R ...] [--profile]
        [--solver ipopt|sqp ...] [--solver-options NAME=VALUE ...] [--initial NAME=VALUE ...]

``--solver-options`` (the former ``--ipopt``) and ``--initial`` (the solver's options, a
starting design in SI units) reproduce the comparisons of options and starts in
docs/performance.md, e.g. ``--solver ipopt --solver-options
limited_memory_update_type=sr1 --initial orifice_radius=0.005 gas_preload=2e4``.
"""

from __future__ import annotations

import argparse
import cProfile
import importlib.util
import multiprocessing as mp
import os
import pstats
import time
from pathlib import Path

import numpy as np

from cedecouple.analysis.optimize import optimize
from sweep_throughput import parallel_control

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "optimise_hydraulic.py"


def load_example():
    spec = importlib.util.spec_from_file_location("optimise_hydraulic", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class Counter:
    """Counts the simulations of the scenarios' models, in this process and in forked
    workers (a shared counter)."""

    def __init__(self, models):
        self.models, self.shared = models, mp.get_context("fork").Value("i", 0)

    @property
    def count(self) -> int:
        return self.shared.value

    def __enter__(self):
        for m in self.models:
            orig = m.simulate

            def counted(*a, _orig=orig, **kw):
                with self.shared.get_lock():
                    self.shared.value += 1
                return _orig(*a, **kw)
            m.simulate = counted
        return self

    def __exit__(self, *exc):
        for m in self.models:
            del m.simulate


def load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def cpu_now() -> float:
    """CPU time of this process and of its finished children (the pool's workers) [s]."""
    t = os.times()
    return time.process_time() + t.children_user + t.children_system


def run(ex, scenarios, workers, initial=None, solver_options=None, solver=None):
    """The example's own optimisation (``solve``: its metrics, bounds, constraint and
    solver, or ``solver``)."""
    return optimize(scenarios, vary=ex.VARY, minimize="peak_push", subject_to=[f"peak_pull <= {ex.PULL_LIMIT}"],
                    max_iter=ex.MAX_ITER, worst_case=ex.WORST_CASE, progress=False, workers=workers,
                    initial=initial, solver_options=solver_options, solver=solver or ex.SOLVER)


def assignments(items) -> dict:
    """``["name=value", ...]`` -> {name: number or text}."""
    out = {}
    for item in items or ():
        name, _, text = item.partition("=")
        try:
            out[name] = int(text) if text.lstrip("-").isdigit() else float(text)
        except ValueError:
            out[name] = text
    return out


def plain_round(scenarios, reps=3, metrics=None) -> tuple[float, float]:
    """Median wall and CPU time of one plain simulation of every scenario (with the files'
    metrics, or ``metrics``)."""
    kw = {} if metrics is None else {"metrics": metrics}
    for s in scenarios:  # warm-up: integrators of the plain runs
        s.model.simulate(params=s.params, **s.options, **kw)
    walls, cpus = [], []
    for _ in range(reps):
        t0, c0 = time.perf_counter(), time.process_time()
        for s in scenarios:
            s.model.simulate(params=s.params, **s.options, **kw)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return float(np.median(walls)), float(np.median(cpus))


def measured(ex, scenarios, models, workers, prof=None, **kw) -> dict:
    before = load()
    with Counter(models) as c:
        w0, c0 = time.perf_counter(), cpu_now()
        if prof:
            prof.enable()
        res = run(ex, scenarios, workers, **kw)
        if prof:
            prof.disable()
        wall, cpu = time.perf_counter() - w0, cpu_now() - c0
    return {"workers": workers, "res": res, "wall": wall, "cpu": cpu, "sims": c.count,
            "load": f"{before} -> {load()}"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=1, help="runs of each variant, alternating (1)")
    ap.add_argument("--rtol", type=float, nargs="+", help="also (or only) integrate the scenarios at "
                    "these rtol (atol = rtol/100); default: the example's")
    ap.add_argument("--profile", action="store_true", help="cProfile the serial optimisation")
    ap.add_argument("--solver", nargs="+", choices=("ipopt", "sqp"), help="the solvers to compare, "
                    "each in every pair (default: the example's)")
    ap.add_argument("--solver-options", "--ipopt", dest="ipopt", nargs="+", metavar="NAME=VALUE",
                    help="the solver's options (solver_options)")
    ap.add_argument("--initial", nargs="+", metavar="NAME=VALUE", help="starting design (SI units)")
    a = ap.parse_args(argv)
    kw = {"initial": assignments(a.initial) or None, "solver_options": assignments(a.ipopt) or None}
    ex = load_example()
    scenarios = ex.scenarios()
    models = list({id(s.model): s.model for s in scenarios}.values())
    tolerances = a.rtol or [scenarios[0].options["rtol"]]
    solvers = a.solver or [ex.SOLVER]
    print(f"optimisation cost; nproc {os.cpu_count()}, load {load()}, the example's rtol "
          f"{scenarios[0].options['rtol']:g}; start {kw['initial'] or 'as the example'}, solver options "
          f"{kw['solver_options'] or 'the defaults'}")
    plain, plain_cpu = plain_round(scenarios)
    own, own_cpu = plain_round(scenarios, metrics=ex.METRICS)
    control = parallel_control()
    print(f"one plain round of the {len(scenarios)} scenarios: {plain:.3f} s wall, {plain_cpu:.3f} s CPU "
          f"with the files' metrics (the 'rounds' below, at the example's rtol); {own:.3f} s wall, {own_cpu:.3f} s CPU with the "
          f"example's 2 metrics; 2-process control speed-up {control:.2f} (2.0: the second core is free)")
    prof = cProfile.Profile(time.process_time) if a.profile else None
    rows = []
    for _ in range(a.pairs):
        for rtol in tolerances:
            for sc in scenarios:
                sc.options = {**sc.options, "rtol": rtol, "atol": rtol / 100}
            for solver in solvers:
                for workers in (1, ex.WORKERS):
                    profiled = prof if workers == 1 and rtol == tolerances[0] and solver == solvers[0] else None
                    rows.append({**measured(ex, scenarios, models, workers, profiled, solver=solver, **kw),
                                 "rtol": rtol, "solver": solver})
    print(f"\n| rtol | solver | workers | status | iterations | evaluations | simulations | wall [s] | CPU [s] | "
          f"rounds (wall) | rounds (CPU) | load before -> after |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        res = r["res"]
        print(f"| {r['rtol']:g} | {r['solver']} | {r['workers']} | {res.status} | {res.iterations} | {res.evaluations} | {r['sims']} | "
              f"{r['wall']:.1f} | {r['cpu']:.1f} | {r['wall'] / plain:.1f} | {r['cpu'] / plain_cpu:.1f} | "
              f"{r['load']} |")
    print()
    for rtol, solver in ((rtol, solver) for rtol in tolerances for solver in solvers):
        same = [r for r in rows if r["rtol"] == rtol and r["solver"] == solver]
        res = same[-1]["res"]
        print(f"rtol {rtol:g}, {solver}: optimum " + ", ".join(f"{k} = {v:.6g}" for k, v in res.optimum.items())
              + f"; objective {res.objective:.7g}; the same iterates in every run: "
              f"{all(r['res'].history == same[0]['res'].history for r in same)}")
        n = res.evaluations
        for w in (1, ex.WORKERS):
            walls = [r["wall"] for r in same if r["workers"] == w]
            cpus = [r["cpu"] for r in same if r["workers"] == w]
            print(f"  workers {w}: median wall {np.median(walls):.1f} s (goal: < 10 s), CPU {np.median(cpus):.1f} s; "
                  f"per evaluation {np.median(walls) / n:.3f} s wall = {np.median(walls) / n / own:.2f} plain "
                  f"rounds with the example's metrics, {np.median(cpus) / n / own_cpu:.2f} in CPU")
    print(f"2-process control at the end: {parallel_control():.2f}; load {load()}")
    if prof:
        pstats.Stats(prof).sort_stats("cumulative").print_stats(40)


if __name__ == "__main__":
    main()
