"""Cost of metrics plus their gradients relative to one simulation, in the same run.

On the paper's small-object models with the files' own settings (t_end 0.55 s, output
every 0.5 ms, rtol 1e-8, atol 1e-10) and the files' own metrics (detection time, the
located maxima of the push and pull forces, the stroke and the gas pressure or the
slider's located minimum, the object's final velocity), ``Model.sensitivities`` computes
the metrics and their gradient with respect to 2 and to 5 free parameters, by both
methods:

* ``tangents`` (the default): one plain run fixes the plan, the plan's steps are
  integrated again with the sensitivity equations, the event-time corrections are
  chained numerically, and each located extremum is differentiated at its located time
  (:mod:`cedecouple.analysis.tangents`);
* ``replay``: the run (with ``exact_plan``) rebuilt as a CasADi graph and differentiated
  by CasADi's forward AD, the graph cached per plan structure.

The baseline is one plain simulation that evaluates the same metrics (``model.simulate()``,
which locates the extrema too). Plain simulations and the sensitivity calls are
interleaved (one of each in turn, several rounds), so that the load of the machine hits
all of them alike; each ratio is the median time of a call over the median time of a
plain simulation in the same rounds. The goals of issue 15: values + gradient for 2
parameters at most 2.5 simulations, for 5 at most 4. The check compares the two methods'
gradients and, for ``t_det``, central differences at rtol 1e-11
(``benchmarks/gradient_accuracy.py`` compares every metric with tight references).

Usage::

    python benchmarks/sensitivity_cost.py          # 7 rounds (~1-2 min)
    python benchmarks/sensitivity_cost.py --quick  # 3 rounds, hydraulic only
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

import cedecouple as cd
from cedecouple.analysis import tangent_metrics as sm

PAPER = Path(__file__).resolve().parent.parent / "models" / "paper"
CASES = {  # the files' own metrics (metrics=None)
    "hydraulic": dict(metrics=None,
                      wrt=["orifice_radius", "gas_preload", "dead_time", "robot.k_r", "object.m"]),
    "bistable": dict(metrics=None,
                     wrt=["effector.k_b", "effector.mu", "dead_time", "robot.k_r", "object.m"]),
}
GOAL = {2: 2.5, 5: 4.0}
CHECK = "detection_time"   # the metric whose gradient is compared with central differences


class Parts:
    """Times of the numeric run and of the tangent integration inside the calls."""

    def __init__(self, model):
        self.model, self.sim, self.tangents = model, [], []

    def __enter__(self):
        orig_sim, orig_tan = self.model.simulate, sm.run_tangents

        def simulate(*a, **kw):
            t0 = time.perf_counter()
            out = orig_sim(*a, **kw)
            self.sim.append(time.perf_counter() - t0)
            return out

        def tangents(*a, **kw):
            t0 = time.perf_counter()
            out = orig_tan(*a, **kw)
            self.tangents.append(time.perf_counter() - t0)
            return out
        self._orig = orig_tan
        self.model.simulate, sm.run_tangents = simulate, tangents
        return self

    def __exit__(self, *exc):
        del self.model.simulate
        sm.run_tangents = self._orig


def central_difference(model, name, rel=1e-4):
    """Central difference of ``CHECK`` at rtol 1e-11 (at 1e-8 the integration error of
    the metric, ~1e-9 s on the detection time, swamps a small step's difference)."""
    p0 = model.defaults[name]
    h = rel * max(abs(p0), 1e-3)
    vals = [model.simulate(params={name: p0 + s * h}, rtol=1e-11, atol=1e-13).metrics[CHECK]
            for s in (+1, -1)]
    return (vals[0] - vals[1]) / (2 * h)


def measure(kind: str, rounds: int):
    case = CASES[kind]
    model = cd.load(PAPER / f"{kind}_small_object.yaml").compile()
    metrics, wrt = case["metrics"], case["wrt"]
    calls = {"sim": lambda: model.simulate()}
    for n in (2, 5):
        calls[f"tangents {n}"] = lambda n=n: model.sensitivities(metrics, wrt[:n])
        calls[f"replay {n}"] = lambda n=n: model.sensitivities(metrics, wrt[:n], method="replay")
    for f in calls.values():  # warm-up: integrators, caches
        f()
    times = {k: [] for k in calls}
    cpu = {k: [] for k in calls}
    parts = {k: ([], []) for k in calls}  # its simulation, its tangents
    for _ in range(rounds):
        for k, f in calls.items():
            with Parts(model) as p:
                t0, c0 = time.perf_counter(), time.process_time()
                f()
                times[k].append(time.perf_counter() - t0)
                cpu[k].append(time.process_time() - c0)
            parts[k][0].extend(p.sim)
            parts[k][1].extend(p.tangents)
    med = {k: float(np.median(v)) for k, v in times.items()}
    med_cpu = {k: float(np.median(v)) for k, v in cpu.items()}
    rows = []
    for k in calls:
        if k == "sim":
            continue
        n = int(k.split()[1])
        p_sim, p_tan = parts[k]
        t_sim = float(np.median(p_sim)) if p_sim else float("nan")
        t_tan = float(np.median(p_tan)) if p_tan else float("nan")
        rows.append((kind, k, med["sim"], med[k], med[k] / med["sim"], GOAL[n], t_sim, t_tan,
                     med_cpu[k] / med_cpu["sim"]))
    St = model.sensitivities(metrics, wrt)
    Sr = model.sensitivities(metrics, wrt, method="replay")
    agree = max(abs(St.gradient[m][q] - Sr.gradient[m][q])
                / max(max(abs(Sr.gradient[m][r]) for r in wrt), 1e-300) for m in St.values for q in wrt)
    tight = model.sensitivities([CHECK], wrt, rtol=1e-11, atol=1e-13)
    checks = [(kind, q, St.gradient[CHECK][q], tight.gradient[CHECK][q],
               central_difference(model, q)) for q in wrt]
    return rows, agree, checks


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    rounds = 3 if a.quick else 7
    kinds = ["hydraulic"] if a.quick else list(CASES)
    print(f"sensitivity cost: file settings, {rounds} interleaved rounds; nproc {os.cpu_count()}, "
          f"load {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    rows, agreements, checks = [], {}, []
    for kind in kinds:
        r, agree, c = measure(kind, rounds)
        rows += r
        agreements[kind] = agree
        checks += c
    head = (f"{'model':<10} {'method / params':<16} {'1 sim [ms]':>10} {'call [ms]':>10} {'ratio':>6} "
            f"{'goal':>5} {'ok':>3} {'CPU ratio':>9} | {'its sim':>8} {'tangents':>9} [ms]")
    print("\n" + head + "\n" + "-" * len(head))
    for kind, k, ts, tc, ratio, goal, t_sim, t_tan, cpu_ratio in rows:
        ok = "yes" if ratio <= goal else "no"
        print(f"{kind:<10} {k:<16} {ts * 1e3:>10.1f} {tc * 1e3:>10.1f} {ratio:>6.2f} {goal:>5.1f} {ok:>3} "
              f"{cpu_ratio:>9.2f} | "
              f"{t_sim * 1e3:>8.1f} {t_tan * 1e3:>9.1f}")
    print("ratio: of the median wall times; CPU ratio: of the median CPU times (the same on a "
          "quiet machine, steadier on a loaded one)")
    print("its sim: the numeric run inside the call (exact_plan for the replay); tangents: the "
          "tangent integration of the plan (tangents method only); the rest is the metric "
          "function and its derivative (tangents) or the graph's evaluation (replay)")
    for kind, agree in agreements.items():
        print(f"{kind}: tangents vs replay, largest gradient difference / largest gradient of "
              f"that metric: {agree:.1e}")
    print(f"\ncheck: d {CHECK} / d p (tangents, at rtol 1e-8 and 1e-11) against central differences "
          "(rtol 1e-11, relative step 1e-4)")
    for kind, q, ad, adt, fd in checks:
        rd = lambda v: abs(v - fd) / max(abs(fd), 1e-300)  # noqa: E731
        print(f"  {kind:<10} {q:<22} {ad:+.6e} ({rd(ad):.0e})  tight {adt:+.6e} ({rd(adt):.0e})  "
              f"FD {fd:+.6e}")


if __name__ == "__main__":
    main()
