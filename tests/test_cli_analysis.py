"""The analysis commands: sensitivity, sweep, optimize (on the small example model)."""

import csv
import json
from pathlib import Path

import pytest

import cedecouple as cd
from cedecouple.cli.main import main
from cedecouple.io.yamlio import simulation_options

OSC = str(Path(__file__).resolve().parent.parent / "models" / "examples" / "oscillator.yaml")


def test_sensitivity_command_writes_values_and_gradient(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["sensitivity", OSC, "--wrt", "stiffness,mass", "--metric", "final_position",
                 "lowest_position", "--set", "stiffness=500N/m", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    # "metrics", as simulate --json and optimize --json name them (it was "values")
    assert set(data["metrics"]) == {"final_position", "lowest_position"} and "values" not in data
    assert data["units"]["metrics"] == {"final_position": "m", "lowest_position": "m"}
    assert set(data["gradient"]["final_position"]) == {"stiffness", "mass"}
    assert data["parameters"]["stiffness"] == 500.0
    assert "d/d stiffness" in capsys.readouterr().out


def test_sensitivity_command_names_a_wrong_parameter(capsys):
    assert main(["sensitivity", OSC, "--wrt", "stifness"]) == 1
    err = capsys.readouterr().err
    assert "stifness" in err and "stiffness" in err


def test_sweep_command_writes_rows_and_a_heat_map(tmp_path):
    out, png = tmp_path / "s.csv", tmp_path / "h.png"
    assert main(["sweep", OSC, "--param", "stiffness=200:800:3", "--param", "mass=0.5kg:2kg:2:log",
                 "--metric", "peak_wall_force", "--out", str(out), "--plot", str(png),
                 "--no-progress", "--backend", "serial", "--t-end", "0.5"]) == 0
    rows = list(csv.DictReader(open(out)))
    assert len(rows) == 6 and rows[0].keys() >= {"stiffness", "mass", "peak_wall_force", "error"}
    assert {float(r["mass"]) for r in rows} == {0.5, 2.0}
    assert png.stat().st_size > 1000
    # resume: nothing left to compute
    assert main(["sweep", OSC, "--param", "stiffness=200:800:3", "--param", "mass=0.5kg:2kg:2:log",
                 "--metric", "peak_wall_force", "--out", str(out), "--resume", "--no-progress",
                 "--backend", "serial", "--t-end", "0.5"]) == 0
    assert len(list(csv.DictReader(open(out)))) == 6


@pytest.mark.parametrize("options, message", [
    (["--metric", "peak_wall_force", "--plot-metric", "final_position"], "Swept: peak_wall_force"),
    (["--plot-metric", "lowest_positon"], "Did you mean one of 'lowest_position'"),
])
def test_sweep_plot_metric_is_checked_before_the_sweep_runs(tmp_path, capsys, options, message):
    """A --plot-metric that is not swept is refused before any point is computed (it used
    to be found only after the whole sweep), with the name it meant."""
    out = tmp_path / "s.csv"
    assert main(["sweep", OSC, "--param", "stiffness=200:800:2", "--out", str(out), "--plot",
                 str(tmp_path / "h.png"), "--no-progress", "--backend", "serial", *options]) == 1
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_sweep_plot_metric_needs_plot(tmp_path, capsys):
    """--plot-metric without --plot used to be ignored silently."""
    out = tmp_path / "s.csv"
    assert main(["sweep", OSC, "--param", "stiffness=200:800:2", "--out", str(out),
                 "--plot-metric", "peak_wall_force", "--no-progress", "--backend", "serial"]) == 1
    assert "give --plot OUT.png" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("workers", ["0", "-3"])
def test_sweep_refuses_fewer_than_one_worker(tmp_path, capsys, workers):
    """As optimize does: --workers 0 or -3 used to run the sweep in this process silently."""
    out = tmp_path / "s.csv"
    assert main(["sweep", OSC, "--param", "stiffness=200:800:2", "--out", str(out),
                 "--no-progress", "--workers", workers]) == 1
    assert f"workers must be a whole number >= 1, got {workers}" in capsys.readouterr().err
    assert not out.exists()
    with pytest.raises(cd.ParameterError, match="workers must be"):
        cd.load(OSC).compile().sweep(grid={"stiffness": [200.0]}, workers=0)


def test_sweep_command_adds_gradients(tmp_path):
    out = tmp_path / "g.csv"
    assert main(["sweep", OSC, "--param", "stiffness=400:600:2", "--metric", "final_position",
                 "--wrt", "stiffness", "--out", str(out), "--no-progress", "--backend", "serial",
                 "--t-end", "0.5"]) == 0
    rows = list(csv.DictReader(open(out)))
    model = cd.load(OSC).compile()
    for r in rows:
        S = model.sensitivities(metrics=["final_position"], wrt=["stiffness"],
                                params={"stiffness": float(r["stiffness"])}, t_end=0.5)
        assert float(r["d(final_position)/d(stiffness)"]) == pytest.approx(
            S.gradient["final_position"]["stiffness"], rel=1e-9)


@pytest.mark.parametrize("options, expected", [
    ([], ("process", 1)),
    (["--workers", "2"], ("process", 2)),
    (["--workers", "2", "--backend", "thread"], ("thread", 2)),
    (["--threads", "2"], ("thread", 2)),               # threads, never a process pool
    (["--threads", "3", "--backend", "thread"], ("thread", 3)),
])
def test_sweep_workers_and_backend(tmp_path, monkeypatch, options, expected):
    import cedecouple.analysis.sweep as sweep_module
    seen = {}
    real = sweep_module.sweep

    def spy(model, **kw):
        seen.update(backend=kw["backend"], workers=kw["workers"])
        return real(model, **dict(kw, backend="serial"))

    monkeypatch.setattr(sweep_module, "sweep", spy)
    assert main(["sweep", OSC, "--param", "stiffness=200:800:2", "--metric", "peak_wall_force",
                 "--out", str(tmp_path / "s.csv"), "--no-progress", "--t-end", "0.1", *options]) == 0
    assert (seen["backend"], seen["workers"]) == expected


def test_sweep_threads_with_the_process_backend_is_refused(tmp_path, capsys):
    assert main(["sweep", OSC, "--param", "stiffness=200:800:2", "--out", str(tmp_path / "s.csv"),
                 "--threads", "2", "--backend", "process"]) == 1
    assert "--threads runs worker threads" in capsys.readouterr().err


def _optimize(out, bound, solver="ipopt"):
    return main(["optimize", OSC, "--vary", "stiffness=50:1000", "--minimize", "final_position",
                 "--subject-to", f"peak_wall_force <= {bound}", "--json", str(out),
                 "--quiet-solver", "--max-iter", "40", "--solver", solver])


@pytest.mark.parametrize("solver", ["ipopt", "sqp"])
def test_optimize_command_reports_and_writes_json(tmp_path, capsys, solver):
    out = tmp_path / "o.json"
    # the stiffness that leaves the mass lowest after 2 s, with the wall force below 3 N
    assert _optimize(out, 3, solver) == 0
    data = json.loads(out.read_text())
    assert set(data) >= {"optimum", "metrics", "initial", "iterations", "status"}
    assert data["status"] == "Solve_Succeeded" and data["solver"] == solver
    assert "status: Solve_Succeeded" in capsys.readouterr().out
    k = data["optimum"]["stiffness"]
    at = data["metrics"]["oscillator"]
    assert 50 < k < 1000 and at["peak_wall_force"] <= 3
    # checked by independent simulations: the reported value, and a local minimum in k
    system = cd.load(OSC)
    model = system.compile()
    options = simulation_options(system)

    def final_position(stiffness):
        return model.simulate(params={"stiffness": stiffness}, **options).metrics["final_position"]

    assert final_position(k) == pytest.approx(at["final_position"], rel=1e-9)
    assert final_position(k) < min(final_position(0.99 * k), final_position(1.01 * k))


def test_optimize_command_takes_the_solver_in_any_case(tmp_path, capsys):
    """--solver SQP is sqp, as solver="SQP" is in Python (it was refused); a solver that
    is not offered is named with the choices."""
    out = tmp_path / "o.json"
    assert _optimize(out, 3, "SQP") == 0
    data = json.loads(out.read_text())
    assert data["solver"] == "sqp" and data["status"] == "Solve_Succeeded"
    capsys.readouterr()
    assert _optimize(out, 3, "slsqp") == 2
    assert "invalid choice: 'slsqp' (choose from 'ipopt', 'sqp')" in capsys.readouterr().err


def test_optimize_command_reads_a_constraint_bound_with_a_unit(tmp_path, capsys):
    """'peak_wall_force <= 3000 mN' is the constraint '<= 3' (N, the metric's unit): the same
    run, violated at the start (3.44 N); a bound of another dimension is refused naming
    the metric."""
    runs = {}
    for bound in ("3", "3000 mN"):
        out = tmp_path / f"o{len(runs)}.json"
        status = main(["optimize", OSC, "--vary", "stiffness=50:1000", "--minimize", "final_position",
                       "--subject-to", f"peak_wall_force <= {bound}", "--json", str(out),
                       "--max-iter", "0", "-q"])
        runs[bound] = (status, json.loads(out.read_text()))
        runs[bound][1].pop("wall_time")
    assert runs["3"] == runs["3000 mN"]
    (violated,) = runs["3"][1]["violated_constraints"]
    assert violated["constraint"] == "peak_wall_force <= 3" and violated["bound"] == 3.0
    capsys.readouterr()
    assert main(["optimize", OSC, "--vary", "stiffness=50:1000", "--minimize", "final_position",
                 "--subject-to", "peak_wall_force <= 3 mm", "--max-iter", "0", "-q"]) == 1
    err = capsys.readouterr().err
    assert ("constraint 'peak_wall_force <= 3 mm': the bound '3 mm' has dimension m (length), "
            "expected N (force, kg.m/s^2) (the unit of metric 'peak_wall_force')") in err


def test_optimize_command_on_worker_processes_writes_the_serial_result(tmp_path):
    """--workers 2: the scenarios of --each on two forked processes; the JSON (iterates,
    metrics, optimum) is the one of --workers 1 but for the wall time."""
    results = []
    for workers in ("1", "2"):
        out = tmp_path / f"o{workers}.json"
        main(["optimize", OSC, "--vary", "stiffness=50:1000", "--minimize", "final_position",
              "--subject-to", "peak_wall_force <= 3", "--each", "mass=1kg,2kg", "--json", str(out),
              "--max-iter", "4", "-q", "--workers", workers])
        data = json.loads(out.read_text())
        data.pop("wall_time")
        results.append(data)
    assert results[0] == results[1] and len(results[0]["history"]) == 5
    assert main(["optimize", OSC, "--vary", "stiffness=50:1000", "--minimize", "final_position",
                 "--workers", "0"]) == 1


def test_optimize_command_exits_1_when_the_request_is_infeasible(tmp_path, capsys):
    out = tmp_path / "o.json"
    # even the softest spring pulls 50 N/m * 10 mm = 0.5 N on the wall at release
    assert _optimize(out, 0.1) == 1
    data = json.loads(out.read_text())
    assert data["status"] not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
    assert data["metrics"]["oscillator"]["peak_wall_force"] > 0.1
    assert "status:" in capsys.readouterr().out


@pytest.mark.parametrize("cmd", ["sensitivity", "sweep", "optimize"])
def test_help(cmd, capsys):
    assert main([cmd, "--help"]) == 0
    assert "usage" in capsys.readouterr().out


def test_a_sweep_whose_every_point_failed_exits_1_and_a_bad_set_value_stops_it_first(tmp_path, capsys):
    out = tmp_path / "s.csv"
    # every mass below the file's 0.01 kg minimum: each point fails, the command says so
    assert main(["sweep", OSC, "--param", "mass=0.001:0.002:2", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "every point of the sweep failed" in err and "must be >= 0.01 kg" in err
    # a --set value out of its bounds is refused before any point runs
    assert main(["sweep", OSC, "--param", "stiffness=100:200:2", "--set", "mass=1e-30",
                 "--out", str(tmp_path / "t.csv")]) == 1
    assert "must be >= 0.01 kg" in capsys.readouterr().err and not (tmp_path / "t.csv").exists()


def test_a_sweep_with_some_failed_points_writes_everything_then_exits_1(tmp_path, capsys):
    """It exited 0 when only some points failed: a script took an incomplete study for a
    whole one. Now the CSV and the plot are written, the status is 1 and stderr says how
    many failed and how to finish; --allow-failures gives 0 (with a warning)."""
    out, png = tmp_path / "s.csv", tmp_path / "s.png"
    args = ["sweep", OSC, "--param", "mass=0.001:1:3", "--metric", "final_position", "--t-end", "0.3",
            "--out", str(out), "--plot", str(png), "--no-progress", "--backend", "serial"]
    assert main(args) == 1                                    # mass 1 g: below its 0.01 kg bound
    err = capsys.readouterr().err
    assert "point 0 failed" in err and "must be >= 0.01 kg" in err
    assert f"error: 1 of 3 points failed; {out} holds the 2 others" in err
    assert "--resume (not --force) to compute only the failed rows" in err and "--allow-failures" in err
    assert png.stat().st_size > 0
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["index"] for r in rows] == ["0", "1", "2"] and rows[0]["error"] and not rows[1]["error"]
    model = cd.load(OSC).compile()
    for row in rows[1:]:                                      # the good points are the runs'
        alone = model.simulate(params={"mass": float(row["mass"])}, t_end=0.3)
        assert float(row["final_position"]) == pytest.approx(alone.metrics["final_position"], rel=1e-12)
    assert main(args + ["--resume", "--allow-failures"]) == 0
    err = capsys.readouterr().err                             # the failed row again, accepted
    assert "warning: 1 of 3 points failed" in err and "(--allow-failures" not in err
    assert main(args + ["--force"]) == 1                      # --force replaces: still incomplete


@pytest.mark.parametrize("options, words", [
    (["--vary", "stiffness=100:500", "--vary", "stiffness=200:300"],
     "--vary stiffness is given twice"),  # the last one used to win silently
    (["--vary", "stiffness=100:500", "--each", "stiffness=100,200"],  # both scenarios were one
     "--vary stiffness: stiffness is also the --each parameter"),
    (["--vary", "stiffness=100:500", "--each", "mass=1kg,2kg", "--set", "mass=3kg"],
     "--each mass and --set mass both set mass"),
    (["--param", "stiffness=100:200:2", "--set", "stiffness=300", "--out", "never.csv"],
     "--param stiffness and --set stiffness both set stiffness"),
])
def test_optimize_and_sweep_refuse_a_parameter_set_twice_over(capsys, options, words):
    command = ["sweep"] if "--param" in options else ["optimize", "--minimize", "peak_wall_force", "-q"]
    assert main([command[0], OSC, *command[1:], *options]) == 1
    err = capsys.readouterr().err
    assert err.startswith("cedecouple: error:") and words in err


def test_sweep_panels_take_patterns_as_simulate_does(tmp_path, capsys):
    """--plot-metric of sweep and --y of plot on a sweep's CSV took plain names only (the
    patterns of simulate --columns and plot --y were refused as unknown metrics)."""
    from cedecouple.analysis.sweepresult import SweepResult
    out, png = tmp_path / "s.csv", tmp_path / "s.png"
    assert main(["sweep", OSC, "--param", "stiffness=200:800:2", "--out", str(out), "--plot", str(png),
                 "--plot-metric", "peak_*", "--no-progress", "--backend", "serial", "--t-end", "0.5"]) == 0
    res = SweepResult.read(out)
    peaks = [m for m in res.metrics if m.startswith("peak_")]
    assert peaks and len(res.plot("peak_*").axes) >= len(peaks)
    assert res._metric_names(["peak_*", peaks[0]]) == peaks  # each once, in the order asked
    assert main(["plot", str(out), "--y", "peak_*", "-o", str(tmp_path / "r.png")]) == 0
    assert main(["plot", str(out), "--y", "nothing_*", "-o", str(tmp_path / "n.png")]) == 1
    assert "nothing_*: the pattern matches no metric" in capsys.readouterr().err
    assert main(["sweep", OSC, "--param", "stiffness=200:800:2", "--out", str(tmp_path / "t.csv"), "--plot",
                 str(png), "--plot-metric", "nothing_*", "--no-progress", "--backend", "serial"]) == 1
    assert "--plot-metric nothing_*: the pattern matches no swept metric" in capsys.readouterr().err


def test_a_name_that_picks_nothing_is_named_as_what_it_is_asked_for():
    """match_names said 'has no variable' of any name, a sweep's metric too (its 'what'
    worded only a pattern's message); --plot-metric kept a copy of the matching of its
    own for that."""
    from cedecouple.errors import UnknownNameError
    from cedecouple.simulate.names import match_names
    with pytest.raises(UnknownNameError, match=r"^this sweep has no metric 'peak_forse'\. Did you mean 'peak_force'\?$"):
        match_names(["peak_forse"], ["peak_force", "final_position"], "this sweep", "metric")
    with pytest.raises(UnknownNameError, match=r"^the result has no variable or output 'bdy\.s'\..*'body\.s'"):
        match_names(["bdy.s"], ["body.s", "body.v"])
    assert match_names(["body.*", "body.s"], ["body.s", "body.v"]) == ["body.s", "body.v"]
