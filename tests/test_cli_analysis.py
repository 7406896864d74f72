"""The analysis commands: sensitivity, sweep, optimize (on the small example model)."""

import csv
import json
from pathlib import Path

import pytest

from cedecouple.cli.main import main

OSC = str(Path(__file__).resolve().parent.parent / "models" / "examples" / "oscillator.yaml")


def test_sensitivity_command_writes_values_and_gradient(tmp_path, capsys):
    out = tmp_path / "s.json"
    assert main(["sensitivity", OSC, "--wrt", "stiffness,mass", "--metric", "final_position",
                 "lowest_position", "--set", "stiffness=500N/m", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set(data["values"]) == {"final_position", "lowest_position"}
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


def test_optimize_command_reports_and_writes_json(tmp_path, capsys):
    out = tmp_path / "o.json"
    # the softest spring that keeps the wall force below 3 N: a binding constraint
    code = main(["optimize", OSC, "--vary", "stiffness=50:1000", "--minimize", "final_position",
                 "--subject-to", "peak_wall_force <= 3", "--json", str(out), "--quiet-solver",
                 "--max-iter", "40"])
    data = json.loads(out.read_text())
    assert set(data) >= {"optimum", "metrics", "initial", "iterations", "status"}
    assert code == (0 if data["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level") else 1)
    assert "status:" in capsys.readouterr().out


@pytest.mark.parametrize("cmd", ["sensitivity", "sweep", "optimize"])
def test_help(cmd, capsys):
    assert main([cmd, "--help"]) == 0
    assert "usage" in capsys.readouterr().out
