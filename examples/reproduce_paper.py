"""Reproduce the paper's eight simulations (Figures 4 to 12) and tabulate all metrics.

Both end-effectors, both scenarios, dead times 70 ms and 10 ms, from the YAML models in
models/paper/. Each model is compiled once and simulated for both dead times (the dead
time is a symbolic parameter). Writes one PNG per paper figure and a table of metrics
(Markdown and CSV) into the output folder. With ``--doc`` it rewrites instead the
generated tables of docs/paper-reproduction.md (the metrics and the verdict on every
claim of the paper, from examples/paper_claims.py); ``--doc --check`` only says whether
they are current (exit status 1 if not).

    python examples/reproduce_paper.py [OUT_DIR]        # default: paper_figures/
    python examples/reproduce_paper.py --doc [--check]  # docs/paper-reproduction.md
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import cedecouple  # noqa: E402
from cedecouple.analysis.metrics import metric_unit, parse_metrics  # noqa: E402
from cedecouple.io.yamlio import simulation_options  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))  # paper_claims.py, beside this file
import paper_claims  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT / "models" / "paper"
DOC = ROOT / "docs" / "paper-reproduction.md"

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


def run_all(**overrides):
    """{(model name, dead time): Result} for the eight simulations, with the files'
    settings (``overrides``: other simulation settings, e.g. ``dt=1e-4``). Each result
    carries ``metric_units`` (metric name -> unit)."""
    results = {}
    for name in sorted({f for f, _, _ in FIGURES.values()}):
        system = cedecouple.load(MODELS / f"{name}.yaml")
        model = system.compile()
        metrics = parse_metrics(model.flat.metrics)
        for dt in (0.07, 0.01):
            r = model.simulate(params={"dead_time": dt}, **simulation_options(system, **overrides))
            r.metric_units = {m: metric_unit(spec, r.units) for m, spec in metrics.items()}
            results[(name, dt)] = r
    return results


def _window(r):
    """The interesting part of the run: from 50 ms before the impact to the end."""
    t0 = r.events["effector.sensor.fired"]
    return (max(0.0, t0 - 0.05) if t0 is not None else 0.0), r.t[-1]


def figure(number, r, out: Path) -> Path:
    """Draw the paper's figure ``number`` from the run ``r`` into ``out``; its path."""
    name, dt, _ = FIGURES[number]
    fig = draw_figure(number, r)
    path = out / f"fig{number:02d}_{name}_{int(dt * 1e3)}ms{'_pressure' if number == 5 else ''}.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def draw_figure(number, r):
    """The matplotlib Figure of the paper's figure ``number``: velocities, force on the
    flange and stroke (or the gas pressure for Fig. 5), from 50 ms before the impact."""
    name, dt, what = FIGURES[number]
    lo, hi = _window(r)
    title = f"Fig. {number}: {name.replace('_', ' ')}, DT = {dt * 1e3:.0f} ms"
    if what == "gas pressure":
        fig, ax = plt.subplots(figsize=(7, 3.5))
        ax.plot(r.t, r["gas_pressure"] / 1e3)
        ax.set_ylabel("gas pressure [kPa]")
        axes = [ax]
    else:
        fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 8))
        for key, label, color in VELOCITIES:
            if key in r:
                axes[0].plot(r.t, r[key], label=label, color=color, lw=1.2)
        axes[0].set_ylabel("velocity [m/s]")
        axes[0].legend(fontsize=8, loc="best")
        axes[1].plot(r.t, r["push_force"], color="C2", lw=1.0)
        axes[1].set_ylabel("force on flange [N]\n(positive pushes the robot)")
        stroke_panel(axes[2], r)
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
    return fig


def stroke_panel(ax, r):
    """The gripper's push-back from its forward stop [mm], with the back stop's position."""
    ax.plot(r.t, r["stroke"] * 1e3, color="C4", lw=1.0)
    back = r.parameters.get("effector.back_stop.gap")
    if back is not None:
        ax.axhline(back * 1e3, color="C4", ls="--", lw=0.8, alpha=0.7)
        ax.annotate("back end-stop", (0.01, back * 1e3), xycoords=("axes fraction", "data"),
                    va="bottom", fontsize=8, color="C4")
        ax.set_ylim(top=back * 1e3 * 1.15)
    ax.set_ylabel("stroke [mm]\n(push-back)")


METRICS = ["detection_time", "peak_push_force", "peak_pull_force", "max_stroke",
           "object_final_velocity", "peak_gas_pressure", "min_slider_x"]
#: metric -> (column heading, format, factor to the heading's unit); other metrics of the
#: models get a column "name [SI unit]" with 4 significant digits
FORMATS = {"detection_time": ("t_det [s]", "{:.4f}", 1.0), "peak_push_force": ("push [N]", "{:.2f}", 1.0),
           "peak_pull_force": ("pull [N]", "{:.2f}", 1.0), "max_stroke": ("stroke [mm]", "{:.2f}", 1e3),
           "object_final_velocity": ("v_obj [m/s]", "{:.3f}", 1.0),
           "peak_gas_pressure": ("p_gas [kPa]", "{:.3f}", 1e-3), "min_slider_x": ("min x [mm]", "{:.2f}", 1e3),
           "impulse_on_robot": ("impulse [N.s]", "{:.4f}", 1.0), "orifice_energy": ("E_orifice [mJ]", "{:.2f}", 1e3)}


def columns(results) -> list[str]:
    """The table's metrics: :data:`METRICS`, then every other metric of the runs."""
    extra = [m for r in results.values() for m in r.metrics if m not in METRICS]
    return METRICS + list(dict.fromkeys(extra))


def column_format(metric, results) -> tuple[str, str, float]:
    if metric in FORMATS:
        return FORMATS[metric]
    units = {getattr(r, "metric_units", {}).get(metric, "") for r in results.values()} - {""}
    return (f"{metric} [{units.pop()}]" if len(units) == 1 else metric), "{:.4g}", 1.0


def table(results) -> list[dict]:
    """One row per simulation, in the order of the paper's figures."""
    rows, seen = [], set()
    for number, (name, dt, _) in FIGURES.items():
        if (name, dt) in seen:
            continue
        seen.add((name, dt))
        r = results[(name, dt)]
        rows.append({"figures": figures_of(name, dt), "model": name, "dead_time_ms": round(dt * 1e3),
                     **{m: r.metrics.get(m) for m in columns(results)}})
    return rows


def figures_of(name, dt) -> str:
    """The paper's figures that show the simulation ``(name, dt)``: ``"4, 5"``."""
    return ", ".join(str(n) for n, (f, d, _) in FIGURES.items() if (f, d) == (name, dt))


def markdown_table(rows, results) -> str:
    """The metrics table in Markdown: one row per simulation, "-" where undefined."""
    metrics = [m for m in rows[0] if m not in ("figures", "model", "dead_time_ms")]
    fmt = {m: column_format(m, results) for m in metrics}
    lines = ["| Fig. | model | DT [ms] | " + " | ".join(fmt[m][0] for m in metrics) + " |",
             "|" + "---|" * (len(metrics) + 3)]
    for row in rows:
        cells = ["-" if row[m] is None or row[m] != row[m] else fmt[m][1].format(row[m] * fmt[m][2])
                 for m in metrics]
        lines.append(f"| {row['figures']} | {row['model']} | {row['dead_time_ms']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_table(rows, out: Path, results=None) -> str:
    with open(out / "metrics.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    text = markdown_table(rows, results or {})
    (out / "metrics.md").write_text(text)
    return text


# ------------------------------------------------------------------ docs/paper-reproduction.md

def marker(key: str, end: bool = False) -> str:
    if end:
        return f"<!-- END GENERATED {key} -->"
    return f"<!-- BEGIN GENERATED {key} (python examples/reproduce_paper.py --doc) -->"


def doc_sections(results) -> dict[str, str]:
    """The generated parts of the document by key: the metrics table and one verdict
    table per part of the paper."""
    rows = paper_claims.claim_rows(paper_claims.Runs(results))
    return {"metrics": markdown_table(table(results), results),
            **{f"claims {part}": paper_claims.markdown_table(rows, part) for part in ("4", "5", "conclusions")}}


def update_doc(text: str, sections: dict[str, str]) -> str:
    """``text`` with each generated part replaced (the text between its two markers)."""
    for key, body in sections.items():
        begin, end = marker(key), marker(key, end=True)
        if begin not in text or end not in text:
            raise SystemExit(f"{DOC}: markers {begin!r} / {end!r} not found")
        head, rest = text.split(begin, 1)
        text = head + begin + "\n" + body + rest[rest.index(end):]
    return text


def generated_part(text: str, key: str) -> str:
    """The text between the markers of ``key`` in ``text``."""
    return text.split(marker(key), 1)[1].split(marker(key, end=True), 1)[0]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="paper_figures", help="folder of the figures and tables")
    parser.add_argument("--doc", action="store_true", help=f"rewrite the generated tables of {DOC.name}")
    parser.add_argument("--check", action="store_true", help="with --doc: exit 1 if they are out of date")
    args = parser.parse_args(argv)
    results = run_all()
    if args.doc:
        old = DOC.read_text(encoding="utf-8")
        new = update_doc(old, doc_sections(results))
        if args.check:
            print(f"{DOC}: {'up to date' if new == old else 'out of date'}")
            return 0 if new == old else 1
        if new != old:
            DOC.write_text(new, encoding="utf-8")
        print(f"{'updated' if new != old else 'unchanged'}: {DOC}")
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for number, (name, dt, _) in FIGURES.items():
        print(f"wrote {figure(number, results[(name, dt)], out)}")
    print(write_table(table(results), out, results))
    print(f"wrote {out / 'metrics.md'} and {out / 'metrics.csv'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
