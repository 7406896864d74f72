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

This module holds :func:`main` (exit statuses, warnings, Ctrl-C, a reader of stdout that
went away), the parser of :data:`COMMANDS` and the ``validate`` and ``components``
commands; ``simulate`` is :mod:`cedecouple.cli.simulate`, ``plot``
:mod:`cedecouple.cli.plot`.

Adding a command: write ``add_NAME(subparsers)`` that creates its parser and sets
``func`` to a ``run_NAME(args) -> int``, and list it in :data:`COMMANDS`. The helpers in
:mod:`cedecouple.cli.common` (:func:`load_system`, :func:`compile_system`, :func:`parse_sets`, :func:`simulate_args`
and :func:`write_json`) are shared by the commands.
"""

from __future__ import annotations

import argparse
import signal
import sys
import warnings
from typing import Callable

from ..core import registry
from ..core.unitformat import format_quantity
from ..errors import CedecoupleError
from ..files import written, written_count
from ..interrupts import watch

from .analysis import add_optimize, add_sensitivity, add_sweep
from .common import (CliError, CommandParser, add_file_argument, add_option_argument, apply_options,
                     compile_system, load_system, place_files)
from .export import add_export
from .plot import add_plot
from .simulate import add_simulate

__all__ = ["main", "build_parser", "COMMANDS"]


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
