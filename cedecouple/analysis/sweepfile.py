"""The CSV of a sweep and the fingerprint that lets a sweep resume only its own rows.

Rows are appended and flushed as points finish (an interrupted sweep keeps them). Beside
``results.csv`` the file ``results.csv-metadata.json`` holds, under ``"sweep"``, the
fingerprint of what defines a row: the model (its equations and defaults, and the
contents of its YAML files, included ones too), the points (grid, ``--set`` values),
the metrics, the simulation settings and the cedecouple version. ``resume=True`` keeps
the rows of a file whose fingerprint is the same, and refuses a different study, naming
what differs; rows that failed are computed again. An existing file is replaced only
with ``force=True``.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
from pathlib import Path

from ..errors import ParameterError
from ..files import atomic_write, metadata_path, open_output

__all__ = ["RowFile", "fingerprint", "metadata_path"]


def _digest(*parts) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(part if isinstance(part, bytes) else str(part).encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()


def model_digest(model) -> str:
    """A digest of the compiled equations, initial values and parameter defaults."""
    funcs = ("f_ode", "f_alg", "f_out", "f_cond", "f_x0", "f_z0", "f_time_events", "f_dep")
    return _digest(model.name, sorted(model.defaults.items()),
                   *(getattr(model, f).serialize() for f in funcs if hasattr(model, f)))


def fingerprint(model, points, metric_specs, sim_options, files=()) -> dict:
    files = list(files)
    """What defines the rows of a sweep (JSON-safe; see the module)."""
    file_digests = {}
    base = os.path.dirname(os.path.abspath(files[0])) if files else ""
    for f in files:  # named relative to the first (the model's own file): a moved folder resumes
        name = os.path.relpath(os.path.abspath(f), base)
        try:
            file_digests[name] = _digest(Path(f).read_bytes())
        except OSError:
            file_digests[name] = "unreadable"
    return {
        "cedecouple version": _version(),
        "model": model.name,
        "model equations": model_digest(model),
        "model files": file_digests,
        "points": {"count": len(points), "parameters": list(points[0]) if points else [],
                   "digest": _digest(json.dumps([[_number(v) for v in p.values()]
                                                 for p in points]))},
        "metrics": {n: repr(m) for n, m in metric_specs.items()},
        "settings": {k: repr(v) for k, v in sorted(sim_options.items())},
    }


def _version() -> str:
    """The installed cedecouple version (read without importing the package)."""
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("cedecouple")
    except PackageNotFoundError:
        return "unknown"


def _number(v) -> str:
    try:
        return repr(float(v))
    except (TypeError, ValueError):
        return str(v)


def differences(old: dict, new: dict) -> list[str]:
    """Readable lines naming what differs between two fingerprints."""
    out = []
    for key in new:
        a, b = old.get(key), new[key]
        if a == b:
            continue
        if key == "model files" and isinstance(a, dict):
            for f in sorted(set(a) | set(b)):
                if a.get(f) != b.get(f):
                    out.append(f"model file {f}: " + ("changed" if f in a and f in b else
                                                      "added" if f in b else "no longer used"))
        elif key == "points" and isinstance(a, dict):
            if a.get("parameters") != b["parameters"]:
                out.append(f"swept/set parameters: {a.get('parameters')} -> {b['parameters']}")
            elif a.get("count") != b["count"]:
                out.append(f"number of points: {a.get('count')} -> {b['count']}")
            else:
                out.append("point values (the grid or the --set values)")
        elif isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b)):
                if a.get(k) != b.get(k):
                    out.append(f"{key} {k}: {a.get(k, '(not given)')} -> {b.get(k, '(not given)')}")
        else:
            out.append(f"{key}: {a} -> {b}")
    return out


class RowFile:
    """The sweep's CSV (or nothing, for ``path=None``): one row per point, appended and
    flushed as points finish; see the module for resume and force."""

    def __init__(self, path, params, metric_names, resume: bool = False, force: bool = False,
                 study: dict | None = None):
        self.path = Path(path) if path is not None else None
        self.params, self.metric_names = list(params), list(metric_names)
        self.resume, self.force, self.study = resume, force, study or {}
        self.fieldnames = ["index"] + self.params + self.metric_names + ["error"]
        self.fh = self.writer = None

    def open(self) -> dict[int, dict]:
        """Open the file for writing; the good rows already done (typed), by point index."""
        if self.path is None:
            return {}
        kept: dict[int, dict] = {}
        if self.path.exists() and self.resume:
            self._check_study()
            kept = {i: r for i, r in _read_done(self.path, self.fieldnames).items()
                    if not r.get("error")}  # failed rows are computed again
        elif self.path.exists() and not self.force:
            raise ParameterError(f"{self.path} exists: resume it (--resume, resume=True) or "
                                 "replace it (--force, force=True)")
        with atomic_write(metadata_path(self.path)) as fh:
            json.dump({"sweep": self.study}, fh, indent=1)
        # (re)write the kept rows (dropping failed and torn lines), then append
        with atomic_write(self.path, newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=self.fieldnames)
            w.writeheader()
            for i in sorted(kept):
                w.writerow(kept[i])
        self.fh = open_output(self.path, "a")
        self.writer = csv.DictWriter(self.fh, fieldnames=self.fieldnames)
        return {i: _typed(r, self.params, self.metric_names) for i, r in kept.items()}

    def _check_study(self) -> None:
        meta = metadata_path(self.path)
        try:
            old = json.loads(meta.read_text(encoding="utf-8"))["sweep"]
        except (OSError, ValueError, KeyError, TypeError):
            raise ParameterError(f"cannot resume {self.path}: its fingerprint {meta} is missing or "
                                 "unreadable, so it cannot be checked to be the same study; "
                                 "replace it with --force (force=True)") from None
        diff = differences(old, self.study)
        if diff:
            raise ParameterError(f"cannot resume {self.path}: it holds another study; what differs: "
                                 + "; ".join(diff[:8]) + ". Give another --out, or --force to "
                                 "replace it")

    def write(self, row: dict) -> None:
        if self.writer is not None:
            self.writer.writerow({k: (_fmt(v) if k != "error" else v) for k, v in row.items()})
            self.fh.flush()

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()

    def rewrite_in_order(self, rows: dict[int, dict]) -> None:
        """Rewrite the finished file with its rows sorted by point index (grid order);
        atomically, so the rows written as points finished survive a failure here."""
        if self.path is None:
            return
        with atomic_write(self.path, newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=self.fieldnames)
            w.writeheader()
            for i in sorted(rows):
                w.writerow({k: (_fmt(v) if k != "error" else v) for k, v in rows[i].items()})


def _read_done(path: Path, fieldnames) -> dict[int, dict]:
    done = {}
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        if reader.fieldnames != fieldnames:
            raise ParameterError(f"cannot resume {path}: its columns {reader.fieldnames} "
                                 f"differ from this sweep's {fieldnames}")
        for row in reader:
            if None in row.values() or None in row:
                continue  # a torn last line from an interrupted run
            try:
                done[int(row["index"])] = row
            except (KeyError, ValueError, TypeError):
                continue
    return done


def _fmt(v):
    if isinstance(v, float):
        return repr(v)
    return v


def _typed(row, params, metric_names):
    out = {"index": int(row["index"]), "error": row.get("error", "")}
    for k in params + metric_names:
        try:
            out[k] = float(row[k])
        except (TypeError, ValueError):
            out[k] = float("nan")
    return out
