"""What the stall of a kinked ks stretch costs: values and gradient of a ks metric by
tangents, the first call on a fresh model and repeated calls, and each stretch's
controlled integration (its steps and time, or the stall: CV_TOO_MUCH_WORK after
``STALL_STEPS``, after which the stretch takes the fallback and is remembered).

The default is the test's case (``tests/test_smooth_max.py``): the bi-stable small object,
``{ks_max: pull_force_nonneg, sharpness: 2}``, the file's settings (rtol 1e-8).

Usage::

    python benchmarks/kinked_ks_cost.py                       # wrt dead_time, 3 rounds
    python benchmarks/kinked_ks_cost.py --wrt all --rounds 2  # every free parameter
    python benchmarks/kinked_ks_cost.py --file hydraulic_small_object --of push_force --sharpness 0.5
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT)]

from cedecouple.analysis import tangent_integrators  # noqa: E402
from cedecouple.io.yamlio import load, simulation_options  # noqa: E402

ATTEMPTS: list[tuple[int | None, float]] = []  # (steps or None: stalled, seconds)


def _counted_exp():
    """Integrators.exp whose controlled integrators record each call's steps and time."""
    exp = tangent_integrators.Integrators.exp

    def counted(self, integrand, settings, n, active, controlled=True):
        F = exp(self, integrand, settings, n, active, controlled)
        if not controlled:
            return F

        def call(**args):
            t0 = time.perf_counter()
            try:
                r = F(**args)
            except RuntimeError:
                ATTEMPTS.append((None, time.perf_counter() - t0))
                raise
            ATTEMPTS.append((int(F.stats()["nsteps"]), time.perf_counter() - t0))
            return r
        return call
    return counted


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default="bistable_small_object", help="a file of models/paper")
    ap.add_argument("--of", default="pull_force_nonneg", help="the variable of ks_max")
    ap.add_argument("--sharpness", type=float, default=2.0)
    ap.add_argument("--wrt", default="dead_time", help="parameter names, comma-separated, or 'all'")
    ap.add_argument("--rtol", type=float, default=None, help="default: the file's (atol rtol/100)")
    ap.add_argument("--rounds", type=int, default=3, help="fresh models, each called 3 times")
    a = ap.parse_args()
    tangent_integrators.Integrators.exp = _counted_exp()
    metrics = {"ks": {"ks_max": a.of, "sharpness": a.sharpness}}
    wrt = None if a.wrt == "all" else a.wrt.split(",")
    print(f"{a.file}: {metrics['ks']}, wrt {a.wrt}; load {os.getloadavg()[0]:.2f}")
    for rnd in range(a.rounds):
        system = load(ROOT / "models" / "paper" / f"{a.file}.yaml")
        model, settings = system.compile(), simulation_options(system)
        if a.rtol is not None:
            settings = dict(settings, rtol=a.rtol, atol=a.rtol / 100)
        model.simulate(metrics=metrics, **settings)  # the run's integrators built
        calls = []
        for k in range(3):
            ATTEMPTS.clear()
            c0, t0 = time.process_time(), time.perf_counter()
            S = model.sensitivities(wrt=wrt, metrics=metrics, **settings)
            calls.append(f"{time.perf_counter() - t0:.3f}/{time.process_time() - c0:.3f}")
            if rnd == 0:
                stretches = ", ".join("stall %.3f s" % t if n is None else f"{n} steps {t:.3f} s"
                                      for n, t in ATTEMPTS)
                print(f"  call {k + 1}: controlled stretches: {stretches or 'none (all remembered)'}")
        print(f"round {rnd + 1}: wall/CPU s, first call then repeated: {'  '.join(calls)}"
              f"  (gradient of {len(S.gradient['ks'])} parameters)")


if __name__ == "__main__":
    main()
