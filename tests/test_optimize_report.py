"""What an optimisation tells its user: feasible or not, violated apart from active
constraints, a labelled progress table, a JSON checkpoint after every iteration that keeps
the best feasible point (also when the run is interrupted), quantities as bounds."""

import json
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.analysis.optimize import Scenario, optimize
from cedecouple.library import Damper, Fixed, Mass, Spring

ROOT = Path(__file__).resolve().parents[1]
OPTS = dict(t_end=0.4, n_out=401, rtol=1e-10, atol=1e-12)
SPECS = {"stroke": {"max": "mass.s"}, "damping": {"final": "damping"}}


def launch():
    """A mass launched at 1 m/s from a wall on a spring (100 N/m) and a damper."""
    s = cd.System("launch")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=100.0))
    s.add("damper", Damper(d=2.0))
    s.add("mass", Mass(m=1.0, v0=1.0))
    for a, b in [("wall.flange", "spring.flange_a"), ("wall.flange", "damper.flange_a"),
                 ("spring.flange_b", "mass.flange_a"), ("damper.flange_b", "mass.flange_a")]:
        s.connect(a, b)
    s.outputs["damping"] = "damper.d"
    return s.compile()


def _run(target, progress=False, **kw):
    return optimize([Scenario(launch(), options=OPTS, metrics=SPECS)], vary={"damper.d": ("0.5 N.s/m", 15.0)},
                    minimize="damping", subject_to=[f"stroke <= {target}"], progress=progress, **kw)


def test_a_feasible_result_lists_its_active_constraint_and_the_table_its_iterations(tmp_path, capsys):
    out = tmp_path / "o.json"
    res = _run(0.06, out=out, progress=True)
    assert res.success and res.feasible and not res.violated_constraints
    assert [c["constraint"] for c in res.active_constraints] == ["stroke <= 0.06"]
    assert res.bounds["damper.d"] == (0.5, 15.0)                       # "0.5 N.s/m" read as a quantity
    assert repr(res).startswith(f"OptimizationResult({res.status}: objective ") and "feasible" in repr(res)
    assert f"{res.iterations} ipopt iterations" in repr(res)  # the solver it was
    assert "<table" in res._repr_html_() and "active constraints" in res._repr_html_()
    data = json.loads(out.read_text())
    assert data["status"] == res.status and data["finished"] is True and data["feasible"] is True
    assert data["best_feasible"]["objective"] == pytest.approx(res.objective, rel=1e-12)
    assert data["units"] == {"design": {"damper.d": "N.s/m"}, "metrics": {"damping": "N.s/m", "stroke": "m"}}
    table = capsys.readouterr().err.splitlines()
    assert re.split(r"\s{2,}", table[0].strip()) == ["iter", "objective [N.s/m]", "violation [rel.]",
                                                     "damper.d [N.s/m]", "feasible"]
    rows = [line.split() for line in table[2:]]
    assert [int(r[0]) for r in rows] == list(range(len(rows))) and len(rows) == res.iterations + 1
    assert float(rows[0][3]) == 2.0 and float(rows[-1][3]) == pytest.approx(res.optimum["damper.d"], rel=1e-5)


def test_an_infeasible_request_says_so_and_names_the_violated_constraint(tmp_path):
    # the first maximum of the stroke is above 10 mm even with the stiffest damper allowed
    res = _run(0.01, out=tmp_path / "o.json", max_iter=15)
    assert not res.feasible and not res.success
    assert [c["constraint"] for c in res.violated_constraints] == ["stroke <= 0.01"]
    assert not res.active_constraints
    assert res.violated_constraints[0]["value"] > 0.01
    data = json.loads((tmp_path / "o.json").read_text())
    assert data["feasible"] is False and data["violated_constraints"][0]["constraint"] == "stroke <= 0.01"
    assert "INFEASIBLE" in res.report() and "violated constraints:" in res.report()


def test_the_checkpoint_is_rewritten_every_iteration_and_survives_an_interrupt(tmp_path):
    model = launch()
    real, calls, seen = model.sensitivities, [0], []
    out = tmp_path / "o.json"

    def interrupt_at_the_fifth_evaluation(*args, **kw):
        calls[0] += 1
        if out.exists():
            seen.append(json.loads(out.read_text()))
        if calls[0] == 5:
            raise KeyboardInterrupt
        return real(*args, **kw)

    model.sensitivities = interrupt_at_the_fifth_evaluation
    with pytest.raises(KeyboardInterrupt):
        optimize([Scenario(model, options=OPTS, metrics=SPECS)], vary={"damper.d": (0.5, 15.0)},
                 minimize="damping", subject_to=["stroke <= 0.06"], out=out, progress=False)
    assert seen and all(s["status"] == "running" and s["finished"] is False for s in seen)
    assert [len(s["history"]) for s in seen] == sorted(len(s["history"]) for s in seen)
    final = json.loads(out.read_text())
    assert final["status"] == "interrupted" and final["finished"] is False
    best = final["best_feasible"]
    assert best is not None and best["feasible"] is True
    feasible = [h for h in final["history"] if h["feasible"]]
    assert best["objective"] == min(h["objective"] for h in feasible)
    # the labelled best point is what an independent simulation gives
    r = launch().simulate(params=best["design"], **OPTS)
    assert float(np.max(r["mass.s"])) <= 0.06 * (1 + 1e-6)


def _readme_optimize_command() -> list[str]:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```sh\n(.*?)```", text[text.index("## The command line"):], re.S).group(1)
    cmd = re.search(r"^cedecouple optimize .*?(?<!\\)$", block.replace("\\\n", " "), re.M | re.S).group(0)
    return shlex.split(cmd)[1:]


def test_the_readme_optimize_command_is_a_feasible_problem():
    args = _readme_optimize_command()
    assert args[0] == "optimize" and "--subject-to" in args


@pytest.mark.slow
def test_the_readme_optimize_command_succeeds(tmp_path):
    args = [a for a in _readme_optimize_command() if a != "optimum.json"]
    args = [str(ROOT / a) if a.startswith("models/") else a for a in args]
    args = [str(tmp_path / a) if a.endswith(".png") else a for a in args]  # not into the cwd
    done = subprocess.run([sys.executable, "-m", "cedecouple", *args[:args.index("--json") + 1],
                           str(tmp_path / "optimum.json"), *args[args.index("--json") + 1:]],
                          capture_output=True, text=True, timeout=900, env=dict(os.environ, MPLBACKEND="Agg"))
    assert done.returncode == 0, done.stdout + done.stderr
    data = json.loads((tmp_path / "optimum.json").read_text())
    assert data["feasible"] is True and data["success"] is True and not data["violated_constraints"]
    assert "iter" in done.stderr.splitlines()[0] and "feasible" in done.stderr.splitlines()[0]
    assert (tmp_path / "iterations.png").read_bytes()[:4] == b"\x89PNG"


def test_an_interrupt_in_the_iteration_callback_is_an_interrupt(tmp_path, monkeypatch):
    """Ctrl-C while IPOPT's iteration callback writes the checkpoint used to stop IPOPT
    as 'User_Requested_Stop', a finished result, with no interrupt raised (and the command
    line then said that no file was written): now optimize() raises KeyboardInterrupt and
    the checkpoint says 'interrupted'."""
    from cedecouple.analysis.design_report import IterationLog
    real, calls = IterationLog.record, [0]

    def interrupted_at_the_third_iterate(self, u):
        calls[0] += 1
        if calls[0] == 3:
            raise KeyboardInterrupt
        return real(self, u)

    monkeypatch.setattr(IterationLog, "record", interrupted_at_the_third_iterate)
    out = tmp_path / "o.json"
    with pytest.raises(KeyboardInterrupt, match="holds its last iteration and the best feasible point"):
        optimize([Scenario(launch(), options=OPTS, metrics=SPECS)], vary={"damper.d": (0.5, 15.0)},
                 minimize="damping", subject_to=["stroke <= 0.06"], out=out, progress=False)
    final = json.loads(out.read_text())
    assert final["status"] == "interrupted" and final["finished"] is False
    assert len(final["history"]) == 2
    calls[0] = 0
    with pytest.raises(KeyboardInterrupt, match=r"the optimisation stopped; nothing was kept "
                       r"\(--json OUT, optimize\(out=...\), keeps the best feasible point\)"):
        optimize([Scenario(launch(), options=OPTS, metrics=SPECS)], vary={"damper.d": (0.5, 15.0)},
                 minimize="damping", subject_to=["stroke <= 0.06"], progress=False)


def test_a_constraint_whose_metric_is_nan_is_violated_not_met():
    """An event that never fires makes its time NaN; max(0, NaN) was 0, so the
    constraint counted as met and the run was reported 'feasible'."""
    model = cd.load(ROOT / "models/examples/robot_pushes_mass.yaml").compile()
    sc = Scenario(model, {"sensor.threshold": 1.0}, {"t_end": 0.3})  # the sensor never fires
    res = optimize([sc], {"buffer_stiffness": (500.0, 5000.0)}, "peak_push_force",
                   subject_to=["detection_time <= 0.1"], log=False, max_iter=2)
    assert not res.feasible and not res.success
    assert [c["constraint"] for c in res.violated_constraints] == ["detection_time <= 0.1"]
    assert "INFEASIBLE" in res.report()


def test_a_nan_objective_is_never_the_best_point():
    """A NaN objective became the best feasible point when it came first, and no later
    point could beat it (every comparison with NaN is false); of several starts, min()
    could keep it too."""
    from types import SimpleNamespace
    from cedecouple.analysis.multistart import _best
    model = cd.load(ROOT / "models/examples/robot_pushes_mass.yaml").compile()
    sc = Scenario(model, {"sensor.threshold": 1.0}, {"t_end": 0.3})  # detection_time is NaN
    res = optimize([sc], {"buffer_stiffness": (500.0, 5000.0)}, "detection_time", log=False, max_iter=2)
    assert res.best_feasible is None and not res.success
    runs = [SimpleNamespace(feasible=True, objective=float("nan"), violated_constraints=[]),
            SimpleNamespace(feasible=True, objective=5.0, violated_constraints=[])]
    assert _best(runs) == 1
