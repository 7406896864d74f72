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
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Any

import casadi as ca
import yaml

from . import registry
from .component import Parameter
from .errors import CedecoupleError, ModelError, ParameterError, suggest
from .expressions import (ExpressionError, expression_names, infer_dimension, parse_expression,
                          rewrite_names, time_function)
from .metrics import KINDS, MetricError, check_metric, normalize_spec, parse_metrics
from .system import System
from .units import (DimensionError, UnitError, describe_dimension, is_quantity, parse_unit, to_si,
                    unit_dimension, unit_text)

__all__ = ["YamlError", "load", "loads", "simulation_options", "locate_error", "SIMULATION_KEYS",
           "TOP_KEYS"]

#: top-level keys of a system file
TOP_KEYS = ("name", "doc", "parameters", "components", "subsystems", "connections", "expose",
            "ports", "outputs", "metrics", "simulation")
#: keys of the ``simulation`` section -> unit ("" for counts and tolerances)
SIMULATION_KEYS = {"t_end": "s", "dt": "s", "n_out": "", "rtol": "", "atol": "", "event_dt": "s",
                   "max_step": "s", "max_num_steps": ""}
_PARAM_KEYS = ("value", "unit", "doc", "min", "max", "positive", "nonnegative")
_SUBSYSTEM_KEYS = ("file", "parameters", "doc")
_OUTPUT_KEYS = ("expr", "unit", "doc")
_STD = "tag:yaml.org,2002:"
_SCALAR_TAGS = {_STD + t for t in ("null", "bool", "int", "float", "str", "timestamp")}
MAX_VALUE_NODES = 10000  # largest option or metric value, aliases expanded


class YamlError(ModelError):
    """An error in a YAML system file; the message starts with ``file:line:``."""

    def __init__(self, file: str, line: int, key: str, message: str):
        self.file, self.line, self.key = file, line, key
        text = f"{file}:{line}: " + (f"{key}: " if key else "") + message
        super().__init__(text)


# ---------------------------------------------------------------------------- YAML nodes

class Node:
    """A YAML node with its line: ``kind`` is ``map`` (value: dict key -> Node, and
    ``key_lines``), ``seq`` (list of Node) or ``scalar`` (a Python value)."""

    __slots__ = ("kind", "value", "line", "key_lines")

    def __init__(self, kind, value, line, key_lines=None):
        self.kind, self.value, self.line, self.key_lines = kind, value, line, key_lines or {}

    def expanded_size(self, _memo=None) -> int:
        """The number of nodes with every alias expanded (computed without expanding)."""
        memo = {} if _memo is None else _memo
        if id(self) not in memo:
            memo[id(self)] = 1  # a (pathological) recursive alias counts once
            kids = self.value.values() if self.kind == "map" else (
                self.value if self.kind == "seq" else ())
            memo[id(self)] = 1 + sum(k.expanded_size(memo) for k in kids)
        return memo[id(self)]

    def python(self, _memo=None):
        """The plain Python value (an aliased node gives one shared object)."""
        memo = {} if _memo is None else _memo
        if id(self) in memo:
            return memo[id(self)]
        if self.kind == "map":
            out = memo[id(self)] = {}
            out.update({k: v.python(memo) for k, v in self.value.items()})
        elif self.kind == "seq":
            out = memo[id(self)] = []
            out.extend(v.python(memo) for v in self.value)
        else:
            out = self.value
        return out


_CONSTRUCTOR = yaml.constructor.SafeConstructor()


def _read(text: str, file: str) -> Node | None:
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as err:
        mark = err.problem_mark or err.context_mark
        line = mark.line + 1 if mark else 1
        raise YamlError(file, line, "", f"YAML syntax error: {err.problem or err}"
                        + (f" ({err.context})" if err.context else "")) from None
    except yaml.YAMLError as err:
        raise YamlError(file, 1, "", f"YAML error: {err}") from None
    if root is None:
        return None
    return _wrap(root, file, {}, "")


def _wrap(node, file: str, memo: dict, path: str) -> Node:
    key = id(node)
    if key in memo:  # an alias: share the wrapped node (no exponential blow-up)
        return memo[key]
    line = node.start_mark.line + 1
    tag = node.tag or ""
    if isinstance(node, yaml.ScalarNode):
        if tag not in _SCALAR_TAGS:
            raise _tag_error(file, line, path, tag)
        if tag.endswith(":timestamp"):
            value = node.value
        else:
            value = _CONSTRUCTOR.construct_object(node, deep=True)
        out = Node("scalar", value, line)
    elif isinstance(node, yaml.SequenceNode):
        if tag != _STD + "seq":
            raise _tag_error(file, line, path, tag)
        out = Node("seq", [], line)
        memo[key] = out
        out.value.extend(_wrap(n, file, memo, f"{path}[{i}]") for i, n in enumerate(node.value))
    elif isinstance(node, yaml.MappingNode):
        if tag != _STD + "map":
            raise _tag_error(file, line, path, tag)
        out = Node("map", {}, line)
        memo[key] = out
        for knode, vnode in node.value:
            kline = knode.start_mark.line + 1
            if not isinstance(knode, yaml.ScalarNode) or knode.tag not in _SCALAR_TAGS:
                if isinstance(knode, yaml.ScalarNode):
                    raise _tag_error(file, kline, path, knode.tag)
                raise YamlError(file, kline, path, "a key must be plain text")
            k = str(knode.value)
            kpath = f"{path}.{k}" if path else k
            if k == "<<":
                raise YamlError(file, kline, kpath, "YAML merge keys ('<<') are not supported; "
                                "write the keys out")
            if k in out.value:
                raise YamlError(file, kline, kpath, f"duplicate key '{k}' (first given at line "
                                f"{out.key_lines[k]})")
            out.value[k] = _wrap(vnode, file, memo, kpath)
            out.key_lines[k] = kline
    else:  # pragma: no cover - yaml has no other node kinds
        raise YamlError(file, line, path, f"unsupported YAML node {type(node).__name__}")
    memo[key] = out
    return out


def _tag_error(file, line, path, tag):
    shown = tag.replace(_STD, "!!")
    return YamlError(file, line, path, f"the YAML tag '{shown}' is not allowed: cedecouple reads "
                     "plain YAML only (numbers, text, true/false, lists and mappings)")


# ---------------------------------------------------------------------------- loading

def load(path, check: bool = True) -> System:
    """Load the system described by the YAML file ``path``.

    ``check=True`` also flattens the system to check what needs the whole hierarchy:
    missing required parameters, the names used by outputs and metrics. Use
    ``check=False`` for a file meant to be used as a subsystem of another (an open
    port or a parameter left for the including file to set is then not an error).
    """
    path = Path(path)
    file = _show(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise YamlError(file, 0, "", "no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise YamlError(file, 0, "", f"cannot read the file: {err}") from None
    system = _Loader(file, path.parent, [os.path.abspath(path)]).load(text, path.stem)
    system.source = str(path)
    if check:
        _check_system(system)
    return system


def loads(text: str, filename: str = "<string>", base_dir=".", check: bool = True) -> System:
    """Load a system from YAML text; included files are relative to ``base_dir``."""
    system = _Loader(filename, Path(base_dir), []).load(text, Path(filename).stem or "system")
    system.source = filename
    if check:
        _check_system(system)
    return system


def _show(path: Path) -> str:
    return os.path.normpath(str(path))


class _Loader:
    def __init__(self, file: str, base: Path, stack: list[str]):
        self.file = file
        self.base = base
        self.stack = stack

    def err(self, line, key, msg):
        return YamlError(self.file, line, key, msg)

    # -- helpers ------------------------------------------------------------------
    def expect_map(self, node: Node, key: str, what: str) -> dict[str, Node]:
        if node.kind != "map":
            got = "a list" if node.kind == "seq" else repr(node.value)
            raise self.err(node.line, key, f"expected {what}, got {got}")
        return node.value

    def check_keys(self, node: Node, allowed, key: str, what: str):
        for k in node.value:
            if k not in allowed:
                hint = ""
                if " " in k.strip():
                    hint = (" (in a {...} mapping a comma separates entries: quote a text that "
                            "contains a comma)")
                raise self.err(node.key_lines[k], f"{key}.{k}" if key else k,
                               f"unknown key '{k}' in {what}." + suggest(k, allowed)
                               + f" Allowed: {', '.join(allowed)}" + hint)

    def check_identifier(self, line, key, kind, name):
        if not name.isidentifier() or name.startswith("__"):
            raise self.err(line, key, f"{kind} name '{name}' must be a Python-style identifier "
                           "(letters, digits and underscores, not starting with a digit)")

    # -- the file -----------------------------------------------------------------
    def load(self, text: str, default_name: str) -> System:
        root = _read(text, self.file)
        if root is None:
            raise self.err(1, "", "the file is empty; a system file needs at least 'components'")
        top = self.expect_map(root, "", "a mapping of sections (components, connections, ...)")
        self.check_keys(root, TOP_KEYS, "", "a system file")
        name = top["name"].value if "name" in top else default_name
        if not isinstance(name, str) or not name:
            raise self.err(top["name"].line, "name", f"the name must be text, got {name!r}")
        doc = top["doc"].value if "doc" in top else ""
        system = System(str(name), doc=str(doc or ""))
        self.system = system
        self.lines: dict[tuple[str, str], int] = {}
        self.param_dims: dict[str, Any] = {}
        self.unknown_unit: set[str] = set()
        system.yaml_file = self.file
        system.yaml_lines = self.lines
        system.output_units = {}
        system.output_docs = {}
        system.simulation = {}
        for section in list(top):  # an empty section ("outputs:" with nothing under it)
            if section not in ("name", "doc") and top[section].kind == "scalar" \
                    and top[section].value is None:
                del top[section]
        if "parameters" in top:
            self.parameters(top["parameters"])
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
        for pname in self.unknown_unit:  # never given a unit nor used by a component
            system.parameters[pname].unit = ""
        return system

    # -- parameters -------------------------------------------------------------------
    def value(self, node: Node, unit: str | None, key: str, names: dict, dims: dict):
        """A parameter value: number, quantity text or an expression of ``names``.

        Returns a float (SI, in ``unit``) or an SX of the system parameter symbols."""
        if node.kind != "scalar":
            raise self.err(node.line, key, "expected a number, a quantity such as '8 mm' or an "
                           "expression of the top-level parameters")
        v = node.value
        if v is None:
            raise self.err(node.line, key, "no value given")
        if isinstance(v, bool):
            raise self.err(node.line, key, f"a boolean ({v}) is not a parameter value")
        if isinstance(v, (int, float)):
            return float(v)
        text = str(v)
        if is_quantity(text):
            try:
                return to_si(text, unit, what="value")
            except UnitError as err:
                hint = "" if isinstance(err, DimensionError) else _unit_hint(unit)
                raise self.err(node.line, key, str(err) + hint) from None
        # an expression of the top-level parameters
        try:
            expr = parse_expression(text, names, what="value")
        except ExpressionError as err:
            msg = str(err).removeprefix("value: ")
            if _looks_like_bad_quantity(text):
                try:
                    to_si(text, unit, what="value")
                except UnitError as uerr:
                    msg = str(uerr)
            raise self.err(node.line, key, msg + (" (top-level parameters: "
                           + ", ".join(names) + ")" if names and "unknown name" in msg else "")) from None
        expected = unit_dimension(unit)
        if expected is not None:
            try:
                got = infer_dimension(text, dims, what="value")
            except DimensionError as err:
                raise self.err(node.line, key, str(err).removeprefix("value: ")) from None
            if got is not None and tuple(got) != tuple(expected):
                raise self.err(node.line, key, f"value '{text}' has dimension "
                               f"{describe_dimension(got, unit_text(got))}, expected "
                               f"{describe_dimension(expected, unit)}")
        bare = text.strip()
        if bare in self.unknown_unit and unit is not None:
            self.system.parameters[bare].unit = unit  # adopts the unit of its first use
            self.param_dims[bare] = expected
            self.unknown_unit.discard(bare)
        if isinstance(expr, ca.SX) and expr.is_constant():
            return float(ca.DM(expr))
        return expr

    def parameters(self, node: Node):
        entries = self.expect_map(node, "parameters", "a mapping name -> value")
        sys = self.system
        for pname, pnode in entries.items():
            key = f"parameters.{pname}"
            line = node.key_lines[pname]
            self.check_identifier(line, key, "parameter", pname)
            self.lines[("parameters", pname)] = line
            unit, doc, bounds, vnode = None, "", {}, pnode
            factor = 1.0  # a plain number in {value: 23, unit: mm} is in mm: stored as SI
            if pnode.kind == "map":
                self.check_keys(pnode, _PARAM_KEYS, key, "a parameter")
                spec = pnode.value
                if "unit" in spec:
                    unit = spec["unit"].value
                    if not isinstance(unit, (str, int)):
                        raise self.err(spec["unit"].line, key + ".unit", "a unit must be text")
                    try:
                        parsed = parse_unit(str(unit))
                    except UnitError as err:
                        raise self.err(spec["unit"].line, key + ".unit", str(err)) from None
                    unit, factor = parsed.si_text, parsed.factor
                doc = str(spec["doc"].value) if "doc" in spec and spec["doc"].value is not None else ""
                vnode = spec.get("value")
                for b in ("positive", "nonnegative"):
                    if b in spec:
                        if not isinstance(spec[b].value, bool):
                            raise self.err(spec[b].line, f"{key}.{b}", "expected true or false")
                        bounds[b] = spec[b].value
            value = None
            if vnode is not None and not (vnode.kind == "scalar" and vnode.value is None):
                if unit is None and vnode.kind == "scalar" and isinstance(vnode.value, str) \
                        and is_quantity(vnode.value) and _unit_part(vnode.value):
                    unit = parse_unit(_unit_part(vnode.value)).si_text  # "8 mm" declares m
                value = self.value(vnode, unit, key if pnode.kind != "map" else key + ".value",
                                   dict(sys.parameter_symbols), dict(self.param_dims))
                if _plain_number(vnode):
                    value = value * factor
                if unit is None and isinstance(value, ca.SX):
                    try:
                        got = infer_dimension(str(vnode.value), self.param_dims)
                    except DimensionError:
                        got = None
                    if got is not None:
                        unit = unit_text(got)  # "pi * radius**2" declares m^2
            if pnode.kind == "map":
                for b in ("min", "max"):
                    if b in pnode.value:
                        bnode = pnode.value[b]
                        bounds[b] = self.value(bnode, unit, f"{key}.{b}", {}, {})
                        if _plain_number(bnode):
                            bounds[b] *= factor
            try:
                if value is not None and not isinstance(value, ca.SX):
                    Parameter(value, unit=unit or "", **bounds).check(pname, value)
                sys.parameter(pname, value, unit=unit or "1", doc=doc, **bounds)
            except CedecoupleError as err:
                raise self.err(line, key, str(err)) from None
            if unit is not None:
                self.param_dims[pname] = unit_dimension(unit)
            elif pname not in self.param_dims:
                self.param_dims[pname] = None
                self.unknown_unit.add(pname)

    # -- components -------------------------------------------------------------------
    def new_name(self, line, key, kind, name):
        self.check_identifier(line, key, kind, name)
        if name in self.system.components:
            first = self.lines.get(("components", name)) or self.lines.get(("subsystems", name))
            raise self.err(line, key, f"duplicate name '{name}': a component or subsystem of this "
                           f"name is defined already (line {first})")

    def components(self, node: Node):
        entries = self.expect_map(node, "components", "a mapping name -> {type: ..., parameters}")
        for cname, cnode in entries.items():
            key = f"components.{cname}"
            line = node.key_lines[cname]
            self.new_name(line, key, "component", cname)
            spec = self.expect_map(cnode, key, "a mapping such as {type: Mass, m: 1 kg}")
            if "type" not in spec:
                if "file" in spec:
                    raise self.err(line, key, "a component from another file belongs under "
                                   "'subsystems' (name -> {file: ..., parameters: ...})")
                raise self.err(line, key, "missing 'type' (the component type, e.g. Mass)."
                               " Run 'cedecouple components' for the list")
            tnode = spec["type"]
            tname = tnode.value
            try:
                cls = registry.get_component_type(tname)
            except ModelError as err:
                raise self.err(tnode.line, key + ".type", str(err)) from None
            kwargs: dict[str, Any] = {}
            for pk, pnode in spec.items():
                if pk in ("type", "doc") and pk not in cls._parameters:
                    continue
                pkey = f"{key}.{pk}"
                pline = cnode.key_lines[pk]
                if pk in cls._parameters:
                    decl = cls._parameters[pk]
                    value = self.value(pnode, decl.unit, pkey, dict(self.system.parameter_symbols),
                                       dict(self.param_dims))
                    if isinstance(value, float):
                        try:
                            decl.check(f"{cname}.{pk}", value)
                        except ParameterError as err:
                            raise self.err(pnode.line, pkey, str(err)) from None
                    kwargs[pk] = value
                elif pk in cls._options:
                    kwargs[pk] = self.option(pnode, pkey)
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

    def plain(self, node: Node, key: str):
        """The Python value of a node, refusing values that aliases blow up."""
        n = node.expanded_size()
        if n > MAX_VALUE_NODES:
            raise self.err(node.line, key, f"value too large: its aliases expand to {n} items "
                           f"(at most {MAX_VALUE_NODES})")
        return node.python()

    def option(self, node: Node, key: str):
        if node.kind == "map" and set(node.value) == {"expression"}:
            text = node.value["expression"].value
            try:
                return time_function(text, what="option")
            except ExpressionError as err:
                raise self.err(node.line, key, str(err) + " (an option expression may use only "
                               "'time' and numbers)") from None
        return self.plain(node, key)

    # -- subsystems -------------------------------------------------------------------
    def subsystems(self, node: Node):
        entries = self.expect_map(node, "subsystems", "a mapping name -> {file: ..., parameters: ...}")
        for sname, snode in entries.items():
            key = f"subsystems.{sname}"
            line = node.key_lines[sname]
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
                chain = [_show(Path(p)) for p in self.stack[self.stack.index(absolute):]]
                chain.append(_show(sub_path))
                raise self.err(fnode.line, key + ".file", "cyclic include: "
                               + " -> ".join(chain))
            if not sub_path.is_file():
                near = ""
                if sub_path.parent.is_dir():
                    near = suggest(sub_path.name, [p.name for p in sub_path.parent.glob("*.yaml")])
                raise self.err(fnode.line, key + ".file", f"no such file '{_show(sub_path)}'" + near)
            text = sub_path.read_text(encoding="utf-8")
            sub = _Loader(_show(sub_path), sub_path.parent, self.stack + [absolute]).load(
                text, sub_path.stem)
            sub.source = str(sub_path)
            overrides: dict[str, Any] = {}
            if "parameters" in spec:
                pnode = spec["parameters"]
                pentries = self.expect_map(pnode, key + ".parameters", "a mapping name -> value")
                for pk, vnode in pentries.items():
                    pkey = f"{key}.parameters.{pk}"
                    decl = _find_parameter(sub, pk)
                    if decl is None:
                        known = _parameter_paths(sub)
                        raise self.err(pnode.key_lines[pk], pkey,
                                       f"subsystem '{sname}' ({_show(sub_path)}) has no parameter "
                                       f"'{pk}'." + suggest(pk, known)
                                       + (f" Its own parameters: {', '.join(sub.parameters)}"
                                          if sub.parameters else ""))
                    value = self.value(vnode, decl.unit, pkey, dict(self.system.parameter_symbols),
                                       dict(self.param_dims))
                    if isinstance(value, float):
                        try:
                            decl.check(f"{sname}.{pk}", value)
                        except ParameterError as err:
                            raise self.err(vnode.line, pkey, str(err)) from None
                    overrides[pk] = value
            try:
                self.system.add(sname, sub, params=overrides)
            except CedecoupleError as err:
                raise self.err(line, key, str(err)) from None
            self.lines[("subsystems", sname)] = line

    # -- ports and connections ----------------------------------------------------------
    def expose(self, node: Node, section: str):
        entries = self.expect_map(node, section, "a mapping port name -> inner port (component.port)")
        for pname, pnode in entries.items():
            key = f"{section}.{pname}"
            line = node.key_lines[pname]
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
        entries = self.expect_map(node, "outputs", "a mapping name -> expression")
        for oname, onode in entries.items():
            key = f"outputs.{oname}"
            line = node.key_lines[oname]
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
                    unit = str(onode.value["unit"].value)
                    try:
                        parse_unit(unit)
                    except UnitError as err:
                        raise self.err(onode.value["unit"].line, key + ".unit", str(err)) from None
                if "doc" in onode.value:
                    doc = str(onode.value["doc"].value)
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
        entries = self.expect_map(node, "metrics", "a mapping name -> {max: NAME} etc.")
        for mname, mnode in entries.items():
            key = f"metrics.{mname}"
            line = node.key_lines[mname]
            self.check_identifier(line, key, "metric", mname)
            try:
                spec = normalize_spec(mname, self.plain(mnode, key))  # SI numbers, checked keys
            except MetricError as err:
                bad = _metric_key_line(mnode, str(err))
                raise self.err(bad or line, key, _strip_metric(str(err))) from None
            for k in list(spec):
                if (k in KINDS and KINDS[k][0] in ("variable", "event")) or k in ("of", "after"):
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
        self.system.simulation = out
        self.lines[("simulation", "")] = node.line


def _plain_number(node: Node) -> bool:
    v = node.value
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return True
    return isinstance(v, str) and is_quantity(v) and not _unit_part(v)


def _unit_part(text: str) -> str:
    m = re.match(r"\s*[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?\s*(.*)$", text)
    return m.group(1) if m else ""


def _looks_like_bad_quantity(text: str) -> bool:
    return bool(re.match(r"\s*[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?\s*[A-Za-zµμ]", text))


def _unit_hint(unit):
    return f" (the declared unit is {unit})" if unit and unit not in ("1", "") else ""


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


def _find_parameter(system: System, dotted: str):
    """The Parameter declaration behind a subsystem override key, or None."""
    head, _, rest = dotted.partition(".")
    if not rest:
        return system.parameters.get(head)
    comp = system.components.get(head)
    if comp is None:
        return None
    if isinstance(comp, System):
        return _find_parameter(comp, rest)
    return type(comp)._parameters.get(rest)


def _parameter_paths(system: System, prefix: str = "") -> list[str]:
    out = [prefix + p for p in system.parameters]
    for cname, comp in system.components.items():
        if isinstance(comp, System):
            out += _parameter_paths(comp, f"{prefix}{cname}.")
        else:
            out += [f"{prefix}{cname}.{p}" for p in type(comp)._parameters]
    return out


# ---------------------------------------------------------------------------- checks

def _location(system: System, dotted: str, sections=("components", "subsystems", "parameters",
                                                       "outputs", "metrics", "ports")):
    """(file, line, key) of the deepest YAML definition behind a dotted name."""
    file = getattr(system, "yaml_file", system.source or "<python>")
    lines = getattr(system, "yaml_lines", {})
    parts = dotted.split(".") if dotted else []
    cur = system
    best = (file, 1, "")
    for i, part in enumerate(parts):
        lines = getattr(cur, "yaml_lines", {})
        file = getattr(cur, "yaml_file", cur.source or "<python>")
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
    for cand in re.findall(r"'([A-Za-z_][\w]*(?:\.[\w]+)*)'", msg):
        file, line, key = _location(system, cand)
        if key:
            return YamlError(file, line, key, msg)
    file = getattr(system, "yaml_file", system.source or "<python>")
    return YamlError(file, 1, "", msg)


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


def _check_system(system: System) -> None:
    """Whole-hierarchy checks: required parameters, flattening, outputs and metrics."""
    from .flatten import flatten
    _check_required(system, {})
    try:
        fm = flatten(system)
    except CedecoupleError as err:
        raise locate_error(system, err) from None
    table = {n: v.symbol for n, v in fm.variables.items()}
    table.update({n: p.symbol for n, p in fm.parameters.items()})
    table.update({n: e.symbol for n, e in fm.events.items()})
    for name, (prefix, spec) in fm.outputs.items():
        if isinstance(spec, str):
            names = {"time": fm.time}
            names.update({n[len(prefix):]: v for n, v in table.items() if n.startswith(prefix)})
            try:
                parse_expression(spec, names, what=f"output '{name[len(prefix):]}'")
            except ExpressionError as err:
                file, line, key = _location(system, name, ("outputs",))
                raise YamlError(file, line, key, str(err)) from None
        table[name] = ca.SX.sym(name)
    values = set(fm.variables) | set(fm.outputs)
    events = set(fm.events)
    for name, (prefix, spec) in fm.metrics.items():
        file, line, key = _location(system, name, ("metrics",))
        try:
            m = parse_metrics({name: (prefix, spec)})[name]
            check_metric(m, values, events)
        except MetricError as err:
            raise YamlError(file, line, key, _strip_metric(str(err))) from None


# ---------------------------------------------------------------------------- simulation

def simulation_options(system: System, **overrides) -> dict[str, Any]:
    """Keyword arguments of :meth:`Model.simulate` from the file's ``simulation``
    section, updated by ``overrides`` (t_end, dt, n_out, rtol, atol, ...; None ignored).

    ``dt`` becomes ``n_out = round(t_end / dt) + 1``.
    """
    s = dict(getattr(system, "simulation", {}) or {})
    for k, v in overrides.items():
        if v is None:
            continue
        if k not in SIMULATION_KEYS:
            raise ParameterError(f"unknown simulation setting '{k}'." + suggest(k, SIMULATION_KEYS))
        if k == "dt":
            s.pop("n_out", None)
        if k == "n_out":
            s.pop("dt", None)
        s[k] = v
    if "t_end" not in s:
        raise ParameterError("no end time: give simulation: {t_end: ...} in the file "
                             "(or --t-end on the command line)")
    dt = s.pop("dt", None)
    if dt is not None:
        s["n_out"] = int(round(s["t_end"] / dt)) + 1
    return s
