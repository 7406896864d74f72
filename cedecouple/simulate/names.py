"""Picking variables by name or shell-style pattern (``"effector.*"``), with the message
for a name or pattern that picks nothing."""

from __future__ import annotations

import fnmatch

from ..errors import UnknownNameError, suggest

__all__ = ["match_names", "is_pattern"]


def match_names(patterns, names, owner: str = "the result", what: str = "variable or output") -> list[str]:
    """The ``names`` that ``patterns`` pick (each a name, or a shell-style pattern such as
    ``"effector.*"``), in the order asked, each once: the matching of ``Result.columns``,
    ``Result.plot`` and the command line's ``--columns`` and ``--y``. One that picks
    nothing is an :class:`UnknownNameError` naming it (and held as its ``name``); ``what``
    the names are, in that message."""
    names = list(names)
    chosen: list[str] = []
    for pat in patterns:
        hits = [pat] if pat in names else fnmatch.filter(names, str(pat))
        if not hits:
            err = UnknownNameError(_no_match(pat, names, owner, what))
            err.name = pat  # the offender, for a caller that words it its own way
            raise err
        chosen += [h for h in hits if h not in chosen]
    return chosen


def is_pattern(name) -> bool:
    """Whether ``name`` is a shell-style pattern (holds ``*``, ``?`` or ``[``)."""
    return any(c in str(name) for c in "*?[")


def _no_match(pat, names: list[str], owner: str, what: str) -> str:
    """Why ``pat`` picks nothing; a pattern's message starts with it and names the patterns
    that would pick something."""
    if not is_pattern(pat):
        return f"{owner} has no {what} '{pat}'." + suggest(pat, names)
    heads = sorted({n.split(".")[0] + ".*" for n in names if "." in n})
    return f"{pat}: the pattern matches no {what}" + (
        f" (patterns such as {', '.join(heads[:4])})" if heads else "")
