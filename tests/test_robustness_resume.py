"""A sweep resumes only its own study (issue 13, item 3): the fingerprint stored beside
the CSV names what differs, failed rows are computed again, and an existing file is
replaced only on request."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from cedecouple.analysis.sweepfile import metadata_path
from cedecouple.cli.main import main
from cedecouple.errors import ParameterError
from cedecouple.io.yamlio import load

from test_robustness_inputs import BASE

GRID = {"k": np.linspace(100.0, 400.0, 4)}
SIM = {"t_end": 0.2, "n_out": 201}


@pytest.fixture()
def model_file(tmp_path):
    path = tmp_path / "m.yaml"
    path.write_text(BASE, encoding="utf-8")
    return path


def rows(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def write_rows(path, table):
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)


def peak(model, k):
    """The metric of one point, simulated on its own."""
    return model.simulate(params={"k": k}, **SIM).metrics["peak"]


def test_an_interrupted_study_resumes_its_missing_and_failed_rows(tmp_path, model_file):
    model = load(model_file).compile()
    out = tmp_path / "s.csv"
    model.sweep(grid=GRID, out=out, backend="serial", progress=False, **SIM)
    table = rows(out)
    table[1].update(peak="nan", error="SimulationError: made to fail")  # a failed point
    table[2]["peak"] = "12345.0"  # a good point kept as it is (not recomputed)
    write_rows(out, table[:3])
    with open(out, "a", encoding="utf-8") as fh:
        fh.write("3,400.0,")  # a torn last line
    res = model.sweep(grid=GRID, out=out, backend="serial", progress=False, resume=True, **SIM)
    assert res.computed == 2  # the failed point and the torn one
    got = {int(r["index"]): r for r in rows(out)}
    assert sorted(got) == [0, 1, 2, 3] and all(r["error"] == "" for r in got.values())
    assert float(got[2]["peak"]) == 12345.0
    for i in (1, 3):
        assert float(got[i]["peak"]) == pytest.approx(peak(model, GRID["k"][i]), rel=1e-12)


@pytest.mark.parametrize("change, words", [
    ({"grid": {"k": np.linspace(100.0, 400.0, 5)}}, "number of points: 4 -> 5"),
    ({"grid": {"k": np.linspace(100.0, 500.0, 4)}}, "point values"),
    ({"t_end": 0.3}, "settings t_end: 0.2 -> 0.3"),
    ({"rtol": 1e-6}, "settings rtol: 1e-08 -> 1e-06"),  # the default the first run used
    ({"metrics": {"low": {"min": "body.s"}}}, "metrics low"),
])
def test_resuming_another_study_is_refused_naming_what_differs(tmp_path, model_file, change, words):
    model = load(model_file).compile()
    out = tmp_path / "s.csv"
    model.sweep(grid=GRID, out=out, backend="serial", progress=False, **SIM)
    before = out.read_text(encoding="utf-8")
    options = {"grid": GRID, **SIM, **change}
    with pytest.raises(ParameterError, match="holds another study") as err:
        model.sweep(out=out, backend="serial", progress=False, resume=True, **options)
    assert words in str(err.value)
    assert out.read_text(encoding="utf-8") == before  # untouched


def test_an_existing_file_is_replaced_only_with_force(tmp_path, model_file):
    model = load(model_file).compile()
    out = tmp_path / "s.csv"
    model.sweep(grid=GRID, out=out, backend="serial", progress=False, **SIM)
    with pytest.raises(ParameterError, match="exists: resume it"):
        model.sweep(grid=GRID, out=out, backend="serial", progress=False, **SIM)
    res = model.sweep(grid={"k": [150.0]}, out=out, backend="serial", progress=False, force=True,
                      **SIM)
    assert len(rows(out)) == 1 and res.computed == 1


def test_resume_and_force_together_are_refused(tmp_path, model_file):
    """Both used to resume, and a changed study then said 'give --force' to a user who had."""
    model = load(model_file).compile()
    out = tmp_path / "s.csv"
    model.sweep(grid=GRID, out=out, backend="serial", progress=False, **SIM)
    before = out.read_bytes()
    with pytest.raises(ParameterError, match="give resume .* or force .*, not both"):
        model.sweep(grid={"k": [150.0]}, out=out, backend="serial", progress=False, resume=True,
                    force=True, **SIM)
    assert out.read_bytes() == before


def test_a_file_without_its_fingerprint_is_not_resumed(tmp_path, model_file):
    model = load(model_file).compile()
    out = tmp_path / "s.csv"
    model.sweep(grid=GRID, out=out, backend="serial", progress=False, **SIM)
    metadata_path(out).unlink()
    with pytest.raises(ParameterError, match="fingerprint .* is missing"):
        model.sweep(grid=GRID, out=out, backend="serial", progress=False, resume=True, **SIM)


def test_the_command_line_names_a_changed_model_file_or_set_value(tmp_path, model_file, capsys):
    out = tmp_path / "s.csv"
    args = ["sweep", str(model_file), "--param", "k=100:400:3", "--out", str(out), "--t-end",
            "0.2", "--no-progress"]
    assert main(args) == 0
    assert main(args) == 1
    assert "exists: resume it (--resume" in capsys.readouterr().err
    assert main(args + ["--resume"]) == 0
    assert "(0 computed" in capsys.readouterr().out
    assert main(args + ["--resume", "--set", "body.m=2"]) == 1
    assert "swept/set parameters: ['k'] -> ['body.m', 'k']" in capsys.readouterr().err
    model_file.write_text(BASE.replace("s0: 10 mm", "s0: 20 mm"), encoding="utf-8")
    assert main(args + ["--resume"]) == 1
    err = capsys.readouterr().err
    assert "model file m.yaml: changed" in err and "model equations" in err
    assert main(args + ["--force"]) == 0


def test_a_resumed_sweeps_wall_time_is_that_of_all_its_runs(tmp_path, model_file, monkeypatch, capsys):
    """Interrupted after two points (0.3 s each), resumed for the other two (0.2 s each):
    the wall time is the two runs' together, each run is recorded with its time and
    count, and the file reads back equal; the command line's line says so too."""
    import time

    import cedecouple.analysis.sweep as sweep_module
    from cedecouple.analysis.sweepresult import SweepResult
    evaluate, pause = sweep_module._evaluate, {"s": 0.3, "left": 2}

    def slow(model, specs, point, options):
        if pause["left"] == 0:
            raise KeyboardInterrupt
        pause["left"] -= 1
        time.sleep(pause["s"])
        return evaluate(model, specs, point, options)

    monkeypatch.setattr(sweep_module, "_evaluate", slow)
    model = load(model_file).compile()
    out = tmp_path / "s.csv"
    with pytest.raises(KeyboardInterrupt):
        model.sweep(grid=GRID, out=out, backend="serial", progress=False, files=[model_file], **SIM)
    pause.update(s=0.2, left=2)
    res = model.sweep(grid=GRID, out=out, backend="serial", progress=False, resume=True,
                      files=[model_file], **SIM)
    first, second = res.runs
    assert first["computed"] == 2 and 0.6 <= first["wall_time"] < 5.0
    assert second["computed"] == res.computed == 2 and 0.4 <= second["wall_time"] < 5.0
    assert res.wall_time == first["wall_time"] + second["wall_time"]  # the total, bit for bit
    assert SweepResult.read(out) == res and SweepResult.read(out).wall_time == res.wall_time
    assert "over 2 runs" in dict(res.summary())["computed"]
    pause.update(s=0.0, left=10)
    assert main(["sweep", str(model_file), "--param", "k=100:400:4", "--out", str(out), "--resume",
                 "--no-progress", "--backend", "serial", "--t-end", "0.2", "--n-out", "201"]) == 0
    printed = capsys.readouterr().out
    assert "(0 computed, 0 failed)" in printed and "over 3 runs" in printed, printed
