"""The answer of a sweep: its rows in grid order, arrays over the grid, units, plots;
read back from the sweep's CSV by :meth:`SweepResult.read`.

A plot has one panel per metric: a line over one swept parameter, a heat map over two;
every axis and colour bar is labelled with its name and unit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import UnknownNameError, suggest
from ..simulate.names import is_pattern, match_names
from ..simulate.result import html_table

__all__ = ["SweepResult"]


class SweepResult:
    """Rows of a sweep: ``params`` and ``metrics`` names, ``rows`` (dicts with an
    ``index``, the parameter values, the metric values and ``error``) in grid order;
    ``units`` of the parameters and metrics ("" where unknown); ``grid`` ``{name:
    values}`` of a grid sweep (else None); ``wall_time`` [s] summed over the ``runs``
    that computed the rows (``{"wall_time": s, "computed": n}`` each, oldest first: an
    interrupted run, then each resume) and the number of points ``computed`` by the last.
    Equal to another with the same columns, rows (NaN equal to NaN), grid, units, model
    name, wall time, count and runs."""

    def __init__(self, params, metrics, rows, grid=None, wall_time=0.0, computed=0, units=None,
                 model_name="", runs=None):
        self.params = list(params)
        self.metrics = list(metrics)
        self.rows = sorted(rows, key=lambda r: r["index"])
        self.grid = grid
        self.wall_time = wall_time
        self.computed = computed
        self.units = dict(units or {})
        self.model_name = model_name
        self.runs = list(runs) if runs is not None else (
            [{"wall_time": wall_time, "computed": computed}] if wall_time or computed else [])

    def __len__(self):
        return len(self.rows)

    @classmethod
    def read(cls, path) -> "SweepResult":
        """The sweep saved in the CSV ``path`` by ``sweep(out=...)`` or ``cedecouple sweep
        --out`` (with the metadata beside it), equal to the one the sweep returned: its
        rows, failed points and their errors, units, grid and wall time (an interrupted
        sweep's file: the rows it holds, wall time 0). A file of the earlier format reads
        without units. A file that is not a sweep's (no sweep metadata beside it, columns
        other than it names, a value that is not a number) is a
        :class:`~cedecouple.errors.ResultFileError` whose message starts with the file's
        name (a missing file an OSError)."""
        from .sweepfile import read_sweep
        return cls(**read_sweep(path))

    def to_csv(self, path) -> Path:
        """Write the rows to the CSV ``path`` with the metadata beside it, as a sweep's
        ``out`` does, so that :meth:`read` gives an equal result back (a sweep run
        without ``out``, saved afterwards). The file holds no study fingerprint, so a
        sweep cannot ``resume`` it. Both files are written atomically; an existing file
        is replaced."""
        from .sweepfile import RowFile
        described = {"model": self.model_name, "parameters": self.params, "metrics": self.metrics,
                     "units": self.units, "grid": self.grid}
        out = RowFile(path, self.params, self.metrics, force=True, result=described)
        out.open()
        out.close()
        out.rewrite_in_order({r["index"]: r for r in self.rows}, self.runs)
        return Path(path)

    def __eq__(self, other):
        if not isinstance(other, SweepResult):
            return NotImplemented
        return ((self.params, self.metrics, self.units, self.model_name, self.wall_time,
                 self.computed, self.runs, len(self.rows)) ==
                (other.params, other.metrics, other.units, other.model_name, other.wall_time,
                 other.computed, other.runs, len(other.rows))
                and _same_grid(self.grid, other.grid)
                and all(_same_row(a, b) for a, b in zip(self.rows, other.rows)))

    __hash__ = None  # mutable, compared by value

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.rows if r.get("error")]

    def column(self, name: str) -> np.ndarray:
        """The values of ``name`` (``index``, a parameter or a metric), one per row in grid
        order (NaN where a point failed); another name is an UnknownNameError."""
        known = ["index", *self.params, *self.metrics]
        if name not in known:
            raise UnknownNameError(f"'{name}' is not a column of this sweep ({', '.join(known)})."
                                   + suggest(name, known))
        return np.array([float(r[name]) if r.get(name) not in (None, "") else np.nan for r in self.rows])

    def array(self, metric: str) -> np.ndarray:
        """The metric (or parameter) reshaped to the grid (first parameter along axis 0;
        NaN at the points an interrupted sweep's file does not hold)."""
        vals = self.column(metric)
        if self.grid is None:
            return vals
        shape = [len(np.atleast_1d(v)) for v in self.grid.values()]
        if len(vals) != int(np.prod(shape)):  # rows missing: place each by its index
            full = np.full(int(np.prod(shape)), np.nan)
            full[self.column("index").astype(int)] = vals
            vals = full
        return vals.reshape(shape)

    def label(self, name: str) -> str:
        """``name [unit]`` (or the name alone when its unit is unknown or 1)."""
        unit = self.units.get(name, "")
        return f"{name} [{unit}]" if unit and unit != "1" else name

    def _metric_names(self, asked: list) -> list[str]:
        """The metrics ``asked`` picks (names or patterns, :func:`match_names`), each once;
        a name that is no metric is an :class:`UnknownNameError` listing them."""
        for m in asked:
            if not is_pattern(m) and m not in self.metrics:
                raise UnknownNameError(f"'{m}' is not a metric of this sweep ({', '.join(self.metrics)})."
                                       + suggest(m, self.metrics))
        return match_names(asked, self.metrics, "this sweep", "metric")

    def plot(self, metrics=None, path=None, ax=None):
        """One panel per metric (a name, a pattern such as ``"peak_*"``, or a list of them;
        default: every metric): a line plot over one parameter, a heat map over two, axes
        and colour bars with their units. Returns the Figure, or writes it to ``path`` and
        returns the path; ``ax`` draws a single metric into an existing Axes."""
        import matplotlib.pyplot as plt
        names = self.metrics if metrics is None else self._metric_names(
            [metrics] if isinstance(metrics, str) else list(metrics))
        if ax is not None:
            if len(names) != 1:
                raise UnknownNameError("plot(ax=...) draws one metric; give its name")
            self._panel(ax, names[0])
            return ax
        cols = 1 if len(names) == 1 else 2
        nrows = -(-len(names) // cols)
        fig, axes = plt.subplots(nrows, cols, figsize=(7 * cols, 5 * nrows), squeeze=False)
        for a, m in zip(axes.ravel(), names):
            self._panel(a, m)
        for a in axes.ravel()[len(names):]:
            a.set_visible(False)
        fig.suptitle(f"{self.model_name}: {len(self.rows) - len(self.failed)} points"
                     + (f", {len(self.failed)} failed" if self.failed else ""))
        fig.tight_layout()
        from ..simulate.plotting import figure_or_file
        return figure_or_file(fig, path)

    def _panel(self, ax, metric):
        if self.grid is not None and len(self.grid) == 2:
            (n1, v1), (n2, v2) = self.grid.items()
            # cell edges halfway between the points (geometrically on a log axis); a grid
            # with a point at inf or NaN (a failed one) or past the float range is drawn by
            # the points' indices, labelled with their values
            e1, e2 = _edges(v1), _edges(v2)
            drawn = [e if np.all(np.isfinite(e)) else np.arange(len(e)) - 0.5 for e in (e2, e1)]
            mesh = ax.pcolormesh(*drawn, self.array(metric), shading="flat")
            ax.figure.colorbar(mesh, ax=ax, label=self.label(metric))
            ax.set_xlabel(self.label(n2))
            ax.set_ylabel(self.label(n1))
            for values, edges, axis, scale in ((v1, e1, ax.yaxis, ax.set_yscale), (v2, e2, ax.xaxis, ax.set_xscale)):
                if not np.all(np.isfinite(edges)):
                    axis.set_ticks(range(len(values)), [f"{v:g}" for v in values])
                elif _is_log(values):
                    scale("log")
        else:  # over the grid's first parameter (not a fixed one before it)
            name = next(iter(self.grid)) if self.grid else self.params[0]
            x = self.column(name)
            ax.plot(x, self.column(metric), "o-")
            ax.set_xlabel(self.label(name))
            ax.set_ylabel(self.label(metric))
            if self.grid is not None and _is_log(list(self.grid.values())[0]):
                ax.set_xscale("log")
            ax.grid(True)
        ax.set_title(metric)

    # -- display --------------------------------------------------------------------
    def summary(self) -> list[tuple[str, str]]:
        shape = " x ".join(str(len(np.atleast_1d(v))) for v in self.grid.values()) if self.grid else ""
        return [("model", self.model_name or "?"),
                ("points", f"{len(self.rows)} ({shape} grid)" if shape else str(len(self.rows))),
                ("parameters", ", ".join(self.label(p) for p in self.params)),
                ("metrics", ", ".join(self.label(m) for m in self.metrics)),
                ("computed", f"{self.computed} in {self.wall_time:.3g} s, {len(self.failed)} failed"
                 + (f" (over {len(self.runs)} runs: resumed)" if len(self.runs) > 1 else ""))]

    def __repr__(self):
        return (f"SweepResult({self.model_name!r}: {len(self.rows)} points over "
                f"{', '.join(self.params)}; metrics {', '.join(self.metrics)}; "
                f"{len(self.failed)} failed)")

    def _repr_html_(self):
        return html_table("SweepResult", self.summary())


def _same_grid(a, b) -> bool:
    if a is None or b is None:
        return a is b
    return list(a) == list(b) and all(np.array_equal(np.asarray(a[k], dtype=float),
                                                     np.asarray(b[k], dtype=float)) for k in a)


def _same_row(a: dict, b: dict) -> bool:
    """The same names and values (NaN equal to NaN: a failed point's metrics)."""
    if set(a) != set(b):
        return False
    for k, v in a.items():
        w = b[k]
        if isinstance(v, str) or isinstance(w, str):
            if v != w:
                return False
        elif not (v == w or (np.isnan(v) and np.isnan(w))):
            return False
    return True


def _edges(values) -> np.ndarray:
    """The edges of the cells around grid ``values`` (midpoints; geometric means if log)."""
    v = np.asarray(values, dtype=float)
    with np.errstate(all="ignore"):  # inf, NaN or 1e308: non-finite edges, drawn by index
        if v.size == 1:
            return np.array([v[0] * 0.9, v[0] * 1.1]) if v[0] else np.array([-0.5, 0.5])
        w = np.log(v) if _is_log(v) else v
        mid = (w[1:] + w[:-1]) / 2
        e = np.concatenate([[w[0] - (mid[0] - w[0])], mid, [w[-1] + (w[-1] - mid[-1])]])
        return np.exp(e) if _is_log(v) else e


def _is_log(values) -> bool:
    """Geometrically spaced values (three or more), or two positive values a decade or more
    apart (``500:1e5:2:log``: on a linear axis their cells would reach negative values)."""
    v = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(v)):
        return False
    if v.size == 2:
        return bool(np.all(v > 0) and max(v) >= 10 * min(v))
    return v.size > 2 and np.all(v > 0) and np.allclose(np.diff(np.log(v)), np.log(v[1] / v[0]))
