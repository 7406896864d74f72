"""Simulation settings: a model's defaults (a YAML file's ``simulation`` section)
merged with the keyword arguments of one call.

The rule, the same for Python and the command line: start from the defaults, let every
argument that is given (not None) replace its default, and keep the output grid
consistent: ``dt`` [s] replaces a default ``n_out`` and the other way round, and an
explicit ``t_eval`` replaces ``t_end``, ``dt`` and ``n_out``.

>>> merge_settings({"t_end": 0.55, "dt": 5e-4, "rtol": 1e-8}, t_end=0.3)
{'t_end': 0.3, 'dt': 0.0005, 'rtol': 1e-08}
>>> merge_settings({"t_end": 1.0, "dt": 0.01}, n_out=11)
{'t_end': 1.0, 'n_out': 11}
"""

from __future__ import annotations

from typing import Any

__all__ = ["merge_settings", "GRID_KEYS"]

#: the settings that define the output grid
GRID_KEYS = ("t_end", "dt", "n_out", "t_eval")

_REPLACES = {"dt": ("n_out",), "n_out": ("dt",), "t_eval": ("t_end", "dt", "n_out")}


def merge_settings(defaults: dict[str, Any] | None, **given: Any) -> dict[str, Any]:
    """``defaults`` updated by the ``given`` settings that are not None (see the module)."""
    out = dict(defaults or {})
    for key, value in given.items():
        if value is None:
            continue
        for other in _REPLACES.get(key, ()):
            if other not in given or given[other] is None:
                out.pop(other, None)
        out[key] = value
    return out
