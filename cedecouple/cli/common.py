"""Helpers shared by the commands: loading, compiling, ``--set`` values, JSON, units,
plots. The commands' modules (:mod:`cedecouple.cli.main`, ``simulate``, ``plot``,
``analysis``, ``export``) import them."""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
from pathlib import Path
from typing import Any


from ..files import atomic_write, check_output, metadata_path
from ..errors import CedecoupleError, ParameterError, suggest
from ..simulate.result import json_safe
from ..simulate.plotting import plot_result  # noqa: F401  (kept for the commands' imports)
from ..core.quantities import to_si
from ..core.units import UnitError, parse_unit

__all__ = ["CliError", "load_system", "compile_system", "parse_sets", "check_parameter", "simulate_args",
           "write_json", "metric_units", "plot_result", "add_run_arguments", "add_set_argument",
           "add_option_argument", "apply_options",
           "add_file_argument", "place_files", "file_backend", "ListOption", "CommandParser", "prepare",
           "check_outputs"]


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
    given: dict[str, str] = {}
    for item in sets or []:
        name, sep, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not sep or not name or not value:
            raise CliError(f"--set '{item}': expected NAME=VALUE, e.g. --set dead_time=10ms")
        check_parameter(model, name, "--set")
        if name in given:
            raise CliError(f"--set {name} is given twice ({given[name]} and {value}); give it once")
        given[name] = value
        decl = model.free_params[name].decl
        try:
            out[name] = to_si(value, decl.unit, what=f"--set {name}")
        except UnitError as err:
            raise CliError(str(err)) from None
        decl.check(name, out[name])  # its own bounds, before any run (a sweep's every point)
    return out


#: what the message of a bound parameter asks for, by option ("set" for the others)
_INSTEAD = {"--wrt": "differentiate with respect to", "--param": "sweep", "--vary": "vary"}


def check_parameter(model, name: str, option: str) -> None:
    """Raise :class:`CliError` (naming ``option``) unless ``name`` is a free parameter."""
    if name in model.free_params:
        return
    if name in model.dep_params:
        raise CliError(f"{option} {name}: this parameter is bound to an expression of other "
                       f"parameters ({model.dep_params[name].expr}); "
                       f"{_INSTEAD.get(option, 'set')} those instead")
    raise CliError(f"{option} {name}: the model has no parameter '{name}'."
                   + suggest(name, model.parameter_names)
                   + " Run 'cedecouple validate FILE --parameters' for the list")


def picked(option: str, patterns, names, owner: str, what: str = "variable or output") -> list[str]:
    """The ``names`` that an option's names and patterns pick
    (:func:`~cedecouple.simulate.names.match_names`; ``owner`` and ``what`` word its
    message); one that picks nothing is a :class:`CliError` naming the option and it."""
    from ..errors import UnknownNameError
    from ..simulate.names import is_pattern, match_names
    try:
        return match_names(patterns, names, owner, what)
    except UnknownNameError as err:  # a pattern's message starts with it, a name's does not
        raise CliError(f"{option} " + ("" if is_pattern(err.name) else f"{err.name}: ") + str(err)) from None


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
    a half-written file or destroys an earlier one; ``"-"``: on stdout."""
    if str(path) == "-":
        json.dump(json_safe(data), sys.stdout, indent=2, allow_nan=False)
        sys.stdout.write("\n")
        sys.stdout.flush()
        return Path(path)
    path = Path(path)
    with atomic_write(path) as fh:
        json.dump(json_safe(data), fh, indent=2, allow_nan=False)
        fh.write("\n")
    return path


#: the outputs that are a CSV with a metadata sidecar, and the ones that are an image
_TABLE_OPTIONS = ("--csv", "--out")
_IMAGE_OPTIONS = ("--plot", "-o")


def check_outputs(outputs: dict, reads=()) -> None:
    """Refuse, before any work, an output that cannot be written (a missing folder, a
    directory, '-', an image format matplotlib lacks), two outputs in one file (a CSV's
    sidecar included) and an output over a file the command reads (``reads``: the model
    and its includes, the result plotted), so that a long run does not end in that
    error or destroy its input. ``outputs``: option (``--csv``) -> path; None skipped (and
    the '-' of a JSON written on stdout, by the caller)."""
    from ..simulate.plotting import check_image_format
    claimed: dict[Path, str] = {}
    for option, path in outputs.items():
        if path is None:
            continue
        if path == "":
            raise CliError(f"{option} '': an empty file name; give a file name")
        real, direct = check_output(path)
        if option in _IMAGE_OPTIONS:
            file_backend()  # before matplotlib is imported
            check_image_format(path)
        if direct:  # /dev/null may take every output
            continue
        for f in [real] + ([metadata_path(real)] if option in _TABLE_OPTIONS else []):
            if f in claimed:
                raise CliError(f"{option} {path}: {claimed[f]} writes '{f.name}' too; give each "
                               "output its own file")
            claimed[f] = f"{option} {path}" + (" (its metadata)" if f != real else "")
    for source in reads:
        f = Path(os.path.realpath(source))
        if f in claimed:
            raise CliError(f"{claimed[f]}: would overwrite {source}, which this command reads; "
                           "give another file name")


def metric_units(model, units: dict[str, str]) -> dict[str, str]:
    """The unit of each of the model's metrics, from the units of what it reduces."""
    from ..analysis.metrics import metric_unit, parse_metrics
    return {name: metric_unit(m, units) for name, m in parse_metrics(model.flat.metrics).items()}


def file_backend() -> None:
    """Draw plots for files (matplotlib's Agg backend): the command line has no display,
    and an MPLBACKEND matplotlib cannot read would stop its import with a traceback."""
    import os
    os.environ["MPLBACKEND"] = "Agg"
    import matplotlib
    matplotlib.use("Agg")


def _fmt(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "n/a"
    return f"{v:.6g}"


# ---------------------------------------------------------------------------- commands

_FILE_SUFFIXES = (".yaml", ".yml", ".csv")


#: an item, never a file, whatever its value holds (a unit such as N/m, m/s): ``NAME=VALUE``
#: (``c.k=1e5 N/m``), a constraint (``"v_end <= 2 m/s"``) or a quantity (``--each v=1m/s 2m/s``)
_ITEM = re.compile(r"\s*[A-Za-z_][\w.]*\s*=|.*[<>]|\s*[+-]?\.?\d")


def _is_file_token(token: str) -> bool:
    if token.lower().endswith(_FILE_SUFFIXES):
        return True
    # a path separator, but not in an item's value: a unit such as N/m or m/s
    return not _ITEM.match(token) and ("/" in token or "\\" in token)


class ListOption(argparse.Action):
    """A list-valued option with one syntax everywhere: ``--x a b``, ``--x a,b`` and
    ``--x a --x b`` all give ``[a, b]``.

    ``split``: "," splits every value at its commas; "assignments" splits only before
    a ``NAME=`` (``--set a=1,b=2``; a value may hold commas, as in ``--each``); None keeps
    each value whole (a constraint such as ``"max(a, b) <= 1"``). A token that is a file
    (ends with .yaml, .yml, .csv or holds a path separator, and is not ``NAME=VALUE``, a
    constraint or a quantity: ``c.k=1e5N/m``, ``"v <= 2 m/s"``, ``2m/s`` are items) and, with ``need_equals``, a token without ``=``, is not an
    item but the command's FILE, handed back to it: so options may come before FILE
    (``simulate --set dead_time=10ms FILE``)."""

    def __init__(self, option_strings, dest, split: str | None = ",", need_equals=False, **kwargs):
        kwargs.setdefault("nargs", "+")
        super().__init__(option_strings, dest, **kwargs)
        self.split = split
        self.need_equals = need_equals

    def __call__(self, parser, namespace, values, option_string=None):
        items = list(getattr(namespace, self.dest, None) or [])
        stray = list(getattr(namespace, "_stray", None) or [])
        taken = 0
        for value in values:
            if taken and (_is_file_token(value) or (self.need_equals and "=" not in value)):
                stray.append(value)
                continue
            taken += 1
            items.extend(_split_list(value, self.split))
        setattr(namespace, self.dest, items)
        namespace._stray = stray


def _split_list(value: str, how: str | None) -> list[str]:
    if how == ",":
        return [v.strip() for v in value.split(",") if v.strip()]
    if how == "assignments":
        return [v.strip() for v in re.split(r",(?=\s*[A-Za-z_][\w.]*\s*=)", value) if v.strip()]
    return [value]


def add_file_argument(p, metavar: str = "FILE", help: str = "YAML system file", many: bool = False,
                      dest: str = "file") -> None:
    """The command's positional FILE (or FILE ...), which may come after its options;
    see :class:`ListOption` and :func:`place_files`."""
    p.add_argument(dest, metavar=metavar, nargs="*" if many else "?", help=help)
    p.set_defaults(_file_argument=(dest, metavar, many), _parser=p)


def place_files(args) -> None:
    """Give the command its FILE when a list option took it (options before FILE);
    a usage error (exit status 2) if FILE is missing or a token is left over."""
    stray = args.__dict__.pop("_stray", None)
    listed, stray = stray is not None, stray or []  # listed: a list option was given
    spec = args.__dict__.pop("_file_argument", None)
    parser = args.__dict__.pop("_parser", None)
    if spec is None:
        return
    dest, metavar, many = spec
    current = getattr(args, dest)
    if many:
        current = list(current or []) + stray
        stray = []
    elif current is None and stray:
        current = stray.pop(0)
    if stray:
        parser.error(f"unrecognized arguments: {' '.join(stray)}" + _unit_hint(stray))
    if not current:
        parser.error(f"the following arguments are required: {metavar}" + (
            " (after a list option, a file without a .yaml, .yml or .csv suffix is read as an "
            "item: write ./FILE, or put the option after FILE)" if listed else ""))
    setattr(args, dest, current)


def _unit_hint(stray: list[str]) -> str:
    """A note where a left-over token is a unit (``--set orifice_radius=8 mm``: the value
    was read as 8 m's number, its unit left over)."""
    for token in stray:
        if re.fullmatch(r"[A-Za-zµ][\w.^/*()µ-]*", token):
            try:
                parse_unit(token)
            except UnitError:
                continue
            return (f" ('{token}' is a unit: write a value and its unit as one argument, without "
                    "a space (orifice_radius=8mm) or in quotes ('orifice_radius=8 mm'))")
    return ""


class CommandParser(argparse.ArgumentParser):
    """A subcommand's parser: its FILE, optional for argparse (see :func:`place_files`),
    is shown as required in the usage line."""

    def _required(self, text: str) -> str:
        spec = self._defaults.get("_file_argument")
        if spec:
            mv = spec[1]
            text = text.replace(f"[{mv} ...]", f"{mv} [{mv} ...]").replace(f"[{mv}]", mv)
        return text

    def format_usage(self):
        return self._required(super().format_usage())

    def format_help(self):
        return self._required(super().format_help())


def add_set_argument(p, help_text: str | None = None) -> None:
    p.add_argument("--set", dest="sets", metavar="NAME=VALUE", action=ListOption, split="assignments",
                   need_equals=True, default=[],
                   help=help_text or "set parameters: a top-level name or a dotted path, the value "
                   "a number in the parameter's unit or a quantity (--set dead_time=10ms "
                   "orifice_radius=6mm, or comma-separated)")


def add_option_argument(p) -> None:
    p.add_argument("--option", dest="options", metavar="NAME=VALUE", action=ListOption,
                   split="assignments", need_equals=True, default=[],
                   help="set a component option before compiling (options shape the equations): "
                   "its dotted path and a YAML value (--option effector.gas.absolute=true); "
                   "'cedecouple validate FILE --options' lists them")


def apply_options(system, options) -> None:
    """The ``--option NAME=VALUE`` items set on ``system`` (VALUE read as YAML: true,
    3, falling), each checked by its component; before it is compiled."""
    import yaml
    given: set[str] = set()
    for item in options or []:
        name, sep, value = (part.strip() for part in item.partition("="))
        if not sep or not name or not value:
            raise CliError(f"--option '{item}': expected NAME=VALUE, e.g. --option effector.gas.absolute=true")
        if name in given:
            raise CliError(f"--option {name} is given twice; give it once")
        given.add(name)
        try:
            system.set_option(name, yaml.safe_load(value))
        except yaml.YAMLError as err:
            first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
            raise CliError(f"--option {name}: {value!r} is not a YAML value ({first})") from None
        except CedecoupleError as err:
            raise CliError(f"--option {name}: {err}") from None


def add_run_arguments(p) -> None:
    """--set, --option and the simulation settings, shared by every command that simulates."""
    add_set_argument(p)
    add_option_argument(p)
    p.add_argument("--t-end", metavar="T", help="end time (s, or a quantity such as 550ms)")
    p.add_argument("--dt", metavar="DT", help="output step (s, or a quantity such as 1ms)")
    p.add_argument("--n-out", type=int, metavar="N", help="number of output points")
    p.add_argument("--rtol", type=float, help="relative tolerance of the integrator")
    p.add_argument("--atol", type=float, help="absolute tolerance of the integrator")


def prepare(args):
    """The command's FILE loaded and compiled, and its --set values: (system, model, params)."""
    system = load_system(args.file)
    apply_options(system, getattr(args, "options", ()))
    model = compile_system(system)
    return system, model, parse_sets(model, args.sets)
