"""The ``cedecouple`` command line.

::

    cedecouple simulate FILE [--set NAME=VALUE ...] [--t-end T] [--json OUT] [--csv OUT] [--plot OUT.png] [--check]
    cedecouple validate FILE
    cedecouple components [NAME ...] [--markdown]
    cedecouple plot RESULT.csv|SWEEP.csv|OPTIMUM.json [--y NAME ...] -o OUT.png
    cedecouple sensitivity | sweep | optimize ...   (see cedecouple.cli.analysis)
    cedecouple export FILE --fmu OUT.fmu [--set NAME=VALUE ...]   (see cedecouple.cli.export)

Every command has ``--help``. The exit status is 0 on success, 1 on any error (the
message goes to stderr, without a traceback for cedecouple's own errors), 2 on a
command-line usage error, 130 after Ctrl-C and 141 when stdout's reader went away. 1
also says that a result is incomplete, after every output is written: a ``sweep`` one of
whose points failed (``--allow-failures``: 0 unless every point failed), an ``optimize``
that did not converge to a feasible point (see :mod:`cedecouple.cli.analysis`).

Adding a command: write ``add_NAME(subparsers)`` that creates its parser and sets
``func`` to a ``run_NAME(args) -> int``, and list it in :data:`COMMANDS`. The helpers in
:mod:`cedecouple.cli.common` (:func:`load_system`, :func:`compile_system`, :func:`parse_sets`, :func:`simulate_args`
and :func:`write_json`) are shared by the commands.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import warnings
from pathlib import Path
from typing import Callable

from ..core import registry
from ..core.unitformat import format_quantity
from ..errors import CedecoupleError, SimulationError
from ..files import written, written_count
from ..interrupts import watch

from .analysis import add_optimize, add_sensitivity, add_sweep
from .common import (CliError, CommandParser, ListOption, _fmt, add_file_argument, add_option_argument,
                     add_run_arguments, apply_options, check_outputs, compile_system, file_backend,
                     load_system, metric_units, picked, place_files, prepare, simulate_args,
                     write_json)
from .export import add_export

__all__ = ["main", "build_parser", "COMMANDS"]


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


def add_validate(sub) -> None:
    p = sub.add_parser("validate", help="check a YAML model (load and compile it)",
                       description="Load FILE and compile it: report the first error with "
                       "file, line and key, or a summary of the model.")
    add_file_argument(p)
    p.add_argument("--parameters", action="store_true",
                   help="also list the free parameters with their values and units")
    p.add_argument("--options", dest="list_options", action="store_true",
                   help="also list the component options (set with --option before compiling)")
    add_option_argument(p)
    p.add_argument("--no-compile", action="store_true",
                   help="only load the file (for a file meant to be used as a subsystem)")
    p.set_defaults(func=run_validate)


def _validated(file: str, options) -> tuple:
    """The system of ``file`` (with the ``--option`` values) and its model. An error of a
    file that exposes ports (a subsystem's, usually: an open port) says that
    ``--no-compile`` checks it as one."""
    try:
        system = load_system(file)
        apply_options(system, options)
        return system, compile_system(system)
    except CedecoupleError as err:
        try:
            exposed = load_system(file, check=False).exposed_ports
        except CedecoupleError:
            exposed = {}
        if not exposed:
            raise
        raise CliError(f"{err}; 'cedecouple validate --no-compile {file}' checks a subsystem's "
                       "file on its own") from None


def run_validate(args) -> int:
    if args.no_compile and args.parameters:  # it would print nothing of them
        raise CliError("--parameters lists the compiled model's parameters: drop --no-compile")
    if args.no_compile:
        system = load_system(args.file, check=False)
        apply_options(system, args.options)
        print(f"{args.file}: OK (loaded: {len(system.components)} components, "
              f"{len(system.connections)} connections, ports: "
              f"{', '.join(system.exposed_ports) or 'none'})")
        if args.list_options:
            _print_options(system)
        return 0
    system, model = _validated(args.file, args.options)
    print(f"{args.file}: OK")
    print(f"  {model}")
    if system.exposed_ports:
        print(f"  ports: {', '.join(system.exposed_ports)} (for a system that includes this one, "
              "which connects them; on their own they are open)")
    print(f"  states: {', '.join(model.state_names) or 'none'}")
    if model.alg_names:
        print(f"  algebraic: {', '.join(model.alg_names)}")
    print(f"  outputs: {', '.join(model.out_names) or 'none'}")
    print(f"  metrics: {', '.join(model.flat.metrics) or 'none'}")
    print(f"  events: {', '.join(model.event_names) or 'none'}")
    if args.list_options:
        _print_options(system)
    if args.parameters:
        units = model.units
        w = max((len(n) for n in model.parameter_names), default=0)
        print("  parameters:")
        for n in model.parameter_names:
            u = units.get(n, "")
            typical = model.free_params[n].decl.typical
            print(f"    {n:<{w}}  {model.defaults[n]:.6g}" + (f" {u}" if u and u != "1" else "")
                  + (f"  (typical {format_quantity(typical[0], u)} to {format_quantity(typical[1], u)})"
                     if typical else "")
                  + ("  (no effect on this model)" if n in model.unused_parameters else ""))
    return 0


def _print_options(system) -> None:
    """The component options: path, value (as YAML writes it) and doc."""
    import yaml
    options = system.options()
    w = max((len(n) for n in options), default=0)
    print("  options:" + ("" if options else " none"))
    for name, (value, doc) in options.items():
        shown = yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip() \
            if isinstance(value, (bool, int, float, str, type(None))) else type(value).__name__
        print(f"    {name:<{w}}  {shown}" + (f"  ({doc})" if doc else ""))


def add_components(sub) -> None:
    p = sub.add_parser("components", help="list the component types with parameters, units, "
                       "defaults and ports",
                       description="The component library: every type a YAML file can name.")
    p.add_argument("names", nargs="*", metavar="NAME", help="only these types")
    p.add_argument("--markdown", action="store_true", help="Markdown (as in docs/yaml.md)")
    p.set_defaults(func=run_components)


def run_components(args) -> int:
    types = registry.component_types()
    if args.names:
        chosen = {}
        for n in args.names:
            try:
                registry.get_component_type(n)
            except CedecoupleError as err:
                raise CliError(str(err)) from None
            chosen[n] = types[n]
        types = chosen
    text = registry.markdown(types) if args.markdown else registry.text_reference(types)
    sys.stdout.write(text)
    return 0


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


#: command name -> function adding its subparser (sets ``func``)
COMMANDS: dict[str, Callable] = {
    "simulate": add_simulate,
    "validate": add_validate,
    "components": add_components,
    "plot": add_plot,
    "sensitivity": add_sensitivity,
    "sweep": add_sweep,
    "optimize": add_optimize,
    "export": add_export,
}


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__
    parser = argparse.ArgumentParser(
        prog="cedecouple",
        description="Dynamics of collision-decoupling robot end-effectors: simulate YAML models.")
    parser.add_argument("--version", action="version", version=f"cedecouple {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                parser_class=CommandParser)
    for add in COMMANDS.values():
        add(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as one line on stderr, without the source line Python would show."""
    print(f"cedecouple: warning: {message}", file=sys.stderr)


def _report_interrupt(err: KeyboardInterrupt, written: list[str]) -> None:
    """What was kept and how to resume (``written``: the files the command completed
    before the interrupt); a second Ctrl-C meanwhile is ignored."""
    import threading
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
    kept = ", ".join(dict.fromkeys(written))
    try:
        print("cedecouple: interrupted" + (
            f": {err}" if str(err) else
            f"; written before it: {kept}; the other outputs were not (run the command again)"
            if kept else "; no output file was written (run the command again)"), file=sys.stderr)
    finally:
        if main_thread:
            signal.signal(signal.SIGINT, previous)


def _plain_streams() -> None:
    """Where stdout or stderr cannot write the micro sign (PYTHONIOENCODING=ascii, a C
    locale), quantities write the prefix as "u" and any other such character is escaped,
    instead of a UnicodeEncodeError after the work."""
    from ..core import unitformat
    for stream in (sys.stdout, sys.stderr):
        try:
            "\u00b5".encode(getattr(stream, "encoding", None) or "utf-8")
        except (UnicodeEncodeError, LookupError):
            unitformat.MICRO = "u"
            if hasattr(stream, "reconfigure"):
                stream.reconfigure(errors="backslashreplace")


def _drop_stdout() -> None:
    """Point stdout at /dev/null, so that Python's flush at exit finds no broken pipe."""
    import os
    if sys.stdout is sys.__stdout__ and sys.stdout is not None:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status (0 success, 1 error, 2 usage, 130
    interrupted, 141 when the reader of stdout went away)."""
    _plain_streams()
    parser = build_parser()
    done_before = written_count()
    try:
        args = parser.parse_args(argv)
        place_files(args)
    except SystemExit as exc:  # --help, --version, usage errors
        return int(exc.code or 0)
    try:
        with warnings.catch_warnings(), watch():  # watch: Ctrl-C anywhere gives exit 130
            warnings.showwarning = _show_warning
            return int(args.func(args) or 0)
    except KeyboardInterrupt as err:
        _report_interrupt(err, written(done_before))
        return 130
    except CedecoupleError as err:
        print(f"cedecouple: error: {err}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # stdout's reader left (| head): stop quietly, as a pipe's writer does
        _drop_stdout()
        return 128 + signal.SIGPIPE
    except OSError as err:
        where = f"{err.filename}: " if err.filename else ""
        print(f"cedecouple: error: {where}{err.strerror or err}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
