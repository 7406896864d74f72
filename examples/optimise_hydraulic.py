"""A robust orifice radius and gas preload for the hydraulic end-effector.

Four scenarios share the design: the small object and the fixed obstacle, each with a
70 ms and a 10 ms reaction dead time. The objective is the mean, over the four, of the
largest force pushing the robot back; the force pulling it forward (the forward-stop
impact, a spike shorter than a millisecond) may not exceed PULL_LIMIT = 57 N in any
scenario, which is what the paper's design (8 mm, 1 kPa) pulls with at 70 ms (57.03 N).

Both are located maxima of the continuous trajectory (``{max: ...}``), not maxima of the
output samples: they do not depend on the output grid, and a design that meets the
constraint here meets it on a run with output every 10 us (tests/test_optimise_example.py
checks the optimum that way). Their gradients are exact (the envelope theorem: the
parameter derivative of the force at the located peak, by forward AD through the
simulations and the sensor events); a max is differentiable as long as the same peak
stays the largest, which holds along this optimisation (the pull peak is the first
forward-stop impact throughout). It is not smooth, though: at 500 Pa that impact comes
2.6 ms earlier between 8.875 and 8.925 mm and the pull's slope in the radius then
quadruples. The smooth ``ks_max`` would not do for the constraint: it lies below the max
(by up to ln(T/w)/rho for a peak of width w in a run of length T), so ``ks_max <= 57``
does not bound the peak.

SOLVER = "sqp" hands the problem to CasADi's SQP method (``sqpmethod``, L-BFGS, the
active-set QP solver qrqp) rather than IPOPT's interior point: the optimum lies on the
pull constraint and on the preload's lower bound, which an active-set method steps onto,
while IPOPT's barrier approaches them over many iterations, and IPOPT's first steps
overshoot the kink into designs that pull harder than the limit, where a restoration
phase brings it back. From the initial design SQP takes 10 iterations and 15 evaluations
(each a simulation with sensitivities of every scenario) to the optimum; from three
other starts (5 mm / 20 kPa, 11 mm / 600 Pa, 3 mm / 100 kPa) 26, 10 and 10 evaluations,
to the same optimum to 1e-9. IPOPT, from the same four starts: 48 (its 40 iterations
spent, at 27.09 N), 47, 9 and 45. IPOPT's path follows the metrics' last bits: it took
29 evaluations from the initial design until the start took Newton's last step, which
moved the metrics by up to 3e-7 (docs/performance.md). SQP stops at a trial design that
does not simulate, where IPOPT backtracks from it (docs/analysis.md): here SQP's trial
designs all simulate (one of IPOPT's 48, inside the bounds, did not). The scenarios are integrated at RTOL = 1e-10: gradients to
about 1e-5 relative. At 1e-9 SQP took 10-18 evaluations and went from 5 mm / 20 kPa to
another local optimum (29.75 N); at 1e-8, 15-23 evaluations, to the optimum within
8e-7 (IPOPT does not converge within MAX_ITER there). WORKERS = 2 simulates the four
scenarios of each design point on two processes (the same iterates, bitwise).

Why the mean and not the worst case: the worst scenario is the fixed obstacle with 70 ms,
where the gripper bottoms on its back end-stop whatever the orifice and the preload (the
robot travels about 35 mm after the impact, the stroke is 23 mm: see
docs/paper-reproduction.md, claim 16). Its force hardly depends on the design, so a
worst-case objective is flat; set WORST_CASE = True (or use ``cedecouple optimize
--worst-case``) to see it. Writes the optimum as JSON and a before/after plot of the force
on the flange, and a plot of the iterations.

Result (measured): SQP converges in 10 iterations (15 evaluations) in 8.4 s with 2
workers and 11.8 s in one process on a machine where a plain round of the four scenarios
with the example's metrics takes 0.51 s (IPOPT: its 40 iterations, 48 evaluations, not
converged, 24.1 and 44.6 s in the same run; docs/performance.md). It converges to
an orifice radius of 9.09 mm and the smallest allowed preload, 500 Pa. The mean push peak falls from 28.79 N to 25.49 N (small object
16.75 -> 11.83 N with either dead time, obstacle 78.38 -> 76.15 N with 70 ms and
3.28 -> 2.17 N with 10 ms); the pull constraint is active in the small-object 70 ms
scenario (57.00 N). Simulated again with output every 10 us at rtol 1e-11, the optimum
pulls with 57.000 N and pushes with the same forces to 1e-6. It is a local optimum;
``optimize(..., starts=6)`` solves from the initial design and five more spread over the
bounds: with SQP all six end at this one, 25.49 N (11 to 31
evaluations each, 63 s with 2 workers on a busy machine). With IPOPT they ended at three
local optima, 25.49 N (starts 1 and 6), 27.27 N (8.43 mm / 733 Pa, where the pull limit
binds in both small-object scenarios; the straight way from there to 9.09 mm / 500 Pa
passes designs that pull with up to 58.8 N: the feasible set is not convex) and 29.75 N
(7.85 mm / 1.35 kPa; measured before the start took Newton's last step).

    python examples/optimise_hydraulic.py [OUT_DIR]       # default: optimise_hydraulic/
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import cedecouple  # noqa: E402
from cedecouple.analysis.optimize import Scenario, optimize  # noqa: E402
from cedecouple.io.yamlio import simulation_options  # noqa: E402

PAPER = Path(__file__).resolve().parent.parent / "models" / "paper"
METRICS = {
    "peak_push": {"max": "push_force"},     # largest force pushing the robot back [N]
    "peak_pull": {"max": "flange_force"},   # largest force pulling it forward [N]
}
PULL_LIMIT = 57.0  # N: no design may pull the robot harder than the paper's design does
WORST_CASE = False  # False: the mean over the scenarios; True: the worst one
VARY = {"orifice_radius": (0.002, 0.012), "gas_preload": (500.0, 4e5)}  # bounds [m], [Pa]
MAX_ITER = 40
RTOL = 1e-10  # gradients to ~1e-5 relative: the solvers' paths to the optimum need them (see above)
SOLVER = "sqp"  # CasADi's sqpmethod: 15 evaluations here; IPOPT spends its 40 iterations (see above)
WORKERS = 2  # the scenarios of each design point on 2 forked processes (the same result as 1)


def scenarios():
    out = []
    for name in ("hydraulic_small_object", "hydraulic_fixed_obstacle"):
        system = cedecouple.load(PAPER / f"{name}.yaml")
        model = system.compile()
        for dt in (0.07, 0.01):
            out.append(Scenario(model, {"dead_time": dt}, simulation_options(system, rtol=RTOL, atol=RTOL / 100),
                                name=f"{name} DT={dt * 1e3:.0f}ms", metrics=METRICS))
    return out


def solve(sc):
    """The optimisation over the scenarios ``sc``: an OptimizationResult."""
    return optimize(sc, vary=VARY, minimize="peak_push", subject_to=[f"peak_pull <= {PULL_LIMIT}"],
                    max_iter=MAX_ITER, worst_case=WORST_CASE, workers=WORKERS, solver=SOLVER)


def main(out="optimise_hydraulic"):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sc = scenarios()
    res = solve(sc)
    print(res.report())
    res.write(out / "optimum.json")
    res.plot(out / "iterations.png")  # objective, pull violation, radius and preload per iteration
    fig, axes = plt.subplots(len(sc), 1, figsize=(8, 2.4 * len(sc)))
    for ax, s in zip(axes, sc):
        for label, design in (("initial", res.initial), ("optimum", res.optimum)):
            r = s.model.simulate(params={**s.params, **design}, metrics=METRICS, **s.options)
            t0 = r.events["effector.sensor.fired"] or 0.0
            keep = r.t >= t0 - 0.02
            ax.plot(r.t[keep], r["push_force"][keep], label=f"{label}: max {r.metrics['peak_push']:.1f} N")
        ax.set_title(s.name, fontsize=9)
        ax.set_ylabel("push force [N]")
        ax.grid(True, alpha=0.4)
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(out / "flange_force_before_after.png", dpi=110)
    print(f"wrote {out / 'optimum.json'}, {out / 'iterations.png'} and {out / 'flange_force_before_after.png'}")


if __name__ == "__main__":
    main(*sys.argv[1:])
