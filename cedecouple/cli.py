"""The ``cedecouple`` command line.

::

    cedecouple simulate FILE [--set NAME=VALUE ...] [--t-end T] [--json OUT] [--csv OUT] [--plot OUT.png]
    cedecouple validate FILE
    cedecouple components [NAME ...] [--markdown]
    cedecouple plot RESULT.csv [--y NAME ...] -o OUT.png
    cedecouple sensitivity | sweep | optimize ...   (see cedecouple.cli_analysis)

Every command has ``--help``. The exit status is 0 on success, 1 on any error (the
message goes to stderr, without a traceback for cedecouple's own errors) and 2 on a
command-line usage error.

Adding a command: write ``add_NAME(subparsers)`` that creates its parser and sets
``func`` to a ``run_NAME(args) -> int``, and list it in :data:`COMMANDS`. The helpers
:func:`load_system`, :func:`compile_system`, :func:`parse_sets`, :func:`simulate_args`
and :func:`write_json` are shared by the commands.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import registry
from .errors import CedecoupleError, ParameterError, suggest
from .expressions import ExpressionError, infer_dimension
from .units import DimensionError, UnitError, dimension_name, to_si, unit_dimension, unit_text

__all__ = ["main", "build_parser", "COMMANDS", "CliError", "load_system", "compile_system",
           "parse_sets", "simulate_args", "write_json", "result_units", "plot_result"]


class CliError(CedecoupleError, ValueError):
    """A command-line error (bad argument, missing file); printed without a traceback."""


# ---------------------------------------------------------------------------- helpers

def load_system(path: str, check: bool = True):
    """Load a YAML system file (a YamlError names file, line and key)."""
    from .yamlio import load
    if not Path(path).exists():
        raise CliError(f"{path}: no such file")
    return load(path, check=check)


def compile_system(system):
    """Compile, reporting a well-posedness error at the YAML definition it names."""
    from .yamlio import locate_error
    try:
        return system.compile()
    except CedecoupleError as err:
        if getattr(system, "yaml_file", None):
            raise locate_error(system, err) from None
        raise


def parse_sets(model, sets: list[str] | None) -> dict[str, float]:
    """``NAME=VALUE`` strings -> {flat parameter name: SI value}.

    NAME is a top-level parameter or a full dotted parameter path; VALUE a number (in
    the parameter's declared unit) or a quantity such as ``10 ms``, converted to it."""
    out: dict[str, float] = {}
    for item in sets or []:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            hint = (" (give FILE before --set, or end the list with --)"
                    if item.endswith((".yaml", ".yml")) else "")
            raise CliError(f"--set '{item}': expected NAME=VALUE, e.g. --set dead_time=10ms" + hint)
        if name in model.dep_params:
            fp = model.dep_params[name]
            raise CliError(f"--set {name}: this parameter is bound to an expression of other "
                           f"parameters ({fp.expr}); set those instead")
        if name not in model.free_params:
            raise CliError(f"--set {name}: the model has no parameter '{name}'."
                           + suggest(name, model.parameter_names)
                           + " Run 'cedecouple validate FILE --parameters' for the list")
        decl = model.free_params[name].decl
        try:
            out[name] = to_si(value, decl.unit, what=f"--set {name}")
        except UnitError as err:
            raise CliError(str(err)) from None
    return out


def simulate_args(system, args) -> dict[str, Any]:
    """Keyword arguments of Model.simulate from the file and the command line."""
    from .yamlio import simulation_options
    over = {}
    for key in ("t_end", "dt"):
        v = getattr(args, key, None)
        if v is not None:
            try:
                over[key] = to_si(v, "s", what=f"--{key.replace('_', '-')}")
            except UnitError as err:
                raise CliError(str(err)) from None
    for key in ("n_out", "rtol", "atol"):
        v = getattr(args, key, None)
        if v is not None:
            over[key] = v
    try:
        return simulation_options(system, **over)
    except ParameterError as err:
        raise CliError(str(err)) from None


def _clean(obj):
    """JSON-safe: NaN and infinities become null, numpy scalars plain numbers."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, (int, str, bool)) or obj is None:
        return obj
    return str(obj)


def write_json(path, data) -> Path:
    """Write JSON atomically (a temporary file then a rename), so a failure never leaves
    a half-written file or destroys an earlier one."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(_clean(data), fh, indent=2, allow_nan=False)
        fh.write("\n")
    tmp.replace(path)
    return path


def _system_at(system, prefix: str):
    cur = system
    for part in [p for p in prefix.split(".") if p]:
        cur = cur.components.get(part, cur)
    return cur


def result_units(model, system=None) -> dict[str, str]:
    """The unit of every variable, output and parameter of a model, by flat name.

    Output units are the declared ones (``unit:`` in YAML) or inferred from the
    expression; "" where unknown."""
    fm = model.flat
    units = {n: v.unit for n, v in fm.variables.items()}
    units.update({n: p.decl.unit for n, p in fm.parameters.items()})
    units.update({n: "s" for n in fm.events})
    dims = {n: unit_dimension(u) for n, u in units.items()}
    for name, (prefix, spec) in fm.outputs.items():
        rel = name[len(prefix):]
        declared = None
        if system is not None:
            declared = getattr(_system_at(system, prefix), "output_units", {}).get(rel)
        if declared:
            units[name] = declared
        elif isinstance(spec, str):
            local = {"time": unit_dimension("s")}
            local.update({n[len(prefix):]: d for n, d in dims.items() if n.startswith(prefix)})
            try:
                units[name] = unit_text(infer_dimension(spec, local))
            except (DimensionError, ExpressionError):
                units[name] = ""
        else:
            units[name] = ""
        dims[name] = unit_dimension(units[name])
    return units


def metric_units(model, units: dict[str, str]) -> dict[str, str]:
    """The unit of each metric: seconds for ``event``, else the unit of what it reduces."""
    from .metrics import parse_metrics
    out = {}
    for name, m in parse_metrics(model.flat.metrics).items():
        out[name] = "s" if m.kind == "event" else units.get(m.of or "", "")
    return out


def _label(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def plot_result(result, names: list[str], path, units: dict[str, str] | None = None,
                title: str | None = None) -> Path:
    """Plot ``names`` against time, one panel per unit, event times as dashed lines;
    written atomically to ``path`` (format from its suffix)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    units = units or {}
    for n in names:
        if n not in result:
            raise CliError(f"result has no variable or output '{n}'." + suggest(n, result.names))
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(units.get(n, ""), []).append(n)
    if len(groups) > 6:  # too many units for one panel each: one panel per name group
        keys = list(groups)
        merged = {k: groups[k] for k in keys[:5]}
        merged["(other)"] = [n for k in keys[5:] for n in groups[k]]
        groups = merged
    fig, axes = plt.subplots(len(groups), 1, sharex=True, squeeze=False,
                             figsize=(8, 2.2 + 2.0 * len(groups)))
    for ax, (unit, members) in zip(axes[:, 0], groups.items()):
        for n in members:
            u = units.get(n, "")
            ax.plot(result.t, result[n], label=n if unit != "(other)" else _label(n, u))
        if unit and unit != "(other)":
            name = dimension_name(unit_dimension(unit))
            ax.set_ylabel(f"{name} [{unit}]" if name else f"[{unit}]")
        else:
            ax.set_ylabel("value")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
        for ename, te in (result.events or {}).items():
            if te is not None:
                ax.axvline(te, color="0.4", linestyle="--", linewidth=0.8)
    for ename, te in (result.events or {}).items():
        if te is not None:
            axes[0, 0].annotate(ename, (te, 1.0), xycoords=("data", "axes fraction"),
                                fontsize="x-small", rotation=90, va="top", ha="right", color="0.3")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(title or result.model_name or "")
    fig.tight_layout()
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    tmp = path.with_name(path.name + ".tmp")
    try:
        fig.savefig(tmp, format=fmt, dpi=120)
    except ValueError as err:
        plt.close(fig)
        raise CliError(f"{path}: cannot write this format ({err})") from None
    plt.close(fig)
    tmp.replace(path)
    return path


def _default_plot_names(model) -> list[str]:
    """The file's own outputs (its subsystems' if it has none), else the states.

    Outputs that only restate another one for a metric (``max(x, 0)``) are left out."""
    outs = [n for n in model.out_names if "." not in n] or list(model.out_names)
    helpers = {n for n in outs if n.endswith(("_nonneg", "_clamped"))}
    return [n for n in outs if n not in helpers] or list(model.state_names)


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:.6g}"


# ---------------------------------------------------------------------------- commands

def add_run_arguments(p) -> None:
    """--set and the simulation settings, shared by every command that simulates."""
    p.add_argument("--set", dest="sets", metavar="NAME=VALUE", action="extend", nargs="+",
                   default=[], help="set a parameter: a top-level name or a dotted path, the "
                   "value a number in the parameter's unit or a quantity (--set dead_time=10ms)")
    p.add_argument("--t-end", metavar="T", help="end time (s, or a quantity such as 550ms)")
    p.add_argument("--dt", metavar="DT", help="output step (s, or a quantity such as 1ms)")
    p.add_argument("--n-out", type=int, metavar="N", help="number of output points")
    p.add_argument("--rtol", type=float, help="relative tolerance of the integrator")
    p.add_argument("--atol", type=float, help="absolute tolerance of the integrator")


def add_simulate(sub) -> None:
    p = sub.add_parser("simulate", help="simulate a YAML model, print its metrics, write results",
                       description="Load FILE, compile it, simulate it with the settings of its "
                       "'simulation' section (overridden by the options below), print the "
                       "metrics, and write the results.")
    p.add_argument("file", metavar="FILE", help="YAML system file")
    add_run_arguments(p)
    p.add_argument("--json", metavar="OUT", help="write metrics, parameters, events and solver "
                   "statistics as JSON")
    p.add_argument("--csv", metavar="OUT", help="write every variable and output as CSV")
    p.add_argument("--plot", metavar="OUT.png", help="write a plot (the outputs, or the states "
                   "if there are none; see --y)")
    p.add_argument("--y", nargs="+", metavar="NAME", help="what to plot (variables or outputs)")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing on success")
    p.set_defaults(func=run_simulate)


def prepare(args):
    """The command's FILE loaded and compiled, and its --set values: (system, model, params)."""
    system = load_system(args.file)
    model = compile_system(system)
    return system, model, parse_sets(model, args.sets)


def run_simulate(args) -> int:
    system, model, params = prepare(args)
    kwargs = simulate_args(system, args)
    result = model.simulate(params=params, **kwargs)
    units = result_units(model, system)
    m_units = metric_units(model, units)
    result.units = units  # kept with the CSV once Result persists units (see plot)
    if args.csv:
        result.to_csv(args.csv)
    if args.json:
        write_json(args.json, {
            "model": model.name,
            "file": str(args.file),
            "metrics": result.metrics,
            "parameters": result.parameters,
            "events": result.events,
            "solver": result.stats,
            "simulation": kwargs,
            "set": params,
            "units": {"metrics": m_units,
                      "parameters": {n: units.get(n, "") for n in result.parameters}},
        })
    if args.plot:
        names = args.y or _default_plot_names(model)
        plot_result(result, names, args.plot, units, title=model.name)
    if not args.quiet:
        print(f"{model.name}: simulated 0 to {result.t[-1]:g} s ({len(result.t)} points, "
              f"{result.stats.get('nsteps', '?')} steps, {result.stats.get('wall_time', 0):.3g} s)")
        for name, te in result.events.items():
            print(f"  event  {name}: " + (f"t = {te:.6g} s" if te is not None else "did not fire"))
        if result.metrics:
            w = max(len(n) for n in result.metrics)
            for name, v in result.metrics.items():
                u = m_units.get(name, "")
                print(f"  {name:<{w}}  {_fmt(v)}" + (f" {u}" if u and _fmt(v) != "n/a" else ""))
        for what, path in (("csv", args.csv), ("json", args.json), ("plot", args.plot)):
            if path:
                print(f"  wrote {path}")
    return 0


def add_validate(sub) -> None:
    p = sub.add_parser("validate", help="check a YAML model (load and compile it)",
                       description="Load FILE and compile it: report the first error with "
                       "file, line and key, or a summary of the model.")
    p.add_argument("file", metavar="FILE", help="YAML system file")
    p.add_argument("--parameters", action="store_true",
                   help="also list the free parameters with their values and units")
    p.add_argument("--no-compile", action="store_true",
                   help="only load the file (for a file meant to be used as a subsystem)")
    p.set_defaults(func=run_validate)


def run_validate(args) -> int:
    system = load_system(args.file, check=not args.no_compile)
    if args.no_compile:
        print(f"{args.file}: OK (loaded: {len(system.components)} components, "
              f"{len(system.connections)} connections, ports: "
              f"{', '.join(system.exposed_ports) or 'none'})")
        return 0
    model = compile_system(system)
    print(f"{args.file}: OK")
    print(f"  {model}")
    print(f"  states: {', '.join(model.state_names) or 'none'}")
    if model.alg_names:
        print(f"  algebraic: {', '.join(model.alg_names)}")
    print(f"  outputs: {', '.join(model.out_names) or 'none'}")
    print(f"  metrics: {', '.join(model.flat.metrics) or 'none'}")
    print(f"  events: {', '.join(model.event_names) or 'none'}")
    if args.parameters:
        units = result_units(model, system)
        w = max((len(n) for n in model.parameter_names), default=0)
        print("  parameters:")
        for n in model.parameter_names:
            u = units.get(n, "")
            print(f"    {n:<{w}}  {model.defaults[n]:.6g}" + (f" {u}" if u and u != "1" else ""))
    return 0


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
    p = sub.add_parser("plot", help="plot a result saved with 'simulate --csv'",
                       description="Replot a CSV result written by 'cedecouple simulate --csv'.")
    p.add_argument("result", metavar="RESULT.csv", help="CSV file written by simulate --csv")
    p.add_argument("--y", nargs="+", metavar="NAME", help="variables or outputs to plot "
                   "(default: the top-level outputs, names without a dot)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.png", help="image file to write")
    p.add_argument("--title", help="figure title (default: the model name)")
    p.set_defaults(func=run_plot)


def run_plot(args) -> int:
    from .result import Result
    path = Path(args.result)
    if not path.is_file():
        raise CliError(f"{path}: no such file")
    try:
        result = Result.from_csv(path)
    except (ValueError, OSError, IndexError) as err:
        raise CliError(f"{path}: not a result CSV ({err})") from None
    names = args.y or [n for n in result.names if "." not in n]
    if not names:
        raise CliError(f"{path}: give the names to plot with --y (e.g. --y {result.names[0]})")
    units = dict(getattr(result, "units", {}) or {})
    plot_result(result, names, args.output, units, title=args.title)
    print(f"wrote {args.output}")
    return 0


#: command name -> function adding its subparser (sets ``func``)
COMMANDS: dict[str, Callable] = {
    "simulate": add_simulate,
    "validate": add_validate,
    "components": add_components,
    "plot": add_plot,
}


def _analysis_commands() -> None:
    from .cli_analysis import add_optimize, add_sensitivity, add_sweep
    COMMANDS.setdefault("sensitivity", add_sensitivity)
    COMMANDS.setdefault("sweep", add_sweep)
    COMMANDS.setdefault("optimize", add_optimize)


def build_parser() -> argparse.ArgumentParser:
    _analysis_commands()
    from . import __version__
    parser = argparse.ArgumentParser(
        prog="cedecouple",
        description="Dynamics of collision-decoupling robot end-effectors: simulate YAML models.")
    parser.add_argument("--version", action="version", version=f"cedecouple {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in COMMANDS.values():
        add(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status (0 success, 1 error, 2 usage)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, usage errors
        return int(exc.code or 0)
    try:
        return int(args.func(args) or 0)
    except CedecoupleError as err:
        print(f"cedecouple: error: {err}", file=sys.stderr)
        return 1
    except OSError as err:
        print(f"cedecouple: error: {err.filename or ''}: {err.strerror or err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("cedecouple: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
