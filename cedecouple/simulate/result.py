"""Simulation results: named trajectories, events, solver statistics, CSV round trip."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import suggest

__all__ = ["Result", "json_safe"]

_MAGIC = "# cedecouple-result "


class Result:
    """Trajectories on the output grid, by flattened name.

    ``result.t`` is the time [s]; ``result["mass.s"]`` any flattened variable (states,
    algebraic and port variables) or declared output; ``result.events`` maps each
    state event to the time it fired, or ``None`` if it did not occur;
    ``result.parameters`` holds every parameter value used (SI); ``result.stats`` the
    solver's statistics; ``result.metrics`` the model's metrics.
    """

    def __init__(self, t, values: dict[str, np.ndarray], events: dict[str, float | None] | None = None,
                 parameters: dict[str, float] | None = None, stats: dict | None = None,
                 metrics: dict[str, float] | None = None, model_name: str = ""):
        self.t = np.asarray(t, dtype=float)
        self.values = {k: np.asarray(v, dtype=float) for k, v in values.items()}
        self.events = dict(events or {})
        self.parameters = dict(parameters or {})
        self.stats = dict(stats or {})
        self.metrics = dict(metrics or {})
        self.model_name = model_name
        self.event_values: dict[str, dict[str, float]] = {}  # every variable at each event
        self.units: dict[str, str] = {}  # unit of each variable or output, where known
        self.plan = None  # what the integrator did (for cedecouple.analysis.sensitivity)

    def __getitem__(self, name: str) -> np.ndarray:
        if name in ("t", "time"):
            return self.t
        try:
            return self.values[name]
        except KeyError:
            raise KeyError(f"result has no variable '{name}'." + suggest(name, self.values)) from None

    def __contains__(self, name: str) -> bool:
        return name in self.values or name in ("t", "time")

    @property
    def names(self) -> list[str]:
        return list(self.values)

    def at(self, name: str, time: float) -> float:
        """Linear interpolation of ``name`` at ``time`` [s]."""
        return float(np.interp(time, self.t, self[name]))

    def event_occurred(self, name: str) -> bool:
        """True if the state event ``name`` (a dotted name, or its last part) fired."""
        return self._event(name) is not None

    def _event(self, name):
        if name in self.events:
            return self.events[name]
        hits = [k for k in self.events if k.endswith("." + name)]
        if len(hits) == 1:
            return self.events[hits[0]]
        raise KeyError(f"no event '{name}'." + suggest(name, self.events))

    # -- persistence ----------------------------------------------------------------
    def to_csv(self, path) -> Path:
        """Write time and every variable as columns; metadata in a leading comment line."""
        path = Path(path)
        meta = {"model": self.model_name, "events": self.events, "parameters": self.parameters,
                "stats": json_safe(self.stats), "metrics": json_safe(self.metrics),
                "units": self.units, "event_values": self.event_values}
        names = list(self.values)
        data = np.column_stack([self.t] + [self.values[n] for n in names])
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(_MAGIC + json.dumps(meta) + "\n")
            fh.write(",".join(["time"] + names) + "\n")
            np.savetxt(fh, data, delimiter=",", fmt="%.17g")
        tmp.replace(path)  # never leave a half-written file behind
        return path

    @classmethod
    def from_csv(cls, path) -> "Result":
        """Read a file written by :meth:`to_csv` (or any CSV whose first column is time)."""
        path = Path(path)
        with open(path, encoding="utf-8") as fh:
            first = fh.readline()
            meta = {}
            if first.startswith(_MAGIC):
                meta = json.loads(first[len(_MAGIC):])
                header = fh.readline()
            else:
                header = first
            names = [h.strip().strip('"') for h in header.strip().split(",")]
            data = np.loadtxt(fh, delimiter=",", ndmin=2)
        values = {n: data[:, k + 1] for k, n in enumerate(names[1:])}
        metrics = {k: (float("nan") if v is None else v) for k, v in (meta.get("metrics") or {}).items()}
        result = cls(data[:, 0], values, meta.get("events"), meta.get("parameters"),
                     meta.get("stats"), metrics, meta.get("model", ""))
        result.units = dict(meta.get("units") or {})
        result.event_values = dict(meta.get("event_values") or {})
        return result

    def __repr__(self):
        return (f"Result({self.model_name!r}: {len(self.t)} samples from {self.t[0]:g} to "
                f"{self.t[-1]:g} s, {len(self.values)} variables)")


def json_safe(obj):
    """``obj`` made JSON-safe: NaN and infinities become None, numpy scalars and arrays
    plain numbers and lists, mapping keys text, anything else its ``str``."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else None
    if isinstance(obj, (int, str)) or obj is None:
        return obj
    return str(obj)
