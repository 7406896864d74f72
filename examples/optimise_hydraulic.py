"""A robust orifice radius and gas preload for the hydraulic end-effector.

Four scenarios share the design: the small object and the fixed obstacle, each with a
70 ms and a 10 ms reaction dead time. The objective is the mean, over the four, of the
largest force pushing the robot back; the force pulling it forward (the forward-stop
impact) is bounded by 40 N in every scenario. Both are smooth Kreisselmeier-Steinhauser
maxima (sharpness 5/N: within ln(N)/5 ~ 1.5 N of the sampled max), so IPOPT sees
differentiable functions. The scenarios are integrated at rtol 1e-10: the forward-stop
impact is a sharp spike, and at the models' default 1e-8 its sampled values carry enough
integration noise to make IPOPT wander (measured: 25 iterations without converging,
against 14 to convergence at 1e-10).

Why the mean and not the worst case: the worst scenario is the fixed obstacle with 70 ms,
where the gripper bottoms on its back end-stop whatever the orifice and the preload (the
robot travels about 35 mm after the impact, the stroke is 23 mm: see
docs/paper-reproduction.md, claim 16). Its force hardly depends on the design, so a
worst-case objective is flat; set WORST_CASE = True (or use ``cedecouple optimize
--worst-case``) to see it. Gradients are
exact (forward AD through the simulations and the sensor events). Writes the optimum as
JSON and a before/after plot of the force on the flange.

    python examples/optimise_hydraulic.py [OUT_DIR]       # default: optimise_hydraulic/
"""

from __future__ import annotations

import json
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
    "push_ks": {"ks_max": "push_force", "sharpness": 5.0},      # max push force [N], within 1.5 N
    "pull_ks": {"ks_max": "flange_force", "sharpness": 5.0},    # max pull force [N], within 1.5 N
}
PULL_LIMIT = 40.0  # N: no design may pull the robot harder than the paper's design does
WORST_CASE = False  # False: the mean over the scenarios; True: the worst one


def scenarios():
    out = []
    for name in ("hydraulic_small_object", "hydraulic_fixed_obstacle"):
        system = cedecouple.load(PAPER / f"{name}.yaml")
        model = system.compile()
        for dt in (0.07, 0.01):
            out.append(Scenario(model, {"dead_time": dt}, simulation_options(system, rtol=1e-10, atol=1e-12),
                                name=f"{name} DT={dt * 1e3:.0f}ms", metrics=METRICS))
    return out


def main(out="optimise_hydraulic"):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sc = scenarios()
    res = optimize(sc, vary={"orifice_radius": (0.002, 0.012), "gas_preload": (500.0, 4e5)},
                   minimize="push_ks", subject_to=[f"pull_ks <= {PULL_LIMIT}"], max_iter=25,
                   worst_case=WORST_CASE)
    print(res.report())
    (out / "optimum.json").write_text(json.dumps(res.to_dict(), indent=2, default=float))
    fig, axes = plt.subplots(len(sc), 1, figsize=(8, 2.4 * len(sc)))
    for ax, s in zip(axes, sc):
        for label, design in (("initial", res.initial), ("optimum", res.optimum)):
            r = s.model.simulate(params={**s.params, **design}, **s.options)
            t0 = r.events["effector.sensor.fired"] or 0.0
            keep = r.t >= t0 - 0.02
            ax.plot(r.t[keep], r["push_force"][keep], label=f"{label}: max {r['push_force'].max():.1f} N")
        ax.set_title(s.name, fontsize=9)
        ax.set_ylabel("push force [N]")
        ax.grid(True, alpha=0.4)
        ax.legend(fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(out / "flange_force_before_after.png", dpi=110)
    print(f"wrote {out / 'optimum.json'} and {out / 'flange_force_before_after.png'}")


if __name__ == "__main__":
    main(*sys.argv[1:])
