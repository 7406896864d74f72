"""Load a system from a YAML file: ``cedecouple.load(path) -> System``.

The format is documented in ``docs/yaml.md``. In short::

    name: oscillator
    parameters:                     # top-level parameters: value with unit, or a mapping
      stiffness: 100 N/m
      mass: {value: 1 kg, min: 0.1 kg, doc: moving mass}
    components:                     # name -> type and parameter values / options
      wall: {type: Fixed}
      spring: {type: Spring, c: stiffness}
      body: {type: Mass, m: mass, s0: 10 mm}
    subsystems:                     # another file used as a component
      mount: {file: mount.yaml, parameters: {k: 2*stiffness}}
    connections:
      - [wall.flange, spring.flange_a]
      - [spring.flange_b, body.flange_a]
    expose: {flange: body.flange_b} # ports of this file when it is used as a subsystem
    outputs: {spring_force: -spring.f}
    metrics: {peak_force: {max: spring_force}}
    simulation: {t_end: 1 s, dt: 1 ms}

Only plain YAML is read (the node level of ``yaml.SafeLoader``: any tag such as
``!!python/object`` is refused), and every error is a :class:`YamlError` whose message
starts with ``file:line:`` and names the key, with the closest valid name for a typo.

This module keeps the public API and the checks that need the whole hierarchy; the
reading is done by :mod:`cedecouple.io.yamlnodes` (safe nodes with their lines),
:mod:`cedecouple.io.yamlvalues` (values and units) and :mod:`cedecouple.io.yamlbuild`
(one System per file; its subsystems in :mod:`cedecouple.io.yamlsubsystems`, its
outputs, metrics and simulation in :mod:`cedecouple.io.yamloutputs`).
"""

from __future__ import annotations

import functools
import os
import re
from pathlib import Path
from typing import Any

import casadi as ca

from ..errors import CedecoupleError, ModelError, ParameterError, suggest
from ..core.expressions import ExpressionError, infer_dimension, parse_expression
from ..core.dimensions import format_dimension
from ..core.units import DimensionError, unit_dimension
from ..compiler.variable_units import check_output_unit
from ..analysis.metrics import MetricError, check_metric, check_metric_times, check_metric_unit, parse_metrics
from ..core.system import System
from ..simulate.settings import check_settings, merge_settings
from .yamlbuild import TOP_KEYS, SystemBuilder
from .yamlnodes import YamlError, read_text
from .yamloutputs import SIMULATION_KEYS, _strip_metric, exposed_names
from .yamlsubsystems import _show

__all__ = ["YamlError", "load", "loads", "simulation_options", "locate_error", "source_files",
           "SIMULATION_KEYS", "TOP_KEYS"]


# ---------------------------------------------------------------------------- loading

def load(path, check: bool = True) -> System:
    """Load the system described by the YAML file ``path``.

    ``check=True`` also flattens the system to check what needs the whole hierarchy:
    missing required parameters, the names used by outputs and metrics. Use
    ``check=False`` for a file meant to be used as a subsystem of another (an open
    port or a parameter left for the including file to set is then not an error).
    """
    if not isinstance(path, (str, bytes, os.PathLike)):
        raise ModelError(f"load() takes the path of a YAML file, got {type(path).__name__} "
                         f"{path!r:.60}; for YAML text use loads()")
    path = Path(os.fsdecode(path))
    file = _show(path)
    text = read_text(path, file)
    system = SystemBuilder(file, path.parent, [os.path.abspath(path)]).load(text, path.stem)
    system.source = str(path)
    # how a worker process rebuilds this system (a Dask sweep): a picklable call
    system.builder = functools.partial(load, os.path.abspath(path))
    if check:
        _check_system(system)
    return system


def loads(text: str, filename: str = "<string>", base_dir=".", check: bool = True) -> System:
    """Load a system from YAML text; included files are relative to ``base_dir``."""
    if not isinstance(text, (str, bytes)):
        raise ModelError(f"loads() takes YAML text, got {type(text).__name__} {text!r:.60}; "
                         "for a file use load(path)")
    system = SystemBuilder(filename, Path(base_dir), []).load(text, Path(filename).stem or "system")
    system.source = filename
    if check:
        _check_system(system)
    return system


def source_files(system: System) -> list[str]:
    """The YAML files a loaded system was read from: its own and every included one."""
    out = [system.source] if system.source else []
    for comp in system.components.values():
        if isinstance(comp, System):
            out += [f for f in source_files(comp) if f not in out]
    return out


# ---------------------------------------------------------------------------- checks

def _location(system: System, dotted: str, sections=("components", "subsystems", "parameters",
                                                       "inputs", "outputs", "metrics", "ports")):
    """(file, line, key) of the deepest YAML definition behind a dotted name; for a
    component's parameter, the outermost file that gives its value."""
    file = getattr(system, "yaml_file", system.source or "<python>")
    lines = getattr(system, "yaml_lines", {})
    parts = dotted.split(".") if dotted else []
    cur = system
    best = (file, 1, "")
    for i, part in enumerate(parts):
        lines = getattr(cur, "yaml_lines", {})
        file = getattr(cur, "yaml_file", cur.source or "<python>")
        given = ".".join(parts[i:])
        if "components" in sections and ("values", given) in lines:
            where = "subsystems" if ("subsystems", part) in lines else "components"
            inner = ("parameters." if where == "subsystems" else "") + given[len(part) + 1:]
            return file, lines[("values", given)], f"{where}.{part}.{inner}"
        for sec in sections:
            if (sec, part) in lines:
                best = (file, lines[(sec, part)], f"{sec}.{part}")
                break
        comp = cur.components.get(part)
        if isinstance(comp, System) and i < len(parts) - 1:
            cur = comp
            continue
        break
    return best


def locate_error(system: System, err: Exception) -> YamlError:
    """Wrap a core error (flattening, compiling) as a YamlError at the YAML definition
    of the first dotted name its message quotes."""
    if isinstance(err, YamlError):
        return err
    msg = str(err)
    quoted = re.match(r"initial (steady|free|equation|guess) '([^']*)'", msg)
    if quoted:  # an entry of an initial section: there, not at the component it names
        key = "equations" if quoted.group(1) == "equation" else quoted.group(1)
        found = _initial_entry(system, key, quoted.group(2), "")
        if found:
            return YamlError(*found, msg)
    if msg.startswith(("initialization over-specified", "initialization under-specified",
                       "initial equations depend on")):  # the section as a whole
        found = _initial_section(system)
        if found:
            return YamlError(*found, msg)
    for cand in re.findall(r"'([A-Za-z_][\w]*(?:\.[\w]+)*)'", msg):
        file, line, key = _location(system, cand)
        if key:
            return YamlError(file, line, key, msg)
    file = getattr(system, "yaml_file", system.source or "<python>")
    return YamlError(file, 1, "", msg)


def _initial_section(system: System):
    """(file, line, "initial") of the first ``initial:`` section, the file's own or else
    a subsystem's (searched depth first); None if no file has one."""
    lines = getattr(system, "yaml_lines", {})
    if ("initial", "") in lines:
        return getattr(system, "yaml_file", system.source), lines[("initial", "")], "initial"
    for comp in system.components.values():
        found = _initial_section(comp) if isinstance(comp, System) else None
        if found:
            return found
    return None


def _initial_entry(system: System, key: str, text: str, prefix: str):
    """(file, line, key) of the ``initial.KEY`` section that declares ``text`` (as given,
    or under the subsystem path ``prefix``), searched down the subsystems; None if none."""
    entries = system.initialization.get(key, [])
    lines = getattr(system, "yaml_lines", {})
    if ("initial", key) in lines and (text in entries or (text.startswith(prefix)
                                                          and text[len(prefix):] in entries)):
        return getattr(system, "yaml_file", system.source), lines[("initial", key)], f"initial.{key}"
    for name, comp in system.components.items():
        if isinstance(comp, System):
            found = _initial_entry(comp, key, text, f"{prefix}{name}.")
            if found:
                return found
    return None


def _check_required(system: System, inherited: dict[str, Any]):
    file = getattr(system, "yaml_file", system.source or "<python>")
    lines = getattr(system, "yaml_lines", {})
    for pname, decl in system.parameters.items():
        if pname in inherited or system.parameter_values.get(pname) is not None:
            continue
        if decl.default is None:
            raise YamlError(file, lines.get(("parameters", pname), 1), f"parameters.{pname}",
                            f"parameter '{pname}' has no value; give it a value here or set it "
                            "from the including file (subsystems: NAME: parameters:)")
    for cname, comp in system.components.items():
        inner = {k[len(cname) + 1:]: v for k, v in inherited.items() if k.startswith(cname + ".")}
        if isinstance(comp, System):
            _check_required(comp, {**system.overrides.get(cname, {}), **inner})
            continue
        for pname, decl in type(comp)._parameters.items():
            if decl.default is None and pname not in comp.values and pname not in inner:
                raise YamlError(
                    file, lines.get(("components", cname), 1), f"components.{cname}",
                    f"missing required parameter '{pname}' [{decl.unit}] of {type(comp).__name__}"
                    + (f" ({decl.doc})" if decl.doc else "")
                    + "; set it here or from the including file")


def _owner(system: System, prefix: str) -> System:
    """The (sub)system at the dotted ``prefix`` (``effector.``)."""
    owner = system
    for part in [p for p in prefix.split(".") if p]:
        owner = owner.components.get(part, owner)
    return owner


def _check_declared_unit(system: System, name: str, prefix: str, got, what: str) -> None:
    """An output's declared ``unit:`` must have the dimension of its expression."""
    owner = _owner(system, prefix)
    check_output_unit(what, getattr(owner, "output_units", {}).get(name[len(prefix):]), got)


def _output_error_as_written(system: System, name: str, prefix: str, spec: str, names: dict,
                             err: Exception) -> str:
    """The error of output ``name`` in the names its file wrote, where it wrote some
    through a subsystem's exposed port (``robot.flange.ff``, not the inner
    ``robot.flange.flange_b.ff``), its suggestions among those names too
    (``robot.flange.f`` for ``robot.flang.f``)."""
    owner, local = _owner(system, prefix), name[len(prefix):]
    written = getattr(owner, "yaml_written", {}).get(("outputs", local), spec)
    if not isinstance(err, ExpressionError):
        return str(err)
    table = {**names, **{w: names[n] for w, n in exposed_names(owner, names).items()}}
    try:
        parse_expression(written, table, what=f"output '{local}'")
    except ExpressionError as again:
        return str(again)
    return str(err)


def _metric_error_as_written(system: System, name: str, prefix: str, spec: dict, values: set,
                             events: set, err: MetricError) -> str:
    """The error of metric ``name`` in the names its file wrote (as for an output)."""
    written = getattr(_owner(system, prefix), "yaml_written", {}).get(("metrics", name[len(prefix):]), spec)
    try:
        check_metric(parse_metrics({name: (prefix, written)})[name],
                     values | set(exposed_names(system, values)), events)
    except MetricError as again:
        return str(again)
    return str(err)


def _check_system(system: System) -> None:
    """Whole-hierarchy checks: required parameters, flattening, outputs and metrics."""
    from ..compiler.flatten import flatten
    if not system.components:
        raise YamlError(getattr(system, "yaml_file", system.source or "<string>"), 1, "",
                        "the file defines no components: a system file needs 'components' "
                        "(or 'subsystems')")
    _check_required(system, {})
    try:
        fm = flatten(system)
    except CedecoupleError as err:
        raise locate_error(system, system.note_exposed_ports(err)) from None
    table = {n: v.symbol for n, v in fm.variables.items()}
    table.update({n: p.symbol for n, p in fm.parameters.items()})
    table.update({n: e.symbol for n, e in fm.events.items()})
    dims = {n: unit_dimension(v.unit) for n, v in fm.variables.items()}
    dims.update({n: unit_dimension(p.decl.unit) for n, p in fm.parameters.items()})
    dims.update({n: unit_dimension("s") for n in fm.events})
    for name, (prefix, spec) in fm.outputs.items():
        dims[name] = None
        if isinstance(spec, str):
            names = {"time": fm.time}
            names.update({n[len(prefix):]: v for n, v in table.items() if n.startswith(prefix)})
            local = {"time": unit_dimension("s")}
            local.update({n[len(prefix):]: d for n, d in dims.items() if n.startswith(prefix)})
            what = f"output '{name[len(prefix):]}'"
            try:
                parse_expression(spec, names, what=what)
                dims[name] = infer_dimension(spec, local, what=what)
                _check_declared_unit(system, name, prefix, dims[name], what)
            except (ExpressionError, DimensionError) as err:
                file, line, key = _location(system, name, ("outputs",))
                raise YamlError(file, line, key,
                                _output_error_as_written(system, name, prefix, spec, names, err)) from None
        table[name] = ca.SX.sym(name)
    values = set(fm.variables) | set(fm.outputs)
    events = set(fm.events)
    units = {n: v.unit for n, v in fm.variables.items()}
    units.update({n: fm.output_units.get(n) or format_dimension(dims[n]) for n in fm.outputs
                  if fm.output_units.get(n) or dims.get(n) is not None})
    for name, (prefix, spec) in fm.metrics.items():
        file, line, key = _location(system, name, ("metrics",))
        try:
            m = parse_metrics({name: (prefix, spec)})[name]
            check_metric(m, values, events)
            check_metric_unit(m, fm.metric_units.get(name), units)
            if "t_end" in (getattr(system, "simulation", None) or {}):
                check_metric_times(m, 0.0, system.simulation["t_end"])
        except MetricError as err:
            message = _metric_error_as_written(system, name, prefix, spec, values, events, err)
            raise YamlError(file, line, key, _strip_metric(message)) from None


# ---------------------------------------------------------------------------- simulation

def simulation_options(system: System, **overrides) -> dict[str, Any]:
    """Keyword arguments of :meth:`Model.simulate` from the file's ``simulation``
    section, updated by ``overrides`` (t_end, dt, n_out, rtol, atol, ...; None ignored).

    ``dt`` becomes ``n_out = round(t_end / dt) + 1``. ``Model.simulate`` applies the
    same settings by itself to a model compiled from the file (see
    :mod:`cedecouple.simulate.settings`).
    """
    for k, v in overrides.items():
        if v is not None and k not in SIMULATION_KEYS:
            raise ParameterError(f"unknown simulation setting '{k}'." + suggest(k, SIMULATION_KEYS))
    s = merge_settings(getattr(system, "simulation", None), **overrides)
    if "t_end" not in s:
        raise ParameterError("no end time: give simulation: {t_end: ...} in the file "
                             "(or --t-end on the command line)" + system.exposed_note())
    check_settings(has_conditions=False, **s)
    dt = s.pop("dt", None)
    if dt is not None:
        s["n_out"] = int(round(s["t_end"] / dt)) + 1
    return s
