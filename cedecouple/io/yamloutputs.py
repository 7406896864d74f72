"""The ``outputs:``, ``metrics:`` and ``simulation:`` sections of a system file: what a
run of the system reports (expressions of its variables, and the metrics of a run) and
how it is run (end time, output step, tolerances). Each section is read into the
:class:`~cedecouple.core.system.System` of the file by a function given the file's
:class:`~cedecouple.io.yamlnodes.NodeReader` (which names file, line and key in its
errors), as :mod:`cedecouple.io.yamlinitial` reads ``initial:``; names that pass
through a subsystem's exposed ports are resolved to the inner port's."""

from __future__ import annotations

import math
import re
from typing import Any

from ..compiler.declarations import si_unit
from ..errors import CedecoupleError, ModelError
from ..core.expressions import ExpressionError, expression_names, rewrite_names
from ..analysis.metrics import KINDS, MetricError, normalize_spec
from ..core.system import System
from ..simulate.settings import check_settings
from ..core.quantities import to_si
from ..core.units import UnitError, parse_unit
from .yamlnodes import Node, NodeReader

__all__ = ["SIMULATION_KEYS", "read_outputs", "read_metrics", "read_simulation", "exposed_names"]

#: keys of the ``simulation`` section -> unit ("" for counts and tolerances)
SIMULATION_KEYS = {"t_end": "s", "dt": "s", "n_out": "", "rtol": "", "atol": "", "event_dt": "s",
                   "max_step": "s", "max_num_steps": ""}
_OUTPUT_KEYS = ("expr", "unit", "doc")


def read_outputs(reader: NodeReader, system: System, node: Node, lines: dict) -> None:
    """The ``outputs`` section (name -> expression, or {expr, unit, doc}) into
    ``system.outputs``, names through a subsystem's exposed ports resolved."""
    for oname, onode, key, line in reader.entries(
            node, "outputs", "a mapping name -> expression"):
        reader.check_identifier(line, key, "output", oname)
        if oname in system.components or oname in system.parameters:
            raise reader.err(line, key, f"the output name '{oname}' is already the name of a "
                             "component, subsystem or parameter")
        unit = doc = None
        enode = onode
        if onode.kind == "map":
            reader.check_keys(onode, _OUTPUT_KEYS, key, "an output")
            if "expr" not in onode.value:
                raise reader.err(line, key, "missing 'expr' (the expression)")
            enode = onode.value["expr"]
            if "unit" in onode.value:
                unit = reader.text(onode.value["unit"], key + ".unit")
                try:
                    parse_unit(unit)
                except UnitError as err:
                    raise reader.err(onode.value["unit"].line, key + ".unit", str(err)) from None
            if "doc" in onode.value:
                doc = reader.text(onode.value["doc"], key + ".doc")
        if enode.kind != "scalar" or enode.value is None or isinstance(enode.value, bool):
            raise reader.err(enode.line, key, "expected an expression such as -robot.flange.f")
        text = str(enode.value)
        try:
            used = expression_names(text, what=f"output '{oname}'")
        except ExpressionError as err:
            raise reader.err(enode.line, key, str(err)) from None
        aliases = {n: a for n in used if (a := _alias(system, n))}
        if aliases:
            _keep_written(system, "outputs", oname, text)
            text = rewrite_names(text, aliases)
        system.outputs[oname] = text
        if unit:
            system.output_units[oname] = unit
        if doc:
            system.output_docs[oname] = doc
        lines[("outputs", oname)] = line


def read_metrics(reader: NodeReader, system: System, node: Node, lines: dict) -> None:
    """The ``metrics`` section (name -> {max: NAME} etc.) into ``system.metrics``, SI
    numbers and checked keys; a metric's ``unit`` into ``system.metric_units``."""
    for mname, mnode, key, line in reader.entries(
            node, "metrics", "a mapping name -> {max: NAME} etc."):
        reader.check_identifier(line, key, "metric", mname)
        raw = reader.plain(mnode, key)
        if isinstance(raw, dict) and raw.get("unit") is not None:  # checked against the
            try:  # metric's own unit when the hierarchy is checked (yamlio)
                system.metric_units[mname] = si_unit("metric", mname, str(raw["unit"]))
            except ModelError as err:
                raise reader.err(mnode.key_lines.get("unit", line), key + ".unit", str(err)) from None
        try:
            spec = normalize_spec(mname, raw)  # SI numbers, checked keys
        except MetricError as err:
            bad = _metric_key_line(mnode, str(err))
            raise reader.err(bad or line, key, _strip_metric(str(err))) from None
        written = dict(spec)
        for k in list(spec):
            if (k in KINDS and KINDS[k].target in ("variable", "event")) or k in ("of", "after"):
                if isinstance(spec[k], str):
                    spec[k] = _alias(system, spec[k].strip()) or spec[k].strip()
        if spec != written:
            _keep_written(system, "metrics", mname, written)
        system.metrics[mname] = spec
        lines[("metrics", mname)] = line


def read_simulation(reader: NodeReader, system: System, node: Node, lines: dict) -> None:
    """The ``simulation`` section (:data:`SIMULATION_KEYS`, times in s) into
    ``system.simulation``, checked as the settings of a run are."""
    entries = reader.expect_map(node, "simulation", "a mapping of settings (t_end, dt, ...)")
    reader.check_keys(node, list(SIMULATION_KEYS), "simulation", "the simulation settings")
    out: dict[str, Any] = {}
    for k, vnode in entries.items():
        key = f"simulation.{k}"
        unit = SIMULATION_KEYS[k]
        v = vnode.value
        if vnode.kind != "scalar" or v is None or isinstance(v, bool):
            raise reader.err(vnode.line, key, "expected a number" + (" or a time such as '1 ms'"
                                                                     if unit else ""))
        try:
            value = to_si(v, unit or "1", what="value")
        except UnitError as err:
            raise reader.err(vnode.line, key, str(err)) from None
        if k in ("n_out", "max_num_steps"):  # their least values: check_settings's, as in Python
            value = int(value) if math.isfinite(value) and value == int(value) else value
        elif not value > 0:
            raise reader.err(vnode.line, key, f"must be positive, got {v!r}")
        out[k] = value
    if "dt" in out and "n_out" in out:
        raise reader.err(node.line, "simulation", "give either dt or n_out, not both")
    try:
        check_settings(**{"t_end": out.get("dt", 1.0), **out}, has_conditions=False)
    except CedecoupleError as err:
        bad = next((k for k in out if str(err).startswith(k)), None)
        line = node.key_lines[bad] if bad else node.line
        raise reader.err(line, f"simulation.{bad}" if bad else "simulation", str(err)) from None
    system.simulation = out
    lines[("simulation", "")] = node.line


def _strip_metric(msg: str) -> str:
    return re.sub(r"^metric '[^']*': ", "", msg)


def _metric_key_line(mnode: Node, msg: str):
    if mnode.kind != "map":
        return mnode.line
    for k, line in mnode.key_lines.items():
        if f"'{k}'" in msg:
            return line
    return None


def _alias(system: System, name: str) -> str | None:
    """Resolve a dotted name through the exposed ports of subsystems:
    ``robot.flange.f`` -> ``robot.mass.flange_b.f``; None if nothing to resolve."""
    parts = name.split(".")
    if len(parts) < 3 or parts[0] not in system.components:
        return None
    comp = system.components[parts[0]]
    if not isinstance(comp, System):
        return None
    if parts[1] in comp.exposed_ports:
        inner = comp.resolve_port(parts[1])
        return f"{parts[0]}.{inner}." + ".".join(parts[2:])
    inner = _alias(comp, ".".join(parts[1:]))
    return f"{parts[0]}.{inner}" if inner else None


def _keep_written(system: System, section: str, name: str, written: Any) -> None:
    """Keep an output's text or a metric's spec as the file wrote it, before its names
    were resolved through exposed ports, so that an error can name what the file says."""
    if not hasattr(system, "yaml_written"):
        system.yaml_written = {}
    system.yaml_written[(section, name)] = written


def exposed_names(system: System, names, prefix: str = "") -> dict[str, str]:
    """{name written through a subsystem's exposed port: its inner name} for each of
    ``names`` (dotted, relative to ``system``) under an exposed port:
    ``robot.flange.f`` for ``robot.flange.flange_b.f``."""
    out: dict[str, str] = {}
    for cname, comp in system.components.items():
        if not isinstance(comp, System):
            continue
        base = f"{prefix}{cname}."
        for port in comp.exposed_ports:
            inner = base + comp.resolve_port(port) + "."
            out.update({base + port + "." + n[len(inner):]: n for n in names if n.startswith(inner)})
        out.update(exposed_names(comp, names, base))
    return out
