"""Compile-time scaling of cedecouple on mass-spring chains.

A wall, then N (spring, mass) pairs in series, the last mass free. For each N the script
builds the system, flattens it, compiles it (alias elimination, matching, BLT, symbolic
solve, CasADi function generation) and prints the wall-clock times and the state count
(which must be 2N).

Usage::

    python benchmarks/compile_scaling.py            # N = 10, 100, 300, 1000, 2000
    python benchmarks/compile_scaling.py 10 100     # chosen sizes
    python benchmarks/compile_scaling.py --profile 1000   # cProfile of one compile
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import time

from cedecouple import System
from cedecouple.compiler import compile_flat
from cedecouple.library import Fixed, Mass, Spring

SIZES = (10, 100, 300, 1000, 2000)


def chain(n: int) -> System:
    """Wall - spring1 - mass1 - spring2 - mass2 - ... - massN."""
    s = System(f"chain{n}")
    s.add("wall", Fixed())
    prev = "wall.flange"
    for i in range(1, n + 1):
        s.add(f"spring{i}", Spring(c=100.0 + i))
        s.add(f"mass{i}", Mass(m=1.0 + 0.01 * i, s0=0.001 * i))
        s.connect(prev, f"spring{i}.flange_a")
        s.connect(f"spring{i}.flange_b", f"mass{i}.flange_a")
        prev = f"mass{i}.flange_b"
    return s


def measure(n: int) -> tuple[float, float, float, int]:
    """(build, flatten, compile) seconds and the number of states for a chain of n."""
    t0 = time.perf_counter()
    system = chain(n)
    t1 = time.perf_counter()
    fm = system.flatten()
    t2 = time.perf_counter()
    model = compile_flat(fm)
    t3 = time.perf_counter()
    if model.n_states != 2 * n:
        raise SystemExit(f"chain of {n}: expected {2 * n} states, got {model.n_states}")
    return t1 - t0, t2 - t1, t3 - t2, model.n_states


def main(argv: list[str]) -> None:
    if argv and argv[0] == "--profile":
        n = int(argv[1]) if len(argv) > 1 else 1000
        fm = chain(n).flatten()
        prof = cProfile.Profile()
        prof.enable()
        compile_flat(fm)
        prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(30)
        return
    sizes = [int(a) for a in argv] or list(SIZES)
    print(f"{'N':>6} {'build [s]':>10} {'flatten [s]':>12} {'compile [s]':>12} {'total [s]':>10} {'states':>7}")
    for n in sizes:
        b, f, c, nx = measure(n)
        print(f"{n:>6} {b:>10.3f} {f:>12.3f} {c:>12.3f} {f + c:>10.3f} {nx:>7}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
