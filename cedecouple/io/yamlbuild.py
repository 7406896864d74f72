"""Build a :class:`~cedecouple.core.system.System` from the nodes of one YAML file.

One :class:`SystemBuilder` reads one file, section by section (parameters, components and
subsystems in the order of the file, ports, connections, outputs, metrics, simulation,
initial), recording the line of every definition in ``system.yaml_lines``. A subsystem
file is read by a builder of its own; a cyclic include is an error."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import casadi as ca

from ..core import registry
from ..compiler.declarations import si_unit
from ..core.component import Parameter
from ..errors import CedecoupleError, ModelError, suggest
from ..core.expressions import ExpressionError, expression_names, rewrite_names
from ..analysis.metrics import KINDS, MetricError, normalize_spec
from ..core.system import System
from ..simulate.settings import check_settings
from ..core.quantities import is_quantity, to_si
from ..core.units import UnitError, parse_unit, unit_dimension
from .yamlinitial import read_initial
from .yamlnodes import Node, NodeReader, read_nodes, read_text
from .yamlvalues import (ValueReader, _find_parameter, _parameter_paths, _sets_units, _unit_part,
                         moved_unit_error)

__all__ = ["SystemBuilder", "SIMULATION_KEYS", "TOP_KEYS"]

#: top-level keys of a system file
TOP_KEYS = ("name", "doc", "parameters", "inputs", "components", "subsystems", "connections", "expose",
            "ports", "outputs", "metrics", "simulation", "initial")
#: keys of the ``simulation`` section -> unit ("" for counts and tolerances)
SIMULATION_KEYS = {"t_end": "s", "dt": "s", "n_out": "", "rtol": "", "atol": "", "event_dt": "s",
                   "max_step": "s", "max_num_steps": ""}
#: most components and subsystem instances in one loaded hierarchy (a file that includes
#: another twice, which includes the next twice..., grows exponentially)
MAX_INSTANCES = 20000
#: deepest chain of includes (a file including one that includes another...): deeper
#: chains would end in a RecursionError (about 330 files) in the recursive walks
MAX_INCLUDE_DEPTH = 100
_PARAM_KEYS = ("value", "unit", "doc", "min", "max", "positive", "nonnegative", "typical")
_SUBSYSTEM_KEYS = ("file", "parameters", "options", "doc")
_OUTPUT_KEYS = ("expr", "unit", "doc")
_INPUT_KEYS = ("start", "unit", "doc")


def _show(path: Path) -> str:
    return os.path.normpath(str(path))


class SystemBuilder(NodeReader):
    """Builds the System of one file; ``stack`` holds the files that include it (absolute
    paths; ``shown``: the same files as the messages name them)."""

    def __init__(self, file: str, base: Path, stack: list[str], count: list[int] | None = None,
                 parsed: dict | None = None, shown: list[str] | None = None):
        super().__init__(file)
        self.base = base
        self.stack = stack
        self.shown = [file] * len(stack) if shown is None else shown
        self.count = [0] if count is None else count  # instances so far, shared by the hierarchy
        self.parsed = {} if parsed is None else parsed  # file -> its nodes, read once (shared)

    def count_instance(self, line: int, key: str):
        self.count[0] += 1
        if self.count[0] > MAX_INSTANCES:
            raise self.err(line, key, f"the model has more than {MAX_INSTANCES} components and "
                           "subsystem instances (the limit MAX_INSTANCES); does a file include "
                           "another several times in a chain?")

    def load(self, text: str, default_name: str, root=None) -> System:
        """The System of the file's ``text`` (or of its nodes ``root``, already read)."""
        root = read_nodes(text, self.file) if root is None else root
        if root is None:
            raise self.err(1, "", "the file is empty; a system file needs at least 'components'")
        top = self.expect_map(root, "", "a mapping of sections (components, connections, ...)")
        self.check_keys(root, TOP_KEYS, "", "a system file")
        name = top["name"].value if "name" in top else default_name
        if not isinstance(name, str) or not name:
            raise self.err(top["name"].line, "name", f"the name must be text, got {top['name']!r}")
        if "doc" in top and top["doc"].kind != "scalar":
            raise self.err(top["doc"].line, "doc", "the doc must be text")
        doc = top["doc"].value if "doc" in top else ""
        system = System(str(name), doc=str(doc or ""))
        self.system = system
        self.values = ValueReader(self.file, system)
        self.lines: dict[tuple[str, str], int] = {}
        system.yaml_file = self.file
        system.yaml_lines = self.lines
        system.output_units = {}
        system.output_docs = {}
        system.simulation = {}
        top = {k: v for k, v in top.items()  # an empty section ("outputs:" with nothing under it)
               if k in ("name", "doc") or v.kind != "scalar" or v.value is not None}
        if "parameters" in top:
            self.parameters(top["parameters"])
        if "inputs" in top:
            self.inputs(top["inputs"])
        for section in top:  # components and subsystems in the order of the file
            if section == "components":
                self.components(top["components"])
            elif section == "subsystems":
                self.subsystems(top["subsystems"])
        for section in ("expose", "ports"):
            if section in top:
                self.expose(top[section], section)
        if "connections" in top:
            self.connections(top["connections"])
        if "outputs" in top:
            self.outputs(top["outputs"])
        if "metrics" in top:
            self.metrics(top["metrics"])
        if "simulation" in top:
            self.simulation(top["simulation"])
        if "initial" in top:
            read_initial(self, system, top["initial"], self.lines)
        for pname in self.values.unknown_unit:  # never given a unit nor used by a component
            system.parameters[pname].unit = ""
        return system

    def parameters(self, node: Node):
        """The ``parameters`` section: each entry a value (number, quantity or expression of
        the parameters above it) or a mapping with value, unit, doc, bounds and typical range."""
        for pname, pnode, key, line in self.entries(node, "parameters", "a mapping name -> value"):
            self.check_identifier(line, key, "parameter", pname)
            self.lines[("parameters", pname)] = line
            if pnode.kind == "map":
                self.check_keys(pnode, _PARAM_KEYS, key, "a parameter")
                unit, factor, doc, bounds, vnode = self.values.parameter_spec(pnode.value, key)
                value, unit = self.values.parameter_value(vnode, unit, factor, key + ".value")
                self.values.parameter_bounds(pnode.value, unit, factor, key, bounds)
            else:
                unit, doc, bounds = None, "", {}
                value, unit = self.values.parameter_value(pnode, None, 1.0, key)
            self.declare_parameter(pname, value, unit, doc, bounds, line, key)

    def declare_parameter(self, pname: str, value, unit: str | None, doc: str, bounds: dict,
                          line: int, key: str):
        """Declare the top-level parameter ``pname`` on the system (a number is checked
        against its bounds first) and record its dimension; one without a unit is unknown
        until a component parameter gives it one (else dimensionless, at the end)."""
        try:
            if value is not None and not isinstance(value, ca.SX):
                Parameter(value, unit=unit or "", **bounds).check(pname, value)
            self.system.parameter(pname, value, unit=unit or "1", doc=doc, **bounds)
        except CedecoupleError as err:
            raise self.err(line, key, str(err)) from None
        if unit is not None:
            self.values.param_dims[pname] = unit_dimension(unit)
        elif pname not in self.values.param_dims:
            self.values.param_dims[pname] = None
            self.values.unknown_unit.add(pname)

    def inputs(self, node: Node):
        """``name: {start: 0 m, unit: m, doc: ...}`` (or ``name: 0 m``): top-level signal
        inputs, connected by their name (``[mount_s, motion.s]``). One without a unit
        takes that of its first use as a value, else that of the ports it drives."""
        for iname, inode, key, line in self.entries(
                node, "inputs", "a mapping name -> {start, unit, doc}"):
            self.check_identifier(line, key, "input", iname)
            spec = {"start": inode} if inode.kind != "map" else inode.value
            if inode.kind == "map":
                self.check_keys(inode, _INPUT_KEYS, key, "an input")
            unit = None
            if "unit" in spec:
                try:
                    unit = parse_unit(str(spec["unit"].value)).si_text
                except UnitError as err:
                    raise self.err(spec["unit"].line, key + ".unit", str(err)) from None
            snode = spec.get("start")
            if unit is None and snode is not None and isinstance(snode.value, str) \
                    and is_quantity(snode.value) and _unit_part(snode.value):
                unit = parse_unit(_unit_part(snode.value)).si_text  # "0 m" declares m
            start = 0.0
            if snode is not None and snode.value is not None:
                start = self.values.value(snode, unit, key + (".start" if inode.kind == "map" else ""),
                                          {}, {})
                if isinstance(start, ca.SX):
                    raise self.err(snode.line, key, "the start value of an input must be a number")
            doc = str(spec["doc"].value) if "doc" in spec and spec["doc"].value is not None else ""
            try:
                self.system.input(iname, float(start), unit=unit, doc=doc)
            except CedecoupleError as err:
                raise self.err(line, key, str(err)) from None
            self.values.param_dims[iname] = unit_dimension(unit)
            if unit is None:  # takes the unit of its first use, or of the ports it drives
                self.values.unknown_unit.add(iname)
            self.lines[("inputs", iname)] = line

    # -- components -------------------------------------------------------------------
    def new_name(self, line, key, kind, name):
        self.check_identifier(line, key, kind, name)
        if name in self.system.components:
            first = self.lines.get(("components", name)) or self.lines.get(("subsystems", name))
            raise self.err(line, key, f"duplicate name '{name}': a component or subsystem of this "
                           f"name is defined already (line {first})")

    def components(self, node: Node):
        for cname, cnode, key, line in self.entries(
                node, "components", "a mapping name -> {type: ..., parameters}"):
            self.new_name(line, key, "component", cname)
            spec = self.expect_map(cnode, key, "a mapping such as {type: Mass, m: 1 kg}")
            if "type" not in spec:
                if "file" in spec:
                    raise self.err(line, key, "a component from another file belongs under "
                                   "'subsystems' (name -> {file: ..., parameters: ...})")
                raise self.err(line, key, "missing 'type' (the component type, e.g. Mass)."
                               " Run 'cedecouple components' for the list")
            tnode = spec["type"]
            tname = self.text(tnode, key + ".type")
            self.count_instance(line, key)
            try:
                cls = registry.get_component_type(tname)
            except ModelError as err:
                raise self.err(tnode.line, key + ".type", str(err)) from None
            kwargs: dict[str, Any] = {}  # the values that set other units first (a contact's n)
            for pk, pnode in sorted(spec.items(), key=lambda item: item[0] not in cls.UNIT_SETTERS):
                if pk in ("type", "doc") and pk not in cls._parameters:
                    continue
                pkey = f"{key}.{pk}"
                pline = cnode.key_lines[pk]
                if pk in cls._parameters:
                    kwargs[pk] = self.values.declared_value(pnode, cls.declaration(pk, kwargs), pkey,
                                                            f"{cname}.{pk}", cls.unit_note(pk, kwargs))
                    self.lines[("values", f"{cname}.{pk}")] = pline
                elif pk in cls._options:
                    kwargs[pk] = self.values.option(pnode, pkey)
                else:
                    known = list(cls._parameters) + list(cls._options)
                    raise self.err(pline, pkey, f"{cls.__name__} has no parameter or option "
                                   f"'{pk}'." + suggest(pk, known)
                                   + (f" Parameters: {', '.join(cls._parameters) or 'none'}"
                                      + (f"; options: {', '.join(cls._options)}" if cls._options else "")))
            try:
                comp = cls(**kwargs)
                self.system.add(cname, comp)
            except CedecoupleError as err:
                raise self.err(line, key, str(err)) from None
            self.lines[("components", cname)] = line

    def subsystems(self, node: Node):
        for sname, snode, key, line in self.entries(
                node, "subsystems", "a mapping name -> {file: ..., parameters: ...}"):
            self.new_name(line, key, "subsystem", sname)
            spec = self.expect_map(snode, key, "a mapping such as {file: other.yaml}")
            self.check_keys(snode, _SUBSYSTEM_KEYS, key, "a subsystem")
            if "file" not in spec:
                raise self.err(line, key, "missing 'file' (the YAML file of the subsystem, "
                               "relative to this file)")
            fnode = spec["file"]
            if not isinstance(fnode.value, str):
                raise self.err(fnode.line, key + ".file", "expected a file name")
            sub_path = Path(fnode.value)
            if not sub_path.is_absolute():
                sub_path = self.base / sub_path
            absolute = os.path.abspath(sub_path)
            if absolute in self.stack:
                chain = self.shown[self.stack.index(absolute):] + [_show(sub_path)]
                raise self.err(fnode.line, key + ".file", "cyclic include: "
                               + " -> ".join(chain))
            if len(self.stack) >= MAX_INCLUDE_DEPTH:
                raise self.err(fnode.line, key + ".file", f"includes nested more than "
                               f"MAX_INCLUDE_DEPTH = {MAX_INCLUDE_DEPTH} files deep: "
                               + " -> ".join(self.shown[:2] + ["..."] + self.shown[-1:]))
            if not sub_path.exists():
                near = ""
                if sub_path.parent.is_dir():
                    near = suggest(sub_path.name, [p.name for p in sub_path.parent.glob("*.yaml")])
                raise self.err(fnode.line, key + ".file", f"no such file '{_show(sub_path)}'" + near)
            self.count_instance(line, key)
            if absolute not in self.parsed:  # a file included many times is read once
                text = read_text(sub_path, self.file, fnode.line, key + ".file")
                self.parsed[absolute] = read_nodes(text, _show(sub_path))
            sub = SystemBuilder(_show(sub_path), sub_path.parent, self.stack + [absolute],
                                self.count, self.parsed, self.shown + [_show(sub_path)]).load("", sub_path.stem,
                                                              self.parsed[absolute])
            sub.source = str(sub_path)
            overrides = (self.subsystem_parameters(sub, sname, sub_path, spec["parameters"], key)
                         if "parameters" in spec else {})
            if "options" in spec:
                self.subsystem_options(sub, sname, sub_path, spec["options"], key)
            try:
                self.system.add(sname, sub, params=overrides)
            except CedecoupleError as err:
                raise self.err(line, key, str(err)) from None
            self.lines[("subsystems", sname)] = line

    def subsystem_parameters(self, sub: System, sname: str, sub_path: Path, pnode: Node,
                             key: str) -> dict[str, Any]:
        """The subsystem's ``parameters`` (its own names or dotted inner paths -> values),
        each read in the unit of its declaration; the unit setters (a contact's ``n``) first,
        and refused where one moves the unit of a value its file gives (:func:`moved_unit_error`)."""
        overrides: dict[str, Any] = {}
        pentries = self.expect_map(pnode, key + ".parameters", "a mapping name -> value")
        for pk, vnode in sorted(pentries.items(), key=lambda item: not _sets_units(sub, item[0])):
            pkey = f"{key}.parameters.{pk}"
            decl, note = _find_parameter(sub, pk, overrides)
            if decl is None:
                raise self.err(pnode.key_lines[pk], pkey,
                               f"subsystem '{sname}' ({_show(sub_path)}) has no parameter "
                               f"'{pk}'." + suggest(pk, _parameter_paths(sub))
                               + (f" Its own parameters: {', '.join(sub.parameters)}"
                                  if sub.parameters else ""))
            overrides[pk] = self.values.declared_value(vnode, decl, pkey, f"{sname}.{pk}", note)
            self.lines[("values", f"{sname}.{pk}")] = pnode.key_lines[pk]
        moved = moved_unit_error(sub, overrides, _show(sub_path))  # c.n: 2 over the file's c.k
        if moved:
            raise self.err(pnode.key_lines[moved[0]], f"{key}.parameters.{moved[0]}", moved[1])
        return overrides

    def subsystem_options(self, sub: System, sname: str, sub_path: Path, onode: Node, key: str) -> None:
        """Set options of the subsystem's components (``{component.option: value}``,
        dotted through nested subsystems), as where each component is declared."""
        entries = self.expect_map(onode, key + ".options", "a mapping component.option -> value")
        for ok, vnode in entries.items():
            okey = f"{key}.options.{ok}"
            try:
                sub.set_option(ok, self.values.option(vnode, okey))
            except CedecoupleError as err:
                message = str(err).replace(f"system '{sub.name}'", f"subsystem '{sname}' ({_show(sub_path)})")
                raise self.err(onode.key_lines[ok], okey, message) from None

    # -- ports and connections ----------------------------------------------------------
    def expose(self, node: Node, section: str):
        for pname, pnode, key, line in self.entries(
                node, section, "a mapping port name -> inner port (component.port)"):
            if not isinstance(pnode.value, str):
                raise self.err(pnode.line, key, "expected an inner port name such as mass.flange_a")
            self.check_identifier(line, key, "port", pname)
            try:
                self.system.expose(pname, pnode.value.strip())
            except CedecoupleError as err:
                raise self.err(pnode.line, key, _strip_system(str(err))) from None
            self.lines[("ports", pname)] = line

    def connections(self, node: Node):
        if node.kind != "seq":
            raise self.err(node.line, "connections", "expected a list of [port, port] pairs")
        for i, item in enumerate(node.value):
            key = f"connections[{i}]"
            ports = item.value if item.kind == "seq" else None
            if ports is None or len(ports) < 2 or any(p.kind != "scalar" or not isinstance(p.value, str)
                                                      for p in ports):
                raise self.err(item.line, key, "expected a list of two (or more) dotted port "
                               "names, e.g. [spring.flange_b, mass.flange_a]")
            names = [p.value.strip() for p in ports]
            for p, pnode in zip(names, ports):
                try:
                    self.system.port(p)
                except CedecoupleError as err:
                    raise self.err(pnode.line, key, _strip_system(str(err))) from None
            for other in names[1:]:
                try:
                    self.system.connect(names[0], other)
                except CedecoupleError as err:
                    raise self.err(item.line, key, _strip_system(str(err))) from None

    # -- outputs, metrics, simulation ---------------------------------------------------
    def outputs(self, node: Node):
        for oname, onode, key, line in self.entries(
                node, "outputs", "a mapping name -> expression"):
            self.check_identifier(line, key, "output", oname)
            if oname in self.system.components or oname in self.system.parameters:
                raise self.err(line, key, f"the output name '{oname}' is already the name of a "
                               "component, subsystem or parameter")
            unit = doc = None
            enode = onode
            if onode.kind == "map":
                self.check_keys(onode, _OUTPUT_KEYS, key, "an output")
                if "expr" not in onode.value:
                    raise self.err(line, key, "missing 'expr' (the expression)")
                enode = onode.value["expr"]
                if "unit" in onode.value:
                    unit = self.text(onode.value["unit"], key + ".unit")
                    try:
                        parse_unit(unit)
                    except UnitError as err:
                        raise self.err(onode.value["unit"].line, key + ".unit", str(err)) from None
                if "doc" in onode.value:
                    doc = self.text(onode.value["doc"], key + ".doc")
            if enode.kind != "scalar" or enode.value is None or isinstance(enode.value, bool):
                raise self.err(enode.line, key, "expected an expression such as -robot.flange.f")
            text = str(enode.value)
            try:
                used = expression_names(text, what=f"output '{oname}'")
            except ExpressionError as err:
                raise self.err(enode.line, key, str(err)) from None
            aliases = {n: a for n in used if (a := _alias(self.system, n))}
            if aliases:
                text = rewrite_names(text, aliases)
            self.system.outputs[oname] = text
            if unit:
                self.system.output_units[oname] = unit
            if doc:
                self.system.output_docs[oname] = doc
            self.lines[("outputs", oname)] = line

    def metrics(self, node: Node):
        for mname, mnode, key, line in self.entries(
                node, "metrics", "a mapping name -> {max: NAME} etc."):
            self.check_identifier(line, key, "metric", mname)
            raw = self.plain(mnode, key)
            if isinstance(raw, dict) and raw.get("unit") is not None:  # checked against the
                try:  # metric's own unit when the hierarchy is checked (yamlio)
                    self.system.metric_units[mname] = si_unit("metric", mname, str(raw["unit"]))
                except ModelError as err:
                    raise self.err(mnode.key_lines.get("unit", line), key + ".unit", str(err)) from None
            try:
                spec = normalize_spec(mname, raw)  # SI numbers, checked keys
            except MetricError as err:
                bad = _metric_key_line(mnode, str(err))
                raise self.err(bad or line, key, _strip_metric(str(err))) from None
            for k in list(spec):
                if (k in KINDS and KINDS[k].target in ("variable", "event")) or k in ("of", "after"):
                    if isinstance(spec[k], str):
                        spec[k] = _alias(self.system, spec[k].strip()) or spec[k].strip()
            self.system.metrics[mname] = spec
            self.lines[("metrics", mname)] = line

    def simulation(self, node: Node):
        entries = self.expect_map(node, "simulation", "a mapping of settings (t_end, dt, ...)")
        self.check_keys(node, list(SIMULATION_KEYS), "simulation", "the simulation settings")
        out: dict[str, Any] = {}
        for k, vnode in entries.items():
            key = f"simulation.{k}"
            unit = SIMULATION_KEYS[k]
            v = vnode.value
            if vnode.kind != "scalar" or v is None or isinstance(v, bool):
                raise self.err(vnode.line, key, "expected a number" + (" or a time such as '1 ms'"
                                                                       if unit else ""))
            try:
                value = to_si(v, unit or "1", what="value")
            except UnitError as err:
                raise self.err(vnode.line, key, str(err)) from None
            if k in ("n_out", "max_num_steps"):
                if value != int(value) or value < 2:
                    raise self.err(vnode.line, key, f"expected a whole number >= 2, got {v!r}")
                value = int(value)
            elif not value > 0:
                raise self.err(vnode.line, key, f"must be positive, got {v!r}")
            out[k] = value
        if "dt" in out and "n_out" in out:
            raise self.err(node.line, "simulation", "give either dt or n_out, not both")
        try:
            check_settings(**{"t_end": out.get("dt", 1.0), **out}, has_conditions=False)
        except CedecoupleError as err:
            bad = next((k for k in out if str(err).startswith(k)), None)
            line = node.key_lines[bad] if bad else node.line
            raise self.err(line, f"simulation.{bad}" if bad else "simulation", str(err)) from None
        self.system.simulation = out
        self.lines[("simulation", "")] = node.line


def _strip_system(msg: str) -> str:
    return re.sub(r"^system '[^']*': ", "", msg)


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
