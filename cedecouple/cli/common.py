"""Helpers shared by the commands: loading, compiling, ``--set`` values, JSON, units,
plots. Both :mod:`cedecouple.cli.main` and :mod:`cedecouple.cli.analysis` import them."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any


from ..errors import CedecoupleError, ParameterError, suggest
from ..simulate.result import json_safe
from ..core.units import UnitError, dimension_name, to_si, unit_dimension

__all__ = ["CliError", "load_system", "compile_system", "parse_sets", "check_parameter", "simulate_args",
           "write_json", "metric_units", "plot_result", "add_run_arguments", "prepare"]


class CliError(CedecoupleError, ValueError):
    """A command-line error (bad argument, missing file); printed without a traceback."""


# ---------------------------------------------------------------------------- helpers

def load_system(path: str, check: bool = True):
    """Load a YAML system file (a YamlError names file, line and key)."""
    from ..io.yamlio import load
    if not Path(path).exists():
        raise CliError(f"{path}: no such file")
    return load(path, check=check)


def compile_system(system):
    """Compile, reporting a well-posedness error at the YAML definition it names."""
    from ..io.yamlio import locate_error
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
        check_parameter(model, name, "--set")
        decl = model.free_params[name].decl
        try:
            out[name] = to_si(value, decl.unit, what=f"--set {name}")
        except UnitError as err:
            raise CliError(str(err)) from None
    return out


def check_parameter(model, name: str, option: str) -> None:
    """Raise :class:`CliError` (naming ``option``) unless ``name`` is a free parameter."""
    if name in model.free_params:
        return
    if name in model.dep_params:
        raise CliError(f"{option} {name}: this parameter is bound to an expression of other "
                       f"parameters ({model.dep_params[name].expr}); set those instead")
    raise CliError(f"{option} {name}: the model has no parameter '{name}'."
                   + suggest(name, model.parameter_names)
                   + " Run 'cedecouple validate FILE --parameters' for the list")


def simulate_args(system, args) -> dict[str, Any]:
    """Keyword arguments of Model.simulate from the file and the command line."""
    from ..io.yamlio import simulation_options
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


def write_json(path, data) -> Path:
    """Write JSON atomically (a temporary file then a rename), so a failure never leaves
    a half-written file or destroys an earlier one."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(json_safe(data), fh, indent=2, allow_nan=False)
        fh.write("\n")
    tmp.replace(path)
    return path


def metric_units(model, units: dict[str, str]) -> dict[str, str]:
    """The unit of each of the model's metrics, from the units of what it reduces."""
    from ..analysis.metrics import metric_unit, parse_metrics
    return {name: metric_unit(m, units) for name, m in parse_metrics(model.flat.metrics).items()}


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


def prepare(args):
    """The command's FILE loaded and compiled, and its --set values: (system, model, params)."""
    system = load_system(args.file)
    model = compile_system(system)
    return system, model, parse_sets(model, args.sets)
