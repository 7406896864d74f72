"""The command line: simulate, validate, components, plot; errors and exit status."""

import json
import os
import subprocess

import numpy as np
import sys
import textwrap
from pathlib import Path

import pytest

import cedecouple as cd
from cedecouple.cli.main import COMMANDS, main
from cedecouple.simulate.result import Result

EXAMPLES = Path(__file__).resolve().parents[1] / "models" / "examples"
PUSH = str(EXAMPLES / "robot_pushes_mass.yaml")
OSC = str(EXAMPLES / "oscillator.yaml")


def test_simulate_writes_json_csv_and_plot(tmp_path, capsys):
    out_json, out_csv, out_png = tmp_path / "r.json", tmp_path / "r.csv", tmp_path / "r.png"
    rc = main(["simulate", PUSH, "--set", "dead_time=10ms", "buffer_stiffness=3e3",
               "--json", str(out_json), "--csv", str(out_csv), "--plot", str(out_png)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "detection_time" in printed and "peak_push_force" in printed and " N\n" in printed
    data = json.loads(out_json.read_text())
    for key in ("metrics", "parameters", "solver", "events", "simulation", "units"):
        assert key in data
    assert data["parameters"]["dead_time"] == pytest.approx(0.01)
    assert data["parameters"]["robot.drive.dead_time"] == pytest.approx(0.01)   # bound, SI
    assert data["parameters"]["buffer_stiffness"] == 3000.0
    assert data["parameters"]["robot.arm.c"] == 2.19e5
    assert data["events"]["sensor.fired"] == data["metrics"]["detection_time"] > 0
    assert data["solver"]["integrator"] == "cvodes" and data["solver"]["nsteps"] > 0
    assert data["units"]["metrics"]["peak_push_force"] == "N"
    assert data["units"]["metrics"]["detection_time"] == "s"
    assert data["simulation"] == {"t_end": 0.6, "n_out": 601}
    result = Result.from_csv(out_csv)
    from cedecouple.compiler.compiled import model_digest  # the fingerprint, as the sidecar's
    assert data["model_digest"] == result.model_digest == model_digest(cd.load(PUSH).compile())
    # the output samples, and both sides of each crossing (the time repeated to 1e-12 s)
    crossings = data["solver"]["switches"] + sum(v is not None for v in data["events"].values())
    assert len(result.t) == 601 + 2 * crossings and "push_force" in result.names
    assert 1 + np.sum(np.diff(result.t) > 1e-9) == 601 + crossings  # each side pair: one time
    assert result.metrics["peak_push_force"] == pytest.approx(data["metrics"]["peak_push_force"])
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert not list(tmp_path.glob("*.tmp"))


def test_set_accepts_dotted_paths_and_units_and_overrides_the_end_time(tmp_path):
    out = tmp_path / "o.json"
    assert main(["simulate", OSC, "--set", "body.L=2 mm", "--set", "spring.s_rel0=0.001",
                 "--t-end", "500 ms", "--dt", "10ms", "--json", str(out), "-q"]) == 0
    data = json.loads(out.read_text())
    assert data["parameters"]["body.L"] == pytest.approx(0.002)
    assert data["parameters"]["spring.s_rel0"] == 0.001
    assert data["simulation"]["t_end"] == 0.5 and data["simulation"]["n_out"] == 51


def test_nan_metrics_are_written_as_null(tmp_path):
    model = tmp_path / "m.yaml"
    text = (EXAMPLES / "robot_pushes_mass.yaml").read_text().replace(
        "threshold: -0.0015", "threshold: -1.0")          # never fires
    model.write_text(text)
    (tmp_path / "robot.yaml").write_text((EXAMPLES / "robot.yaml").read_text())
    out = tmp_path / "o.json"
    assert main(["simulate", str(model), "--t-end", "0.1", "--json", str(out), "-q"]) == 0
    data = json.loads(out.read_text())
    assert data["events"]["sensor.fired"] is None
    assert data["metrics"]["detection_time"] is None
    assert data["metrics"]["peak_push_after_detection"] is None
    assert data["metrics"]["peak_push_force"] is not None


@pytest.mark.parametrize("args, fragment", [
    (["simulate", OSC, "--set", "stifness=3"], "no parameter 'stifness'. Did you mean 'stiffness'?"),
    (["simulate", OSC, "--set", "stiffness=3 m"], "'3 m' has dimension m (length), expected N/m"),
    (["simulate", OSC, "--set", "stiffness"], "expected NAME=VALUE"),
    (["simulate", OSC, "--set", "body.m=2"], "bound to an expression"),
    (["sensitivity", OSC, "--wrt", "body.m"], "(mass); differentiate with respect to those instead"),
    (["sweep", OSC, "--param", "body.m=1:2:2", "--out", "x.csv"], "(mass); sweep those instead"),
    (["optimize", OSC, "--vary", "body.m=1:2", "--minimize", "final_position"], "(mass); vary those"),
    (["simulate", OSC, "--t-end", "1 m"], "expected s (time)"),
    (["simulate", "missing.yaml"], "missing.yaml: no such file"),
    (["validate", "missing.yaml"], "no such file"),
    (["plot", "missing.csv", "-o", "x.png"], "no such file"),
    (["components", "Mas"], "Did you mean 'Mass'?"),
])
def test_errors_go_to_stderr_with_a_nonzero_status(args, fragment, capsys):
    assert main(args) == 1
    err = capsys.readouterr().err
    assert err.startswith("cedecouple: error: ") and fragment in err
    assert "Traceback" not in err


def test_an_error_in_the_file_names_file_and_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("components:\n  body: {type: Mas}\n")
    assert main(["validate", str(bad)]) == 1
    err = capsys.readouterr().err
    assert f"{os.path.normpath(str(bad))}:2: components.body.type: unknown component type 'Mas'" in err


def test_a_well_posedness_error_is_reported_at_its_component(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(textwrap.dedent("""\
        components:
          wall: {type: Fixed}
          body: {type: Mass}
          pin: {type: Fixed}
        connections:
          - [wall.flange, body.flange_a]
          - [body.flange_b, pin.flange]
        """))
    assert main(["validate", str(bad)]) == 1
    err = capsys.readouterr().err
    # the compiler's message, at the YAML line of the first component it names
    assert err.startswith(f"cedecouple: error: {os.path.normpath(str(bad))}:")
    assert ": components." in err


def test_validate_prints_a_summary(capsys):
    assert main(["validate", PUSH, "--parameters"]) == 0
    out = capsys.readouterr().out
    assert "OK" in out and "sensor.fired" in out and "dead_time" in out and "N/m" in out
    assert main(["validate", str(EXAMPLES / "robot.yaml"), "--no-compile"]) == 0
    assert "ports: flange, trigger" in capsys.readouterr().out


def test_validate_without_compiling_lists_the_options_and_refuses_parameters(capsys):
    """--options and --parameters with --no-compile used to print nothing of them, exit 0."""
    effector = str(EXAMPLES.parent / "effectors" / "hydraulic.yaml")
    assert main(["validate", effector, "--no-compile", "--options"]) == 0
    assert "gas.absolute             false" in capsys.readouterr().out
    assert main(["validate", effector, "--no-compile", "--parameters"]) == 1
    assert "--parameters lists the compiled model's parameters: drop --no-compile" in capsys.readouterr().err


def test_components_lists_the_library(capsys):
    assert main(["components"]) == 0
    out = capsys.readouterr().out
    assert "Mass: " in out and "param  m = 1 [kg]" in out and "TrapezoidalDrive" in out
    assert main(["components", "Spring", "--markdown"]) == 0
    md = capsys.readouterr().out
    assert md.startswith("### Spring") and "| `c` | 1 | N/m |" in md


def test_components_shows_a_parameter_of_any_dimension_as_any(capsys):
    """Constant.k and ThresholdSensor.threshold (declared unit="": any dimension) were
    listed as '[]' beside the '[1]' of a dimensionless parameter or signal, and as an empty
    cell in the Markdown reference."""
    assert main(["components", "Constant", "ThresholdSensor", "Brake"]) == 0
    out = capsys.readouterr().out
    assert "param  k = 0 [any]  value of the signal" in out
    assert "param  threshold = 0 [any]  threshold" in out and "[]" not in out
    assert "param  mu = 0.5 [1] (>= 0)  friction coefficient" in out  # dimensionless: [1]
    assert main(["components", "Constant", "--markdown"]) == 0
    assert "| `k` | 0 | any |  | value of the signal, in the unit of y (any dimension) |" in capsys.readouterr().out
    from cedecouple.library import Constant
    assert "k = 0 [any] value of the signal" in Constant.describe()


def test_plot_replots_a_saved_result(tmp_path, capsys):
    csv = tmp_path / "r.csv"
    assert main(["simulate", OSC, "--csv", str(csv), "-q"]) == 0
    png = tmp_path / "p.png"
    assert main(["plot", str(csv), "--y", "body.s", "body.v", "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert main(["plot", str(csv), "-o", str(tmp_path / "d.svg")]) == 0   # default: outputs
    assert (tmp_path / "d.svg").read_text().lstrip().startswith("<?xml")
    assert main(["plot", str(csv), "--y", "body.vv", "-o", str(png)]) == 1
    assert "Did you mean one of 'body.v'" in capsys.readouterr().err


def test_plot_y_takes_the_patterns_of_columns(tmp_path, capsys):
    """plot --y took names only ('body.*' was "no variable"), while simulate --columns took
    patterns; both now pick with the same code (match_names), and --y of simulate too."""
    csv, png = tmp_path / "r.csv", tmp_path / "p.png"
    assert main(["simulate", OSC, "--csv", str(csv), "--plot", str(tmp_path / "s.png"),
                 "--y", "body.?", "-q"]) == 0
    assert main(["plot", str(csv), "--y", "body.*", "wall_force", "-o", str(png)]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    fig = Result.from_csv(csv).plot(["body.?", "body.s"])   # each name once, in the order asked
    labels = [t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts()]
    assert sorted(labels) == ["body.a", "body.s", "body.v"]
    capsys.readouterr()
    assert main(["plot", str(csv), "--y", "bdy.*", "-o", str(png)]) == 1
    err = capsys.readouterr().err
    assert "--y bdy.*: the pattern matches no variable or output (patterns such as body.*" in err, err


def test_plot_of_a_file_that_holds_no_trajectory_says_what_to_plot(tmp_path, capsys):
    """The model itself, or the JSON of simulate/sensitivity, instead of a result CSV: one
    line naming the file and the command that writes what plot reads."""
    js, grad = tmp_path / "r.json", tmp_path / "g.json"
    assert main(["simulate", OSC, "--t-end", "0.1", "--json", str(js), "-q"]) == 0
    assert main(["sensitivity", OSC, "--t-end", "0.1", "--wrt", "stiffness", "--json", str(grad), "-q"]) == 0
    capsys.readouterr()
    for path, words in [(OSC, "a model, not a result: simulate it with 'cedecouple simulate"),
                        (js, "written by 'simulate --json' or 'sensitivity --json'"),
                        (grad, "written by 'simulate --json' or 'sensitivity --json'")]:
        assert main(["plot", str(path), "-o", str(tmp_path / "p.png")]) == 1
        err = capsys.readouterr().err
        assert err.startswith(f"cedecouple: error: {path}: {words}"), err
        assert err.count("\n") == 1 and not (tmp_path / "p.png").exists()
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2,3\n")
    assert main(["plot", str(bad), "-o", str(tmp_path / "p.png")]) == 1
    err = capsys.readouterr().err
    assert err.count(str(bad)) == 1 and "not a result CSV" in err, err  # named once


def test_a_failed_write_keeps_the_earlier_file(tmp_path, capsys):
    png = tmp_path / "p.png"
    png.write_bytes(b"old")
    assert main(["simulate", OSC, "--t-end", "0.1", "--plot", str(png), "--y", "nothing", "-q"]) == 1
    assert png.read_bytes() == b"old"


@pytest.mark.parametrize("options, message", [
    (["--columns", "body.s"], "--columns picks what --csv writes: give --csv OUT.csv too"),
    (["--y", "body.s"], "--y picks what --plot draws: give --plot OUT.png too"),
    (["--csv", "{tmp}/r.csv", "--columns", "bdy.*"], "--columns bdy.*: the pattern matches no variable or "
     "output (patterns such as body.*, damper.*"),
    (["--plot", "{tmp}/p.png", "--y", "body.vv"], "Did you mean one of 'body.v'"),
])
def test_simulate_output_options_are_checked_before_the_run(tmp_path, capsys, monkeypatch, options, message):
    """--columns without --csv and --y without --plot used to be ignored, and a misspelt
    name was found only after the simulation; now nothing runs and nothing is written."""
    import cedecouple.model as model_module
    def no_run(*args, **kwargs):
        raise AssertionError("simulated before checking the options")
    monkeypatch.setattr(model_module.Model, "simulate", no_run)
    assert main(["simulate", OSC, *[o.format(tmp=tmp_path) for o in options]]) == 1
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_simulate_columns_take_time_names_and_patterns(tmp_path):
    csv = tmp_path / "r.csv"
    assert main(["simulate", OSC, "--csv", str(csv), "--columns", "time", "body.*", "-q"]) == 0
    header = csv.read_text().splitlines()[0].split(",")
    assert header[0] == "time" and "body.s" in header and all(h.startswith("body.") for h in header[1:])


@pytest.mark.parametrize("command", [[]] + [[c] for c in COMMANDS])
def test_every_command_has_help(command, capsys):
    assert main(command + ["--help"]) == 0
    assert "usage: cedecouple" in capsys.readouterr().out


def test_usage_errors_exit_with_status_2(capsys):
    assert main(["simulate"]) == 2
    assert main(["frobnicate"]) == 2
    assert main([]) == 2


def test_the_console_command_runs_in_a_subprocess(tmp_path):
    out = tmp_path / "o.json"
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, "-m", "cedecouple", "simulate", OSC, "--t-end", "0.2",
                           "--json", str(out)], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "peak_wall_force" in done.stdout
    assert json.loads(out.read_text())["metrics"]["peak_wall_force"] > 0
    bad = subprocess.run([sys.executable, "-m", "cedecouple", "validate", str(tmp_path / "no.yaml")],
                         capture_output=True, text=True, env=env, timeout=120)
    assert bad.returncode == 1 and "no such file" in bad.stderr and "Traceback" not in bad.stderr


def test_a_subsystem_file_says_it_exposes_ports(capsys):
    """models/effectors/hydraulic.yaml is an effector for a robot to carry: validate lists
    its ports, and a run of it on its own (its mount free, the integration failing at
    once) says that the ports are open."""
    path = str(Path(__file__).resolve().parents[1] / "models/effectors/hydraulic.yaml")
    assert main(["validate", path]) == 0
    assert "ports: mount, tool, detect (for a system that includes this one" in capsys.readouterr().out
    assert main(["simulate", path, "--t-end", "0.05", "-q"]) == 1
    err = capsys.readouterr().err
    assert "integration failed" in err and "exposes mount, tool, detect" in err
    # SUNDIALS says why once, for the run: not again for each call of the bisection
    # that finds how far it got (there were 9 such lines)
    assert err.count("the corrector convergence failed") <= 1


def test_validate_of_a_subsystem_file_points_at_no_compile(capsys):
    """A file meant as a subsystem (models/examples/robot.yaml: its drive's trigger is
    exposed, open on its own) fails to compile; the error says how to check it alone."""
    robot = str(EXAMPLES / "robot.yaml")
    assert main(["validate", robot]) == 1
    err = capsys.readouterr().err
    assert "port 'drive.trigger' is not connected" in err
    assert f"'cedecouple validate --no-compile {robot}' checks a subsystem's file" in err
    assert main(["validate", "--no-compile", robot]) == 0
    assert main(["validate", OSC]) == 0  # a whole system: validated as before
