"""The metrics of the paper's eight simulations, written to a JSON file or compared with
one: the check that a change leaves the paper's numbers as they were (bit for bit, or
by how much they moved).

    python benchmarks/paper_metrics.py write REF.json     # before the change
    python benchmarks/paper_metrics.py check REF.json     # after it: every metric that moved

``check`` prints each metric whose relative change exceeds ``--tol`` (default 0: any
change) and the worst change; it exits with status 1 where one exceeds ``--tol``. The
runs are those of ``examples/reproduce_paper.py`` (the files' settings).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT), str(ROOT / "examples")]


def metrics() -> dict[str, dict[str, float]]:
    """{"model@dead_time": {metric: value}} of the eight paper simulations."""
    import reproduce_paper
    return {f"{name}@{dt:g}": {m: float(v) for m, v in r.metrics.items()}
            for (name, dt), r in reproduce_paper.run_all().items()}


def compare(reference: dict, now: dict, tol: float) -> tuple[float, list[str]]:
    """The worst relative change and a line per metric changed by more than ``tol``."""
    worst, lines = 0.0, []
    for run, values in reference.items():
        for m, v in values.items():
            w = now[run][m]
            d = 0.0 if w == v else abs(w - v) / max(abs(v), 1e-300)
            worst = max(worst, d)
            if d > tol:
                lines.append(f"{run:32s} {m:30s} {v:.12g} -> {w:.12g} (relative {d:.2e})")
    return worst, lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("mode", choices=("write", "check"))
    p.add_argument("file", help="the reference JSON")
    p.add_argument("--tol", type=float, default=0.0, help="relative change allowed in check (0)")
    args = p.parse_args(argv)
    now = metrics()
    if args.mode == "write":
        Path(args.file).write_text(json.dumps(now, indent=1) + "\n")
        print(f"wrote {args.file}: {sum(len(v) for v in now.values())} metrics of {len(now)} runs")
        return 0
    worst, lines = compare(json.loads(Path(args.file).read_text()), now, args.tol)
    print("\n".join(lines + [f"worst relative change: {worst:.3g}"]))
    return 1 if worst > args.tol else 0


if __name__ == "__main__":
    sys.exit(main())
