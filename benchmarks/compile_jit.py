"""Compile time of the four paper models with and without CasADi's JIT, and its break-even.

For each paper model (hydraulic / bi-stable effector x small object / fixed obstacle,
dead time 70 ms, output every 1 ms, rtol 1e-8, atol 1e-10) the script measures

* ``compile``: build the System, flatten and compile it (``System.compile()``);
* ``compile jit``: the same with ``compile(jit=True)``. Today that option JIT-compiles
  only ``Model.f_ode`` (used by ``Model.rhs``), not what the integrators evaluate: the
  integrators are built from the expression DAE, so a simulation runs exactly as without
  JIT and the JIT time is never paid back;
* ``first sim``: the first simulation of a compiled model (builds the Simulator and its
  CVODES integrators), and ``sim``: the median of the next ones;
* ``sim, JIT RHS``: the median simulation time when the integrators evaluate a
  right-hand side compiled to C: the Simulator's two DAE functions (the grid DAE and the
  time-scaled bridge DAE) are generated with ``ca.CodeGenerator`` together with their
  Jacobian and first forward/reverse derivatives, compiled with ``gcc -O2 -shared``,
  loaded with ``ca.external`` and handed to the integrators instead of the SX
  functions. ``JIT RHS cost`` is the time of generating and compiling them.
* ``break-even``: the number of simulations after which the JIT cost is paid back,
  cost / (sim - sim JIT RHS); "never" if the compiled RHS is not faster.

Usage::

    python benchmarks/compile_jit.py            # 5 compiles, 15 simulations per model (~1-2 min)
    python benchmarks/compile_jit.py --quick    # 2 compiles, 5 simulations (~30 s)
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import casadi as ca  # noqa: E402
from paper_models import KINDS, SCENARIOS, T_END, cedecouple_metrics, paper_system  # noqa: E402

RTOL, ATOL, DT_OUT = 1e-8, 1e-10, 1e-3


def grid_for(scenario):
    return np.linspace(0.0, T_END[scenario], int(round(T_END[scenario] / DT_OUT)) + 1)


def median(fn, n):
    ts = []
    out = None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


_BUILDS = [0]


def compiled_external(f: ca.Function, workdir: str) -> ca.Function:
    """``f`` generated as C with its Jacobian and first derivatives, compiled, loaded.

    Each build gets a file name of its own: the dynamic loader caches a library by path,
    so a second model's function written to the same file would load the first one."""
    name = f.name()
    _BUILDS[0] += 1
    lib = f"{name}_{_BUILDS[0]}"
    gen = ca.CodeGenerator(f"{lib}.c", {"with_header": False})
    gen.add(f)
    gen.add(f.jacobian())
    gen.add(f.forward(1))
    gen.add(f.reverse(1))
    cwd = os.getcwd()
    os.chdir(workdir)
    try:
        gen.generate()
        subprocess.check_call(["gcc", "-O2", "-fPIC", "-shared", f"{lib}.c", "-o", f"{lib}.so"])
    finally:
        os.chdir(cwd)
    return ca.external(name, os.path.join(workdir, f"{lib}.so"))


def jit_simulator(model, workdir):
    """A Simulator of ``model`` whose integrators evaluate compiled C right-hand sides."""
    from cedecouple.simulate.simulator import Simulator
    sim = Simulator(model)
    t0 = time.perf_counter()
    sim.dae_function = compiled_external(sim.dae_function, workdir)
    sim.bridge_function = compiled_external(sim.bridge_function, workdir)
    return sim, time.perf_counter() - t0


def measure(kind, scenario, n_compile, n_sim, workdir):
    grid = grid_for(scenario)
    t_compile, model = median(lambda: paper_system(kind, scenario).compile(), n_compile)
    t_compile_jit, model_jit = median(lambda: paper_system(kind, scenario).compile(jit=True), n_compile)

    def sim(m):
        return m.simulate(t_eval=grid, rtol=RTOL, atol=ATOL)
    t0 = time.perf_counter()
    r = sim(model)
    t_first = time.perf_counter() - t0
    sim(model_jit)
    # the JIT'd integrators: a model of its own, so that its simulator is not shared
    model_x = paper_system(kind, scenario).compile()
    model_x._simulator, t_jit_rhs = jit_simulator(model_x, workdir)
    rx = sim(model_x)
    # interleave the three variants
    ts = {"plain": [], "jit": [], "jitrhs": []}
    for _ in range(n_sim):
        for key, m in (("plain", model), ("jit", model_jit), ("jitrhs", model_x)):
            t0 = time.perf_counter()
            sim(m)
            ts[key].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in ts.items()}
    a, b = cedecouple_metrics(r, kind), cedecouple_metrics(rx, kind)
    dev = max(abs(a[k] - b[k]) / max(abs(a[k]), 1e-300) for k in a
              if a[k] is not None and np.isfinite(a[k]))
    return dict(states=model.n_states, compile=t_compile, compile_jit=t_compile_jit, first=t_first,
                sim=med["plain"], sim_jitmodel=med["jit"], sim_jitrhs=med["jitrhs"],
                jit_rhs_cost=t_jit_rhs, dev=dev,
                instr=model.simulator.dae_function.n_instructions())


def breakeven(cost, saving):
    return "never" if saving <= 0 else f"{cost / saving:,.0f}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args(argv)
    n_compile, n_sim = (2, 5) if a.quick else (5, 15)
    print(f"compile time and JIT: CasADi {ca.__version__}, gcc "
          f"{subprocess.run(['gcc', '-dumpfullversion'], capture_output=True, text=True).stdout.strip()}, "
          f"nproc {os.cpu_count()}, load {' '.join(f'{v:.2f}' for v in os.getloadavg())}; "
          f"medians of {n_compile} compiles and {n_sim} interleaved simulations")
    rows = []
    with tempfile.TemporaryDirectory(prefix="cedecouple_jit_") as workdir:
        for kind in KINDS:
            for scenario in SCENARIOS:
                rows.append((kind, scenario, measure(kind, scenario, n_compile, n_sim, workdir)))
                print(f"  measured {kind} / {scenario}", flush=True)
    print()
    head = (f"{'model':<26} {'states':>6} {'RHS ops':>7} {'compile [s]':>11} {'compile jit [s]':>15} "
            f"{'first sim [ms]':>14} {'sim [ms]':>9} {'sim, jit model [ms]':>19} "
            f"{'JIT RHS cost [s]':>16} {'sim, JIT RHS [ms]':>17} {'break-even':>10}")
    print(head)
    print("-" * len(head))
    for kind, scenario, m in rows:
        print(f"{kind + ' / ' + scenario:<26} {m['states']:>6} {m['instr']:>7} {m['compile']:>11.3f} "
              f"{m['compile_jit']:>15.3f} {m['first'] * 1e3:>14.1f} {m['sim'] * 1e3:>9.2f} "
              f"{m['sim_jitmodel'] * 1e3:>19.2f} {m['jit_rhs_cost']:>16.2f} {m['sim_jitrhs'] * 1e3:>17.2f} "
              f"{breakeven(m['jit_rhs_cost'], m['sim'] - m['sim_jitrhs']):>10}")
    print("\nbreak-even of compile(jit=True) as it is: never (its integrators do not use the JIT'd "
          "function; 'sim, jit model' equals 'sim' up to noise)")
    print("largest relative metric difference, JIT RHS vs SX RHS: "
          + ", ".join(f"{k[:1]}/{s.split('_')[0]} {m['dev']:.0e}" for k, s, m in rows))


if __name__ == "__main__":
    main()
