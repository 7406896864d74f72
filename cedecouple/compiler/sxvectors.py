"""Small helpers for column vectors of CasADi SX expressions, shared by the compiler stages.

Empty lists and empty index sets give empty columns, so callers need no special cases.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["_vcat", "_split", "_foreign", "_index"]


def _vcat(items) -> ca.SX:
    """vertcat of a list of SX (an empty column for an empty list)."""
    return ca.vertcat(*items) if len(items) else ca.SX(0, 1)


def _split(vec: ca.SX) -> list:
    return ca.vertsplit(vec) if vec.numel() else []


def _foreign(expr: ca.SX, args: list) -> list:
    """The symbols of ``expr`` that are none of the symbols in ``args`` (one Function call)."""
    if not expr.numel():
        return []
    f = ca.Function("free_check", args, [expr], {"allow_free": True})
    if not f.has_free():
        return []
    known = {s.element_hash() for a in args for s in (ca.symvar(a) if a.numel() else [])}
    return [s for s in ca.symvar(expr) if s.element_hash() not in known]


def _index(vec: ca.SX, idx: list) -> ca.SX:
    """vec[idx] as a column (an empty column for no indices)."""
    if not idx:
        return ca.SX(0, 1)
    if len(idx) == vec.numel() and idx == list(range(len(idx))):
        return vec
    return vec[idx]
