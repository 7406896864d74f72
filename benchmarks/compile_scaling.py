"""Compile-time scaling of cedecouple on chains of N elements.

The default family is the mass-spring chain: a wall, then N (spring, mass) pairs in
series, the last mass free. For each N the script builds the system, flattens it,
compiles it (alias elimination, matching, BLT, symbolic solve, CasADi function
generation) and prints the wall-clock times (best of ``--repeat`` runs) and the number
of states, which is checked against the expected count.

Other families stress other compiler paths: ``maxwell`` (wall, then N spring - damper -
mass triples: every massless node's position becomes a state), ``rigid`` (a force
pushing N masses in direct contact: they merge into one body, 2 states) and ``rods``
(a spring, then N masses joined by N - 1 rods: index reduction leaves 2 states).

Usage::

    python benchmarks/compile_scaling.py                 # N = 10, 100, 300, 1000, 2000
    python benchmarks/compile_scaling.py 10 100          # chosen sizes
    python benchmarks/compile_scaling.py --repeat 3      # best of three runs
    python benchmarks/compile_scaling.py --family maxwell 10 100 1000
    python benchmarks/compile_scaling.py --profile 1000  # cProfile of one compile
"""

from __future__ import annotations

import cProfile
import pstats
import sys
import time

from cedecouple import System
from cedecouple.compiler.pipeline import compile_flat
from cedecouple.library import Damper, Fixed, Force, Mass, Rod, Spring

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


def maxwell_chain(n: int) -> System:
    """Wall - (spring - node - damper - mass) x N: N massless nodes."""
    s = System(f"maxwell{n}")
    s.add("wall", Fixed())
    prev = "wall.flange"
    for i in range(1, n + 1):
        s.add(f"spring{i}", Spring(c=100.0 + i))
        s.add(f"damper{i}", Damper(d=1.0 + 0.01 * i))
        s.add(f"mass{i}", Mass(m=1.0))
        s.connect(prev, f"spring{i}.flange_a")
        s.connect(f"spring{i}.flange_b", f"damper{i}.flange_a")
        s.connect(f"damper{i}.flange_b", f"mass{i}.flange_a")
        prev = f"mass{i}.flange_b"
    return s


def rigid_body(n: int) -> System:
    """A force pushing N masses in direct contact."""
    s = System(f"rigid{n}")
    s.add("push", Force(F=1.0))
    prev = "push.flange"
    for i in range(1, n + 1):
        s.add(f"mass{i}", Mass(m=1.0, L=0.1, s0=0.1 * i))
        s.connect(prev, f"mass{i}.flange_a")
        prev = f"mass{i}.flange_b"
    return s


def rod_chain(n: int) -> System:
    """Wall - spring - mass1 = rod = mass2 = ... = massN (a higher-index model)."""
    s = System(f"rods{n}")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=100.0))
    s.connect("wall.flange", "spring.flange_a")
    prev = "spring.flange_b"
    for i in range(1, n + 1):
        s.add(f"mass{i}", Mass(m=1.0, s0=0.1 * (i - 1)))
        s.connect(prev, f"mass{i}.flange_a")
        if i < n:
            s.add(f"rod{i}", Rod(L=0.1))
            s.connect(f"mass{i}.flange_b", f"rod{i}.flange_a")
            prev = f"rod{i}.flange_b"
    return s


#: family -> (builder, expected number of states for size n)
FAMILIES = {
    "chain": (chain, lambda n: 2 * n),
    "maxwell": (maxwell_chain, lambda n: 3 * n),
    "rigid": (rigid_body, lambda n: 2),
    "rods": (rod_chain, lambda n: 2),
}


def measure(n: int, family: str = "chain", repeat: int = 1) -> tuple[float, float, float, int]:
    """Best (build, flatten, compile) seconds over ``repeat`` runs, and the state count."""
    builder, expected = FAMILIES[family]
    best = [float("inf")] * 3
    for _ in range(repeat):
        t0 = time.perf_counter()
        system = builder(n)
        t1 = time.perf_counter()
        fm = system.flatten()
        t2 = time.perf_counter()
        model = compile_flat(fm)
        t3 = time.perf_counter()
        best = [min(b, t) for b, t in zip(best, (t1 - t0, t2 - t1, t3 - t2))]
        if model.n_states != expected(n):
            raise SystemExit(f"{family} of {n}: expected {expected(n)} states, got {model.n_states}")
    return best[0], best[1], best[2], model.n_states


def main(argv: list[str]) -> None:
    family, repeat, profile, sizes = "chain", 1, False, []
    args = list(argv)
    while args:
        a = args.pop(0)
        if a in ("-h", "--help"):
            print(__doc__)
            return
        if a == "--family":
            family = args.pop(0)
            if family not in FAMILIES:
                raise SystemExit(f"unknown family '{family}'; choose from {', '.join(FAMILIES)}")
        elif a == "--repeat":
            repeat = int(args.pop(0))
        elif a == "--profile":
            profile = True
        else:
            sizes.append(int(a))
    if profile:
        n = sizes[0] if sizes else 1000
        fm = FAMILIES[family][0](n).flatten()
        prof = cProfile.Profile()
        prof.enable()
        compile_flat(fm)
        prof.disable()
        pstats.Stats(prof).sort_stats("cumulative").print_stats(30)
        return
    sizes = sizes or list(SIZES)
    print(f"# {family}, best of {repeat}")
    print(f"{'N':>6} {'build [s]':>10} {'flatten [s]':>12} {'compile [s]':>12} {'total [s]':>10} {'states':>7}")
    for n in sizes:
        b, f, c, nx = measure(n, family, repeat)
        print(f"{n:>6} {b:>10.3f} {f:>12.3f} {c:>12.3f} {f + c:>10.3f} {nx:>7}", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
