"""The bi-stable end-effector with a sticking guide: what it changes on the paper metrics.

The paper models keep the regularised guide friction (``NormalForceFriction``: mu |N|
tanh(v_rel / v_s)). This script builds the sticking variant of the four bi-stable
runs (``NormalForceStickSlip``: the slider moves with the housing while the holding
force stays within mu |N|, and slides with mu |N| sign(v_rel) otherwise), simulates
both laws with the paper models' own settings and prints a Markdown table of the
metrics side by side: the numbers of the section "Guide friction with sticking" of
docs/paper-reproduction.md.

    python examples/sticking_guide.py [OUT_DIR] [--grid]   # OUT_DIR: where the variant's YAML goes

``--grid`` adds how far each sticking run's metrics move with the output grid.

The variant is the paper's YAML with one line of ``models/effectors/bistable.yaml``
changed and the start guess of the two bi-stable paper files dropped
(:func:`sticking_models`); everything else (initialization at rest, settings, metrics)
is the paper models'. The guess goes because the sticking guide has no unique rest (the
stuck slider rests wherever the friction can hold it): Newton keeps its first iterate
there, so the guess (10 um into the stop, which the smooth law needs to find its stable
rest) would be the start. Without it the slider starts on the stop's edge, its start
value.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from functools import lru_cache
from pathlib import Path

import cedecouple
from cedecouple.io.yamlio import simulation_options

MODELS = Path(__file__).resolve().parent.parent / "models"
BISTABLE = ("bistable_small_object", "bistable_fixed_obstacle")
DEAD_TIMES = (0.07, 0.01)
SMOOTH_GUIDE = "guide: {type: NormalForceFriction, mu: mu, v_s: v_s}"
STICKING_GUIDE = "guide: {type: NormalForceStickSlip, mu: mu}"
START_GUESS = ", guess: {effector.gripper.s: effector.gripper.s0 + 1e-5}"
#: (metric, column title, scale to the column's unit)
COLUMNS = [("detection_time", "t_det [s]", 1.0), ("peak_push_force", "push [N]", 1.0),
           ("peak_pull_force", "pull [N]", 1.0), ("max_stroke", "stroke [mm]", 1e3),
           ("object_final_velocity", "v_obj [m/s]", 1.0), ("min_slider_x", "min x [mm]", 1e3)]


def sticking_models(dest: Path) -> Path:
    """Copy ``models/`` into ``dest`` with the bi-stable guide made sticking and the
    paper files' start guess dropped; the folder of the variant's paper models
    (``dest/models/paper``)."""
    target = Path(dest) / "models"
    shutil.copytree(MODELS, target, dirs_exist_ok=True)
    _replace(target / "effectors" / "bistable.yaml", SMOOTH_GUIDE, STICKING_GUIDE)
    for name in BISTABLE:
        _replace(target / "paper" / f"{name}.yaml", START_GUESS, "")
    return target / "paper"


def _replace(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    if old not in text:
        raise RuntimeError(f"{path}: the text '{old}' is not there any more")
    path.write_text(text.replace(old, new))


@lru_cache(maxsize=None)
def _compiled(path: str):
    system = cedecouple.load(path)
    return simulation_options(system), system.compile()


def run(folder: Path, name: str, dead_time: float, **settings):
    """One paper run from ``folder`` (the file's settings, updated by ``settings``; an
    output step ``dt`` replaces the file's number of points)."""
    defaults, model = _compiled(str(Path(folder) / f"{name}.yaml"))
    options = {**defaults, **settings}
    if "dt" in settings:
        options.pop("n_out", None)
    return model.simulate(params={"dead_time": dead_time}, **options)


def comparison(paper_folder: Path) -> list[dict]:
    """Rows (model, dead time [ms], law, metrics) of both laws on the four runs."""
    rows = []
    for name in BISTABLE:
        for law, folder in (("smooth", MODELS / "paper"), ("sticking", paper_folder)):
            for dt in DEAD_TIMES:
                r = run(folder, name, dt)
                rows.append({"model": name, "dead_time_ms": round(dt * 1e3), "law": law,
                             "transitions": r.stats["transitions"], **r.metrics})
    return rows


def _cell(value, scale):
    return "-" if value is None else f"{value * scale:.6g}"


def start_settling(paper_folder: Path) -> str:
    """How the sticking slider settles at the start (small object, 70 ms), in words."""
    r = run(paper_folder, "bistable_small_object", 0.07)
    first = next(s for s in r.plan.steps if getattr(s, "crossing", None) is not None
                 and s.crossing.name.endswith("guide.stick_forward") and hasattr(s, "duration"))
    k = min(range(len(r.t)), key=lambda i: abs(r.t[i] - 0.01))
    return (f"at t = 0 the holding force exceeds mu |N| and the slider breaks away; it sticks "
            f"at t = {first.time * 1e3:.3g} ms, {-r['stroke'][k] * 1e6:.3g} um onto its forward "
            "stop (the stop carries the spring force less mu |N|)")


def markdown(rows: list[dict]) -> str:
    """The comparison as a Markdown table, the laws of one run on consecutive lines."""
    head = ["model", "DT [ms]", "guide", *(title for _, title, _ in COLUMNS), "transitions fired"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    order = sorted(rows, key=lambda r: (BISTABLE.index(r["model"]), -r["dead_time_ms"], r["law"]))
    for r in order:
        cells = [r["model"], str(r["dead_time_ms"]), r["law"],
                 *(_cell(r.get(m), s) for m, _, s in COLUMNS),
                 str(r["transitions"]) if r["law"] == "sticking" else "-"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def grid_agreement(paper_folder: Path) -> list[str]:
    """Per sticking run: the worst relative difference of its metrics from the 1 ms,
    0.5 ms, 0.1 ms and default outputs to a 10 us-output run, and of the detection time
    [s] (about a minute)."""
    lines = []
    for name in BISTABLE:
        for dt in DEAD_TIMES:
            ref = run(paper_folder, name, dt, dt=1e-5)
            worst, worst_t = 0.0, 0.0
            for grid in (dict(dt=1e-3), dict(dt=5e-4), dict(dt=1e-4), {}):
                r = run(paper_folder, name, dt, **grid)
                for k, v in ref.metrics.items():
                    if k == "detection_time":
                        worst_t = max(worst_t, abs(r.metrics[k] - v))
                    else:
                        worst = max(worst, abs(r.metrics[k] - v) / max(abs(v), 1e-3))
            lines.append(f"{name} DT = {dt * 1e3:.0f} ms: metrics within {worst:.2g} (relative), "
                         f"detection time within {worst_t:.2g} s")
    return lines


def main(*args):
    grid = "--grid" in args
    out = next((a for a in args if a != "--grid"), None)
    with tempfile.TemporaryDirectory() as tmp:
        folder = sticking_models(Path(out or tmp))
        print(markdown(comparison(folder)))
        print()
        print(f"Start (sticking): {start_settling(folder)}.")
        if grid:
            print()
            print("\n".join(grid_agreement(folder)))


if __name__ == "__main__":
    main(*sys.argv[1:])
