"""What an optimisation reports: feasibility, violated and active constraints, the
iterations as a table, the best feasible point, and a JSON checkpoint after every
iteration (so an interrupted run keeps its best feasible design).

:class:`IterationLog` is IPOPT's iteration callback (through CasADi's
``iteration_callback``): at every iterate it reads the metrics the solver has just
evaluated (no extra simulation), prints one row of the progress table, and rewrites the
checkpoint. :class:`OptimizationResult` is the final answer, with the same fields as the
checkpoint.
"""

from __future__ import annotations

import json
import math
import sys

import casadi as ca
import numpy as np

from ..core.unitformat import format_quantity
from ..errors import ResultFileError
from ..files import atomic_write, file_path
from ..simulate.result import html_table, json_safe, saved_numbers
from ..simulate.saved_shapes import (COUNT, FLAG, NUMBER, TEXT, check_shape, listing, mapping, nullable,
                                      pair, record)

__all__ = ["OptimizationResult", "IterationLog", "FEASIBILITY_TOL", "ACTIVE_TOL", "AT_BOUND_TOL"]

#: a constraint ``value <= bound`` holds when value <= bound + FEASIBILITY_TOL * |bound|
FEASIBILITY_TOL = 1e-6
#: ... and is active when it also lies within ACTIVE_TOL * |bound| of its bound
ACTIVE_TOL = 1e-4
#: a design variable is at a bound within AT_BOUND_TOL of its scaled range [0, 1] (not
#: within numpy's isclose, whose absolute 1e-8 put a 5e-9 kg mass between 1e-9 and 1e-8 kg,
#: or 0 and 1e-7 kg, at its bound)
AT_BOUND_TOL = 1e-6

_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: what a file must hold to be read as an optimisation result
_REQUIRED = ("status", "optimum", "objective", "feasible", "history", "bounds")


def design_point(pb, u, iteration=None, start=None) -> dict:
    """The metrics of every scenario at the scaled design ``u`` (the evaluator's cache:
    the solver has evaluated them), reduced to objective, worst violation, feasibility;
    ``start``: the start's number, of several."""
    v, _ = pb.evaluator(u)
    nm = len(pb.needed)
    objectives = v[0::nm]
    objective = float(max(objectives) if pb.worst_case else np.dot(pb.weights, objectives))
    checks = constraint_checks(pb, v)
    worst = max([c["violation"] for c in checks], default=0.0)
    point = {"design": dict(zip(pb.names, map(float, pb.evaluator.design(u)))), "objective": objective,
             "worst_violation": worst, "feasible": worst <= FEASIBILITY_TOL,
             "metrics": per_scenario(v, pb.scenarios, pb.needed), "_values": v}
    if iteration is not None:
        point = {"iteration": int(iteration), **point}
    if start is not None:
        point = {"start": int(start), **point}
    return point


def constraint_checks(pb, v) -> list[dict]:
    """Every constraint in every scenario: value, bound and violation (>= 0), relative
    to the constraint's scale (its bound's magnitude, see
    :func:`~cedecouple.analysis.optimize.constraint_scales`)."""
    out = []
    nm = len(pb.needed)
    for s, sc in enumerate(pb.scenarios):
        for (name, bound), scale in zip(pb.constraints, pb.constraint_scales):
            value = float(v[s * nm + pb.needed.index(name)])
            violation = (math.inf if math.isnan(value)  # NaN (an event that did not fire) is
                         else max(0.0, (value - bound) / scale))  # no bound met
            out.append({"scenario": sc.name, "constraint": f"{name} <= {bound:g}", "value": value,
                        "bound": bound, "violation": violation,
                        "active": value >= bound - ACTIVE_TOL * scale})
    return out


def per_scenario(v, scenarios, needed) -> dict:
    nm = len(needed)
    return {sc.name: {m: float(v[s * nm + k]) for k, m in enumerate(needed)}
            for s, sc in enumerate(scenarios)}


#: the entries of a result file that hold numbers (nested; NaN written as null, the
#: infinities as "Infinity" and "-Infinity": :func:`~cedecouple.simulate.result.json_safe`)
_NUMBERS = ("objective", "optimum", "metrics", "metrics_initial", "initial", "history", "starts",
            "best_feasible", "violated_constraints", "active_constraints", "wall_time")


class OptimizationResult:
    """An optimisation's answer (or, while it runs, its checkpoint).

    ``optimum`` (the final iterate's design), ``objective``, ``metrics`` per scenario;
    ``feasible`` (every constraint holds within :data:`FEASIBILITY_TOL`), ``converged``
    (the solver's ``status`` says so), ``success`` (both); ``violated_constraints`` and
    ``active_constraints`` (satisfied, within :data:`ACTIVE_TOL` of their bound) as
    dicts; ``at_bounds``: design variables at a bound; ``best_feasible``: the feasible
    iterate with the lowest objective (None if none was feasible); ``history``: one row per
    iteration; ``units`` of the design variables and metrics; ``failed_evaluations``: how
    many trial designs did not simulate (IPOPT backtracks from them, SQP stops at one), ``failure`` the
    first one's error ("" if none); ``solver``: ``"ipopt"`` or ``"sqp"``.
    """

    KEYS = ("status", "finished", "converged", "feasible", "success", "optimum", "objective",
            "metrics", "violated_constraints", "active_constraints", "at_bounds", "best_feasible",
            "initial", "metrics_initial", "bounds", "iterations", "evaluations", "wall_time",
            "units", "history", "minimize", "start", "starts", "failed_evaluations", "failure",
            "solver")
    minimize = None  # the objective's metric
    solver = "ipopt"  # optimize()'s solver (a file written before it was recorded: IPOPT)
    failed_evaluations = 0  # trial designs that did not simulate (a file before them: 0)
    failure = ""  # the first one's error
    start = None  # which start this result is, of several (1, 2, ...; None: one start)
    starts = None  # with several starts: one summary per start

    def __init__(self, **kw):
        self.__dict__.update(kw)

    @property
    def converged(self) -> bool:
        return self.status in _CONVERGED

    @property
    def success(self) -> bool:
        return self.converged and self.feasible

    def to_dict(self) -> dict:
        return json_safe({k: getattr(self, k) for k in self.KEYS})

    def write(self, path) -> None:
        """Write :meth:`to_dict` as JSON, atomically."""
        with atomic_write(path) as fh:
            json.dump(self.to_dict(), fh, indent=2, allow_nan=False)
            fh.write("\n")

    @classmethod
    def read(cls, path) -> "OptimizationResult":
        """A result (or checkpoint) written by :meth:`write` (``optimize(out=...)``,
        ``cedecouple optimize --json``)."""
        try:
            data = json.loads(file_path(path, "OptimizationResult.read: path").read_text())
        except (OSError, UnicodeDecodeError, ValueError) as err:
            raise ResultFileError(f"{path}: not readable as an optimisation result ({err})") from None
        missing = [k for k in _REQUIRED if not isinstance(data, dict) or k not in data]
        if missing:
            raise ResultFileError(f"{path}: not an optimisation result (it has no "
                                  f"{', '.join(repr(k) for k in missing)}; write one with "
                                  "'cedecouple optimize --json' or optimize(out=...))")
        kept = {k: v for k, v in data.items() if k in cls.KEYS and k not in ("converged", "success")}
        for key in _NUMBERS:  # the numbers bitwise, a null NaN
            if kept.get(key) is not None or key == "objective":
                kept[key] = saved_numbers(kept.get(key))
        _check_saved(kept, path)
        return cls(**kept)

    def plot(self, path=None):
        """The objective, the worst violation and each design variable against the
        iteration, one line per start; the Figure, or written to ``path``."""
        from .design_plot import plot_optimization
        return plot_optimization(self, path, FEASIBILITY_TOL)

    def _q(self, name, value) -> str:
        return format_quantity(value, (self.units.get("design", {}) | self.units.get("metrics", {})).get(name, ""))

    def report(self) -> str:
        verdict = ("converged, feasible" if self.success else
                   f"{'converged' if self.converged else 'not converged'}, "
                   f"{'feasible' if self.feasible else 'INFEASIBLE'}")
        runs = (f"{self.evaluations} simulations per scenario, {self.wall_time:.1f} s" if not self.starts else
                f"{self.evaluations} simulations per scenario; {len(self.starts)} starts: "
                f"{sum(r['evaluations'] for r in self.starts)} simulations per scenario, "
                f"{self.wall_time:.1f} s in all")
        if self.failed_evaluations:
            said = self.failure if len(self.failure) <= 300 else self.failure[:297] + "..."
            runs += (f"; {self.failed_evaluations} trial design{'s' * (self.failed_evaluations > 1)} "
                     f"did not simulate, first {said}")
        lines = [f"status: {self.status} ({verdict}) after {self.iterations} {self.solver} iterations ({runs})"]
        w = max(len(n) for n in self.optimum)
        for n, v in self.optimum.items():
            lo, hi = self.bounds[n]
            at = " (at a bound)" if n in self.at_bounds else ""
            lines.append(f"  {n:<{w}} = {self._q(n, v)}   (initial {self._q(n, self.initial[n])}, "
                         f"bounds {self._q(n, lo)} to {self._q(n, hi)}){at}")
        lines.append("metrics (initial -> optimum):")
        for s, vals in self.metrics.items():
            for k, v in vals.items():
                lines.append(f"  {s}: {k} = {self._q(k, self.metrics_initial[s][k])} -> {self._q(k, v)}")
        for title, rows in (("violated constraints", self.violated_constraints),
                            ("active constraints", self.active_constraints)):
            if rows:
                lines.append(f"{title}:")
                lines += [f"  {c['scenario']}: {c['constraint']} (value {c['value']:.6g})" for c in rows]
        lines += self._starts_lines()
        if not self.feasible and self.best_feasible:
            b = self.best_feasible
            where = (f"start {b['start']}, " if "start" in b else "") + f"iteration {b['iteration']}"
            lines.append(f"best feasible point ({where}): objective "
                         f"{b['objective']:.6g}, " + ", ".join(f"{n} = {self._q(n, v)}"
                                                               for n, v in b["design"].items()))
        elif not self.feasible:
            lines.append("no iterate was feasible")
        return "\n".join(lines)

    def _starts_lines(self) -> list[str]:
        """With several starts: one line per start, the chosen one marked."""
        if not self.starts:
            return []
        lines = [f"starts ({len(self.starts)}; this result is start {self.start}, the best):"]
        for row in self.starts:
            state = ("feasible" if row["feasible"] else "not solved" if row["status"].startswith("start failed")
                     else f"INFEASIBLE by {row['worst_violation']:.3g}")
            design = ", ".join(f"{n} = {self._q(n, v)}" for n, v in row["optimum"].items())
            lines.append(f"  {'*' if row.get('chosen') else ' '} start {row['start']}: objective "
                         f"{row['objective']:.6g}, {state}, {row['status']}, {row['iterations']} "
                         f"iterations: {design}")
        return lines

    def __repr__(self):
        return (f"OptimizationResult({self.status}: objective {self.objective:.6g}, "
                f"{'feasible' if self.feasible else 'infeasible'}, {self.iterations} {self.solver} iterations, "
                + ", ".join(f"{n}={v:.6g}" for n, v in self.optimum.items()) + ")")

    def _repr_html_(self):
        return html_table("OptimizationResult", [line.split(": ", 1) if ": " in line else (line, "")
                                                 for line in self.report().splitlines()])


class IterationLog(ca.Callback):
    """The solver's iteration callback: a table row per iterate, and the checkpoint JSON."""

    def __init__(self, pb, result_fields, out=None, stream=None, start=None, best=None):
        ca.Callback.__init__(self)
        self.pb, self.fields, self.out = pb, result_fields, out
        self.stream, self.start = stream, start
        self.nx = int(pb.nlp["x"].numel())
        self.ng = int(pb.nlp["g"].numel())
        self.history: list[dict] = []
        self.best: dict | None = best  # the best feasible iterate (also of earlier starts)
        self.last: dict | None = None  # the latest iterate
        self.construct("iteration_log", {})

    # CasADi's callback interface: the solver's outputs in, 0 (continue) out
    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        n = {"f": 1, "x": self.nx, "lam_x": self.nx, "g": self.ng, "lam_g": self.ng}.get(name)
        return ca.Sparsity.dense(n, 1) if n is not None else ca.Sparsity(0, 0)

    def eval(self, args):
        # the iterate exactly as the solver evaluated it: its metrics are in the cache;
        # Ctrl-C here stops IPOPT (1), and optimize() raises it again, as from an evaluation
        try:
            self.record(np.asarray(args[0]).ravel()[:len(self.pb.names)])
        except KeyboardInterrupt:
            self.pb.evaluator.interrupted = True
            return [1]
        return [0]

    def keep_if_best(self, point: dict, ties: bool = False) -> bool:
        """Make ``point`` the best feasible point where it is feasible and its objective a
        number (NaN beats nothing, and nothing beats it) below the best's, or equal to it
        with ``ties``; whether it did."""
        obj, best = point["objective"], self.best
        better = point["feasible"] and not math.isnan(obj) and (
            best is None or obj < best["objective"] or (ties and obj == best["objective"]))
        if better:
            self.best = {k: v for k, v in point.items() if k != "_values"}
        return better

    def record(self, u) -> dict:
        """Add the iterate ``u`` (scaled design) to the history, print and checkpoint."""
        point = self.last = design_point(self.pb, u, iteration=len(self.history), start=self.start)
        self.history.append({k: point[k] for k in ("start", "iteration", "objective", "worst_violation",
                                                   "feasible", "design") if k in point})
        new_best = self.keep_if_best(point)
        if self.stream is not None:
            if len(self.history) == 1:
                self.stream.write(self.header() + "\n")
            self.stream.write(self.row(point, new_best) + "\n")
            self.stream.flush()
        if self.out is not None:
            self.result(point, status="running", finished=False).write(self.out)
        return point

    def result(self, point, status, finished, **extra) -> OptimizationResult:
        """The result (or checkpoint) with ``point`` as the current design."""
        pb = self.pb
        checks = constraint_checks(pb, point["_values"])
        u = pb.evaluator.scaled(np.array(list(point["design"].values())))
        at_bounds = [n for n, ui in zip(pb.names, u) if min(ui, 1.0 - ui) <= AT_BOUND_TOL]
        fields = dict(self.fields)
        fields.update(status=status, finished=finished, optimum=point["design"],
                      objective=point["objective"], metrics=point["metrics"],
                      feasible=point["feasible"],
                      violated_constraints=[_public(c) for c in checks if c["violation"] > FEASIBILITY_TOL],
                      active_constraints=[_public(c) for c in checks
                                          if c["active"] and c["violation"] <= FEASIBILITY_TOL],
                      at_bounds=at_bounds, best_feasible=self.best, history=self.history,
                      iterations=max(len(self.history) - 1, 0), evaluations=pb.evaluator.count,
                      start=self.start, failed_evaluations=len(pb.evaluator.failed),
                      failure=pb.evaluator.failed[0] if pb.evaluator.failed else "")
        fields.update(extra)
        return OptimizationResult(**fields)

    def header(self) -> str:
        units = self.fields["units"]
        obj = units["metrics"].get(self.pb.needed[0], "")
        cols = ["iter", f"objective [{obj}]" if obj else "objective", "violation [rel.]"]
        cols += [f"{n} [{units['design'].get(n, '')}]".replace(" []", "") for n in self.pb.names]
        self.widths = [max(len(c), 12) for c in cols]
        self.widths[0] = 4
        head = "  ".join(f"{c:>{w}}" for c, w in zip(cols, self.widths))
        return head + "  feasible\n" + "-" * (len(head) + 10)

    def row(self, point, new_best) -> str:
        cells = [f"{point['iteration']:>4}", f"{point['objective']:>{self.widths[1]}.6g}",
                 f"{point['worst_violation']:>{self.widths[2]}.3g}"]
        cells += [f"{point['design'][n]:>{w}.6g}" for n, w in zip(self.pb.names, self.widths[3:])]
        mark = ("yes, best so far" if new_best else "yes") if point["feasible"] else "no"
        return "  ".join(cells) + f"  {mark}"


def _public(check: dict) -> dict:
    return {k: check[k] for k in ("scenario", "constraint", "value", "bound", "violation")}


_POINT = record({"iteration": COUNT, "objective": NUMBER, "worst_violation": NUMBER, "feasible": FLAG,
                 "design": mapping(NUMBER)}, {"start": COUNT, "metrics": mapping(mapping(NUMBER))})
_CHECK = record({"scenario": TEXT, "constraint": TEXT, "value": NUMBER},
                {"bound": NUMBER, "violation": NUMBER})
_START = record({"start": COUNT, "status": TEXT, "feasible": FLAG, "objective": NUMBER,
                 "worst_violation": NUMBER, "optimum": mapping(NUMBER), "iterations": COUNT,
                 "evaluations": COUNT}, {"history": listing(_POINT), "chosen": FLAG})
#: what :meth:`OptimizationResult.write` writes (``minimize``, ``start``, ``starts``, ``failed_evaluations``, ``failure``
#: and ``solver``, added later, may be missing)
_SHAPE = record({"status": TEXT, "finished": FLAG, "optimum": mapping(NUMBER), "objective": NUMBER,
                 "metrics": mapping(mapping(NUMBER)), "feasible": FLAG,
                 "violated_constraints": listing(_CHECK), "active_constraints": listing(_CHECK),
                 "at_bounds": listing(TEXT), "best_feasible": nullable(_POINT),
                 "initial": mapping(NUMBER), "metrics_initial": mapping(mapping(NUMBER)),
                 "bounds": mapping(pair(NUMBER)), "iterations": COUNT, "evaluations": COUNT,
                 "wall_time": NUMBER, "units": record({}, {"design": mapping(TEXT), "metrics": mapping(TEXT)}),
                 "history": listing(_POINT)},
                {"minimize": nullable(TEXT), "start": nullable(COUNT), "starts": nullable(listing(_START)),
                 "failed_evaluations": COUNT, "failure": TEXT, "solver": TEXT})


def _check_saved(data: dict, path) -> None:
    """A ResultFileError naming ``path`` and the entry where a read result is not what
    :meth:`OptimizationResult.write` writes: a kind of value, or a design variable that
    the bounds, the initial design or an iterate lacks (the report and the plot read them)."""
    check_shape(data, _SHAPE, "", path)
    names = list(data["optimum"])
    if not names:
        raise ResultFileError(f"{path}: entry 'optimum' holds no design variable")
    rows = [("history", data["history"])] + [
        (f"starts[{i}].history", row.get("history", [])) for i, row in enumerate(data.get("starts") or [])]
    needs = [("bounds", data["bounds"]), ("initial", data["initial"])] + [
        (f"{where}[{i}].design", point["design"]) for where, points in rows for i, point in enumerate(points)]
    for where, entry in needs:
        missing = [n for n in names if n not in entry]
        if missing:
            raise ResultFileError(f"{path}: entry '{where}' has no design variable '{missing[0]}' "
                                  f"(the optimum's: {', '.join(names)})")
    for scenario, values in data["metrics"].items():
        missing = [k for k in values if k not in data["metrics_initial"].get(scenario, {})]
        if missing:
            raise ResultFileError(f"{path}: entry 'metrics_initial' has no '{missing[0]}' of "
                                  f"scenario '{scenario}' (the entry 'metrics' has)")


def default_stream(progress: bool | None):
    """Where the progress table goes: stderr when asked (default: when it is a terminal)."""
    if progress is None:
        progress = sys.stderr.isatty()
    return sys.stderr if progress else None
