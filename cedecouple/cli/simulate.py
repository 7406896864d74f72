"""``cedecouple simulate FILE [--set NAME=VALUE ...] [--t-end T] [--json OUT] [--csv OUT]
[--plot OUT.png] [--check]``: simulate a YAML model with the settings of its
``simulation`` section, print its metrics and events, and write the results (JSON, CSV,
a plot); ``--check`` adds a reference run with tighter tolerances and reports how far
each metric is from it. The names ``--columns`` and ``--y`` pick are checked before
the run, not after it."""

from __future__ import annotations

import sys

from ..errors import SimulationError
from .common import (CliError, ListOption, _fmt, add_file_argument, add_run_arguments, check_outputs,
                     file_backend, metric_units, picked, prepare, simulate_args, write_json)

__all__ = ["add_simulate"]


def add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="simulate a YAML model, print its metrics, write results",
                       description="Load FILE, compile it, simulate it with the settings of its "
                       "'simulation' section (overridden by the options below), print the "
                       "metrics, and write the results.")
    add_file_argument(p)
    add_run_arguments(p)
    p.add_argument("--json", metavar="OUT", help="write metrics, parameters, events and solver "
                   "statistics as JSON ('-': on stdout, the report then on stderr)")
    p.add_argument("--csv", metavar="OUT", help="write the variables and outputs as a plain CSV "
                   "table (metadata beside it in OUT-metadata.json; see --columns)")
    p.add_argument("--columns", action=ListOption, metavar="NAME", help="the CSV's columns: "
                   "names or patterns such as 'effector.*' (default: every variable)")
    p.add_argument("--plot", metavar="OUT.png", help="write a plot (the outputs, or the states "
                   "if there are none; see --y)")
    p.add_argument("--y", action=ListOption, metavar="NAME", help="what to plot: variables or outputs, "
                   "or patterns such as 'body.*' (default: the outputs)")
    p.add_argument("--check", action="store_true", help="also run a reference with rtol and atol "
                   "100x tighter and a 4x finer output grid, and print how far each metric is from "
                   "it (an estimate of its error; in the JSON as 'accuracy')")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run_simulate)


def run_simulate(args) -> int:
    from ..io.yamlio import source_files
    system, model, params = prepare(args)
    kwargs = simulate_args(system, args)
    _check_outputs(model, args)
    if args.check and not model.flat.metrics:  # before the run, not after it
        raise CliError(f"--check: model '{model.name}' has no metrics to check")
    check_outputs({"--csv": args.csv, "--json": None if args.json == "-" else args.json,
                   "--plot": args.plot}, source_files(system))
    if not args.quiet:  # on stderr: stdout stays the report; says the run has started
        print(f"{model.name}: simulating 0 to {kwargs['t_end']:g} s (Ctrl-C stops)",
              file=sys.stderr, flush=True)
    try:
        result = model.simulate(params=params, **kwargs)
    except SimulationError as err:  # a subsystem file run on its own, say
        raise system.note_exposed_ports(err) from None
    units = result.units  # model.units: declared or inferred once per model
    m_units = metric_units(model, units)
    accuracy = _check_accuracy(model, params, kwargs, result, args) if args.check else None
    if args.csv:
        result.to_csv(args.csv, columns=args.columns)
    if args.json:
        write_json(args.json, {
            "model": model.name,
            "file": str(args.file),
            "metrics": result.metrics,
            "parameters": result.parameters,
            "events": result.events,
            "solver": result.stats,
            "simulation": kwargs,
            "model_digest": result.model_digest,  # as the CSV's sidecar has it
            "set": params,
            "units": {"metrics": m_units,
                      "parameters": {n: units.get(n, "") for n in result.parameters}},
            **({"accuracy": accuracy.to_dict()} if accuracy is not None else {}),
        })
    if args.plot:
        file_backend()
        result.plot(args.y or None, args.plot)
    if not args.quiet:
        _report(model, result, m_units, accuracy, args, sys.stderr if args.json == "-" else sys.stdout)
    return 0


def _report(model, result, m_units, accuracy, args, out) -> None:
    """simulate's report: on stdout, or on stderr when the JSON goes to stdout (--json -)."""
    print(f"{model.name}: simulated 0 to {result.t[-1]:g} s ({len(result.t)} points, "
          f"{result.stats.get('nsteps', '?')} steps, {result.stats.get('wall_time', 0):.3g} s)", file=out)
    for name, te in result.events.items():
        print(f"  event  {name}: " + (f"t = {te:.6g} s" if te is not None else "did not fire"), file=out)
    if result.metrics:
        w = max(len(n) for n in result.metrics)
        for name, v in result.metrics.items():
            u = m_units.get(name, "")
            print(f"  {name:<{w}}  {_fmt(v)}" + (f" {u}" if u and _fmt(v) != "n/a" else ""), file=out)
    if accuracy is not None:
        print(accuracy.table(m_units), file=out)
    for what, path in (("csv", args.csv), ("json", args.json), ("plot", args.plot)):
        if path and path != "-":
            print(f"  wrote {path}", file=out)


def _check_outputs(model, args) -> None:
    """--columns and --y name the model's variables or outputs (or patterns of them) and
    come with --csv and --plot: checked before the simulation, not after it."""
    names = list(dict.fromkeys([*model.var_names, *model.out_names]))
    for option, given, needs, target in (("--columns", args.columns, args.csv, "writes: give --csv OUT.csv"),
                                         ("--y", args.y, args.plot, "draws: give --plot OUT.png")):
        if given and not needs:
            raise CliError(f"{option} picks what {target.split()[-2]} {target} too")
        keep_time = option == "--columns"  # the CSV's time column
        picked(option, [p for p in given or () if not (keep_time and p in ("t", "time"))],
                names, "the model")


def _check_accuracy(model, params, kwargs, result, args):
    """The run's metrics against a reference run (``simulate --check``)."""
    if not args.quiet:
        print(f"{model.name}: reference run for --check (tolerances 100x tighter, output 4x finer)",
              file=sys.stderr, flush=True)
    return model.check_accuracy(params, result=result, **kwargs)
