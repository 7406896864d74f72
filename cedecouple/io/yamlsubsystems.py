"""The ``subsystems:`` section of a system file: other files used as components. Each
file is found relative to the including one, refused where it includes itself (a cycle)
or nests includes deeper than :data:`MAX_INCLUDE_DEPTH`, read once per hierarchy and
built by a :class:`~cedecouple.io.yamlbuild.SystemBuilder` of its own; the subsystem's
``parameters`` (its own names or dotted inner paths) are read in the units of their
declarations and its ``options`` set on its components. ``builder`` is the builder of
the including file."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..errors import CedecoupleError, suggest
from ..core.system import System, shadowed_setting
from .yamlnodes import Node, read_nodes, read_text
from .yamlvalues import _find_parameter, _parameter_paths, _sets_units, moved_unit_error

__all__ = ["MAX_INCLUDE_DEPTH", "read_subsystems"]

#: deepest chain of includes (a file including one that includes another...): deeper
#: chains would end in a RecursionError (about 330 files) in the recursive walks
MAX_INCLUDE_DEPTH = 100
_SUBSYSTEM_KEYS = ("file", "parameters", "options", "doc")


def _show(path: Path) -> str:
    return os.path.normpath(str(path))


def read_subsystems(builder, node: Node) -> None:
    """The ``subsystems`` section (name -> {file, parameters, options, doc}) of the file
    of ``builder``: each subsystem built by a builder of its own (``builder.include``)
    and added to ``builder.system`` with its parameters and options."""
    for sname, snode, key, line in builder.entries(
            node, "subsystems", "a mapping name -> {file: ..., parameters: ...}"):
        builder.new_name(line, key, "subsystem", sname)
        spec = builder.expect_map(snode, key, "a mapping such as {file: other.yaml}")
        builder.check_keys(snode, _SUBSYSTEM_KEYS, key, "a subsystem")
        if "file" not in spec:
            raise builder.err(line, key, "missing 'file' (the YAML file of the subsystem, "
                              "relative to this file)")
        fnode = spec["file"]
        if not isinstance(fnode.value, str):
            raise builder.err(fnode.line, key + ".file", "expected a file name")
        sub_path = Path(fnode.value)
        if not sub_path.is_absolute():
            sub_path = builder.base / sub_path
        absolute = os.path.abspath(sub_path)
        if absolute in builder.stack:
            chain = builder.shown[builder.stack.index(absolute):] + [_show(sub_path)]
            raise builder.err(fnode.line, key + ".file", "cyclic include: "
                              + " -> ".join(chain))
        if len(builder.stack) >= MAX_INCLUDE_DEPTH:
            raise builder.err(fnode.line, key + ".file", f"includes nested more than "
                              f"MAX_INCLUDE_DEPTH = {MAX_INCLUDE_DEPTH} files deep: "
                              + " -> ".join(builder.shown[:2] + ["..."] + builder.shown[-1:]))
        if not sub_path.exists():
            near = ""
            if sub_path.parent.is_dir():
                near = suggest(sub_path.name, [p.name for p in sub_path.parent.glob("*.yaml")])
            raise builder.err(fnode.line, key + ".file", f"no such file '{_show(sub_path)}'." + near)
        builder.count_instance(line, key)
        if absolute not in builder.parsed:  # a file included many times is read once
            text = read_text(sub_path, builder.file, fnode.line, key + ".file")
            builder.parsed[absolute] = read_nodes(text, _show(sub_path))
        sub = builder.include(_show(sub_path), sub_path.parent, absolute).load(
            "", sub_path.stem, builder.parsed[absolute])
        sub.source = str(sub_path)
        overrides = (_subsystem_parameters(builder, sub, sname, sub_path, spec["parameters"], key)
                     if "parameters" in spec else {})
        if "options" in spec:
            _subsystem_options(builder, sub, sname, sub_path, spec["options"], key)
        try:
            builder.system.add(sname, sub, params=overrides)
        except CedecoupleError as err:
            raise builder.err(line, key, str(err)) from None
        builder.lines[("subsystems", sname)] = line


def _subsystem_parameters(builder, sub: System, sname: str, sub_path: Path, pnode: Node,
                          key: str) -> dict[str, Any]:
    """The subsystem's ``parameters`` (its own names or dotted inner paths -> values),
    each read in the unit of its declaration; the unit setters (a contact's ``n``) first,
    and refused where one moves the unit of a value its file gives (:func:`moved_unit_error`)."""
    overrides: dict[str, Any] = {}
    pentries = builder.expect_map(pnode, key + ".parameters", "a mapping name -> value")
    for pk, vnode in sorted(pentries.items(), key=lambda item: not _sets_units(sub, item[0])):
        pkey = f"{key}.parameters.{pk}"
        decl, note = _find_parameter(sub, pk, overrides)
        if decl is None:
            raise builder.err(pnode.key_lines[pk], pkey,
                              f"subsystem '{sname}' ({_show(sub_path)}) has no parameter "
                              f"'{pk}'." + suggest(pk, _parameter_paths(sub))
                              + (f" Its own parameters: {', '.join(sub.parameters)}"
                                 if sub.parameters else ""))
        overrides[pk] = builder.values.declared_value(vnode, decl, pkey, f"{sname}.{pk}", note)
        builder.lines[("values", f"{sname}.{pk}")] = pnode.key_lines[pk]
    shadowed = shadowed_setting(sub, overrides)  # k: 400 N/m beside spring.c, given k
    if shadowed:
        fed, inner = shadowed
        raise builder.err(pnode.key_lines[inner], f"{key}.parameters.{inner}",
                          f"subsystem '{sname}': '{fed}' (line {pnode.key_lines[fed]}) and "
                          f"'{inner}' (line {pnode.key_lines[inner]}) are both set, but "
                          f"{_given_at(sub, inner)} gives '{inner}' from '{fed}': the value set "
                          f"for '{inner}' replaces that, so '{fed}' would not reach it; set "
                          "only one of them")
    moved = moved_unit_error(sub, overrides, _show(sub_path))  # c.n: 2 over the file's c.k
    if moved:
        raise builder.err(pnode.key_lines[moved[0]], f"{key}.parameters.{moved[0]}", moved[1])
    return overrides


def _subsystem_options(builder, sub: System, sname: str, sub_path: Path, onode: Node,
                       key: str) -> None:
    """Set options of the subsystem's components (``{component.option: value}``,
    dotted through nested subsystems), as where each component is declared."""
    entries = builder.expect_map(onode, key + ".options", "a mapping component.option -> value")
    for ok, vnode in entries.items():
        okey = f"{key}.options.{ok}"
        try:
            sub.set_option(ok, builder.values.option(vnode, okey))
        except CedecoupleError as err:
            message = str(err).replace(f"system '{sub.name}'", f"subsystem '{sname}' ({_show(sub_path)})")
            raise builder.err(onode.key_lines[ok], okey, message) from None


def _given_at(system: System, dotted: str) -> str:
    """``file:line`` where the value of the inner parameter ``dotted`` is given (the file
    of its component, or of the ``parameters`` of a subsystem between that set it)."""
    head, _, rest = dotted.partition(".")
    comp = system.components[head]
    if isinstance(comp, System) and rest not in system.overrides.get(head, {}):
        return _given_at(comp, rest)
    line = getattr(system, "yaml_lines", {}).get(("values", dotted))
    file = getattr(system, "yaml_file", system.source or system.name)
    return f"{file}:{line}" if line else file
