"""The CSV of a sweep, the fingerprint that lets a sweep resume only its own rows, and
reading a saved sweep back.

Rows are appended and flushed as points finish (an interrupted sweep keeps them). Beside
``results.csv`` the file ``results.csv-metadata.json`` holds, under ``"sweep"``, the
fingerprint of what defines a row: the model (its equations and defaults, and the
contents of its YAML files, included ones too), the points (grid, ``--set`` values),
the metrics, the simulation settings and the cedecouple version. ``resume=True`` keeps
the rows of a file whose fingerprint is the same, and refuses a different study, naming
what differs; rows that failed are computed again. An existing file is replaced only
with ``force=True``.

Under ``"sweep result"`` the sidecar describes the answer (:func:`read_sweep` reads it
back into a :class:`~cedecouple.analysis.sweepresult.SweepResult`): the model's name,
the parameter and metric columns, their units, the grid (``{name: values}``, null for a
list of points), the ``runs`` that computed its rows (``{"wall_time": s, "computed": n}``
each, oldest first: an interrupted run, then each resume), and, once the sweep is
complete, its wall time [s] summed over those runs and how many points the last run
computed. A file of the earlier format (fingerprint only) reads with units unknown and
the grid recovered from the rows when they form one.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import os
from pathlib import Path

import numpy as np

from ..compiler.compiled import model_digest
from ..errors import ParameterError, ResultFileError
from ..files import atomic_write, check_output, file_path, metadata_path, open_output
from ..simulate.result import json_safe, saved_number

__all__ = ["RowFile", "fingerprint", "model_digest", "metadata_path", "read_sweep", "is_sweep_file", "RESULT_KEY"]

#: the sidecar's entry describing the sweep's answer (see the module)
RESULT_KEY = "sweep result"


def _digest(*parts) -> str:
    h = hashlib.sha256()
    for part in parts:
        h.update(part if isinstance(part, bytes) else str(part).encode("utf-8"))
        h.update(b"\0")
    return h.hexdigest()


def fingerprint(model, points, metric_specs, sim_options, files=()) -> dict:
    """What defines the rows of a sweep (JSON-safe; see the module)."""
    files = list(files)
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
                 study: dict | None = None, result: dict | None = None):
        if resume and force:  # keep the rows, or replace them: not both
            raise ParameterError(f"{path}: give resume (--resume, resume=True) to keep its rows "
                                 "or force (--force, force=True) to replace them, not both")
        if path is not None:  # an empty name, '.', '/': no file (not 'exists: resume it')
            check_output(file_path(path, "sweep: out"))
        self.path = Path(path) if path is not None else None
        self.params, self.metric_names = list(params), list(metric_names)
        self.resume, self.force, self.study = resume, force, study or {}
        self.result = dict(result or {})  # the sidecar's "sweep result" (see the module)
        self.fieldnames = ["index"] + self.params + self.metric_names + ["error"]
        self.fh = self.writer = None
        self.earlier_runs: list[dict] = []  # the runs of a resumed file before this one

    def open(self) -> dict[int, dict]:
        """Open the file for writing; the good rows already done (typed), by point index."""
        if self.path is None:
            return {}
        kept: dict[int, dict] = {}
        if self.path.exists() and self.resume:
            self.earlier_runs = self._check_study()
            kept = {i: r for i, r in _read_done(self.path, self.fieldnames).items()
                    if not r.get("error")}  # failed rows are computed again
        elif self.path.exists() and not self.force:
            raise ParameterError(f"{self.path} exists: resume it (--resume, resume=True) or "
                                 "replace it (--force, force=True)")
        self._write_metadata(complete=False, runs=self.earlier_runs)
        # (re)write the kept rows (dropping failed and torn lines), then append
        with atomic_write(self.path, newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=self.fieldnames)
            w.writeheader()
            for i in sorted(kept):
                w.writerow(kept[i])
        self.fh = open_output(self.path, "a")
        self.writer = csv.DictWriter(self.fh, fieldnames=self.fieldnames)
        return {i: _typed(r, self.params, self.metric_names) for i, r in kept.items()}

    def _check_study(self) -> list[dict]:
        """The file's fingerprint checked to be this study's; the runs it records."""
        meta = metadata_path(self.path)
        try:
            side = json.loads(meta.read_text(encoding="utf-8"))
            old = side["sweep"]
        except (OSError, ValueError, KeyError, TypeError):
            raise ParameterError(f"cannot resume {self.path}: its fingerprint {meta} is missing or "
                                 "unreadable, so it cannot be checked to be the same study; "
                                 "replace it with --force (force=True)") from None
        diff = differences(old, self.study)
        if diff:
            raise ParameterError(f"cannot resume {self.path}: it holds another study; what differs: "
                                 + "; ".join(diff[:8]) + ". Give another --out, or --force to "
                                 "replace it")
        saved = side.get(RESULT_KEY)
        return _runs(saved) if isinstance(saved, dict) else []

    def write(self, row: dict) -> None:
        if self.writer is not None:
            self.writer.writerow({k: (_fmt(v) if k != "error" else v) for k, v in row.items()})
            self.fh.flush()

    def close(self) -> None:
        if self.fh is not None:
            self.fh.close()

    def interrupted(self, run: dict) -> None:
        """Record in the sidecar the ``run`` (wall time [s], points computed) that was
        interrupted, after the earlier runs, so that a resume adds its wall time."""
        if self.path is not None:
            self._write_metadata(complete=False, runs=self.earlier_runs + [run])

    def rewrite_in_order(self, rows: dict[int, dict], runs: list[dict] = ()) -> None:
        """Rewrite the finished file with its rows sorted by point index (grid order);
        atomically, so the rows written as points finished survive a failure here. The
        sidecar then records the sweep as complete, with its ``runs``, their total
        ``wall_time`` [s] and the number of points the last one ``computed``."""
        if self.path is None:
            return
        with atomic_write(self.path, newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=self.fieldnames)
            w.writeheader()
            for i in sorted(rows):
                w.writerow({k: (_fmt(v) if k != "error" else v) for k, v in rows[i].items()})
        self._write_metadata(complete=True, wall_time=sum(r["wall_time"] for r in runs),
                             computed=runs[-1]["computed"] if runs else 0, runs=runs)

    def _write_metadata(self, **state) -> None:
        """The sidecar: the fingerprint and the description of the answer (atomically)."""
        meta = {"sweep": self.study,
                RESULT_KEY: json_safe({**self.result, "complete": False, **state})}
        with atomic_write(metadata_path(self.path)) as fh:
            json.dump(meta, fh, indent=1, allow_nan=False)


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
    if isinstance(v, (float, np.floating)):
        return repr(float(v))  # a numpy float's repr would be "np.float64(...)"
    return v


def _typed(row, params, metric_names):
    out = {"index": int(row["index"]), "error": row.get("error", "")}
    for k in params + metric_names:
        try:
            out[k] = float(row[k])
        except (TypeError, ValueError):
            out[k] = float("nan")
    return out


# -------------------------------------------------------------------- reading a sweep back

def is_sweep_file(path) -> bool:
    """True if ``path`` is a sweep's CSV: its sidecar has a ``"sweep"`` or ``"sweep
    result"`` entry, or (no sidecar) its header reads ``index, ..., error``."""
    path = file_path(path, "is_sweep_file: path")
    side = metadata_path(path)
    try:
        if side.is_file():
            meta = json.loads(side.read_text(encoding="utf-8"))
            return isinstance(meta, dict) and ("sweep" in meta or RESULT_KEY in meta)
        with open(path, newline="", encoding="utf-8") as fh:
            header = next(csv.reader(fh), [])
    except (OSError, ValueError):
        return False
    return len(header) >= 2 and header[0] == "index" and header[-1] == "error"


def read_sweep(path) -> dict:
    """The keyword arguments of the :class:`~cedecouple.analysis.sweepresult.SweepResult`
    saved in the CSV ``path`` and its sidecar (see the module); a file that is not a
    sweep's is a :class:`~cedecouple.errors.ResultFileError` whose message starts with
    ``path`` (a missing CSV an OSError)."""
    path = file_path(path, "SweepResult.read: path")
    meta = _read_sidecar(path)
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            lines = list(reader)
    except (UnicodeDecodeError, csv.Error) as err:
        raise ResultFileError(f"{path}: not a sweep's CSV: {str(err)[:200]}") from None
    if not header:
        raise ResultFileError(f"{path}: not a sweep's CSV: the file is empty")
    saved = meta.get(RESULT_KEY)
    saved = _checked_description(path, saved) if saved is not None else _earlier(path, meta, header)
    columns = ["index"] + saved["parameters"] + saved["metrics"] + ["error"]
    if header != columns:
        raise ResultFileError(f"{path}: its columns {', '.join(header)[:200]} are not those its "
                              f"metadata names ({', '.join(columns)[:200]})")
    rows = _rows(path, columns, lines, saved["grid"])
    grid = saved["grid"] if RESULT_KEY in meta else _grid_of_rows(saved["parameters"], rows)
    return dict(params=saved["parameters"], metrics=saved["metrics"], rows=rows, grid=grid,
                wall_time=saved["wall_time"], computed=saved["computed"], units=saved["units"],
                runs=saved.get("runs"),
                model_name=saved["model"])


def _read_sidecar(path: Path) -> dict:
    side = metadata_path(path)
    if not side.is_file():
        raise ResultFileError(f"{path}: not a saved sweep: its metadata {side.name} is missing "
                              "(a sweep writes it beside its CSV)")
    try:
        meta = json.loads(side.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ResultFileError(f"{path}: its metadata {side.name} is not readable JSON: "
                              f"{str(err)[:200]}") from None
    if not isinstance(meta, dict) or not ("sweep" in meta or RESULT_KEY in meta):
        raise ResultFileError(f"{path}: not a saved sweep: its metadata {side.name} has no "
                              f"'sweep' entry (a simulation result? read it with Result.from_csv)")
    return meta


def _checked_description(path: Path, saved) -> dict:
    """The sidecar's "sweep result" entry with its kinds checked (else a ResultFileError)."""
    def bad(what):
        return ResultFileError(f"{path}: metadata entry '{RESULT_KEY}' {what}")

    if not isinstance(saved, dict):
        raise bad(f"must be a JSON object, got {saved!r:.60}")
    names = {k: saved.get(k) for k in ("parameters", "metrics")}
    for key, value in names.items():
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise bad(f"'{key}' must be a list of names, got {value!r:.60}")
    units = saved.get("units") or {}
    if not isinstance(units, dict) or not all(isinstance(u, str) for u in units.values()):
        raise bad(f"'units' must map names to unit texts, got {units!r:.60}")
    grid = saved.get("grid")
    try:
        grid = None if grid is None else {str(k): np.array([saved_number(x) for x in v], dtype=float)
                                          for k, v in grid.items()}
    except (AttributeError, TypeError, ValueError):
        raise bad(f"'grid' must map parameter names to lists of numbers, got {grid!r:.60}") from None
    if grid is not None and (not grid or any(v.ndim != 1 or not v.size for v in grid.values())):
        raise bad(f"'grid' must map parameter names to lists of numbers, got {saved['grid']!r:.60}")
    wall, computed = saved.get("wall_time"), saved.get("computed")
    if not isinstance(wall, (int, float, type(None))) or not isinstance(computed, (int, type(None))):
        raise bad(f"'wall_time' and 'computed' must be numbers, got {wall!r:.30}, {computed!r:.30}")
    try:
        runs = _runs(saved, strict=True)
    except (AttributeError, KeyError, TypeError, ValueError):
        raise bad(f"'runs' must be a list of {{wall_time, computed}}, got {saved['runs']!r:.60}") from None
    return dict(names, units=dict(units), grid=grid, model=str(saved.get("model") or ""),
                wall_time=float(wall or 0.0), computed=int(computed or 0), runs=runs)


def _runs(saved: dict, strict: bool = False) -> list[dict]:
    """The runs a sidecar's "sweep result" records; a complete file of the format before
    them one run of its wall time and count. Unreadable: [] (an error if ``strict``)."""
    if "runs" not in saved:
        wall = saved.get("wall_time")
        return [] if wall is None else [{"wall_time": float(wall), "computed": int(saved.get("computed") or 0)}]
    try:
        return [{"wall_time": float(r["wall_time"]), "computed": int(r["computed"])} for r in saved["runs"]]
    except (AttributeError, KeyError, TypeError, ValueError):
        if strict:
            raise
        return []


def _earlier(path: Path, meta: dict, header: list[str]) -> dict:
    """The description of a file of the earlier format (the fingerprint alone): the
    parameters it names, the columns after them the metrics, units and wall time unknown."""
    points = meta["sweep"].get("points") if isinstance(meta["sweep"], dict) else None
    params = points.get("parameters") if isinstance(points, dict) else None
    if not isinstance(params, list) or header[1:1 + len(params)] != params or header[-1:] != ["error"]:
        raise ResultFileError(f"{path}: its columns {', '.join(header)[:200]} are not those of "
                              "the sweep its metadata describes")
    return dict(parameters=list(params), metrics=header[1 + len(params):-1], units={}, grid=None,
                model=str(meta["sweep"].get("model") or ""), wall_time=0.0, computed=0)


def _rows(path: Path, columns: list[str], lines: list[list[str]], grid) -> list[dict]:
    """The typed rows (index int, values float, NaN for an empty cell, error text); a torn
    last line (an interrupted sweep) is dropped, anything else malformed is an error."""
    size = int(np.prod([len(v) for v in grid.values()])) if grid else None
    rows: dict[int, dict] = {}
    for k, line in enumerate(lines):
        if len(line) != len(columns):
            if k == len(lines) - 1:
                continue  # torn: the interrupted sweep's last write
            raise ResultFileError(f"{path}: line {k + 2} has {len(line)} values, not "
                                  f"{len(columns)} (one per column)")
        row = dict(zip(columns, line))
        try:
            index = int(row["index"])
            values = {c: float(row[c]) if row[c] != "" else float("nan") for c in columns[1:-1]}
        except ValueError:
            raise ResultFileError(f"{path}: line {k + 2}: a value is not a number "
                                  f"({', '.join(line)[:120]})") from None
        if index < 0 or (size is not None and index >= size):
            raise ResultFileError(f"{path}: line {k + 2}: point index {index} is not a point of "
                                  f"the sweep's {size if size is not None else 'points'}")
        rows[index] = {"index": index, **values, "error": row["error"]}
    return [rows[i] for i in sorted(rows)]


def _grid_of_rows(params: list[str], rows: list[dict]):
    """The grid that the rows of a complete file of the earlier format form (each
    parameter's distinct values, the first slowest; a parameter with one value, such as
    a ``--set`` one, is no axis unless all are), or None if they form none."""
    if not rows or [r["index"] for r in rows] != list(range(len(rows))):
        return None
    values = {p: list(dict.fromkeys(r[p] for r in rows)) for p in params}
    axes = {p: v for p, v in values.items() if len(v) > 1} or values
    combos = list(itertools.product(*axes.values()))
    if combos != [tuple(r[p] for p in axes) for r in rows]:
        return None
    return {p: np.asarray(v, dtype=float) for p, v in axes.items()}
