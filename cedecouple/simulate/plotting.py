"""Plots of a :class:`~cedecouple.simulate.result.Result` against time (matplotlib).

One panel per unit (a force panel in N, a velocity panel in m/s, ...), each labelled with
its quantity and unit; the state events as dashed vertical lines, named in the legend of
the first panel (never written over a trace); the title names the model and the
parameters the run set (``dead_time = 10 ms``). Quantities are printed with SI prefixes
by matplotlib's ``EngFormatter``.
"""

from __future__ import annotations

from pathlib import Path

from ..core.unitformat import format_quantity
from ..core.dimensions import dimension_name
from ..core.units import unit_dimension
from ..errors import ParameterError
from ..files import atomic_path, file_path
from .names import match_names

__all__ = ["plot_result", "format_quantity", "run_title", "default_plot_names", "save_figure",
           "figure_or_file", "check_image_format"]

#: outputs that only restate another one for a metric (``max(x, 0)``), left out by default
_HELPER_SUFFIXES = ("_nonneg", "_clamped")
_MAX_PANELS = 6


def run_title(result) -> str:
    """The model name and the parameters the run set: ``model (dead_time = 10 ms)``."""
    name = result.model_name or ""
    overrides = getattr(result, "overrides", None) or {}
    if not overrides:
        return name
    units = result.units or {}
    sets = ", ".join(f"{k} = {format_quantity(v, units.get(k, ''))}" for k, v in overrides.items())
    return f"{name} ({sets})" if name else sets


def default_plot_names(names, outputs=(), states=()) -> list[str]:
    """What to plot when nothing is asked: the top-level outputs (names without a dot;
    every output if there are none at the top), without helper outputs; else the states."""
    outs = [n for n in outputs if "." not in n] or list(outputs)
    chosen = [n for n in outs if not n.endswith(_HELPER_SUFFIXES)]
    if not chosen and not outputs:
        chosen = [n for n in names if "." not in n and not n.endswith(_HELPER_SUFFIXES)]
    return chosen or list(states)


def _panels(names, units) -> dict[str, list[str]]:
    groups: dict[str, list[str]] = {}
    for n in names:
        groups.setdefault(units.get(n, ""), []).append(n)
    if len(groups) > _MAX_PANELS:  # too many units for a panel each: the rest share one
        keys = list(groups)
        merged = {k: groups[k] for k in keys[:_MAX_PANELS - 1]}
        merged["(other)"] = [n for k in keys[_MAX_PANELS - 1:] for n in groups[k]]
        groups = merged
    return groups


def _ylabel(unit: str) -> str:
    if not unit or unit == "(other)":
        return "value (see legend)" if unit else "value"
    name = dimension_name(unit_dimension(unit))
    return f"{name} [{unit}]" if name else f"[{unit}]"


def plot_result(result, names=None, path=None, units=None, title=None):
    """Plot ``names`` (names or patterns such as ``"object.*"``, see
    :func:`~cedecouple.simulate.names.match_names`; default: :func:`default_plot_names`)
    against time.

    ``units`` defaults to ``result.units``; ``title`` to :func:`run_title`. Returns the
    matplotlib Figure, or, with ``path``, writes it there (format from the suffix,
    atomically) and returns the path."""
    import matplotlib.pyplot as plt

    units = dict(result.units if units is None else units)
    if names is None:
        names = [n for n in (getattr(result, "plot_names", None) or []) if n in result] \
            or default_plot_names(result.names)
    names = match_names([names] if isinstance(names, str) else list(names), result.names)
    if not names:
        raise ParameterError("nothing to plot: give the names, e.g. "
                             f"plot({result.names[:2]!r})" if result.names else "the result is empty")
    groups = _panels(names, units)
    fig, axes = plt.subplots(len(groups), 1, sharex=True, squeeze=False,
                             figsize=(8, 2.2 + 2.0 * len(groups)))
    events = [(n, te) for n, te in (result.events or {}).items() if te is not None]
    for i, (ax, (unit, members)) in enumerate(zip(axes[:, 0], groups.items())):
        for n in members:
            label = f"{n} [{units[n]}]" if unit == "(other)" and units.get(n) else n
            ax.plot(result.t, result[n], label=label)
        for k, (ename, te) in enumerate(events):
            ax.axvline(te, color="0.35", linestyle=(0, (4, 2 + 2 * k)), linewidth=0.8,
                       label=f"event {ename} ({format_quantity(te, 's')})" if i == 0 else None)
        ax.set_ylabel(_ylabel(unit))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(run_title(result) if title is None else title)
    fig.tight_layout()
    return figure_or_file(fig, path)


def figure_or_file(fig, path):
    """``fig`` itself when ``path`` is None; else ``fig`` written to ``path`` and closed
    (the path returned)."""
    if path is None:
        return fig
    import matplotlib.pyplot as plt
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def check_image_format(path) -> str:
    """The image format of ``path`` (its suffix, ``png`` without one); a format matplotlib
    cannot write is an error naming the file and the formats, before any figure is drawn."""
    from matplotlib.backend_bases import FigureCanvasBase
    fmt = file_path(path, "the image file").suffix.lstrip(".").lower() or "png"
    known = FigureCanvasBase.get_supported_filetypes()
    if fmt not in known:
        raise ParameterError(f"{path}: cannot write an image of format '{fmt}'; give a file "
                             f"ending in one of {', '.join('.' + k for k in sorted(known))}")
    return fmt


def save_figure(fig, path) -> Path:
    """Write ``fig`` to ``path`` (format from the suffix) through a temporary file, so a
    failure never leaves a half-written image or destroys an earlier one."""
    path = file_path(path, "the image file")
    fmt = check_image_format(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, dpi=120)
    except ValueError as err:
        raise ParameterError(f"{path}: cannot write this format ({err})") from None
    return path
