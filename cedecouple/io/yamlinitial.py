"""The ``initial:`` section of a system file: how the system starts (``System.initial``).

    initial:
      steady: [effector]            # or "all": those states start at rest, derivatives 0
      equations: ["der(gripper.v) = 0"]
      free: [gripper.s]             # start values released (one more equation each)

Paths and names are relative to the file's system.
"""

from __future__ import annotations

from .yamlnodes import Node, NodeReader

__all__ = ["INITIAL_KEYS", "read_initial"]

#: keys of the ``initial`` section -> what they hold
INITIAL_KEYS = {"steady": "subsystem or component paths, or 'all'",
                "equations": "initial equations 'lhs = rhs'",
                "free": "state names whose start value is released"}


def read_initial(reader: NodeReader, system, node: Node, lines: dict) -> None:
    """Read the section into ``system.initial``; record its line in ``lines``."""
    if node.kind == "scalar" and node.value == "steady":  # initial: steady (the whole system)
        system.initial(steady=["all"])
        lines[("initial", "steady")] = node.line
        return
    reader.expect_map(node, "initial", "a mapping with steady, equations and/or free")
    reader.check_keys(node, list(INITIAL_KEYS), "initial", "the initialization")
    entries = {}
    for key, item in node.value.items():
        items = item.value if item.kind == "seq" else [item]
        texts = []
        for entry in items:
            if entry.kind != "scalar" or not isinstance(entry.value, str) or not entry.value.strip():
                raise reader.err(entry.line, f"initial.{key}",
                                 f"expected {INITIAL_KEYS[key]} as text, got {entry!r}")
            texts.append(entry.value)
        entries[key] = texts
        lines[("initial", key)] = node.key_lines.get(key, node.line)
    system.initial(**entries)
