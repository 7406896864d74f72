"""Sweeps: every point equals an individual simulate; failures isolated; resume."""

import csv

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.library import Damper, Fixed, Mass, Spring
from cedecouple.analysis.sweep import grid_points, parse_range, sweep

from conftest import value_of


SPECS = {"x_end": {"final": "mass.s"}, "x_max": {"max": "mass.s"}}
OPTS = dict(t_end=0.5, n_out=201, rtol=1e-9, atol=1e-11)


@pytest.fixture(scope="module")
def model():
    s = cd.System("osc")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=100.0))
    s.add("damper", Damper(d=1.0))
    s.add("mass", Mass(m=1.0, v0=1.0))
    for a, b in [("wall.flange", "spring.flange_a"), ("wall.flange", "damper.flange_a"),
                 ("spring.flange_b", "mass.flange_a"), ("damper.flange_b", "mass.flange_a")]:
        s.connect(a, b)
    return s.compile()


def test_parse_range_and_grid():
    name, v = parse_range("spring.c=1:100:3:log")
    assert name == "spring.c" and np.allclose(v, [1, 10, 100])
    assert np.allclose(parse_range("a=0:1:5")[1], [0, 0.25, 0.5, 0.75, 1])
    pts = grid_points({"a": [1, 2], "b": [3, 4, 5]})
    assert len(pts) == 6 and pts[0] == {"a": 1.0, "b": 3.0} and pts[-1] == {"a": 2.0, "b": 5.0}
    with pytest.raises(cd.ParameterError, match="NAME=START:STOP:N"):
        parse_range("a=1:2")


@pytest.mark.parametrize("backend,workers", [("serial", 1), ("process", 2), ("thread", 2)])
def test_every_point_equals_an_individual_simulation(model, backend, workers, tmp_path):
    grid = {"spring.c": [50.0, 100.0, 200.0], "damper.d": [0.5, 2.0]}
    res = sweep(model, grid=grid, metrics=SPECS, workers=workers, backend=backend,
                out=tmp_path / "s.csv", progress=False, **OPTS)
    assert len(res) == 6 and not res.failed
    for row in res.rows:
        r = model.simulate(params={"spring.c": row["spring.c"], "damper.d": row["damper.d"]}, **OPTS)
        for name, spec in SPECS.items():
            assert row[name] == pytest.approx(value_of(r, spec), rel=1e-12, abs=1e-15)
    # the CSV holds the same rows, written as they finished
    with open(tmp_path / "s.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and set(rows[0]) == {"index", "spring.c", "damper.d", "x_end", "x_max", "error"}
    assert res.array("x_max").shape == (3, 2)


def test_a_failing_point_is_isolated(model, tmp_path):
    pts = [{"mass.m": 1.0}, {"mass.m": -1.0}, {"mass.m": 2.0}]  # a negative mass is refused
    res = sweep(model, points=pts, metrics=SPECS, out=tmp_path / "f.csv", progress=False, **OPTS)
    assert len(res) == 3 and len(res.failed) == 1
    bad = res.failed[0]
    assert bad["index"] == 1 and "mass.m" in bad["error"] and np.isnan(bad["x_end"])
    assert np.isfinite(res.rows[0]["x_end"]) and np.isfinite(res.rows[2]["x_end"])


def test_resume_computes_only_missing_points(model, tmp_path):
    grid = {"spring.c": [50.0, 100.0, 150.0, 200.0]}
    path = tmp_path / "r.csv"
    full = model.sweep(grid=grid, metrics=SPECS, out=path, progress=False, **OPTS)
    # simulate an interruption: keep the header and two rows, plus a torn line
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:3]) + "\n2,15")
    again = sweep(model, grid=grid, metrics=SPECS, out=path, resume=True, progress=False, **OPTS)
    assert again.computed == 2
    assert [r["index"] for r in again.rows] == [0, 1, 2, 3]
    for a, b in zip(full.rows, again.rows):
        assert a["x_end"] == pytest.approx(b["x_end"], rel=1e-12)


def test_sweep_errors_name_the_offender(model):
    with pytest.raises(cd.ParameterError, match="spring.cc"):
        sweep(model, grid={"spring.cc": [1.0]}, metrics=SPECS, progress=False, **OPTS)
    with pytest.raises(cd.ParameterError, match="backend"):
        sweep(model, grid={"spring.c": [1.0]}, metrics=SPECS, backend="gpu", progress=False, **OPTS)


@pytest.mark.parametrize("options, words", [
    (dict(OPTS, t_ed=0.5), "no option 't_ed'. Did you mean one of 't_end'"),
    (dict(OPTS, rtol=0.5), "MAX_RTOL"),
    (dict(OPTS, t_end=-1.0), "t_end must be a positive"),
    (dict(OPTS, workers=-1), "workers must be a whole number >= 1"),
    (dict(OPTS, workers=1.5), "workers must be a whole number >= 1"),
])
def test_bad_settings_are_refused_before_any_point_runs(model, tmp_path, options, words):
    # they used to make every point a failed row (a CSV of failures) or a bare TypeError
    out = tmp_path / "bad.csv"
    with pytest.raises(cd.ParameterError) as err:
        sweep(model, grid={"spring.c": [50.0, 100.0]}, metrics=SPECS, out=out, progress=False,
              **options)
    assert words in str(err.value) and not out.exists()


@pytest.mark.parametrize("kwargs, words", [
    (dict(grid={"spring.c": [[50.0, 100.0], [150.0, 200.0]]}), "grid 'spring.c' must be one list"),
    (dict(grid={"spring.c": [50.0, [1.0, 2.0]]}), "parameter 'spring.c': expected a number"),
    (dict(points={"spring.c": 50.0}), "points must be a list of {name: value}"),
    (dict(points=[{"spring.c": None}]), "parameter 'spring.c': expected a number"),
    (dict(grid={"spring.c": [50.0], "damper.d": []}), "grid 'damper.d' has no values"),
    (dict(grid={"spring.c": "50:100"}), "write NAME=START:STOP:N"),
    (dict(points=[]), "no points (points=[] is empty)"),
])
def test_malformed_grids_and_points_name_the_parameter(model, kwargs, words):
    with pytest.raises(cd.ParameterError) as err:
        sweep(model, metrics=SPECS, progress=False, **kwargs, **OPTS)
    assert words in str(err.value)


def test_wrt_as_one_name_is_that_parameter(model):
    res = sweep(model, grid={"spring.c": [50.0]}, metrics=SPECS, wrt="spring.c", progress=False, **OPTS)
    assert "d(x_end)/d(spring.c)" in res.metrics and not res.failed


def test_heat_map_and_line_plot(model, tmp_path):
    res = sweep(model, grid={"spring.c": [50.0, 100.0], "damper.d": [0.5, 1.0, 2.0]}, metrics=SPECS,
                progress=False, **OPTS)
    res.plot("x_max", tmp_path / "heat.png")
    line = sweep(model, grid={"spring.c": [50.0, 100.0, 200.0]}, metrics=SPECS, progress=False, **OPTS)
    line.plot("x_max", tmp_path / "line.png")
    assert (tmp_path / "heat.png").stat().st_size > 1000 and (tmp_path / "line.png").stat().st_size > 1000


def test_dask_local_cluster_equals_the_threaded_sweep(tmp_path):
    pytest.importorskip("distributed")
    from pathlib import Path
    model = cd.load(Path(__file__).resolve().parent.parent / "models" / "examples" / "oscillator.yaml").compile()
    grid = {"stiffness": [200.0, 400.0, 800.0], "mass": [0.5, 1.0]}
    opts = dict(t_end=0.5, n_out=201, rtol=1e-9, atol=1e-11)
    threaded = model.sweep(grid=grid, metrics=["peak_wall_force", "final_position"], workers=2,
                           backend="thread", progress=False, **opts)
    dask = model.sweep(grid=grid, metrics=["peak_wall_force", "final_position"], scheduler="local",
                       out=tmp_path / "dask.csv", progress=False, **opts)
    assert len(dask) == len(threaded) == 6 and not dask.failed
    for a, b in zip(threaded.rows, dask.rows):
        assert a["index"] == b["index"]
        for k in ("peak_wall_force", "final_position"):
            assert a[k] == pytest.approx(b[k], rel=1e-12, abs=1e-15)
    # ad-hoc metric specs reach the workers too (regression: only names were sent)
    adhoc = model.sweep(grid={"stiffness": [300.0]}, metrics={"v_end": {"final": "body.v"}},
                        scheduler="local", progress=False, **opts)
    r = model.simulate(params={"stiffness": 300.0}, **opts)
    assert adhoc.rows[0]["v_end"] == pytest.approx(r["body.v"][-1], rel=1e-12)


def test_a_dask_sweep_runs_the_model_it_was_given():
    """The Dask workers compile the model from its file: a system changed after it was
    loaded (released from 20 mm, not the file's 10 mm) came out as the file's, silently
    (peak wall force 0.744 N instead of 1.488 N at 100 N/m); it is refused, naming the
    backends that run it. A model compiled with options (max_linear_block=0) is compiled
    the same on the workers: the rows of the serial sweep."""
    pytest.importorskip("distributed")
    from pathlib import Path
    from cedecouple.errors import ParameterError
    path = Path(__file__).resolve().parent.parent / "models" / "examples" / "oscillator.yaml"
    kw = dict(grid={"stiffness": [100.0, 400.0]}, metrics=["peak_wall_force", "lowest_position"],
              progress=False, t_end=0.5, n_out=201, rtol=1e-9, atol=1e-11)
    system = cd.load(path)
    system.parameter_values["release"] = 0.02
    changed = system.compile()
    assert changed.sweep(backend="serial", **kw).rows[0]["peak_wall_force"] == pytest.approx(1.48816, rel=1e-4)
    with pytest.raises(ParameterError, match="differs from the one given to sweep.*process or thread"):
        changed.sweep(scheduler="local", **kw)
    blocks = cd.load(path).compile(max_linear_block=0)
    serial, dask = blocks.sweep(backend="serial", **kw), blocks.sweep(scheduler="local", **kw)
    for a, b in zip(serial.rows, dask.rows):  # numbers only: pytest 9.2's approx refuses a str
        assert a.keys() == b.keys() and a["error"] == b["error"] == ""
        assert [a[k] for k in a if k != "error"] == pytest.approx(
            [b[k] for k in b if k != "error"], rel=1e-12, abs=1e-15)


def test_a_dask_worker_kept_running_compiles_a_file_edited_since(tmp_path, monkeypatch):
    """A worker of a cluster that outlives a sweep kept the model it compiled first: after
    the file was edited (release 10 mm -> 20 mm) and loaded again, the next sweep's model
    was refused as 'changed after it was loaded' though it is the file's. Run in this
    process (the task itself, its cache emptied): the edited file's peak wall force is
    twice the first (linear in the release), each the model's own run."""
    from pathlib import Path
    from cedecouple.analysis import sweep as sweep_module
    from cedecouple.analysis.metrics import resolve_metrics
    from cedecouple.analysis.sweepfile import model_digest
    monkeypatch.setattr(sweep_module, "_WORKER", {})
    path = tmp_path / "osc.yaml"
    text = (Path(__file__).resolve().parent.parent / "models" / "examples" / "oscillator.yaml").read_text()
    run = dict(t_end=0.5, n_out=201, rtol=1e-9, atol=1e-11)
    peaks = []
    for release in ("10 mm", "20 mm"):
        path.write_text(text.replace("release: {value: 10 mm", f"release: {{value: {release}"))
        model = cd.load(path).compile()
        specs = resolve_metrics(model, ["peak_wall_force"])
        recipe = (model.flat.builder, dict(model.compile_options), model_digest(model))
        _, out = sweep_module._dask_task(recipe, 0, {"stiffness": 100.0}, specs, run)
        assert out["error"] == ""
        expected = model.simulate(params={"stiffness": 100.0}, **run).metrics["peak_wall_force"]
        assert out["metrics"]["peak_wall_force"] == pytest.approx(expected, rel=1e-12)
        peaks.append(expected)
    assert peaks[1] == pytest.approx(2 * peaks[0], rel=1e-7)  # two runs at rtol 1e-9


def test_a_dask_sweep_of_a_model_whose_inputs_follow_signals_is_refused(tmp_path):
    """The Dask workers compile the model from its file: signals bound by with_inputs
    would be lost (the driven end-effector's peak mount force came out 1e-13 N instead of
    12.4 N, its mount standing still); refused before any cluster starts, naming them."""
    from pathlib import Path
    import casadi as ca
    from cedecouple.errors import ParameterError
    path = Path(__file__).resolve().parent.parent / "models" / "examples" / "hydraulic_effector_driven.yaml"
    driven = cd.load(path).compile().with_inputs(
        {"mount_s": lambda t: 0.01 * ca.sin(7 * t), "mount_v": lambda t: 0.07 * ca.cos(7 * t)})
    with pytest.raises(ParameterError, match="mount_s, mount_v.*process or thread backend"):
        driven.sweep(grid={"orifice_radius": [0.004, 0.008]}, metrics={"f": {"max": "flange_force"}},
                     scheduler="local", progress=False, t_end=0.1, out=tmp_path / "s.csv")
    assert not (tmp_path / "s.csv").exists()
