"""The ``initial:`` section of a system file: how the system starts (``System.initial``).

    initial:
      steady: [effector]            # or "all": those states start at rest, derivatives 0
      equations: ["der(gripper.v) = 0"]
      free: [gripper.s]             # start values released (one more equation each)
      guess: {gripper.s: 10 um}     # Newton's first iterate for a released start value

Paths and names are relative to the file's system.
"""

from __future__ import annotations

from .yamlnodes import Node, NodeReader

__all__ = ["INITIAL_KEYS", "read_initial"]

#: keys of the ``initial`` section -> what they hold
INITIAL_KEYS = {"steady": "subsystem or component paths, or 'all'",
                "equations": "initial equations 'lhs = rhs'",
                "free": "state names whose start value is released",
                "guess": "a mapping of released states to Newton's first iterates"}


def read_initial(reader: NodeReader, system, node: Node, lines: dict) -> None:
    """Read the section into ``system.initial``; record its line in ``lines`` (the
    section's own under ``("initial", "")``, each key's under ``("initial", key)``)."""
    lines[("initial", "")] = node.line
    if node.kind == "scalar" and node.value == "steady":  # initial: steady (the whole system)
        system.initial(steady=["all"])
        lines[("initial", "steady")] = node.line
        return
    reader.expect_map(node, "initial", "a mapping with steady, equations, free and/or guess")
    reader.check_keys(node, list(INITIAL_KEYS), "initial", "the initialization")
    entries = {}
    for key, item in node.value.items():
        lines[("initial", key)] = node.key_lines.get(key, node.line)
        if key == "guess":
            entries[key] = _guesses(reader, item)
            continue
        items = item.value if item.kind == "seq" else [item]
        texts, first = [], {}
        for entry in items:
            if entry.kind != "scalar" or not isinstance(entry.value, str) or not entry.value.strip():
                raise reader.err(entry.line, f"initial.{key}",
                                 f"expected {INITIAL_KEYS[key]} as text, got {entry!r}")
            text = entry.value.strip()
            if text in first:
                raise reader.err(entry.line, f"initial.{key}", f"initial {key} '{text}' is listed twice "
                                 + ("(both on this line)" if first[text] == entry.line
                                    else f"(first at line {first[text]})") + "; list each once")
            first[text] = entry.line
            texts.append(entry.value)
        entries[key] = texts
    system.initial(**entries)


def _guesses(reader: NodeReader, node: Node) -> dict:
    """``guess: {state: number or quantity}`` as a dict, each value a scalar."""
    out = {}
    for name, sub, key, line in reader.entries(node, "initial.guess", INITIAL_KEYS["guess"]):
        if sub.kind != "scalar" or isinstance(sub.value, bool) or sub.value is None:
            raise reader.err(line, key, f"expected a number or a quantity such as '10 um', got {sub!r}")
        out[name] = sub.value
    return out
