"""The command line's outputs as a script sees them: what an interrupted command says it
wrote, JSON on stdout (``--json -``), progress on a terminal only, devices as outputs."""

import json
from pathlib import Path

from cedecouple.cli.main import main
from cedecouple.simulate.result import Result

OSC = str(Path(__file__).resolve().parents[1] / "models" / "examples" / "oscillator.yaml")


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
