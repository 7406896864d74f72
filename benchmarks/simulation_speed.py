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

    python benchmarks/simulation_speed.py            # full run (~40 s)
    python benchmarks/simulation_speed.py --quick    # fewer repetitions (~15 s)
    python benchmarks/simulation_speed.py --profile  # also: where cedecouple's time goes
    python benchmarks/simulation_speed.py --lsoda-full  # let LSODA finish the hydraulic model (~10 min)
    python benchmarks/simulation_speed.py --quick --no-scipy   # CasADi baselines only
    python benchmarks/simulation_speed.py --file-only  # the YAML files with their own settings

Every ratio is printed as the ratio of the medians and of the minima, of wall and of CPU
time (on a shared machine, CPU time is the one to read), against the hand-written CasADi
with the same restarts (+switches) and without them. cedecouple runs twice: with its
defaults (the condition indicators as states, cedecouple.simulate.indicators) and with
``indicator_states=False`` (the indicators as CVODES quadratures).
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


def _without_hint(model):
    """``model`` with its simulator's look-ahead hints forgotten: the next run is timed as
    the first run of a simulator (or a run whose crossings all moved), whose segments
    stop by themselves just past their first crossing, or integrate to their end where
    they cannot (``simulate/segment_stops.py``, ``simulate/lookahead.py``)."""
    model.simulator.thread_cache("hints").clear()
    return model


def implementations(kind: str, lsoda_budget, scipy=True):
    """name -> (callable returning metrics, repetitions class 'fast' or 'slow')."""
    model = cedecouple_model(kind)
    cas = CasadiBaseline(kind, rtol=RTOL, atol=ATOL)
    cas_sw = CasadiBaseline(kind, rtol=RTOL, atol=ATOL, switches=True)
    sp = ScipyBaseline(kind)
    impls = {
        "cedecouple": (lambda: cedecouple_metrics(model.simulate(t_eval=GRID, rtol=RTOL, atol=ATOL), kind), "fast"),
        "cedecouple, no hint": (lambda: cedecouple_metrics(_without_hint(model).simulate(
            t_eval=GRID, rtol=RTOL, atol=ATOL), kind), "fast"),
        "cedecouple, quad. ind.": (lambda: cedecouple_metrics(model.simulate(
            t_eval=GRID, rtol=RTOL, atol=ATOL, indicator_states=False), kind), "fast"),
        "CasADi by hand": (lambda: cas.run(GRID), "fast"),
        "CasADi by hand +switches": (lambda: cas_sw.run(GRID), "fast"),
        "scipy BDF": (lambda: sp.run(GRID, "BDF", RTOL, ATOL, max_step=SCIPY_MAX_STEP), "slow"),
        "scipy LSODA": (lambda: sp.run(GRID, "LSODA", RTOL, ATOL, max_step=SCIPY_MAX_STEP,
                                       max_fev=lsoda_budget), "slow"),
    }
    if not scipy:
        impls = {n: v for n, v in impls.items() if not n.startswith("scipy")}
    return model, impls, sp


def agreement(kind, model, impls, sp, lsoda_budget, scipy=True):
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
    for method in ("BDF", "LSODA") if scipy else ():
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
    for a in ("cedecouple", "cedecouple, no hint", "cedecouple, quad. ind."):
        for n in ("CasADi by hand +switches", "CasADi by hand"):
            if a in wall:
                ratio_line(a, n, wall, cpu, goal(kind, n))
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


def goal(kind: str, baseline: str) -> float:
    """The goal of cedecouple's time over a hand-written baseline's: hydraulic no slower
    than the one with the same restarts, within 1.5x of the one without; bi-stable (no
    switch in this scenario: the two baselines restart alike) within 1.1x."""
    if kind == "bistable":
        return 1.1
    return 1.0 if "+switches" in baseline else 1.5


def ratio_line(a, b, wall, cpu, target):
    """Print a / b as the ratio of the medians and of the minima, wall and CPU time."""
    med = lambda d, n: float(np.median(d[n]))
    q = {"wall": (med(wall, a) / med(wall, b), min(wall[a]) / min(wall[b])),
         "CPU": (med(cpu, a) / med(cpu, b), min(cpu[a]) / min(cpu[b]))}
    print(f"{a} / {b}: " + ", ".join(f"{k} {v[0]:.2f} (minima {v[1]:.2f})" for k, v in q.items())
          + f"  (goal <= {target:g}: {'met' if q['CPU'][0] <= target else 'MISSED'} on the CPU median)")


def interleaved(impls: dict, reps: int):
    """Wall and CPU times [s] of ``reps`` interleaved runs of each callable (after one
    warm-up run each)."""
    for fn in impls.values():
        fn()
    wall = {n: [] for n in impls}
    cpu = {n: [] for n in impls}
    for _ in range(reps):
        for n, fn in impls.items():
            c0, t0 = time.process_time(), time.perf_counter()
            fn()
            wall[n].append(time.perf_counter() - t0)
            cpu[n].append(time.process_time() - c0)
    return wall, cpu


def file_settings(kind: str, reps: int):
    """The paper model loaded from models/paper/<kind>_small_object.yaml, simulated with
    the file's settings (t_end 0.55 s, output every 0.5 ms, rtol 1e-8, atol 1e-10), without
    its metrics and with them (located extrema: more quadratures and searches), against
    the hand-written CasADi on the same output grid; interleaved."""
    import cedecouple as cd
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "models", "paper",
                        f"{kind}_small_object.yaml")
    model = cd.load(path).compile()
    st = model.simulation_settings()
    grid = np.linspace(0.0, st["t_end"], int(round(st["t_end"] / st["dt"])) + 1)
    cas = CasadiBaseline(kind, rtol=st["rtol"], atol=st["atol"])
    cas_sw = CasadiBaseline(kind, rtol=st["rtol"], atol=st["atol"], switches=True)
    impls = {"cedecouple, file": lambda: model.simulate(metrics={}),
             "cedecouple, file + metrics": lambda: model.simulate(),
             "cedecouple, file, quad. ind.": lambda: model.simulate(metrics={}, indicator_states=False),
             "CasADi by hand +switches": lambda: cas_sw.run(grid),
             "CasADi by hand": lambda: cas.run(grid)}
    wall, cpu = interleaved(impls, reps)
    print(f"\n== {kind}, small object, {os.path.basename(path)} with its settings (output every "
          f"{st['dt'] * 1e3:g} ms, {len(grid)} points): {reps} interleaved runs; load {load()}")
    print(f"{'implementation':<30} {'wall [ms]':>10} {'min [ms]':>9} {'CPU [ms]':>9} {'min CPU [ms]':>13}")
    for n in impls:
        print(f"{n:<30} {np.median(wall[n]) * 1e3:>10.2f} {min(wall[n]) * 1e3:>9.2f} "
              f"{np.median(cpu[n]) * 1e3:>9.2f} {min(cpu[n]) * 1e3:>13.2f}")
    for a in ("cedecouple, file", "cedecouple, file + metrics", "cedecouple, file, quad. ind."):
        for b in ("CasADi by hand +switches", "CasADi by hand"):
            ratio_line(a, b, wall, cpu, goal(kind, b))


def _instrumented(run, patch, unpatch, n=7):
    """Median over n runs of each category's time and steps, and of the wall time."""
    per_run, walls = [], []
    for _ in range(n):
        log = []
        patch(log)
        try:
            t0 = time.perf_counter()
            out = run()
            walls.append(time.perf_counter() - t0)
        finally:
            unpatch()
        per_run.append(log)
    cats = sorted({(e[0], e[1]) for log in per_run for e in log})
    med = {}
    for c in cats:
        sel = [[e for e in log if (e[0], e[1]) == c] for log in per_run]
        med[c] = (int(np.median([len(s) for s in sel])), float(np.median([sum(e[2] for e in s) for s in sel])),
                  int(np.median([sum(e[3] for e in s) for s in sel])))
    return med, float(np.median(walls)), out


class _Timed:
    """A CasADi integrator wrapper that logs (kind, phase, seconds, steps) per call."""

    def __init__(self, F, label, log, phase):
        self.F, self.label, self.log, self.phase = F, label, log, phase

    def __call__(self, **kw):
        t0 = time.perf_counter()
        r = self.F(**kw)
        self.log.append((self.label, self.phase[0], time.perf_counter() - t0, self.F.stats().get("nsteps", 0)))
        return r

    def stats(self):
        return self.F.stats()


def folded_simulator(model):
    """A Simulator of ``model`` whose DAE functions have the default parameter values
    substituted for the parameter symbols (same signatures; an experiment only: such a
    simulator ignores parameter changes). Its integrators still hoist what depends on the
    event times alone (cedecouple.simulate.hoist)."""
    import casadi as ca
    from cedecouple.simulate.simulator import Simulator
    sim = Simulator(model)
    pv = ca.DM(model.parameter_vector())
    for attr in ("dae_function", "bridge_function"):
        f = getattr(sim, attr)
        ins = [f.sx_in(i) for i in range(f.n_in())]
        outs = [ca.substitute(o, model.P, pv) for o in f.call(ins)]
        setattr(sim, attr, ca.Function(f.name(), ins, outs, f.name_in(), f.name_out()))
    return sim


def profile(kind):
    """Where the time goes: integrator calls by kind (segments, bridges at segment ends,
    Brent iterations) and the rest, for cedecouple and for the hand-written CasADi."""
    from cedecouple.simulate.buffers import IntegratorCall
    from cedecouple.simulate.simulator import Simulator
    model = cedecouple_model(kind)
    model.simulate(t_eval=GRID)
    orig = (IntegratorCall.__call__, Simulator.locate_crossing)
    phase = ["segment"]

    def patch(log):
        def call(self, x0, z0, p):  # every numeric integrator call of a run goes through here
            t1, stopped = time.perf_counter(), True
            try:
                r = orig[0](self, x0, z0, p)
                stopped = False
                return r
            finally:  # a look-ahead ends by raising (simulate/stopping.py): timed too
                label = "grid" if self.F.name() == "segment" else "bridge"
                steps = 0 if stopped else self.stats().get("nsteps", 0)
                log.append((label, "look-ahead" if stopped else phase[0], time.perf_counter() - t1, steps))

        def locate(self, *a, **k):
            phase[0] = "root finding"
            try:
                return orig[1](self, *a, **k)
            finally:
                phase[0] = "segment"
        IntegratorCall.__call__, Simulator.locate_crossing = call, locate

    def unpatch():
        IntegratorCall.__call__, Simulator.locate_crossing = orig

    med, wall, r = _instrumented(lambda: model.simulate(t_eval=GRID), patch, unpatch)
    print(f"\n== {kind}: where the time goes (instrumented; medians of 7 runs)")
    print(f"cedecouple: {sum(v is not None for v in r.events.values())} event, {r.stats['switches']} switches, "
          f"{r.stats['root_findings']} root findings, {len(r.plan.segments)} planned segments")
    names = {("grid", "segment"): "grid integrator (segments)",
             ("bridge", "segment"): "bridge (segment starts/ends)",
             ("bridge", "root finding"): "bridge (Brent iterations)",
             ("grid", "root finding"): "grid (root finding)",
             ("grid", "look-ahead"): "grid, look-ahead (stopped; no steps)"}

    def table(label, med, wall):
        print(f"  {label:<34} {'calls':>6} {'time [ms]':>10} {'steps':>7}")
        tot_t = tot_s = 0
        for c, (nc, tt, st) in med.items():
            print(f"  {names.get(c, str(c)):<34} {nc:>6} {tt * 1e3:>10.2f} {st:>7}")
            tot_t += tt
            tot_s += st
        print(f"  {'integrators, total':<34} {'':>6} {tot_t * 1e3:>10.2f} {tot_s:>7}")
        print(f"  {'rest (Python, conditions, outputs)':<34} {'':>6} {(wall - tot_t) * 1e3:>10.2f}")
        print(f"  {'wall (instrumented)':<34} {'':>6} {wall * 1e3:>10.2f}")
    table("cedecouple", med, wall)
    for sw in (False, True):
        cb = CasadiBaseline(kind, rtol=RTOL, atol=ATOL, switches=sw)
        cb.run(GRID)
        integ, bridge = cb.integrator, cb.bridge
        mode = ["segment"]

        def patch_h(log, cb=cb, integ=integ, bridge=bridge):
            cb.integrator = lambda t0, tout: _Timed(integ(t0, tout), "grid", log, mode)
            cb.bridge = _Timed(bridge, "bridge", log, ["root finding"])

        def unpatch_h(cb=cb, integ=integ, bridge=bridge):
            cb.integrator, cb.bridge = integ, bridge
        med_h, wall_h, _ = _instrumented(lambda: cb.run(GRID), patch_h, unpatch_h)
        table("CasADi by hand" + (" +switches" if sw else ""), med_h, wall_h)
    import casadi as ca
    cb = CasadiBaseline(kind)
    h = ca.Function("h", [cb.dae["t"], cb.dae["x"], cb.dae["p"]], [cb.dae["ode"]])
    hj = ca.Function("hj", [cb.dae["t"], cb.dae["x"], cb.dae["p"]], [ca.jacobian(cb.dae["ode"], cb.dae["x"])])
    from cedecouple.simulate.hoist import hoisted_dae
    dae = model.simulator.dae_function
    hoisted, extender = hoisted_dae(dae, model.P.numel() + model.E.numel())
    jac = lambda f: ca.Function("j", [f.sx_in(i) for i in range(f.n_in())], [ca.jacobian(
        f.call([f.sx_in(i) for i in range(f.n_in())])[0], f.sx_in(1))]).n_instructions()
    n_d = 0 if extender is None else extender.nnz_out(0)
    print(f"  right-hand side: {hoisted.n_instructions()} SX instructions in cedecouple (parameters are "
          f"inputs; {n_d} parameter-only values hoisted out, computed once per integrator call; "
          f"{dae.n_instructions()} unhoisted), {h.n_instructions()} by hand (numbers folded in); "
          f"Jacobian {jac(hoisted)} ({jac(dae)} unhoisted) vs {hj.n_instructions()}")
    # experiment: the same simulator without the hoisting, and with the parameter values
    # folded into its two DAE functions (what the hand-written code does by writing
    # numbers; the event times are still hoisted), 15 interleaved runs
    plain = cedecouple_model(kind)
    plain.simulator.hoist = False
    folded = cedecouple_model(kind)
    folded._simulator = folded_simulator(folded)
    variants = (("cedecouple", model), ("not hoisted", plain), ("parameters folded", folded))
    ts = {key: [] for key, _ in variants}
    plain.simulate(t_eval=GRID)
    folded.simulate(t_eval=GRID)
    for _ in range(15):
        for key, mm in variants:
            t0 = time.process_time()
            mm.simulate(t_eval=GRID)
            ts[key].append(time.process_time() - t0)
    a, b, c = (float(np.median(ts[k])) for k in ts)
    folded_dae = folded.simulator.dae_function
    print(f"  experiment (CPU, median of 15 interleaved runs): cedecouple {a * 1e3:.2f} ms, parameter-only "
          f"values not hoisted {b * 1e3:.2f} ms, parameters folded into the DAE ({folded_dae.n_instructions()} "
          f"instructions, {hoisted_dae(folded_dae, model.P.numel() + model.E.numel())[0].n_instructions()} with "
          f"the event times' values hoisted) {c * 1e3:.2f} ms")
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(5):
        model.simulate(t_eval=GRID)
    prof.disable()
    print("  cProfile of 5 cedecouple runs, by internal time:")
    pstats.Stats(prof).sort_stats("tottime").print_stats(6)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    ap.add_argument("--profile", action="store_true", help="profile cedecouple's runs")
    ap.add_argument("--lsoda-full", action="store_true",
                    help="let LSODA finish the hydraulic model (about 10 minutes)")
    ap.add_argument("--models", default=",".join(KINDS), help="hydraulic,bistable")
    ap.add_argument("--no-scipy", action="store_true", help="leave the scipy baselines out")
    ap.add_argument("--file-only", action="store_true",
                    help="only the YAML models with their file settings (no agreement table)")
    a = ap.parse_args(argv)
    reps_fast, reps_slow = (9, 3) if a.quick else (31, 7)
    budget = None if a.lsoda_full else (300_000 if a.quick else 1_000_000)
    import casadi
    import scipy
    print(f"simulation speed: t_end {T_END} s, output every {DT_OUT * 1e3:g} ms ({len(GRID)} points), "
          f"rtol {RTOL:g}, atol {ATOL:g}; scipy max_step {SCIPY_MAX_STEP:g} s; "
          f"Python {sys.version.split()[0]}, CasADi {casadi.__version__}, scipy {scipy.__version__}, "
          f"nproc {os.cpu_count()}, load {load()}")
    for kind in a.models.split(","):
        if not a.file_only:
            model, impls, sp = implementations(kind, budget, scipy=not a.no_scipy)
            ok, failed = agreement(kind, model, impls, sp, budget, scipy=not a.no_scipy)
            timing(kind, impls, ok, failed, reps_fast, reps_slow)
        file_settings(kind, reps_fast)
        if a.profile:
            profile(kind)
    print(f"\nload at the end {load()}")


if __name__ == "__main__":
    main()
