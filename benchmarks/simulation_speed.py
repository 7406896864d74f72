"""Simulation speed: cedecouple against hand-written scipy and CasADi implementations.

The paper's small-object models (hydraulic and bi-stable effector, dead time 70 ms,
t_end 0.55 s, output every 1 ms, rtol 1e-8, atol 1e-10) are simulated by

* cedecouple: the model built with the Python API (examples/) and compiled once;
* CasADi by hand: the same equations as an SX right-hand side, CVODES on the output
  grid, restarts at the drive's phase changes and at the sensor event (located by Brent
  on a time-scaled integrator); ``+switches`` also restarts at every first touch of the
  forward end-stop, as cedecouple does (benchmarks/paper_models.py);
* scipy by hand: ``solve_ivp`` on a numpy right-hand side, the sensor as a terminal
  event, then a restart with the braking profile; BDF and LSODA.

First every implementation's metrics (detection time, peak push and pull force on the
robot, largest push-back of the gripper, final object velocity, peak gas pressure) are
compared with a tight-tolerance cedecouple reference; then each is timed, the
implementations interleaved in every repetition so that machine load hits all alike.
Every figure is a median of repeated runs in this process; ratios are of those medians.

Usage::

    python benchmarks/simulation_speed.py            # full run (~1-2 min)
    python benchmarks/simulation_speed.py --quick    # fewer repetitions (~30 s)
    python benchmarks/simulation_speed.py --profile  # also: where cedecouple's time goes
    python benchmarks/simulation_speed.py --lsoda-full  # let LSODA finish the hydraulic model (~10 min)
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from paper_models import (KINDS, METRICS, UNITS, Budget, CasadiBaseline, ScipyBaseline,  # noqa: E402
                          cedecouple_metrics, cedecouple_model, rel_dev)

T_END, DT_OUT, RTOL, ATOL = 0.55, 1e-3, 1e-8, 1e-10
GRID = np.linspace(0.0, T_END, int(round(T_END / DT_OUT)) + 1)
#: agreement tolerance (relative) of every metric against the tight reference; see the
#: performance page: ~100x the spread between rtol 1e-8 and rtol 1e-11 runs
AGREE = 1e-4
SCIPY_MAX_STEP = 5e-4   # without it, BDF steps over the first contact (see --quick output)


def load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def implementations(kind: str, lsoda_budget):
    """name -> (callable returning metrics, repetitions class 'fast' or 'slow')."""
    model = cedecouple_model(kind)
    cas = CasadiBaseline(kind, rtol=RTOL, atol=ATOL)
    cas_sw = CasadiBaseline(kind, rtol=RTOL, atol=ATOL, switches=True)
    sp = ScipyBaseline(kind)
    impls = {
        "cedecouple": (lambda: cedecouple_metrics(model.simulate(t_eval=GRID, rtol=RTOL, atol=ATOL), kind), "fast"),
        "CasADi by hand": (lambda: cas.run(GRID), "fast"),
        "CasADi by hand +switches": (lambda: cas_sw.run(GRID), "fast"),
        "scipy BDF": (lambda: sp.run(GRID, "BDF", RTOL, ATOL, max_step=SCIPY_MAX_STEP), "slow"),
        "scipy LSODA": (lambda: sp.run(GRID, "LSODA", RTOL, ATOL, max_step=SCIPY_MAX_STEP,
                                       max_fev=lsoda_budget), "slow"),
    }
    return model, impls, sp


def agreement(kind, model, impls, sp, lsoda_budget):
    """Metrics of every implementation against cedecouple at rtol 1e-11, atol 1e-13."""
    ref = cedecouple_metrics(model.simulate(t_eval=GRID, rtol=1e-11, atol=1e-13), kind)
    rows, failed = {}, {}
    for name, (fn, _) in impls.items():
        t0 = time.perf_counter()
        try:
            rows[name] = fn()
        except Budget as err:
            failed[name] = f"did not finish: stopped after {err} ({time.perf_counter() - t0:.1f} s)"
    # the same scipy solvers with default settings (no max_step), for the record
    for method in ("BDF", "LSODA"):
        name = f"scipy {method} (no max_step)"
        t0 = time.perf_counter()
        try:
            rows[name] = sp.run(GRID, method, RTOL, ATOL, max_fev=lsoda_budget)
        except Budget as err:
            failed[name] = f"did not finish: stopped after {err} ({time.perf_counter() - t0:.1f} s)"
    names = list(rows)
    print(f"\n== {kind}, small object: metrics (reference: cedecouple at rtol 1e-11, atol 1e-13)")
    w = 26
    print(f"{'metric':<12} {'unit':<4} {'reference':>16} " + " ".join(f"{n[:w]:>{w}}" for n in names))
    worst = {n: 0.0 for n in names}
    for k in METRICS:
        if kind == "bistable" and k == "peak_gas":
            continue
        vals = []
        for n in names:
            v = rows[n][k]
            d = rel_dev(v, ref[k])
            worst[n] = max(worst[n], d)
            vals.append(f"{'None' if v is None else f'{v:.9g}'} ({d:.0e})")
        print(f"{k:<12} {UNITS[k]:<4} {ref[k]:>16.10g} " + " ".join(f"{s:>{w}}" for s in vals))
    ok = {n: worst[n] <= AGREE for n in names}
    print(f"{'agrees':<12} {'':<4} {'(rel <= %.0e)' % AGREE:>16} "
          + " ".join(f"{('yes' if ok[n] else 'NO') + f' (max {worst[n]:.1e})':>{w}}" for n in names))
    for n, msg in failed.items():
        print(f"  {n}: {msg}")
    return ok, failed


def timing(kind, impls, ok, failed, reps_fast, reps_slow):
    """Interleaved repetitions; wall-clock and CPU time (process_time) of each run."""
    usable = {n: v for n, v in impls.items() if n not in failed and ok.get(n, False)}
    wall = {n: [] for n in usable}
    cpu = {n: [] for n in usable}
    cold = {}
    for n, (fn, _) in usable.items():  # warm-up (integrators built, caches filled)
        t0 = time.perf_counter()
        fn()
        cold[n] = time.perf_counter() - t0
    for r in range(reps_fast):
        for n, (fn, cls) in usable.items():
            if cls == "slow" and r >= reps_slow:
                continue
            c0, t0 = time.process_time(), time.perf_counter()
            fn()
            wall[n].append(time.perf_counter() - t0)
            cpu[n].append(time.process_time() - c0)
    med = {n: float(np.median(v)) for n, v in wall.items()}
    medc = {n: float(np.median(v)) for n, v in cpu.items()}
    ced, cedc = med["cedecouple"], medc["cedecouple"]
    print(f"\n== {kind}, small object: time per simulation (median of interleaved runs; load {load()})")
    print(f"{'implementation':<26} {'runs':>5} {'wall [ms]':>10} {'min [ms]':>9} {'CPU [ms]':>9} "
          f"{'wall / cedecouple':>18} {'CPU / cedecouple':>17}")
    for n in impls:
        if n in med:
            print(f"{n:<26} {len(wall[n]):>5} {med[n] * 1e3:>10.2f} {min(wall[n]) * 1e3:>9.2f} "
                  f"{medc[n] * 1e3:>9.2f} {med[n] / ced:>18.2f} {medc[n] / cedc:>17.2f}")
        elif n in failed:
            print(f"{n:<26} {'-':>5} {'DNF':>10}   ({failed[n]})")
        else:
            print(f"{n:<26} {'-':>5} {'excluded: its metrics disagree':>30}")
    for n in ("CasADi by hand", "CasADi by hand +switches"):
        q, qc = ced / med[n], cedc / medc[n]
        print(f"cedecouple / {n}: {q:.2f} wall, {qc:.2f} CPU"
              + (f"  (target <= 1.2: {'met' if max(q, qc) <= 1.2 else 'MISSED'})" if n == "CasADi by hand" else ""))
    for n in ("scipy BDF", "scipy LSODA"):
        if n in med:
            q, qc = med[n] / ced, medc[n] / cedc
            print(f"{n} / cedecouple: {q:.1f} wall, {qc:.1f} CPU  (target >= 10: "
                  f"{'met' if min(q, qc) >= 10 else 'MISSED'})")
        elif n in failed:
            print(f"{n} / cedecouple: did not finish within its evaluation budget (target >= 10: met)")
    print("first run in this process [ms] (builds the integrators): "
          + ", ".join(f"{n} {cold[n] * 1e3:.1f}" for n in ("cedecouple", "CasADi by hand")))
    return med


def profile(kind):
    """Where cedecouple's time goes: integrator calls by kind, Brent, the rest."""
    from cedecouple.simulate import Simulator
    model = cedecouple_model(kind)
    model.simulate(t_eval=GRID)
    log = []
    orig_grid, orig_bridge, orig_locate = Simulator.grid_integrator, Simulator.bridge_call, Simulator._locate
    phase = ["segment"]

    class Timed:
        def __init__(self, F, label):
            self.F, self.label = F, label

        def __call__(self, **kw):
            t0 = time.perf_counter()
            r = self.F(**kw)
            log.append((self.label, phase[0], time.perf_counter() - t0, self.F.stats().get("nsteps", 0)))
            return r

        def stats(self):
            return self.F.stats()

    def grid(self, t0, pts, ko):
        return Timed(orig_grid(self, t0, pts, ko), "grid")

    def bridge_call(self, x, z, pe, t0, T, ko, stats=None):
        t1 = time.perf_counter()
        r = orig_bridge(self, x, z, pe, t0, T, ko, stats)
        log.append(("bridge", phase[0], time.perf_counter() - t1, self.bridge(ko).stats().get("nsteps", 0)))
        return r

    def locate(self, *a, **k):
        phase[0] = "root finding"
        try:
            return orig_locate(self, *a, **k)
        finally:
            phase[0] = "segment"

    Simulator.grid_integrator, Simulator.bridge_call, Simulator._locate = grid, bridge_call, locate
    try:
        walls = []
        for _ in range(5):
            log.clear()
            t0 = time.perf_counter()
            r = model.simulate(t_eval=GRID)
            walls.append(time.perf_counter() - t0)
    finally:
        Simulator.grid_integrator, Simulator.bridge_call, Simulator._locate = orig_grid, orig_bridge, orig_locate
    wall = float(np.median(walls))
    print(f"\n== {kind}: profile of one cedecouple run (last of 5; wall median {wall * 1e3:.1f} ms, "
          f"instrumented)")
    print(f"events {sum(v is not None for v in r.events.values())}, switches {r.stats['switches']}, "
          f"root findings {r.stats['root_findings']}, segments in the plan "
          f"{sum(s[0] == 'seg' for s in r.plan.steps)}")
    print(f"{'integrator calls':<34} {'calls':>6} {'time [ms]':>10} {'steps':>7}")
    total = 0.0
    for label, ph in [("grid", "segment"), ("bridge", "segment"), ("bridge", "root finding")]:
        sel = [e for e in log if e[0] == label and e[1] == ph]
        tt = sum(e[2] for e in sel)
        total += tt
        what = {"grid": "grid integrator (segments)", "bridge": "bridge (segment ends/starts)"}[label] \
            if ph == "segment" else "bridge (Brent iterations)"
        print(f"{what:<34} {len(sel):>6} {tt * 1e3:>10.2f} {sum(e[3] for e in sel):>7}")
    print(f"{'rest (Python, conditions, outputs)':<34} {'':>6} {(walls[-1] - total) * 1e3:>10.2f}")
    # the redundant part: grid calls whose end lies beyond the crossing they found
    seg_steps = [s for s in r.plan.steps if s[0] == "seg"]
    print(f"grid integrator calls {sum(e[0] == 'grid' for e in log)} for {len(seg_steps)} planned segments: "
          "a segment that finds a crossing is integrated again up to the point before it")
    # the same counts for the hand-written CasADi with the same restarts
    for sw in (False, True):
        cb = CasadiBaseline(kind, rtol=RTOL, atol=ATOL, switches=sw)
        cb.run(GRID)
        hl = []
        integ, bridge = cb.integrator, cb.bridge

        def timed_integrator(t0, tout, integ=integ):
            return Timed(integ(t0, tout), "grid")
        cb.integrator = timed_integrator
        cb.bridge = Timed(bridge, "bridge")
        log.clear()
        t0 = time.perf_counter()
        cb.run(GRID)
        wall_h = time.perf_counter() - t0
        hl = list(log)
        print(f"CasADi by hand{' +switches' if sw else ''}: {sum(e[0] == 'grid' for e in hl)} grid calls "
              f"({sum(e[2] for e in hl if e[0] == 'grid') * 1e3:.2f} ms, "
              f"{sum(e[3] for e in hl if e[0] == 'grid')} steps), {sum(e[0] == 'bridge' for e in hl)} bridge "
              f"calls ({sum(e[2] for e in hl if e[0] == 'bridge') * 1e3:.2f} ms, "
              f"{sum(e[3] for e in hl if e[0] == 'bridge')} steps), rest "
              f"{(wall_h - sum(e[2] for e in hl)) * 1e3:.2f} ms")
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(5):
        model.simulate(t_eval=GRID)
    prof.disable()
    print("cProfile, 5 runs, by internal time:")
    pstats.Stats(prof).sort_stats("tottime").print_stats(8)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--profile", action="store_true", help="profile cedecouple's runs")
    ap.add_argument("--lsoda-full", action="store_true",
                    help="let LSODA finish the hydraulic model (about 10 minutes)")
    ap.add_argument("--models", default=",".join(KINDS), help="hydraulic,bistable")
    a = ap.parse_args(argv)
    reps_fast, reps_slow = (9, 3) if a.quick else (31, 7)
    budget = None if a.lsoda_full else (300_000 if a.quick else 1_000_000)
    import casadi
    import scipy
    print(f"simulation speed: t_end {T_END} s, output every {DT_OUT * 1e3:g} ms ({len(GRID)} points), "
          f"rtol {RTOL:g}, atol {ATOL:g}; scipy max_step {SCIPY_MAX_STEP:g} s; "
          f"Python {sys.version.split()[0]}, CasADi {casadi.__version__}, scipy {scipy.__version__}, "
          f"nproc {os.cpu_count()}, load {load()}")
    summary = {}
    for kind in a.models.split(","):
        model, impls, sp = implementations(kind, budget)
        ok, failed = agreement(kind, model, impls, sp, budget)
        summary[kind] = timing(kind, impls, ok, failed, reps_fast, reps_slow)
        if a.profile:
            profile(kind)
    print(f"\nload at the end {load()}")


if __name__ == "__main__":
    main()
