"""An optimisation saved and read back, and its plot: the iterations of every start."""

import json
from pathlib import Path

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.analysis.design_report import OptimizationResult
from cedecouple.cli.main import main
from cedecouple.errors import ResultFileError

OSC = str(Path(__file__).resolve().parent.parent / "models" / "examples" / "oscillator.yaml")


@pytest.fixture(scope="module")
def two_starts(tmp_path_factory):
    out = tmp_path_factory.mktemp("opt") / "o.json"
    model = cd.load(OSC).compile()
    res = cd.optimize([model], vary={"stiffness": (100.0, 600.0), "mass": ("0.5 kg", "60 kg")},
                      minimize="final_position", subject_to=["peak_wall_force <= 5"],
                      starts=[{"stiffness": 400.0, "mass": 1.0}, {"stiffness": 130.0, "mass": 1.0}],
                      max_iter=15, progress=False, out=out)
    return res, out


def test_a_written_result_reads_back_equal(two_starts):
    res, out = two_starts
    back = OptimizationResult.read(out)
    assert back.to_dict() == json.loads(out.read_text()) == json.loads(json.dumps(res.to_dict()))
    assert back.success == res.success and back.minimize == "final_position"
    assert "start" in back.report() and back.report() == res.report()


def test_the_plot_draws_every_iterate_of_every_start(two_starts):
    res, _ = two_starts
    fig = res.plot()
    objective, violation, stiffness, mass = fig.axes
    drawn = [line for line in objective.lines if line.get_linestyle() == "-"]
    assert len(drawn) == 2  # one line per start, then its feasible iterates as dots
    for line, row in zip(drawn, res.starts):
        assert list(line.get_ydata()) == [h["objective"] for h in row["history"]]
        assert line.get_linewidth() == (2.0 if row["chosen"] else 0.9)
    chosen = next(row for row in res.starts if row["chosen"])
    k_line = [line for line in stiffness.lines if line.get_linewidth() == 2.0][0]
    assert list(k_line.get_ydata()) == [h["design"]["stiffness"] for h in chosen["history"]]
    floor = min(min(line.get_ydata()) for line in violation.lines if len(line.get_ydata()) > 1)
    assert violation.get_yscale() == "log" and floor >= 1e-12
    assert mass.get_yscale() == "log" and stiffness.get_yscale() == "linear"  # 120x: log-scaled
    bounds = sorted({line.get_ydata()[0] for line in stiffness.lines if line.get_linestyle() == "--"})
    assert bounds == [100.0, 600.0]
    assert "objective [m]" == objective.get_ylabel() and "stiffness [N/m]" == stiffness.get_ylabel()


def test_a_short_optimisation_is_plotted_at_whole_iterations(two_starts, tmp_path):
    """Three iterations drawn: the iteration axis is ticked at 0, 1, 2, not 0.25, 0.5."""
    _, out = two_starts
    data = json.loads(out.read_text())
    for row in data["starts"]:
        row["history"] = row["history"][:3]
    data["history"] = data["history"][:3]
    short = tmp_path / "short.json"
    short.write_text(json.dumps(data))
    fig = OptimizationResult.read(short).plot()
    fig.canvas.draw()
    axis = fig.axes[-1]
    lo, hi = axis.get_xlim()
    ticks = [t for t in axis.get_xticks() if lo <= t <= hi]
    assert len(ticks) >= 2 and all(float(t).is_integer() for t in ticks)


def test_command_line_plots_a_saved_optimisation(two_starts, tmp_path, capsys):
    _, out = two_starts
    png = tmp_path / "o.png"
    assert main(["plot", str(out), "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = tmp_path / "not_an_optimum.json"
    bad.write_text(json.dumps({"values": {"a": 1}}))
    assert main(["plot", str(bad), "-o", str(png)]) == 1
    err = capsys.readouterr().err
    assert str(bad) in err and "not an optimisation result" in err and "'status'" in err
    with pytest.raises(ResultFileError, match="not readable"):
        OptimizationResult.read(tmp_path / "missing.json")


def test_optimize_command_writes_its_plot(tmp_path):
    png = tmp_path / "path.png"
    assert main(["optimize", OSC, "--vary", "stiffness=100:600", "--minimize", "final_position",
                 "--plot", str(png), "-q"]) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
