"""The command line as a user types it: options before or after FILE, and one list
syntax everywhere (``--x a b``, ``--x a,b``, ``--x a --x b``). The words go through
:func:`cedecouple.cli.main.main` in this process (a real subprocess is
``test_cli_commands.test_the_console_command_runs_in_a_subprocess``)."""

import contextlib
import io
import json
import types
from pathlib import Path

import pytest

from cedecouple.cli.main import main

EXAMPLES = Path(__file__).resolve().parents[1] / "models" / "examples"
PUSH = EXAMPLES / "robot_pushes_mass.yaml"


def cli(*args):
    """``cedecouple ARGS``: its exit status, stdout and stderr."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main([str(a) for a in args])
    return types.SimpleNamespace(returncode=status, stdout=out.getvalue(), stderr=err.getvalue())


def test_options_may_come_before_the_file(tmp_path):
    before, after = tmp_path / "before.json", tmp_path / "after.json"
    a = cli("simulate", "--set", "dead_time=10ms", "buffer_stiffness=3e3", PUSH, "--json", before, "-q")
    b = cli("simulate", PUSH, "--set", "dead_time=10ms,buffer_stiffness=3 kN/m", "--json", after, "-q")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    ja, jb = json.loads(before.read_text()), json.loads(after.read_text())
    assert ja["set"] == jb["set"] == {"dead_time": 0.01, "buffer_stiffness": 3000.0}
    assert ja["metrics"] == jb["metrics"]


def test_every_list_option_takes_both_forms(tmp_path):
    spaced = cli("sensitivity", "--wrt", "dead_time", "buffer_stiffness", "--metric", "peak_push_force",
                 "detection_time", PUSH, "--json", tmp_path / "a.json", "-q")
    commas = cli("sensitivity", PUSH, "--wrt", "dead_time,buffer_stiffness",
                 "--metric", "peak_push_force,detection_time", "--json", tmp_path / "b.json", "-q")
    repeated = cli("sensitivity", PUSH, "--wrt", "dead_time", "--wrt", "buffer_stiffness",
                   "--metric", "peak_push_force", "--metric", "detection_time",
                   "--json", tmp_path / "c.json", "-q")
    for done in (spaced, commas, repeated):
        assert done.returncode == 0, done.stderr
    a, b, c = (json.loads((tmp_path / f"{k}.json").read_text()) for k in "abc")
    assert set(a["gradient"]) == {"peak_push_force", "detection_time"}
    assert set(a["gradient"]["peak_push_force"]) == {"dead_time", "buffer_stiffness"}
    assert a["gradient"] == b["gradient"] == c["gradient"]


def test_plot_takes_its_csv_after_the_names(tmp_path):
    csv = tmp_path / "r.csv"
    assert cli("simulate", PUSH, "--csv", csv, "--columns", "push_force", "load.*", "-q").returncode == 0
    done = cli("plot", "--y", "push_force", "load.v", csv, "-o", tmp_path / "p.png")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("args, message", [
    (["simulate", "--set", "dead_time=10ms"], "the following arguments are required: FILE"),
    (["simulate", PUSH, "other.yaml"], "unrecognized arguments: other.yaml"),
    (["simulate", PUSH, "--set", "dead_time"], "--set 'dead_time': expected NAME=VALUE"),
])
def test_a_misplaced_or_missing_file_is_a_usage_error(args, message):
    done = cli(*args)
    assert done.returncode in (1, 2) and message in done.stderr and "Traceback" not in done.stderr


@pytest.mark.parametrize("words", [["--set", "dead_time=10", "ms"], ["--set", "buffer_stiffness=2", "kN/m"]])
def test_a_unit_after_a_space_is_named_as_a_unit(words):
    """'--set dead_time=10 ms' would be 10 s if 'ms' were dropped: a usage error that
    names the unit and says to write the quantity as one argument."""
    done = cli("simulate", PUSH, *words)
    unit = words[-1]
    assert done.returncode == 2, done.stderr
    assert f"unrecognized arguments: {unit} ('{unit}' is a unit: write a value and its unit as one argument" in done.stderr
    assert "is a unit" not in cli("simulate", PUSH, "other.yaml").stderr


def test_the_usage_line_shows_file_as_required():
    done = cli("simulate", "--help")
    assert done.returncode == 0
    usage = done.stdout.split("\n\n")[0]
    assert usage.rstrip().endswith(" FILE") and "[FILE]" not in usage
    assert "FILE [FILE ...]" in cli("optimize", "--help").stdout


def test_sweep_params_split_at_names_and_a_list_of_values_is_refused_by_name(tmp_path):
    """``--param a=..,b=..`` is two ranges; ``--param dead_time=10ms,70ms`` (the --each
    syntax) is one parameter given a list, refused with the range that says it, not read
    as 'dead_time=10ms' and a stray '70ms'."""
    two = cli("sweep", PUSH, "--param", "dead_time=10ms:70ms:2,buffer_stiffness=2e3:3e3:2",
              "--metric", "peak_push_force", "--out", tmp_path / "s.csv", "--no-progress")
    assert two.returncode == 0, two.stderr
    assert len((tmp_path / "s.csv").read_text().splitlines()) == 1 + 4
    listed = cli("sweep", PUSH, "--param", "dead_time=10ms,70ms", "--metric", "peak_push_force",
                 "--out", tmp_path / "l.csv")
    assert listed.returncode == 1 and "Traceback" not in listed.stderr
    assert ("'dead_time=10ms,70ms': a sweep takes a range, not a list of values" in listed.stderr
            and "'dead_time=10ms:70ms:2'" in listed.stderr), listed.stderr
    mixed = cli("sweep", PUSH, "--param", "buffer_stiffness=2,3e3N/m", "--metric", "peak_push_force",
                "--out", tmp_path / "m.csv")  # '2:3e3N/m:2' would read 2 as 2 N/m: not offered
    assert mixed.returncode == 1 and "not a list" in mixed.stderr and ":2'" not in mixed.stderr


def test_a_value_with_a_unit_per_something_is_an_item_not_the_file(tmp_path):
    """``--set dead_time=10ms buffer_stiffness=3kN/m``: the second item holds a '/', and
    was taken for the FILE ('unrecognized arguments'); it is an item wherever FILE stands."""
    after, before = tmp_path / "after.json", tmp_path / "before.json"
    a = cli("simulate", PUSH, "--set", "dead_time=10ms", "buffer_stiffness=3kN/m", "--json", after, "-q")
    b = cli("simulate", "--set", "dead_time=10ms", "buffer_stiffness=3 kN/m", PUSH, "--json", before, "-q")
    assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
    ja, jb = json.loads(after.read_text()), json.loads(before.read_text())
    assert ja["set"] == jb["set"] == {"dead_time": 0.01, "buffer_stiffness": 3000.0}
    assert ja["metrics"] == jb["metrics"]
    plain = tmp_path / "models" / "oscillator"  # a path without a suffix is still the FILE
    plain.parent.mkdir()
    plain.write_text((EXAMPLES / "oscillator.yaml").read_text())
    c = cli("simulate", "--set", "stiffness=0.5kN/m", plain, "--json", tmp_path / "c.json", "-q")
    assert c.returncode == 0, c.stderr
    assert json.loads((tmp_path / "c.json").read_text())["set"] == {"stiffness": 500.0}


def test_a_constraint_bound_per_something_is_an_item_not_the_file():
    """``--subject-to "max_stroke <= 0.02" "object_final_velocity <= 10 m/s"``: the second
    constraint holds a '/' and was taken for a FILE ('no such file')."""
    from cedecouple.cli.common import place_files
    from cedecouple.cli.main import build_parser
    for words in (["--subject-to", "max_stroke <= 0.02", "object_final_velocity <= 10 m/s", str(PUSH)],
                  [str(PUSH), "--subject-to", "max_stroke <= 0.02", "object_final_velocity <= 10 m/s"]):
        args = build_parser().parse_args(["optimize", "--vary", "dead_time=10ms:70ms",
                                          "--minimize", "peak_push_force", *words])
        place_files(args)
        assert args.constraints == ["max_stroke <= 0.02", "object_final_velocity <= 10 m/s"]
        assert args.files == [str(PUSH)]
    args = build_parser().parse_args(["optimize", "--each", "v=1m/s", "2m/s", str(PUSH), "--vary",
                                      "dead_time=10ms:70ms", "--minimize", "peak_push_force"])
    place_files(args)
    assert args.each == ["v=1m/s", "2m/s"] and args.files == [str(PUSH)]
