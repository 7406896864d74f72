"""Cost of metrics plus their gradients (forward AD) relative to one simulation.

On the paper's small-object models (dead time 70 ms, t_end 0.55 s, output every 1 ms,
rtol 1e-8, atol 1e-10), ``Model.sensitivities`` computes ad-hoc metrics and their
gradient with respect to 2 and to 5 free parameters: one numeric run fixes the plan, the
run is replayed as a CasADi MX graph and differentiated in forward mode through the
CVODES sensitivity equations and the event times. The table gives the median time of a
call, split into its numeric simulation and the rest (graph, AD, evaluation), and its
ratio to the median time of one plain simulation. For reference, a central-difference
gradient needs 2 n + 1 simulations (ratio 5 for n = 2, 11 for n = 5); its values are
shown beside the AD gradient of one metric as a check.

Usage::

    python benchmarks/sensitivity_cost.py          # 5 calls per case (~1-2 min)
    python benchmarks/sensitivity_cost.py --quick  # 2 calls per case, hydraulic only
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from paper_models import cedecouple_model  # noqa: E402

SIM = dict(t_end=0.55, n_out=551, rtol=1e-8, atol=1e-10)

CASES = {
    "hydraulic": dict(
        metrics={"vfinal": {"final": "object.v"},
                 "peak_gas": {"max": "effector.gas.port.p"},
                 "t_det": {"event": "effector.sensor.fired"},
                 "min_flange_force": {"min": "robot.mass.flange_b.f"}},
        wrt={2: ["effector.orifice_radius", "effector.gas_preload"],
             5: ["effector.orifice_radius", "effector.gas_preload", "dead_time",
                 "robot.k_r.c", "object.m"]}),
    "bistable": dict(
        metrics={"vfinal": {"final": "object.v"},
                 "max_stroke": {"min": "effector.stroke.s_rel.u"},
                 "t_det": {"event": "effector.sensor.fired"},
                 "min_flange_force": {"min": "robot.mass.flange_b.f"}},
        wrt={2: ["effector.chevron.k_b", "effector.friction.mu"],
             5: ["effector.chevron.k_b", "effector.friction.mu", "dead_time",
                 "robot.k_r.c", "object.m"]}),
}
CHECK = "t_det"   # the metric whose gradient is compared with central differences


def median_time(fn, n):
    ts, out = [], None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


TIGHT = dict(SIM, rtol=1e-11, atol=1e-13)


def central_difference(model, metric_spec, name, rel=1e-4):
    """Central difference at tight tolerances (rtol 1e-11): with rtol 1e-8 the metric's
    integration error (~1e-9 s on t_det) swamps a small step's difference."""
    from cedecouple.analysis.metrics import evaluate_metrics
    p0 = model.defaults[name]
    h = rel * max(abs(p0), 1e-3)
    vals = []
    for s in (+1, -1):
        r = model.simulate(params={name: p0 + s * h}, **TIGHT)
        vals.append(evaluate_metrics(r, {CHECK: ("", metric_spec)})[CHECK])
    return (vals[0] - vals[1]) / (2 * h)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    n_rep, n_sim = (2, 5) if a.quick else (5, 15)
    kinds = ["hydraulic"] if a.quick else list(CASES)
    print(f"sensitivity cost: t_end {SIM['t_end']} s, {SIM['n_out']} output points, rtol {SIM['rtol']:g}, "
          f"atol {SIM['atol']:g}; medians of {n_rep} sensitivity calls and {n_sim} simulations; nproc "
          f"{os.cpu_count()}, load {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    rows, checks = [], []
    for kind in kinds:
        case = CASES[kind]
        model = cedecouple_model(kind)
        model.simulate(**SIM)
        t_sim, _ = median_time(lambda: model.simulate(**SIM), n_sim)
        for n, wrt in case["wrt"].items():
            model.sensitivities(case["metrics"], wrt, **SIM)  # warm-up: integrators, caches
            # split: how much of a call is its own numeric simulation
            inner = []
            orig = model.simulate

            def timed_simulate(*args, **kw):
                t0 = time.perf_counter()
                r = orig(*args, **kw)
                inner.append(time.perf_counter() - t0)
                return r
            model.simulate = timed_simulate
            # and how much goes to replaying the plan as a graph and to the AD construction
            import casadi as ca
            from cedecouple.analysis import sensitivity as sm
            parts = {"graph": [], "jtimes": []}
            orig_graph, orig_jtimes = sm.build_graph, ca.jtimes

            def timed(fn, key):
                def wrapper(*args, **kw):
                    t0 = time.perf_counter()
                    out = fn(*args, **kw)
                    parts[key].append(time.perf_counter() - t0)
                    return out
                return wrapper
            sm.build_graph, ca.jtimes = timed(orig_graph, "graph"), timed(orig_jtimes, "jtimes")
            try:
                t_sens, S = median_time(lambda: model.sensitivities(case["metrics"], wrt, **SIM), n_rep)
            finally:
                del model.simulate
                sm.build_graph, ca.jtimes = orig_graph, orig_jtimes
            t_inner = float(np.median(inner))
            t_graph = float(np.sum(parts["graph"]) / n_rep)
            t_jt = float(np.sum(parts["jtimes"]) / n_rep)
            rows.append((kind, n, len(case["metrics"]), t_sim, t_sens, t_inner, t_graph, t_jt))
            if n == max(case["wrt"]):
                St = model.sensitivities({CHECK: case["metrics"][CHECK]}, wrt, **TIGHT)
                for p in wrt:
                    fd = central_difference(model, case["metrics"][CHECK], p)
                    checks.append((kind, p, S.gradient[CHECK][p], St.gradient[CHECK][p], fd))
    print()
    head = (f"{'model':<10} {'params':>6} {'metrics':>7} {'1 sim [ms]':>11} {'values+gradient [ms]':>21} "
            f"{'ratio to 1 sim':>15} {'central diff. ratio':>20} | {'its sim':>8} {'graph':>7} "
            f"{'jtimes':>7} {'build+eval':>10} [ms]")
    print(head)
    print("-" * len(head))
    for kind, n, nm, ts, tg, ti, tgr, tj in rows:
        print(f"{kind:<10} {n:>6} {nm:>7} {ts * 1e3:>11.1f} {tg * 1e3:>21.1f} {tg / ts:>15.1f} "
              f"{2 * n + 1:>20} | {ti * 1e3:>8.1f} {tgr * 1e3:>7.1f} {tj * 1e3:>7.1f} "
              f"{(tg - ti - tgr - tj) * 1e3:>10.1f}")
    print("its sim: the numeric run inside the call; graph: the plan replayed as an MX graph "
          "(with one numeric slope per event/switch); jtimes: forward-mode AD of that graph; "
          "build+eval: the gradient Function built and evaluated (CVODES with forward sensitivities)")
    print(f"\ncheck: d {CHECK} / d p by forward AD (at rtol 1e-8 as timed, and at rtol 1e-11) against "
          "central differences (rtol 1e-11, relative step 1e-4)")
    for kind, p, ad, adt, fd in checks:
        rd = lambda v: abs(v - fd) / max(abs(fd), 1e-300)  # noqa: E731
        print(f"  {kind:<10} {p:<26} AD {ad:+.6e} ({rd(ad):.0e})  AD tight {adt:+.6e} ({rd(adt):.0e})  "
              f"FD {fd:+.6e}")


if __name__ == "__main__":
    main()
