"""Simulation results: named trajectories, events, solver statistics, CSV round trip."""

from __future__ import annotations

import html as _html
import json
import math
from pathlib import Path

import numpy as np

from ..core.component import Event
from ..files import atomic_write, file_path, metadata_path
from .names import match_names
from .samples import Samples
from .saved_shapes import NUMBER, TEXT, check_shape, listing, mapping, nullable, record, table_fault
from .stats import RunStats
from ..errors import ResultFileError, UnknownNameError, suggest

__all__ = ["Result", "Samples", "fired_events", "json_safe", "saved_number", "saved_numbers",
           "metadata_path", "html_table", "JSON_INFINITIES"]

_MAGIC = "# cedecouple-result "


class Result:
    """Trajectories on the output grid and at every event and switch, by flattened name.

    ``result.t`` is the time [s]: the output samples, and at each event and switch two
    columns, just before and just past it (their times 1e-12 s apart), so that a jump or
    a peak at the switch is in the table; ``result.is_sample`` marks the output samples.
    ``result["mass.s"]`` any flattened variable (states,
    algebraic and port variables) or declared output; ``result.events`` maps each
    state event to the time it fired, or ``None`` if it did not occur;
    ``result.parameters`` holds every parameter value used (SI); ``result.stats`` the
    solver's statistics; ``result.metrics`` the model's metrics; ``result.settings`` the
    run's settings (:meth:`record_run`) and ``result.model_digest`` the fingerprint of the
    model that made it.

    A Result read back (:meth:`from_csv`) or unpickled has ``read_back`` true: its
    ``metrics`` are the run's, bit for bit, but it has no knots, so a metric evaluated on
    it again reduces the output samples only (an extremum between samples, an integral's
    quadrature are not there), which a MetricWarning says.
    """

    read_back = False  # read from a file or unpickled: no knots, metrics as the run gave them
    _run_model = None  # the model of a run, whose digest model_digest computes when asked
    _model_digest = None  # that digest (read back from a file: the saved one)

    def __init__(self, t, values: dict[str, np.ndarray], events: dict[str, float | None] | None = None,
                 parameters: dict[str, float] | None = None, stats: dict | None = None,
                 metrics: dict[str, float] | None = None, model_name: str = ""):
        self.t = np.asarray(t, dtype=float)
        #: name -> values; a run's are :class:`Samples` (evaluated when first read)
        self.values = (values if isinstance(values, Samples)
                       else {k: np.asarray(v, dtype=float) for k, v in values.items()})
        self.events = dict(events or {})
        self.parameters = dict(parameters or {})
        #: a run's are a :class:`~cedecouple.simulate.stats.RunStats` (the solver's counts
        #: read when asked for)
        self.stats = stats if isinstance(stats, RunStats) else dict(stats or {})
        self.metrics = dict(metrics or {})
        self.model_name = model_name
        self.event_values: dict[str, dict[str, float]] = {}  # every variable at each event
        self.units: dict[str, str] = {}  # unit of each variable or output, where known
        self.metric_units: dict[str, str] = {}  # unit of each metric, where known
        self.plan = None  # what the integrator did (for cedecouple.analysis.sensitivity)
        self.overrides: dict[str, float] = {}  # the parameters the run set (others: defaults)
        self.plot_names: list[str] = []  # what plot() shows by default (the model's outputs)
        #: which columns are output samples; the others are the two sides of an event or
        #: switch (time repeated: just before and just past it)
        self.is_sample = np.ones(self.t.shape, dtype=bool)
        self.knots = self.watch = self.simulator = None  # the run's knots (simulate/knots.py)
        #: the settings of the run (SI): t_end, the output grid (dt or n_out, or t_eval),
        #: rtol, atol and the options given; ``model.simulate(params=result.overrides,
        #: **result.settings)`` runs it again (its ``inputs=`` and ad-hoc ``metrics=``, not
        #: settings, given again). Empty where unknown (a file of an earlier version)
        self.settings: dict = {}

    def record_run(self, model, settings: dict) -> None:
        """Note the ``model`` that made this run and its checked ``settings``
        (:meth:`cedecouple.Model.checked_settings`); the grid's default ``n_out`` is
        written out where neither ``dt``, ``n_out`` nor ``t_eval`` was given."""
        from .settings import DEFAULT_N_OUT, GRID_KEYS
        self._run_model, self._model_digest = model, None
        first = [k for k in GRID_KEYS + ("rtol", "atol") if k in settings]  # the grid first
        self.settings = {k: settings[k] for k in first + [k for k in settings if k not in first]}
        if not any(k in settings for k in ("dt", "n_out", "t_eval")):
            self.settings = {"t_end": settings.get("t_end"), "n_out": DEFAULT_N_OUT, **self.settings}

    @property
    def model_digest(self) -> str | None:
        """The fingerprint of the model that made the run
        (:func:`~cedecouple.compiler.compiled.model_digest`, as a sweep's file stores it;
        computed when first asked for), None where unknown (a Result built by hand, a
        file of an earlier version or not written by cedecouple)."""
        if self._model_digest is None and self._run_model is not None:
            from ..compiler.compiled import model_digest
            self._model_digest = model_digest(self._run_model)
        return self._model_digest

    def __getitem__(self, name: str) -> np.ndarray:
        if name in ("t", "time"):
            return self.t
        try:
            return self.values[name]
        except (KeyError, TypeError):  # TypeError: an unhashable key (a list)
            hint = "" if isinstance(name, str) else " Variables are named by text: result['body.s']."
            raise UnknownNameError(f"result has no variable {name!r}." + suggest(name, self.values)
                                   + hint) from None

    def __contains__(self, name: str) -> bool:
        return name in self.values or name in ("t", "time")

    def __getstate__(self) -> dict:
        """What a pickle holds: the data (every variable evaluated, the solver's
        statistics read), not the run's integrators: an unpickled Result is like one read
        by :meth:`from_csv` (no ``plan``, ``knots``, ``simulator``; a metric evaluated on
        it reduces its samples)."""
        state = dict(self.__dict__)
        state["values"] = {k: np.asarray(v, dtype=float) for k, v in self.values.items()}
        state["stats"] = self.stats.copy() if isinstance(self.stats, RunStats) else dict(self.stats)
        state.update(plan=None, knots=None, watch=None, simulator=None, _run_model=None,
                     _model_digest=self.model_digest, read_back=True)
        return state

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

    # -- plots ----------------------------------------------------------------------
    def plot(self, names=None, path=None, title=None):
        """Plot ``names`` (a name, a pattern such as ``"object.*"`` or a list of them;
        default: the model's top-level outputs)
        against time, one panel per unit, events as dashed lines, the parameters the run
        set in the title. Returns the matplotlib Figure, or writes it to ``path`` (PNG,
        PDF, SVG by suffix); see :func:`cedecouple.simulate.plotting.plot_result`."""
        from .plotting import plot_result
        return plot_result(self, names, path, title=title)

    # -- persistence ----------------------------------------------------------------
    def columns(self, patterns=None) -> list[str]:
        """The variable names matching ``patterns`` (names or shell-style patterns such
        as ``"effector.*"``), in the order asked; every name if ``patterns`` is None."""
        if patterns is None:
            return list(self.values)
        patterns = [patterns] if isinstance(patterns, str) else list(patterns)
        return match_names([p for p in patterns if p not in ("t", "time")], self.values)

    def metadata(self, columns=None) -> dict:
        """What :meth:`to_csv` writes beside the table (:func:`json_safe`): model, events,
        parameters, overrides, solver statistics, metrics and their units, units, event
        values, the run's ``settings`` and ``model_digest``, and ``event_columns``: the
        rows that are not output samples (the two sides of each event and switch,
        :attr:`is_sample` false)."""
        names = self.columns(columns)
        return json_safe({
            "model": self.model_name, "columns": ["time"] + names,
            "units": {"time": "s", **self.units}, "events": self.events,
            "parameters": self.parameters, "overrides": self.overrides, "metrics": self.metrics,
            "stats": self.stats, "event_values": self.event_values,
            "metric_units": self.metric_units,
            "plot_names": [n for n in self.plot_names if n in names],
            "event_columns": np.flatnonzero(~self.is_sample),
            "settings": self.settings, "model_digest": self.model_digest,
        })

    def to_csv(self, path, columns=None) -> Path:
        """Write time and the chosen variables (default: all; see :meth:`columns`) as a
        plain CSV table, and the metadata (:meth:`metadata`) beside it in
        ``PATH-metadata.json`` (the sidecar name of the W3C CSV-on-the-Web convention).

        The table has one header line (``time`` and the names) and is read as it is by
        ``pandas.read_csv(path)`` and ``numpy.genfromtxt(path, delimiter=",",
        names=True)``. A signal that holds an event time is ``nan`` until the event fires
        (the model uses exactly 1e30 s for "not yet"); every other value, infinities and
        other large numbers included, is written with all its digits and reads back
        bitwise; so are the numbers of the metadata (infinities as ``"Infinity"``,
        ``"-Infinity"``, NaN as null: :func:`json_safe`). Both files are written atomically.
        """
        path = file_path(path, "Result.to_csv: path")
        names = self.columns(columns)
        data = np.column_stack([self.t] + [self.values[n] for n in names])
        data = np.where(data == _NOT_FIRED, np.nan, data)  # not inf, not 2e30: real values
        _write_atomic(path, lambda fh: (fh.write(",".join(["time"] + names) + "\n"),
                                        np.savetxt(fh, data, delimiter=",", fmt="%.17g")))
        meta = self.metadata(columns)
        _write_atomic(metadata_path(path), lambda fh: json.dump(meta, fh, indent=1, allow_nan=False))
        return path

    @classmethod
    def from_csv(cls, path) -> "Result":
        """Read a file written by :meth:`to_csv` with its sidecar metadata, a file of the
        earlier format (metadata in a leading ``# cedecouple-result`` line), or any CSV
        whose first column is time. A file that is not such a table, or metadata that is
        not what :meth:`to_csv` writes, is a :class:`~cedecouple.errors.ResultFileError`
        naming the file (a missing file an OSError)."""
        path = file_path(path, "Result.from_csv: path")
        meta, names, data = _read_table(path)
        side = metadata_path(path)
        if not meta and side.is_file():
            meta = _read_metadata(side, side.read_text(encoding="utf-8"))
        values = {n: data[:, k + 1] for k, n in enumerate(names[1:])}
        numbers = {k: saved_numbers(meta.get(k) or {}, None if k in ("events", "stats") else math.nan)
                   for k in ("events", "parameters", "stats", "metrics", "event_values", "overrides",
                             "settings")}  # null: an event that did not fire, else NaN
        given = {k: meta.get(k) or ([] if k == "plot_names" else {})
                 for k in ("units", "metric_units", "plot_names")}
        check_shape({**numbers, **given}, _META_SHAPE, "", side if side.is_file() else path)
        result = cls(data[:, 0], values, numbers["events"], numbers["parameters"],
                     numbers["stats"], numbers["metrics"], meta.get("model", ""))
        result.units = {k: v for k, v in (meta.get("units") or {}).items() if k != "time"}
        result.event_values, result.overrides = numbers["event_values"], numbers["overrides"]
        result.settings = _read_settings(path, numbers["settings"])
        result._model_digest = _read_digest(path, meta.get("model_digest"))
        result.plot_names = list(meta.get("plot_names") or [])
        result.metric_units = dict(meta.get("metric_units") or {})
        result.is_sample = _samples_mask(path, meta.get("event_columns"), len(result.t))
        result.read_back = True
        return result

    @classmethod
    def read(cls, path) -> "Result":
        """The result saved in ``path`` (the same as :meth:`from_csv`; every saved result
        type reads with ``read``: ``SweepResult.read``, ``OptimizationResult.read``)."""
        return cls.from_csv(path)

    # -- display --------------------------------------------------------------------
    def summary(self) -> list[tuple[str, str]]:
        """(label, text) lines describing the run: grid, events, metrics, solver."""
        from .plotting import format_quantity, run_title
        rows = [("model", run_title(self) or "?"),
                ("grid", f"{len(self.t)} samples from {self.t[0]:g} to {self.t[-1]:g} s, "
                         f"{len(self.values)} variables")]
        if self.settings:
            rows.append(("settings", describe_settings(self.settings)))
        for name, te in self.events.items():
            rows.append((f"event {name}", "did not fire" if te is None else format_quantity(te, "s")))
        for name, v in self.metrics.items():
            unit = self.metric_units.get(name, "")
            rows.append((name, "n/a" if v is None or v != v else format_quantity(v, unit)))
        if self.stats:
            rows.append(("solver", ", ".join(f"{k} {self.stats[k]}" for k in ("integrator", "nsteps")
                                             if k in self.stats)))
        return rows

    def __repr__(self):
        return (f"Result({self.model_name!r}: {len(self.t)} samples from {self.t[0]:g} to "
                f"{self.t[-1]:g} s, {len(self.values)} variables"
                + (f", {len(self.metrics)} metrics" if self.metrics else "")
                + (", read back: new metrics from the samples" if self.read_back else "") + ")")

    def _repr_html_(self):
        return html_table("Result", self.summary())


_NOT_FIRED = 1e30  # the model's "event has not fired" time (core.component.Event.NOT_FIRED)


def _write_atomic(path: Path, write) -> None:
    """``write(fh)`` into ``path`` through :func:`cedecouple.files.atomic_write`: never a
    half-written file, errors naming the file."""
    with atomic_write(path, newline="") as fh:
        write(fh)


#: the metadata entries that are mappings, and those that are lists
_META_MAPPINGS = ("events", "parameters", "stats", "metrics", "units", "event_values", "overrides",
                  "metric_units", "settings")
_META_LISTS = ("plot_names", "columns", "event_columns")


#: the kinds of the metadata's entries that a reader uses (their numbers read back)
_META_SHAPE = record({"events": mapping(nullable(NUMBER)), "parameters": mapping(NUMBER),
                      "metrics": mapping(NUMBER), "overrides": mapping(NUMBER),
                      "event_values": mapping(mapping(NUMBER)), "units": mapping(TEXT),
                      "metric_units": mapping(TEXT), "plot_names": listing(TEXT)})


def describe_settings(settings: dict) -> str:
    """One line of a run's settings: ``t_end 0.55 s, dt 500 us, rtol 1e-08, atol 1e-10``
    (given times as their count and span), then any other option."""
    from .plotting import format_quantity
    parts = []
    for key, value in settings.items():
        if key == "t_eval":
            t = np.asarray(value, dtype=float)
            parts.append(f"t_eval {len(t)} times" + (f" from {t[0]:g} to {t[-1]:g} s" if len(t) else ""))
        elif key in ("t_end", "dt", "event_dt", "max_step") and isinstance(value, (int, float)):
            parts.append(f"{key} {format_quantity(value, 's')}")
        else:
            parts.append(f"{key} {value:g}" if isinstance(value, float) else f"{key} {value}")
    return ", ".join(parts)


def _read_settings(path, settings) -> dict:
    """The saved settings (their ``t_eval`` an array again); a kind that is not a
    setting's is a ResultFileError naming ``path``."""
    settings = dict(settings)
    if "t_eval" in settings:
        try:
            settings["t_eval"] = np.asarray(settings["t_eval"], dtype=float).ravel()
        except (TypeError, ValueError):
            raise ResultFileError(f"{path}: metadata entry 'settings' holds a t_eval that is not "
                                  f"a list of times: {settings['t_eval']!r:.60}") from None
    return settings


def _read_digest(path, digest) -> str | None:
    """The saved model digest (None if the file has none), else a ResultFileError."""
    if digest is not None and not isinstance(digest, str):
        raise ResultFileError(f"{path}: metadata entry 'model_digest' must be text, got {digest!r:.60}")
    return digest


def _samples_mask(path, event_columns, n: int) -> np.ndarray:
    """``is_sample`` of a table of ``n`` rows whose rows ``event_columns`` (metadata) are
    the sides of events and switches; a bad index is a ResultFileError naming ``path``."""
    mask = np.ones(n, dtype=bool)
    for i in event_columns or ():
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < n:
            raise ResultFileError(f"{path}: metadata entry 'event_columns' holds {i!r}, not a "
                                  f"row index of the table's {n} rows")
        mask[i] = False
    return mask


def _read_table(path: Path) -> tuple[dict, list[str], np.ndarray]:
    """(leading metadata of the earlier format, column names, data with one row per
    sample) of a result CSV; a malformed table is a ResultFileError naming the file."""
    import warnings
    meta, first, names = {}, "", []
    with open(path, encoding="utf-8") as fh:
        try:
            first = fh.readline()
            if first.startswith(_MAGIC):
                meta = _read_metadata(path, first[len(_MAGIC):])
                first = fh.readline()
            names = [h.strip().strip('"') for h in first.strip().split(",")] if first else ["time"]
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # numpy's "input contained no data": below
                data = np.loadtxt(fh, delimiter=",", ndmin=2)
        except (ValueError, UnicodeDecodeError) as err:
            if names[:1] == ["index"] and names[-1:] == ["error"]:  # a sweep's columns
                raise ResultFileError(f"{path}: a sweep's CSV (index, parameters, metrics, error), not "
                                      "a result table: read it with SweepResult.read") from None
            fault = table_fault(path, _MAGIC)  # numpy's text: 'use usecols', rows from 0
            raise ResultFileError(f"{path}: not a result table: {fault}") from None
    if data.shape[0] == 0:
        data = np.empty((0, len(names)))
    if data.shape[1] != len(names) and names[0]:  # every row wider than the header
        raise ResultFileError(f"{path}: not a result table: {table_fault(path, _MAGIC)}")
    if data.shape[1] != len(names) or not names[0]:
        raise ResultFileError(f"{path}: not a result table: {len(names)} column names "
                              f"({', '.join(names[:5])}) but {data.shape[1]} values a row")
    t = data[:, 0]
    back = np.flatnonzero(~np.isfinite(t) | np.concatenate([[False], np.diff(t) < 0]))
    if back.size:  # a line moved or edited: at() and the plots would read it wrongly
        k = back[0]
        raise ResultFileError(f"{path}: not a result table: its time ('{names[0]}', the first column) "
                              f"is {t[k]:g} on line {k + 2 + bool(meta)}" + (f", after {t[k - 1]:g}"
                                                                            if k else "")
                              + ": the times of a run are finite and never go back")
    return meta, names, data


def _read_metadata(path, text: str) -> dict:
    """The metadata of a result: a JSON object whose entries have the kinds
    :meth:`Result.metadata` writes, else a ResultFileError naming ``path``."""
    try:
        meta = json.loads(text)
    except ValueError as err:
        raise ResultFileError(f"{path}: the metadata is not JSON: {err}") from None
    if not isinstance(meta, dict):
        raise ResultFileError(f"{path}: the metadata must be a JSON object, got {type(meta).__name__}")
    for key in _META_MAPPINGS + _META_LISTS:
        kind = dict if key in _META_MAPPINGS else list
        if meta.get(key) is not None and not isinstance(meta[key], kind):
            raise ResultFileError(f"{path}: metadata entry '{key}' must be a JSON "
                                  f"{'object' if kind is dict else 'list'}, got {meta[key]!r:.60}")
    return meta


def html_table(title: str, rows) -> str:
    """A small HTML table of (label, text) rows, for notebooks."""
    cells = "".join(f"<tr><th style='text-align:left'>{_html.escape(str(k))}</th>"
                    f"<td style='text-align:left'>{_html.escape(str(v))}</td></tr>" for k, v in rows)
    return f"<table><caption style='text-align:left'><b>{_html.escape(title)}</b></caption>{cells}</table>"


#: how :func:`json_safe` writes the infinities, which strict JSON has no number for
#: (Protocol Buffers' JSON spelling, which JavaScript's ``Number()`` and Python's
#: ``float()`` read); NaN is ``null``, JSON's "no value"
JSON_INFINITIES = {math.inf: "Infinity", -math.inf: "-Infinity"}
#: the texts that :func:`saved_numbers` reads as non-finite numbers
_NONFINITE_TEXTS = {"Infinity": math.inf, "-Infinity": -math.inf, "NaN": math.nan,
                    "inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def json_safe(obj):
    """``obj`` made strict JSON: NaN becomes None (``null``), +-infinity the text
    ``"Infinity"``/``"-Infinity"`` (:data:`JSON_INFINITIES`), numpy scalars and arrays
    plain numbers and lists, mapping keys text, anything else its ``str``. Every finite
    float is written with all its digits (``-0.0`` and subnormals too):
    :func:`saved_numbers` reads the numbers back bitwise."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if np.isfinite(obj) else JSON_INFINITIES.get(float(obj))
    if isinstance(obj, (int, str)) or obj is None:
        return obj
    return str(obj)


def saved_number(value) -> float:
    """One number as :func:`json_safe` wrote it: null is NaN, a text such as
    ``"Infinity"`` the number it spells (ValueError, TypeError if none)."""
    return math.nan if value is None else float(value)


def saved_numbers(obj, null=math.nan):
    """``obj`` read from JSON with the numbers :func:`json_safe` wrote as text
    (``"Infinity"``, ``"-Infinity"``; also ``"NaN"``, ``"inf"``, ``"-inf"``, ``"nan"``)
    numbers again, and every null ``null`` (NaN: as written; None where null means
    "none", as an event that did not fire), in lists and mappings at any depth; other
    texts and values are kept."""
    if obj is None:
        return null
    if isinstance(obj, dict):
        return {k: saved_numbers(v, null) for k, v in obj.items()}
    if isinstance(obj, list):
        return [saved_numbers(v, null) for v in obj]
    if isinstance(obj, str):
        return _NONFINITE_TEXTS.get(obj, obj)
    return obj


def fired_events(model, e) -> dict[str, float | None]:
    """Each event's time [s], None where it did not fire."""
    return {name: (float(e[i]) if e[i] < Event.NOT_FIRED else None)
            for i, name in enumerate(model.event_names)}
