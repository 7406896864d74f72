"""``cedecouple plot RESULT.csv|SWEEP.csv|OPTIMUM.json [--y NAME ...] -o OUT.png``: replot
a saved result: the CSV of ``simulate --csv`` (its variables and outputs), a sweep of
``sweep --out`` (the panels of its ``--plot``) or the iterations of ``optimize --json``
(objective, violation, design variables). A model file, or the JSON of ``simulate
--json`` or ``sensitivity --json`` (metrics, not a trajectory), is refused with what to
run instead."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

from .common import CliError, ListOption, add_file_argument, check_outputs, file_backend, picked

__all__ = ["add_plot"]


def add_plot(sub) -> None:
    p = sub.add_parser("plot", help="plot a result saved with 'simulate --csv', 'sweep --out' "
                       "or 'optimize --json'",
                       description="Replot a CSV result written by 'cedecouple simulate --csv', a "
                                   "sweep written by 'cedecouple sweep --out' (the same panels as "
                                   "its --plot), or the iterations of an optimisation written by "
                                   "'cedecouple optimize --json'.")
    add_file_argument(p, "RESULT", "CSV file written by simulate --csv or sweep --out, or JSON "
                      "file written by optimize --json", dest="result")
    p.add_argument("--y", action=ListOption, metavar="NAME", help="variables or outputs to plot, or "
                   "patterns such as 'body.*' (default: the model's top-level outputs); of a sweep, "
                   "its metrics, names or patterns (default: all)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.png", help="image file to write")
    p.add_argument("--title", help="figure title (default: the model name)")
    p.set_defaults(func=run_plot)


def run_plot(args) -> int:
    from ..files import metadata_path
    from ..simulate.result import Result
    path = Path(args.result)
    if not path.is_file():
        raise CliError(f"{path}: no such file")
    check_outputs({"-o": args.output}, [path, metadata_path(path)])
    if path.suffix.lower() in (".yaml", ".yml"):
        raise CliError(f"{path}: a model, not a result: simulate it with 'cedecouple simulate "
                       f"{path} --plot OUT.png' (or --csv OUT.csv, then plot that)")
    if path.suffix.lower() == ".json":
        return _plot_optimization(path, args)
    from ..analysis.sweepfile import is_sweep_file
    if is_sweep_file(path):
        return _plot_sweep(path, args)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numpy's "empty input file": reported below
            result = Result.from_csv(path)
    except (ValueError, OSError, IndexError, KeyError, TypeError) as err:
        detail = str(err).removeprefix(f"{path}: ")[:200]
        raise CliError(f"{path}: not a result CSV of 'cedecouple simulate --csv' or 'sweep --out' "
                       f"({detail})") from None
    if not result.names or len(result.t) < 1:
        raise CliError(f"{path}: nothing to plot: the file has no data columns besides time, "
                       "or no rows (write it with 'cedecouple simulate --csv')")
    names = (picked("--y", args.y, result.names, "the file") if args.y else
             [n for n in result.plot_names if n in result] or [n for n in result.names if "." not in n])
    if not names:
        raise CliError(f"{path}: give the names to plot with --y (e.g. --y {result.names[0]})")
    file_backend()
    result.plot(names, args.output, title=args.title)
    print(f"wrote {args.output}")
    return 0


def _plot_sweep(path: Path, args) -> int:
    """A saved sweep's panels, as ``sweep --plot`` draws them (``--y``: some metrics)."""
    from ..analysis.sweepresult import SweepResult
    res = SweepResult.read(path)
    if not res.rows:
        raise CliError(f"{path}: nothing to plot: the sweep holds no points yet (finish it "
                       "with 'cedecouple sweep ... --resume')")
    file_backend()
    fig = res.plot(args.y or None)
    if args.title:
        fig.suptitle(args.title)
    from ..simulate.plotting import figure_or_file
    figure_or_file(fig, args.output)
    print(f"wrote {args.output}")
    return 0


def _plot_optimization(path: Path, args) -> int:
    from ..analysis.design_report import OptimizationResult
    if _is_run_summary(path):
        raise CliError(f"{path}: written by 'simulate --json' or 'sensitivity --json': metrics, "
                       "not a trajectory; plot the CSV of 'cedecouple simulate --csv' (or use "
                       "'simulate --plot')")
    if args.y:
        raise CliError("--y: an optimisation's plot has fixed panels (objective, violation, "
                       "design variables); leave --y out")
    file_backend()
    fig = OptimizationResult.read(path).plot()
    if args.title:
        fig.suptitle(args.title, fontsize=10)
    from ..simulate.plotting import figure_or_file
    figure_or_file(fig, args.output)
    print(f"wrote {args.output}")
    return 0


def _is_run_summary(path: Path) -> bool:
    """Whether a JSON file is what ``simulate --json`` or ``sensitivity --json`` writes."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return False  # OptimizationResult.read says what is wrong with it
    return isinstance(data, dict) and "model" in data and "status" not in data and (
        "events" in data and ("solver" in data or "gradient" in data))
