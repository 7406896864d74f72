"""A plot of an optimisation (:class:`~cedecouple.analysis.design_report.OptimizationResult`):
the objective, the worst constraint violation and each design variable against the
iteration, one line per start (the chosen start's bold), feasible iterates marked by
dots, the design variables' bounds dashed."""

from __future__ import annotations

from ..core.unitformat import format_quantity

__all__ = ["plot_optimization"]

#: violations below this are drawn at it, on the logarithmic violation axis
VIOLATION_FLOOR = 1e-12


def plot_optimization(result, path=None, feasibility_tol: float = 1e-6):
    """The Figure of ``result``'s iterations, or written to ``path`` (the path returned);
    ``feasibility_tol``: the relative violation below which a point is feasible (dotted)."""
    import matplotlib.pyplot as plt
    from ..simulate.plotting import figure_or_file
    names = list(result.optimum)
    fig, axes = plt.subplots(2 + len(names), 1, figsize=(7.5, 1.9 * (2 + len(names)) + 0.6),
                             sharex=True, squeeze=False)
    axes = axes[:, 0]
    for label, history, chosen in _runs(result):
        _draw(axes, names, label, history, chosen)
    _decorate(axes, names, result, feasibility_tol)
    fig.suptitle(_title(result), fontsize=10)
    fig.tight_layout()
    return figure_or_file(fig, path)


def _runs(result) -> list[tuple[str, list, bool]]:
    """(label, history, chosen) of every start; the result's own history for one start."""
    if result.starts and all("history" in row for row in result.starts):
        return [(f"start {row['start']}" + (" (result)" if row.get("chosen") else ""), row["history"],
                 bool(row.get("chosen"))) for row in result.starts]
    return [("", result.history, True)]


def _draw(axes, names, label, history, chosen) -> None:
    it = [h["iteration"] for h in history]
    style = {"lw": 2.0, "alpha": 1.0, "zorder": 3} if chosen else {"lw": 0.9, "alpha": 0.6}
    line, = axes[0].plot(it, [h["objective"] for h in history], label=label or None, **style)
    color = line.get_color()
    feasible = [h for h in history if h["feasible"]]
    axes[0].plot([h["iteration"] for h in feasible], [h["objective"] for h in feasible], "o",
                 color=color, ms=3.5 if chosen else 2.5)
    axes[1].plot(it, [max(h["worst_violation"], VIOLATION_FLOOR) for h in history], color=color, **style)
    for ax, n in zip(axes[2:], names):
        ax.plot(it, [h["design"][n] for h in history], color=color, **style)


def _decorate(axes, names, result, feasibility_tol: float) -> None:
    units = result.units or {}
    objective_unit = units.get("metrics", {}).get(getattr(result, "minimize", None) or "", "")
    axes[0].set_ylabel(f"objective [{objective_unit}]" if objective_unit else "objective")
    values = [y for line in axes[0].lines for y in line.get_ydata()]
    if values and min(values) > 0 and max(values) > 5 * min(values):  # early iterates far off
        axes[0].set_yscale("log")
    if any(line.get_label() and not line.get_label().startswith("_") for line in axes[0].lines):
        axes[0].legend(fontsize=7, ncol=2)
    axes[1].set_yscale("log")
    axes[1].axhline(feasibility_tol, ls=":", color="grey", lw=0.8)
    axes[1].set_ylabel("violation [rel.]\n(dotted: feasible below,\n0 drawn at 1e-12)", fontsize=8)
    for ax, n in zip(axes[2:], names):
        lo, hi = result.bounds[n]
        for b in (lo, hi):
            ax.axhline(b, ls="--", color="grey", lw=0.8)
        if lo > 0 and hi >= 100 * lo:  # scaled logarithmically for the solver: drawn so too
            ax.set_yscale("log")
        unit = units.get("design", {}).get(n, "")
        ax.set_ylabel(f"{n} [{unit}]" if unit else n, fontsize=8)
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("iteration (dots: feasible)")
    from matplotlib.ticker import MaxNLocator
    axes[-1].xaxis.set_major_locator(MaxNLocator(integer=True))  # iterations: no 0.5


def _title(result) -> str:
    units = result.units or {}
    design = ", ".join(f"{n} = {format_quantity(v, units.get('design', {}).get(n, ''))}"
                       for n, v in result.optimum.items())
    starts = f", start {result.start} of {len(result.starts)}" if result.starts else ""
    state = "feasible" if result.feasible else "INFEASIBLE"
    objective = format_quantity(result.objective, units.get("metrics", {}).get(result.minimize or "", ""))
    return f"{result.status} ({state}{starts}): objective {objective}\nat {design}"
