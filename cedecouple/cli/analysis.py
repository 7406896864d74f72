"""Command-line analysis: ``sensitivity``, ``sweep`` and ``optimize``.

::

    cedecouple sensitivity FILE --wrt NAME[,NAME...] [--metric NAME ...] [--set NAME=VALUE ...] [--json OUT]
    cedecouple sweep FILE --param NAME=START:STOP:N[:log] [--param ...] [--metric NAME ...] --out results.csv
                     [--plot OUT.png] [--workers N] [--backend process|thread|serial] [--threads N]
                     [--scheduler local|ADDRESS] [--resume | --force] [--allow-failures]
    cedecouple optimize FILE [FILE ...] --vary NAME=LO:HI [--vary ...] --minimize METRIC
                     [--subject-to "METRIC <= VALUE" ...] [--each NAME=V1,V2] [--worst-case | --weights W,...]
                     [--set NAME=VALUE ...] [--max-iter N] [--solver ipopt|sqp] [--workers N] [--starts N] [--json OUT]
                     [--plot OUT.png] [--solver-log] [-q]

START, STOP, LO, HI and the --each values may carry units (``4mm``, ``10ms``), converted to
the parameter's declared unit.

``sweep`` writes its CSV (and ``--plot``) even when points fail, then exits with status 1
if any point failed (the study is incomplete: the CSV holds the other points, and the
failed rows with their errors, which ``--resume`` computes again); ``--allow-failures``
makes that status 0 unless every point failed. Only ``sweep --out`` needs ``--force`` to
replace a file: a sweep's CSV can be resumed, so replacing it silently could lose a long
study; every other output (``--json``, ``--csv``, ``--plot``, ``-o``, ``--fmu``) is
replaced, atomically, as a re-run's output.
"""

from __future__ import annotations

import argparse
import sys


from .common import (CliError, ListOption, add_file_argument, add_option_argument, add_run_arguments,
                     add_set_argument, apply_options, check_outputs, check_parameter, compile_system,
                     file_backend, load_system, parse_sets, picked, prepare, simulate_args, write_json)
from ..analysis.design_request import SOLVERS
from ..core.quantities import to_si
from ..core.units import UnitError

__all__ = ["add_sensitivity", "add_sweep", "add_optimize"]


def _value(model, name, text, what):
    check_parameter(model, name, what.split()[0])
    try:
        return float(to_si(text, model.free_params[name].decl.unit, what=what))
    except UnitError as err:
        raise CliError(str(err)) from None


def _sim_args(system, args):
    return simulate_args(system, args)


def _common(p, metric_help="metrics to evaluate (default: all the model's metrics)"):
    p.add_argument("--metric", dest="metrics", action=ListOption, metavar="NAME", help=metric_help)
    add_run_arguments(p)


# ---------------------------------------------------------------------------- sensitivity

def add_sensitivity(sub) -> None:
    p = sub.add_parser("sensitivity", help="metrics and their exact gradients (forward AD)",
                       description="Simulate once and differentiate the metrics with respect to "
                                   "the given parameters by forward AD through the integrators and "
                                   "the event times.")
    add_file_argument(p)
    p.add_argument("--wrt", required=True, action=ListOption, metavar="NAME",
                   help="parameters to differentiate with respect to (--wrt a b or --wrt a,b)")
    _common(p)
    p.add_argument("--json", metavar="OUT", help="write values and gradient as JSON ('-': on "
                   "stdout, the table then on stderr)")
    p.add_argument("--check", action="store_true", help="also compute them with rtol and atol 100x "
                   "tighter and a 4x finer output grid, and print how far each value and gradient "
                   "entry is from that reference (in the JSON as 'accuracy')")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run_sensitivity)


def run_sensitivity(args) -> int:
    from ..io.yamlio import source_files
    system, model, params = prepare(args)
    wrt = args.wrt
    for w in wrt:
        check_parameter(model, w, "--wrt")
    check_outputs({"--json": None if args.json == "-" else args.json}, source_files(system))
    settings = _sim_args(system, args)
    S = model.sensitivities(metrics=args.metrics, wrt=wrt, params=params, **settings)
    accuracy = (model.check_accuracy(params, args.metrics, result=S, wrt=wrt, **settings)
                if args.check else None)
    if args.json:
        write_json(args.json, {"model": model.name, "file": str(args.file), **S.to_dict(),
                               "parameters": {w: S.result.parameters[w] for w in wrt},
                               "events": S.result.events, "wall_time": S.wall_time,
                               **({"accuracy": accuracy.to_dict()} if accuracy is not None else {})})
    if not args.quiet:  # on stderr when the JSON goes to stdout (--json -)
        out = sys.stderr if args.json == "-" else sys.stdout
        print(S.table(), file=out)
        print(f"({S.wall_time:.3g} s for one simulation and {len(wrt)} forward directions)", file=out)
        if accuracy is not None:
            print(accuracy.table(), file=out)
        if args.json and args.json != "-":
            print(f"wrote {args.json}", file=out)
    return 0


# ---------------------------------------------------------------------------- sweep

def _range(model, text):
    from ..analysis.sweep import parse_range
    name = text.partition("=")[0].strip()
    if "=" in text:
        check_parameter(model, name, "--param")
    return parse_range(text, lambda name, value, what: _value(model, name, value, f"--param {what}"))


def _grid_of(model, texts) -> dict:
    """The ``--param`` ranges by name; a parameter given twice is an error."""
    grid = {}
    for text in texts:
        name, values = _range(model, text)
        if name in grid:
            raise CliError(f"--param {name} is given twice; give each swept parameter once")
        grid[name] = values
    return grid


def add_sweep(sub) -> None:
    p = sub.add_parser("sweep", help="simulate over a grid of parameter values",
                       description="Evaluate the metrics on a grid (Cartesian product of the "
                                   "--param ranges) with the model compiled once. Rows are "
                                   "written to the CSV as they finish; --resume computes only "
                                   "the missing ones.")
    add_file_argument(p)
    p.add_argument("--param", dest="params", required=True, action=ListOption, need_equals=True,
                   split="assignments",  # 'a=1:2:3,b=...' is two; 'a=4,8mm' one (a list: refused)
                   metavar="NAME=START:STOP:N[:log]", help="the swept parameters (several give a grid)")
    _common(p)
    p.add_argument("--out", required=True, metavar="results.csv", help="CSV file, one row per point")
    p.add_argument("--plot", metavar="OUT.png", help="one panel per metric: a line plot (one "
                   "parameter) or a heat map (two), with units")
    p.add_argument("--plot-metric", action=ListOption, metavar="NAME",
                   help="the metrics to plot, names or patterns such as 'peak_*' (default: every "
                   "swept metric)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="number of workers of the --backend (default 1: in this process)")
    p.add_argument("--backend", choices=("process", "thread", "serial"),
                   help="workers: forked processes (default; CasADi holds Python's lock while it "
                        "integrates, so threads overlap little), threads, or none")
    p.add_argument("--threads", type=int, metavar="N",
                   help="N worker threads: the same as --backend thread --workers N")
    p.add_argument("--scheduler", metavar="local|ADDRESS",
                   help="run on Dask: 'local' starts a LocalCluster, else a scheduler address "
                        "(needs pip install \"cedecouple[dask]\")")
    p.add_argument("--resume", action="store_true", help="keep the rows already in --out if it "
                   "holds the same study (model files, points, metrics, settings); failed rows "
                   "are computed again")
    p.add_argument("--force", action="store_true", help="replace an existing --out (only --out "
                   "asks: a sweep's CSV can be resumed, a long study is not replaced silently)")
    p.add_argument("--allow-failures", action="store_true", help="exit with status 0 when some "
                   "points failed (default: 1 after writing everything, the study is incomplete)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--no-progress", action="store_true", help="no progress bar (default when "
                   "stderr is not a terminal: a log or a pipe gets no carriage returns)")
    g.add_argument("--progress", action="store_true", help="the progress bar even when stderr "
                   "is not a terminal")
    p.add_argument("--wrt", action=ListOption, metavar="NAME", default=None,
                   help="also the gradient of every metric with respect to these parameters at "
                        "every point (columns d(metric)/d(param); --wrt a b or --wrt a,b)")
    p.set_defaults(func=run_sweep)


def _workers(args) -> tuple[str, int]:
    """(backend, workers) from --backend, --workers and --threads."""
    if args.threads is None:
        return args.backend or "process", args.workers
    if args.backend not in (None, "thread"):
        raise CliError(f"--threads runs worker threads; it contradicts --backend {args.backend} "
                       "(use --workers N with --backend)")
    return "thread", args.threads


def run_sweep(args) -> int:
    from ..analysis.sweep import sweep
    from ..io.yamlio import source_files
    system, model, fixed = prepare(args)
    grid = _grid_of(model, args.params)
    for name in grid.keys() & fixed.keys():  # the swept values would win silently
        raise CliError(f"--param {name} and --set {name} both set {name}; give it once")
    backend, workers = _workers(args)
    _check_plot_metrics(model, args)
    check_outputs({"--out": args.out, "--plot": args.plot}, source_files(system))
    for w in args.wrt or ():
        check_parameter(model, w, "--wrt")
    gradients = {"wrt": list(args.wrt)} if args.wrt else {}
    options = dict(metrics=args.metrics, workers=workers, backend=backend, scheduler=args.scheduler,
                   out=args.out, resume=args.resume, force=args.force,
                   files=source_files(system),
                   progress=False if args.no_progress else True if args.progress else None,
                   **gradients, **_sim_args(system, args))
    # the --set values enter every point: columns of the CSV, not axes of the grid
    res = sweep(model, grid=grid, fixed=fixed, **options)
    runs = f" over {len(res.runs)} runs, {res.runs[-1]['wall_time']:.3g} s this one" if len(res.runs) > 1 else ""
    print(f"{model.name}: {len(res)} points ({res.computed} computed, {len(res.failed)} failed) "
          f"in {res.wall_time:.3g} s{runs} -> {args.out}")
    for row in res.failed[:5]:
        print(f"  point {row['index']} failed: {row['error']}", file=sys.stderr)
    if len(res.failed) == len(res) and len(res):  # nothing to plot or to use
        print(f"cedecouple: error: every point of the sweep failed (the first: "
              f"{res.failed[0]['error']})", file=sys.stderr)
        return 1
    if args.plot:
        file_backend()
        res.plot(args.plot_metric or None, args.plot)
        print(f"wrote {args.plot}")
    return _failures_status(res, args)


def _failures_status(res, args) -> int:
    """sweep's exit status once everything is written: 1 if a point failed (the study is
    incomplete, said on stderr), unless --allow-failures; else 0."""
    if not res.failed:
        return 0
    n = len(res.failed)
    print(f"cedecouple: {'warning' if args.allow_failures else 'error'}: {n} of {len(res)} points "
          f"failed; {args.out} holds the {len(res) - n} others (and the failed rows with their "
          f"errors); run it again with --resume (not --force) to compute only the failed rows"
          + ("" if args.allow_failures else " (--allow-failures: exit status 0)"), file=sys.stderr)
    return 0 if args.allow_failures else 1


def _check_plot_metrics(model, args) -> None:
    """--plot-metric names swept metrics and comes with --plot: checked before the sweep
    runs, not after it."""
    if not args.plot_metric:
        return
    if not args.plot:
        raise CliError("--plot-metric picks the panels of --plot: give --plot OUT.png too")
    swept = list(args.metrics) if args.metrics else list(model.metrics)
    try:
        picked("--plot-metric", args.plot_metric, swept, "the sweep", "swept metric")
    except CliError as err:
        raise CliError(f"{err} Swept: {', '.join(swept)}") from None



# ---------------------------------------------------------------------------- optimize

def add_optimize(sub) -> None:
    p = sub.add_parser("optimize", help="optimise design parameters over one or more scenarios",
                       description="IPOPT (or an SQP method) with exact gradients from the "
                                   "sensitivities. Several "
                                   "scenario files share the design variables; the objective is "
                                   "their worst case (default) or a weighted sum.")
    add_file_argument(p, help="YAML scenario files", many=True, dest="files")
    p.add_argument("--vary", required=True, action=ListOption, need_equals=True, metavar="NAME=LO:HI",
                   help="the design variables and their bounds")
    p.add_argument("--minimize", required=True, metavar="METRIC", help="the metric to minimise")
    p.add_argument("--subject-to", dest="constraints", action=ListOption, split=None, default=[],
                   metavar='"METRIC <= VALUE"',
                   help="constraints, in every scenario; VALUE a number in the metric's SI unit "
                        "or a quantity such as '20 mm'")
    p.add_argument("--each", action=ListOption, split=None, metavar="NAME=V1,V2,...",
                   help="run every file once per value (dead_time=70ms,10ms or dead_time=70ms 10ms)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--worst-case", action="store_true", help="minimise the worst scenario (default)")
    g.add_argument("--weights", action=ListOption, metavar="W", help="minimise the weighted sum "
                   "instead (one weight per scenario: --weights 1 2 or --weights 1,2)")
    add_set_argument(p, "fixed parameter values in every scenario")
    add_option_argument(p)
    p.add_argument("--max-iter", type=int, default=30, metavar="N", help="solver iterations (30)")
    p.add_argument("--solver", choices=SOLVERS, default="ipopt", type=str.lower,
                   help="ipopt (default, interior point; where trial designs may fail to "
                        "simulate) or sqp (CasADi's sqpmethod, active set: often far fewer "
                        "iterations for a few design variables with the optimum on constraints "
                        "or bounds)")
    p.add_argument("--workers", type=int, default=1, metavar="N",
                   help="simulate the scenarios of each design point in N forked processes, "
                        "started once and kept for the whole optimisation (default 1: in this "
                        "process; at most one per scenario); the result is the same")
    p.add_argument("--starts", type=int, default=1, metavar="N",
                   help="solve from N starting designs (the initial one and N - 1 spread over the "
                        "bounds, the same every run) and keep the best: for problems with "
                        "several local optima (default 1)")
    p.add_argument("--json", metavar="OUT", help="write the result as JSON, rewritten after every "
                   "iteration (status 'running', the current and the best feasible design)")
    p.add_argument("--plot", metavar="OUT.png", help="plot the objective, the worst violation "
                   "and each design variable against the iteration (one line per start)")
    p.add_argument("--solver-log", action="store_true", help="also show the solver's own log")
    p.add_argument("--quiet-solver", action="store_true", help=argparse.SUPPRESS)  # the former default
    p.add_argument("-q", "--quiet", action="store_true", help="no progress table")
    p.set_defaults(func=run_optimize)


def _each(items: list[str]) -> tuple[str, list[str]]:
    """``["dead_time=70ms,10ms"]`` or ``["dead_time=70ms", "10ms"]`` -> (name, values)."""
    name, sep, first = items[0].partition("=")
    values = [v.strip() for item in [first] + items[1:] for v in item.split(",") if v.strip()]
    if not sep or not name.strip() or not values or any("=" in v for v in values):
        raise CliError(f"--each {' '.join(items)}: write NAME=V1,V2 (one parameter)")
    return name.strip(), values


def _vary_of(model, items: list[str], each: str | None) -> dict:
    """The ``--vary NAME=LO:HI`` bounds by name (in the parameter's unit); a name given
    twice, or also the ``--each`` parameter that tells the scenarios apart, is an error."""
    vary = {}
    for item in items:
        name, sep, rng = item.partition("=")
        lo, sep2, hi = rng.partition(":")
        name = name.strip()
        if not sep or not sep2:
            raise CliError(f"--vary '{item}': write NAME=LO:HI")
        if name in vary:
            raise CliError(f"--vary {name} is given twice; give each design variable once")
        if name == each:
            raise CliError(f"--vary {name}: {name} is also the --each parameter that sets the "
                           "scenarios apart; a design variable takes one value in every scenario")
        vary[name] = (_value(model, name, lo, f"--vary {name} LO"), _value(model, name, hi, f"--vary {name} HI"))
    return vary


def run_optimize(args) -> int:
    from ..analysis.optimize import Scenario, optimize
    from ..io.yamlio import simulation_options, source_files
    scenarios, reads = [], []
    for f in args.files:
        system = load_system(f)
        reads += source_files(system)
        apply_options(system, args.options)
        model = compile_system(system)
        fixed = parse_sets(model, args.sets)
        sim = simulation_options(system)
        if args.each:
            name, values = _each(args.each)
            if name in fixed:
                raise CliError(f"--each {name} and --set {name} both set {name}; give it once")
            for v in values:
                val = _value(model, name, v.strip(), f"--each {name}")
                scenarios.append(Scenario(model, {**fixed, name: val}, sim, name=f"{model.name}[{name}={v.strip()}]"))
        else:
            scenarios.append(Scenario(model, fixed, sim, name=model.name))
    check_outputs({"--json": args.json, "--plot": args.plot}, reads)
    vary = _vary_of(scenarios[0].model, args.vary, _each(args.each)[0] if args.each else None)
    weights = None
    if args.weights:
        try:
            weights = [float(w) for w in args.weights]
        except ValueError:
            raise CliError(f"--weights {' '.join(args.weights)}: expected numbers") from None
    res = optimize(scenarios, vary, args.minimize, subject_to=args.constraints,
                   worst_case=weights is None, weights=weights, max_iter=args.max_iter,
                   progress=not args.quiet, solver_log=args.solver_log, out=args.json,
                   workers=args.workers, starts=args.starts, solver=args.solver)
    print(res.report())
    if args.json:
        print(f"wrote {args.json}")
    if args.plot:
        file_backend()
        res.plot(args.plot)
        print(f"wrote {args.plot}")
    return 0 if res.success else 1
