"""Reproduce the paper's eight simulations (Figures 4 to 12) and tabulate all metrics.

Both end-effectors, both scenarios, dead times 70 ms and 10 ms, from the YAML models in
models/paper/. Each model is compiled once and simulated for both dead times (the dead
time is a symbolic parameter). Writes one PNG per paper figure and a table of metrics
(Markdown and CSV) into the output folder.

    python examples/reproduce_paper.py [OUT_DIR]        # default: paper_figures/
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import cedecouple  # noqa: E402
from cedecouple.io.yamlio import simulation_options  # noqa: E402

MODELS = Path(__file__).resolve().parent.parent / "models" / "paper"

#: paper figure -> (model file, dead time [s], what the figure shows)
FIGURES = {
    4: ("hydraulic_small_object", 0.07, "velocities and flange force"),
    5: ("hydraulic_small_object", 0.07, "gas pressure"),
    6: ("bistable_small_object", 0.07, "velocities and flange force"),
    7: ("hydraulic_small_object", 0.01, "velocities and flange force"),
    8: ("bistable_small_object", 0.01, "velocities and flange force"),
    9: ("hydraulic_fixed_obstacle", 0.07, "velocities and flange force"),
    10: ("bistable_fixed_obstacle", 0.07, "velocities and flange force"),
    11: ("hydraulic_fixed_obstacle", 0.01, "velocities and flange force"),
    12: ("bistable_fixed_obstacle", 0.01, "velocities and flange force"),
}

VELOCITIES = [("commanded_velocity", "commanded slider", "0.4"), ("flange_velocity", "robot flange", "C0"),
              ("gripper_velocity", "end-effector", "C1"), ("object_velocity", "object", "C3")]


def run_all():
    """{(model name, dead time): Result} for the eight simulations."""
    results = {}
    for name in sorted({f for f, _, _ in FIGURES.values()}):
        system = cedecouple.load(MODELS / f"{name}.yaml")
        model = system.compile()
        for dt in (0.07, 0.01):
            results[(name, dt)] = model.simulate(params={"dead_time": dt}, **simulation_options(system))
    return results


def _window(r):
    """The interesting part of the run: from 50 ms before the impact to the end."""
    t0 = r.events["effector.sensor.fired"]
    return (max(0.0, t0 - 0.05) if t0 is not None else 0.0), r.t[-1]


def figure(number, r, out: Path) -> Path:
    name, dt, what = FIGURES[number]
    lo, hi = _window(r)
    title = f"Fig. {number}: {name.replace('_', ' ')}, DT = {dt * 1e3:.0f} ms"
    if what == "gas pressure":
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(r.t, r["gas_pressure"] / 1e3)
        ax.set_ylabel("gas pressure [kPa]")
        axes = [ax]
    else:
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
        for key, label, color in VELOCITIES:
            if key in r:
                axes[0].plot(r.t, r[key], label=label, color=color, lw=1.2)
        axes[0].set_ylabel("velocity [m/s]")
        axes[0].legend(fontsize=8, loc="best")
        axes[1].plot(r.t, r["push_force"], color="C2", lw=1.0)
        axes[1].set_ylabel("force on flange [N]\n(positive pushes the robot)")
    for ax in axes:
        ax.set_xlim(lo, hi)
        ax.grid(True, alpha=0.4)
        te = r.events["effector.sensor.fired"]
        if te is not None:
            ax.axvline(te, color="0.5", ls=":", lw=0.8)
            ax.axvline(te + dt, color="0.5", ls="--", lw=0.8)
    axes[0].set_title(title, fontsize=10)
    axes[-1].set_xlabel("time [s]  (dotted: detection, dashed: braking starts)")
    fig.tight_layout()
    path = out / f"fig{number:02d}_{name}_{int(dt * 1e3)}ms{'_pressure' if number == 5 else ''}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


METRICS = ["detection_time", "peak_push_force", "peak_pull_force", "max_stroke",
           "object_final_velocity", "peak_gas_pressure", "min_slider_x"]


def table(results) -> list[dict]:
    rows = []
    for (name, dt), r in sorted(results.items(), key=lambda kv: (kv[0][0], -kv[0][1])):
        rows.append({"model": name, "dead_time_ms": round(dt * 1e3), **{m: r.metrics.get(m) for m in METRICS}})
    return rows


def write_table(rows, out: Path) -> str:
    with open(out / "metrics.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    fmt = {"detection_time": ("t_det [s]", "{:.4f}"), "peak_push_force": ("push [N]", "{:.1f}"),
           "peak_pull_force": ("pull [N]", "{:.1f}"), "max_stroke": ("stroke [mm]", "{:.2f}"),
           "object_final_velocity": ("v_obj [m/s]", "{:.3f}"), "peak_gas_pressure": ("p_gas [kPa]", "{:.3f}"),
           "min_slider_x": ("min x [mm]", "{:.2f}")}
    scale = {"max_stroke": 1e3, "peak_gas_pressure": 1e-3, "min_slider_x": 1e3}
    head = "| model | DT [ms] | " + " | ".join(fmt[m][0] for m in METRICS) + " |"
    lines = [head, "|" + "---|" * (len(METRICS) + 2)]
    for row in rows:
        cells = []
        for m in METRICS:
            v = row[m]
            cells.append("-" if v is None else fmt[m][1].format(v * scale.get(m, 1.0)))
        lines.append(f"| {row['model']} | {row['dead_time_ms']} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    (out / "metrics.md").write_text(text)
    return text


def main(out="paper_figures"):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    results = run_all()
    for number, (name, dt, _) in FIGURES.items():
        print(f"wrote {figure(number, results[(name, dt)], out)}")
    print(write_table(table(results), out))
    print(f"wrote {out / 'metrics.md'} and {out / 'metrics.csv'}")


if __name__ == "__main__":
    main(*sys.argv[1:])
