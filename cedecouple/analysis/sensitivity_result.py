"""The answer of :func:`~cedecouple.analysis.sensitivity.sensitivities`: metric values and
their gradients with units, a printable table, and JSON that reads back.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import ResultFileError
from ..files import atomic_write, file_path
from ..simulate.result import json_safe, saved_numbers
from ..simulate.saved_shapes import NUMBER, TEXT, check_shape, listing, mapping, nullable, record

__all__ = ["Sensitivities"]


class Sensitivities:
    """Metric values and their gradients with respect to chosen parameters.

    ``values[metric]`` (SI) and ``gradient[metric][param]`` (unit of the metric per unit
    of the parameter); ``result`` is the simulation they were computed on.
    """

    def __init__(self, values, gradient, wrt, result, wall_time, units=None):
        self.values = values
        self.gradient = gradient
        self.wrt = list(wrt)
        self.result = result
        self.wall_time = wall_time
        #: ``{"values": {metric: unit}, "parameters": {param: unit},
        #: "gradient": {metric: {param: unit}}}`` ("" where unknown)
        self.units = units or {"values": {}, "parameters": {}, "gradient": {}}
        self.model_name = ""  # read back from a file (else the result's)

    def to_dict(self) -> dict:
        """Strict JSON (:func:`~cedecouple.simulate.result.json_safe`: NaN as None,
        infinities as ``"Infinity"``, ``"-Infinity"``): the values under ``"metrics"`` (as
        ``simulate --json`` and ``optimize --json`` name them), ``gradient``, ``wrt`` and
        ``units`` (the values' under ``"metrics"`` too)."""
        units = {("metrics" if k == "values" else k): v for k, v in self.units.items()}
        return json_safe({"metrics": self.values, "gradient": self.gradient, "wrt": self.wrt,
                          "units": units})

    def write(self, path) -> Path:
        """Write :meth:`to_dict` (with the model's name and the wall time) as JSON,
        atomically; :meth:`read` reads it back."""
        model = getattr(self.result, "model_name", "") or self.model_name
        with atomic_write(path) as fh:
            json.dump(json_safe({"model": model, **self.to_dict(), "wall_time": self.wall_time}),
                      fh, indent=2, allow_nan=False)
            fh.write("\n")
        return Path(path)

    @classmethod
    def read(cls, path) -> "Sensitivities":
        """The values, gradient, parameters and units saved by :meth:`write` or
        ``cedecouple sensitivity --json`` (every number bitwise, nulls as NaN; the run itself is not
        saved: ``result`` is None). Anything else is a
        :class:`~cedecouple.errors.ResultFileError` naming the file."""
        try:
            data = json.loads(file_path(path, "Sensitivities.read: path").read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError) as err:
            raise ResultFileError(f"{path}: not readable as sensitivities ({err})") from None
        if not isinstance(data, dict) or any(k not in data for k in ("metrics", "gradient", "wrt")):
            raise ResultFileError(f"{path}: not sensitivities (it needs 'metrics', 'gradient' and "
                                  "'wrt' as 'cedecouple sensitivity --json' writes them)")
        data = {k: saved_numbers(v) if k in ("metrics", "gradient", "wall_time") else v
                for k, v in data.items()}
        check_shape(data, _SHAPE, "", path)
        wrt, values = data["wrt"], data["metrics"]
        for m in values:
            missing = [p for p in wrt if p not in data["gradient"].get(m, {})]
            if missing:
                raise ResultFileError(f"{path}: entry 'gradient' has no d {m} / d {missing[0]} "
                                      f"(a value for each metric and each of 'wrt')")
        gradient = {m: {p: data["gradient"][m][p] for p in wrt} for m in values}
        units = {("values" if k == "metrics" else k): v for k, v in (data.get("units") or {}).items()}
        out = cls(values, gradient, wrt, None, data.get("wall_time", 0.0), units or None)
        out.model_name = data.get("model") or ""
        return out

    def __eq__(self, other):
        if not isinstance(other, Sensitivities):
            return NotImplemented
        same = lambda a, b: a == b or (np.isnan(a) and np.isnan(b))  # noqa: E731
        return (self.wrt == other.wrt and list(self.values) == list(other.values)
                and all(same(self.values[m], other.values[m]) for m in self.values)
                and all(same(self.gradient[m][p], other.gradient[m][p])
                        for m in self.values for p in self.wrt)
                and self.units == other.units)

    __hash__ = None  # mutable, compared by value

    def __repr__(self):
        model = getattr(self.result, "model_name", "") or self.model_name or "?"
        return (f"Sensitivities({model!r}: {len(self.values)} metrics ({', '.join(self.values)}) "
                f"d/d {len(self.wrt)} parameters ({', '.join(self.wrt)}), {self.wall_time:.3g} s)")

    def table(self) -> str:
        """A printable table: one row per metric (its value with its unit), one column per
        parameter (the gradient, in the metric's unit per the parameter's unit)."""
        vu, gu = self.units.get("values", {}), self.units.get("gradient", {})
        w = max([len(k) for k in self.values] + [6])
        uw = max([len(u) for u in vu.values()] + [4])
        heads = [f"d/d {p}" for p in self.wrt]
        cw = [max(14, len(h)) for h in heads]
        head = f"{'metric':<{w}}  {'value':>12} {'unit':<{uw}}  " + "  ".join(f"{h:>{c}}" for h, c in zip(heads, cw))
        lines = [head, "-" * len(head)]
        for k, v in self.values.items():
            lines.append(f"{k:<{w}}  {_g(v, 5):>12} {vu.get(k, ''):<{uw}}  "
                         + "  ".join(f"{_g(self.gradient[k][p], 6):>{c}}" for p, c in zip(self.wrt, cw)))
            units = [gu.get(k, {}).get(p, "") for p in self.wrt]
            if any(units):
                lines.append(f"{'':<{w}}  {'':>12} {'':<{uw}}  "
                             + "  ".join(f"{'[' + u + ']' if u else '':>{c}}" for u, c in zip(units, cw)))
        return "\n".join(lines)


#: what :meth:`Sensitivities.write` writes (the numbers after :func:`saved_numbers`)
_SHAPE = record({"metrics": mapping(NUMBER), "gradient": mapping(mapping(NUMBER)), "wrt": listing(TEXT)},
                {"model": nullable(TEXT), "wall_time": NUMBER,
                 "units": nullable(record({}, {"metrics": mapping(TEXT), "parameters": mapping(TEXT),
                                               "gradient": mapping(mapping(TEXT))}))})


def _g(v: float, digits: int) -> str:
    """``%g`` without a negative zero."""
    return f"{v + 0.0:.{digits}g}"

