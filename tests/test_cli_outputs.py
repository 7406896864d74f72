"""The command line's outputs as a script sees them: what an interrupted command says it
wrote, JSON on stdout (``--json -``), progress on a terminal only, devices as outputs."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from cedecouple.cli.main import main
from cedecouple.simulate.result import Result

ROOT = Path(__file__).resolve().parents[1]
OSC = str(ROOT / "models" / "examples" / "oscillator.yaml")


def test_an_interrupt_after_some_outputs_names_the_files_written(tmp_path, capsys, monkeypatch):
    def interrupted_plot(*args, **kwargs):
        raise KeyboardInterrupt
    monkeypatch.setattr(Result, "plot", interrupted_plot)
    csv, js = tmp_path / "r.csv", tmp_path / "r.json"
    rc = main(["simulate", OSC, "-q", "--csv", str(csv), "--json", str(js),
               "--plot", str(tmp_path / "r.png")])
    err = capsys.readouterr().err
    assert rc == 130 and csv.is_file() and js.is_file()
    assert "no output file was written" not in err, err
    assert f"written before it: {csv}, {csv}-metadata.json, {js}" in err, err


def test_json_dash_puts_the_json_alone_on_stdout(capsys):
    assert main(["simulate", OSC, "--json", "-"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["metrics"]["peak_wall_force"] > 0   # nothing else on stdout
    assert "peak_wall_force" in err and "wrote" not in err      # the report on stderr
    assert main(["sensitivity", OSC, "--wrt", "mass", "--json", "-"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["gradient"]["peak_wall_force"]["mass"] > 0
    assert "d/d mass" in err


@pytest.mark.parametrize("argv", [
    ["optimize", OSC, "--vary", "mass=1:2", "--minimize", "energy_left", "-q", "--json", "{missing}/o.json"],
    ["optimize", OSC, "--vary", "mass=1:2", "--minimize", "energy_left", "-q", "--plot", "{missing}/o.png"],
    ["optimize", OSC, "--vary", "mass=1:2", "--minimize", "energy_left", "-q", "--json", "-"],
    ["simulate", OSC, "--csv", "{tmp}/r.csv", "--plot", "{missing}/r.png"],
    ["simulate", OSC, "--json", "{tmp}/r.json", "--csv", "-"],
    ["sensitivity", OSC, "--wrt", "mass", "--json", "{missing}/s.json"],
    ["sweep", OSC, "--param", "mass=1:2:2", "--out", "-"],
    ["sweep", OSC, "--param", "mass=1:2:2", "--out", "{missing}/w.csv"],
    ["sweep", OSC, "--param", "mass=1:2:2", "--out", "{tmp}/w.csv", "--plot", "{missing}/w.png"],
    ["export", OSC, "--fmu", "{missing}/m.fmu"],
], ids=["optimize-json", "optimize-plot", "optimize-json-dash", "simulate-plot", "simulate-csv-dash",
        "sensitivity-json", "sweep-out-dash", "sweep-out", "sweep-plot", "export-fmu"])
def test_an_output_that_cannot_be_written_is_refused_before_any_work(tmp_path, capfd, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    argv = [a.format(tmp=tmp_path, missing=tmp_path / "missing") for a in argv]
    assert main(argv) == 1
    out, err = capfd.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith("cedecouple: error: "), err
    assert "/missing" in err or "'-'" in err
    assert list(tmp_path.iterdir()) == []   # nothing simulated, nothing written (no '--metadata.json')


def test_dev_stdout_on_a_pipe_is_named_as_the_fifo_it_is(tmp_path):
    run = subprocess.run([sys.executable, "-m", "cedecouple", "simulate", OSC, "-q", "--json", "/dev/stdout"],
                         capture_output=True, text=True, cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert run.returncode == 1 and "/dev/stdout: is a FIFO" in run.stderr, run.stderr
    assert "/proc/" not in run.stderr


def _sweep_stderr(tmp_path, *options):
    run = subprocess.run([sys.executable, "-m", "cedecouple", "sweep", OSC, "--param", "mass=1:2:3",
                          "--out", "w.csv", "--force", *options], capture_output=True, text=True,
                         cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert run.returncode == 0, run.stderr
    return run.stderr


def test_the_sweep_progress_bar_is_left_out_of_a_log_unless_asked_for(tmp_path):
    assert "\r" not in _sweep_stderr(tmp_path) and "pts/s" not in _sweep_stderr(tmp_path)
    assert "pts/s" in _sweep_stderr(tmp_path, "--progress")


def test_a_plot_is_drawn_whatever_mplbackend_says(tmp_path):
    run = subprocess.run([sys.executable, "-m", "cedecouple", "simulate", OSC, "-q", "--plot", "p.png"],
                         capture_output=True, text=True, cwd=tmp_path,
                         env={**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "no_such_backend"})
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert (tmp_path / "p.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args", [["components"], ["validate", OSC]])
def test_a_reader_that_leaves_the_pipe_ends_the_command_quietly(args):
    """``cedecouple validate FILE | head -1``: no 'error: Broken pipe', the status of a
    pipe's writer ended by SIGPIPE (141), as the shell reports it."""
    proc = subprocess.Popen([sys.executable, "-m", "cedecouple", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env={**os.environ, "PYTHONPATH": str(ROOT)})
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait() == 141 and err == "", err


def test_check_of_a_model_without_metrics_is_refused_before_the_run(tmp_path, capsys):
    text = Path(OSC).read_text()
    model = tmp_path / "no_metrics.yaml"
    model.write_text(text[:text.index("metrics:")] + text[text.index("simulation:"):])
    assert main(["simulate", str(model), "--check"]) == 1
    err = capsys.readouterr().err
    assert "has no metrics to check" in err and "simulating" not in err, err


def test_an_upper_case_suffix_is_a_file_after_a_list_option(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("OSC.YAML").write_text(Path(OSC).read_text())
    assert main(["simulate", "--columns", "body.s", "OSC.YAML", "--csv", "r.csv", "-q"]) == 0
    assert Path("r.csv").read_text().splitlines()[0] == "time,body.s"
    Path("osc").write_text(Path(OSC).read_text())   # no suffix: an item; the error says so
    assert main(["simulate", "--columns", "body.s", "osc", "--csv", "r.csv", "-q"]) == 2
    assert "write ./FILE" in capsys.readouterr().err


def test_a_terminal_that_cannot_write_the_micro_sign_gets_u():
    """PYTHONIOENCODING=ascii: the report's 349.486 µJ ended the command in a
    UnicodeEncodeError traceback after the optimisation; it is written 349.486 uJ."""
    done = subprocess.run([sys.executable, "-m", "cedecouple", "optimize", OSC, "--vary",
                           "stiffness=100:600", "--minimize", "energy_left", "-q", "--max-iter", "3"],
                          capture_output=True, env=dict(os.environ, PYTHONIOENCODING="ascii"),
                          cwd=ROOT, timeout=300)  # cwd: this checkout's package
    out = done.stdout.decode("ascii")
    assert "Traceback" not in done.stderr.decode("ascii", "replace")
    assert "energy_left = 349.486 uJ" in out
