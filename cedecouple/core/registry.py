"""The component types a YAML file can name, and their reference documentation.

Every :class:`~cedecouple.core.component.Component` subclass exported by
``cedecouple.library.__all__`` is a type, found when the registry is asked (so a
component added to the library later is available without touching this module).
Types defined elsewhere are added with :func:`register`. YAML files can name only
registered types; they never import anything.
"""

from __future__ import annotations

import importlib
import inspect

from .component import Component
from .unitformat import declared_unit
from ..errors import ModelError, suggest

__all__ = ["component_types", "get_component_type", "register", "unregister", "markdown",
           "text_reference"]

_EXTRA: dict[str, type] = {}


def register(cls: type, name: str | None = None) -> type:
    """Make a Component subclass available to YAML files under ``name`` (default: the
    class name). Usable as a class decorator."""
    if not (inspect.isclass(cls) and issubclass(cls, Component)):
        raise ModelError(f"register: {cls!r} is not a Component subclass")
    key = name or cls.__name__
    lib = _library_types()
    if key in lib and lib[key] is not cls:
        raise ModelError(f"register: the library already has a component type '{key}'")
    _EXTRA[key] = cls
    return cls


def unregister(name: str) -> None:
    """Remove a type added with :func:`register`."""
    _EXTRA.pop(name, None)


def _library_types() -> dict[str, type]:
    lib = importlib.import_module("cedecouple.library")
    out = {}
    for name in getattr(lib, "__all__", []):
        obj = getattr(lib, name, None)
        if inspect.isclass(obj) and issubclass(obj, Component) and obj is not Component:
            out[name] = obj
    return out


def component_types() -> dict[str, type]:
    """Name -> class of every component type: the library's, then registered ones."""
    out = _library_types()
    out.update(_EXTRA)
    return out


def get_component_type(name: str) -> type:
    """The class of a component type; a ModelError with the closest names otherwise."""
    types = component_types()
    if isinstance(name, str) and name in types:
        return types[name]
    hint = suggest(str(name), types)
    if not hint:
        low = {k.lower(): k for k in types}
        if str(name).lower() in low:
            hint = f" Did you mean '{low[str(name).lower()]}'?"
    raise ModelError(f"unknown component type '{name}'." + hint
                     + " Run 'cedecouple components' for the list.")


# -- reference documentation ------------------------------------------------------------

def _first_paragraph(doc: str | None) -> str:
    doc = inspect.cleandoc(doc or "")
    para = doc.split("\n\n")[0]
    return " ".join(line.strip() for line in para.splitlines())


def _rest(doc: str | None) -> str:
    doc = inspect.cleandoc(doc or "")
    parts = doc.split("\n\n")[1:]
    return "\n\n".join(" ".join(line.strip() for line in p.splitlines()) for p in parts)


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _fmt_num(v) -> str:
    if v is None:
        return "**required**"
    if isinstance(v, float):
        return f"{v:g}"
    return repr(v)


def _bounds(p) -> str:
    out = []
    if p.positive:
        out.append("> 0")
    if p.nonnegative:
        out.append(">= 0")
    if p.min is not None:
        out.append(f">= {p.min:g}")
    if p.max is not None:
        out.append(f"<= {p.max:g}")
    return ", ".join(out)


def _ports_line(port, md: bool = True) -> str:
    pt = port.ptype
    q = "`" if md else ""
    vars_ = ", ".join(f"{q}{v.name}{q} [{port.unit if v.kind == 'signal' and port.unit else v.unit}]"
                      for v in pt.variables)
    kind = type(port).__name__
    req = ", required" if port.required else ""
    return f"{kind} ({pt.domain}{req}): {vars_}"


def markdown(types: dict[str, type] | None = None, heading: str = "###") -> str:
    """A Markdown reference of every component type (generated from the classes)."""
    types = component_types() if types is None else types
    lines: list[str] = []
    for name in sorted(types, key=lambda n: (types[n].__module__, n)):
        cls = types[name]
        lines.append(f"{heading} {name}")
        lines.append("")
        lines.append(f"*{cls.__module__}* — {_first_paragraph(cls.__doc__)}")
        rest = _rest(cls.__doc__)
        if rest:
            lines.append("")
            lines.append(rest)
        lines.append("")
        if cls._parameters:
            lines.append("| parameter | default | unit | bounds | meaning |")
            lines.append("| --- | --- | --- | --- | --- |")
            for p in cls._parameters.values():
                lines.append(f"| `{p.name}` | {_fmt_num(p.default)} | {_cell(declared_unit(p.unit))} | "
                             f"{_bounds(p)} | {_cell(p.doc)} |")
            lines.append("")
        if cls._options:
            lines.append("| option | default | meaning |")
            lines.append("| --- | --- | --- |")
            for o in cls._options.values():
                lines.append(f"| `{o.name}` | `{o.default!r}` | {_cell(o.doc)} |")
            lines.append("")
        if cls._ports:
            lines.append("Ports: " + "; ".join(f"`{n}` {_cell(_ports_line(p))}"
                                                for n, p in cls._ports.items()) + ".")
            lines.append("")
        if cls._variables:
            lines.append("Variables: " + "; ".join(
                f"`{n}` [{v.unit}]{' (state)' if v.is_state else ''} {_cell(v.doc)}".rstrip()
                for n, v in cls._variables.items()) + ".")
            lines.append("")
        if cls._events:
            lines.append("Events: " + "; ".join(f"`{n}` {_cell(e.doc)}".rstrip()
                                                 for n, e in cls._events.items()) + ".")
            lines.append("")
        if cls._modes:
            lines.append("Modes: " + "; ".join(f"`{n}` (start {md.start:g}) {_cell(md.doc)}".rstrip()
                                                for n, md in cls._modes.items()) + ".")
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def text_reference(types: dict[str, type] | None = None) -> str:
    """The plain-text listing printed by ``cedecouple components``."""
    types = component_types() if types is None else types
    blocks = []
    for name in sorted(types):
        cls = types[name]
        lines = [f"{name}: {_first_paragraph(cls.__doc__)}"]
        for p in cls._parameters.values():
            b = _bounds(p)
            lines.append(f"  param  {p.name} = {_fmt_num(p.default).strip('*')} [{declared_unit(p.unit)}]"
                         + (f" ({b})" if b else "") + (f"  {p.doc}" if p.doc else ""))
        for o in cls._options.values():
            lines.append(f"  option {o.name} = {o.default!r}" + (f"  {o.doc}" if o.doc else ""))
        for n, p in cls._ports.items():
            lines.append(f"  port   {n}: {_ports_line(p, md=False)}")
        for n, v in cls._variables.items():
            lines.append(f"  {'state ' if v.is_state else 'var   '} {n} [{v.unit}]"
                         + (f"  {v.doc}" if v.doc else ""))
        for n, e in cls._events.items():
            lines.append(f"  event  {n}" + (f"  {e.doc}" if e.doc else ""))
        for n, md in cls._modes.items():
            lines.append(f"  mode   {n} = {md.start:g}" + (f"  {md.doc}" if md.doc else ""))
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"
