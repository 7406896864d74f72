"""What the plots show: the stroke of the paper's end-effectors, the parameters a run
set in the title, the paper reproduction's figures and table in the paper's order."""

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import cedecouple as cd

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper"


def _svg_texts(path: Path) -> list[str]:
    """The texts of a matplotlib SVG (each drawn text is preceded by a comment holding it)."""
    return re.findall(r"<!-- (.*?) -->", path.read_text())


def test_simulate_plot_has_a_stroke_panel_and_the_set_values_in_its_title(tmp_path):
    out = tmp_path / "h.svg"
    env = dict(os.environ, MPLBACKEND="Agg")
    done = subprocess.run([sys.executable, "-m", "cedecouple", "simulate",
                           str(PAPER / "hydraulic_small_object.yaml"), "--set", "dead_time=10ms",
                           "orifice_radius=6 mm", "--plot", str(out), "-q"],
                          capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr
    texts = _svg_texts(out)
    assert "hydraulic_small_object (dead_time = 10 ms, orifice_radius = 6 mm)" in texts
    assert "stroke" in texts and "length [m]" in texts
    assert "force [N]" in texts and "velocity [m/s]" in texts and "pressure [Pa]" in texts
    assert any(t.startswith("event effector.sensor.fired (") for t in texts)


@pytest.mark.parametrize("name", ["hydraulic_small_object", "bistable_small_object",
                                  "hydraulic_fixed_obstacle", "bistable_fixed_obstacle"])
def test_every_paper_model_plots_its_stroke_by_default(name):
    model = cd.load(PAPER / f"{name}.yaml").compile()
    assert model.units["stroke"] == "m"
    from cedecouple.simulate.plotting import default_plot_names
    assert "stroke" in default_plot_names(model.var_names, model.out_names, model.state_names)


def _reproduce_paper():
    spec = importlib.util.spec_from_file_location("reproduce_paper", ROOT / "examples" / "reproduce_paper.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_paper_table_follows_the_figures():
    rp = _reproduce_paper()

    class Run:  # only what table() reads
        def __init__(self, key):
            self.metrics = {"peak_push_force": float(len(key[0])) + key[1]}

    results = {(name, dt): Run((name, dt)) for name, dt, _ in rp.FIGURES.values()}
    rows = rp.table(results)
    assert [r["figures"] for r in rows] == ["4, 5", "6", "7", "8", "9", "10", "11", "12"]
    assert [(r["model"], r["dead_time_ms"]) for r in rows][:2] == [("hydraulic_small_object", 70),
                                                                   ("bistable_small_object", 70)]


def test_the_paper_figures_show_the_stroke_against_the_back_stop():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rp = _reproduce_paper()
    model = cd.load(PAPER / "hydraulic_small_object.yaml").compile()
    fig = rp.draw_figure(4, model.simulate(t_end=0.45, dt=2e-3))
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels[2].startswith("stroke [mm]")
    stop = [line for line in fig.axes[2].get_lines() if line.get_linestyle() == "--"
            and len(set(line.get_ydata())) == 1]
    assert any(abs(line.get_ydata()[0] - 23.0) < 1e-9 for line in stop)   # L = 23 mm
    plt.close(fig)


def test_a_csv_written_from_python_replots_with_its_units(tmp_path):
    # Result.units are filled from Python, kept beside the CSV, and used by 'cedecouple plot'
    r = cd.load(PAPER / "hydraulic_small_object.yaml").compile().simulate(t_end=0.4)
    assert r.units["push_force"] == "N" and r.units["gas_pressure"] == "Pa"
    csv = r.to_csv(tmp_path / "run.csv", columns=["push_force", "gas_pressure", "stroke"])
    out = tmp_path / "replot.svg"
    done = subprocess.run([sys.executable, "-m", "cedecouple", "plot", str(csv), "-o", str(out)],
                          capture_output=True, text=True, env=dict(os.environ, MPLBACKEND="Agg"), timeout=300)
    assert done.returncode == 0, done.stderr
    texts = _svg_texts(out)
    assert {"force [N]", "pressure [Pa]", "length [m]"} <= set(texts) and "value" not in texts
