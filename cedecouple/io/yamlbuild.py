"""Build a :class:`~cedecouple.core.system.System` from the nodes of one YAML file.

One :class:`SystemBuilder` reads one file, section by section (parameters, components and
subsystems in the order of the file, ports, connections, outputs, metrics, simulation,
initial), recording the line of every definition in ``system.yaml_lines``. It reads the
system's own sections (its parameters, inputs, components, ports and connections) and
counts the instances of the hierarchy; a subsystem file is read by a builder of its own
(:mod:`cedecouple.io.yamlsubsystems`, where a cyclic include is an error), and the
outputs, metrics and simulation by :mod:`cedecouple.io.yamloutputs`."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import casadi as ca

from ..core import registry
from ..core.component import Parameter
from ..errors import CedecoupleError, ModelError, suggest
from ..core.system import System
from ..core.quantities import is_quantity
from ..core.units import UnitError, parse_unit, unit_dimension
from .yamlinitial import read_initial
from .yamlnodes import Node, NodeReader, read_nodes
from .yamloutputs import read_metrics, read_outputs, read_simulation
from .yamlsubsystems import read_subsystems
from .yamlvalues import ValueReader, _unit_part

__all__ = ["SystemBuilder", "TOP_KEYS"]

#: top-level keys of a system file
TOP_KEYS = ("name", "doc", "parameters", "inputs", "components", "subsystems", "connections", "expose",
            "ports", "outputs", "metrics", "simulation", "initial")
#: most components and subsystem instances in one loaded hierarchy (a file that includes
#: another twice, which includes the next twice..., grows exponentially)
MAX_INSTANCES = 20000
_PARAM_KEYS = ("value", "unit", "doc", "min", "max", "positive", "nonnegative", "typical")
_INPUT_KEYS = ("start", "unit", "doc")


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

    def include(self, file: str, base: Path, absolute: str) -> SystemBuilder:
        """The builder of a file this one includes: ``file`` as the messages name it,
        ``base`` its folder, ``absolute`` its absolute path (on the stack of includes)."""
        return SystemBuilder(file, base, self.stack + [absolute], self.count, self.parsed,
                             self.shown + [file])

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
                read_subsystems(self, top["subsystems"])
        for section in ("expose", "ports"):
            if section in top:
                self.expose(top[section], section)
        if "connections" in top:
            self.connections(top["connections"])
        if "outputs" in top:
            read_outputs(self, system, top["outputs"], self.lines)
        if "metrics" in top:
            read_metrics(self, system, top["metrics"], self.lines)
        if "simulation" in top:
            read_simulation(self, system, top["simulation"], self.lines)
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
                unit = self.values.parameter_bounds(pnode.value, unit, factor, key, bounds)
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


def _strip_system(msg: str) -> str:
    return re.sub(r"^system '[^']*': ", "", msg)
