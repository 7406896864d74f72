"""Results as files and figures: a plain CSV that pandas and NumPy read as they are, its
metadata beside it, chosen columns, the earlier format still read; Result.plot."""

import json
from pathlib import Path

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.simulate.result import metadata_path

MODELS = Path(__file__).resolve().parents[1] / "models"
PUSH = MODELS / "examples" / "robot_pushes_mass.yaml"


@pytest.fixture(scope="module")
def run():
    """robot_pushes_mass, the sensor firing at ~28 ms: event-time signals are 1e30 before."""
    return cd.load(PUSH).compile().simulate(params={"dead_time": "10 ms"})


def test_the_csv_is_read_by_plain_pandas_and_numpy(run, tmp_path):
    pd = pytest.importorskip("pandas")
    path = run.to_csv(tmp_path / "r.csv")
    table = pd.read_csv(path)                                # no comment=, no skiprows=
    assert list(table.columns) == ["time"] + run.names
    np.testing.assert_array_equal(table["time"].to_numpy(), run.t)
    np.testing.assert_array_equal(table["load.v"].to_numpy(), run["load.v"])  # 17 digits: exact
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    assert data.shape == (len(run.t), len(run.names) + 1)
    named = np.genfromtxt(path, delimiter=",", names=True, deletechars="")
    np.testing.assert_array_equal(named["push_force"], run["push_force"])


def test_an_event_that_has_not_fired_is_nan_in_the_csv(run, tmp_path):
    pd = pytest.importorskip("pandas")
    te = run.events["sensor.fired"]
    assert te is not None and 0.01 < te < 0.5
    held = [n for n in run.names if np.any(run[n] >= 1e30)]   # the signals carrying the event time
    assert "sensor.fired_at.u" in held
    table = pd.read_csv(run.to_csv(tmp_path / "r.csv"))
    column = table["sensor.fired_at.u"].to_numpy()
    before = run["sensor.fired_at.u"] >= 1e30
    assert np.all(np.isnan(column[before])) and before.sum() > 10
    np.testing.assert_array_equal(column[~before], te)
    assert float(np.nanmax(table.drop(columns="time").to_numpy())) < 1e29


def test_infinities_and_large_values_read_back_bitwise(tmp_path):
    """Only the exact not-fired time 1e30 is written as NaN: +inf and values above 1e30
    (a quantity that blew up) used to read back as NaN too."""
    values = {"x": [1.0, np.inf, -np.inf, np.nan], "big": [2e30, 1e300, -1e30, 1.7976931348623157e308],
              "held": [1e30, 1e30, 0.5, 0.5]}
    r = cd.Result([0.0, 0.25, 0.5, 1.0], values)
    back = cd.Result.read(r.to_csv(tmp_path / "r.csv"))
    np.testing.assert_array_equal(back["x"], values["x"])
    np.testing.assert_array_equal(back["big"], values["big"])
    np.testing.assert_array_equal(back["held"], [np.nan, np.nan, 0.5, 0.5])


def test_the_metadata_sits_beside_the_table_and_round_trips(run, tmp_path):
    path = run.to_csv(tmp_path / "r.csv")
    side = metadata_path(path)
    assert side.name == "r.csv-metadata.json"
    meta = json.loads(side.read_text())
    assert meta["model"] == "robot_pushes_mass" and meta["overrides"] == {"dead_time": 0.01}
    assert meta["columns"][0] == "time" and meta["events"]["sensor.fired"] == run.events["sensor.fired"]
    back = cd.Result.from_csv(path)
    assert back.metrics == run.metrics and back.events == run.events
    assert back.parameters == run.parameters and back.overrides == run.overrides
    assert back.plot_names == run.plot_names == ["push_force", "compression"]
    assert not list(tmp_path.glob("*.tmp"))


def test_to_csv_writes_the_chosen_columns_in_the_order_asked(run, tmp_path):
    pd = pytest.importorskip("pandas")
    path = run.to_csv(tmp_path / "few.csv", columns=["push_force", "load.*"])
    table = pd.read_csv(path)
    load = [n for n in run.names if n.startswith("load.")]
    assert list(table.columns) == ["time", "push_force"] + load and len(load) >= 3
    with pytest.raises(cd.UnknownNameError, match=r"no variable or output 'push_forse'.*Did you mean 'push_force'"):
        run.to_csv(tmp_path / "bad.csv", columns=["push_forse"])
    assert not (tmp_path / "bad.csv").exists()


def test_a_csv_of_the_earlier_format_is_still_read(tmp_path):
    old = tmp_path / "old.csv"
    meta = {"model": "m", "events": {"e": None}, "parameters": {"k": 2.0}, "stats": {},
            "metrics": {"a": 1.5, "b": None}, "units": {"x": "m"}, "event_values": {}}
    old.write_text("# cedecouple-result " + json.dumps(meta) + "\ntime,x\n0,1\n0.5,2\n")
    r = cd.Result.from_csv(old)
    np.testing.assert_array_equal(r["x"], [1.0, 2.0])
    assert r.units == {"x": "m"} and r.parameters == {"k": 2.0} and np.isnan(r.metrics["b"])


def test_result_plot_draws_one_labelled_panel_per_unit(run, tmp_path):
    import copy
    import matplotlib
    matplotlib.use("Agg")
    run = copy.copy(run)
    run.units = {"push_force": "N", "compression": "m", "load.v": "m/s", "robot.flange.v": "m/s",
                 "dead_time": "s"}
    fig = run.plot(["push_force", "load.v", "robot.flange.v", "compression"])
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["force [N]", "velocity [m/s]", "length [m]"]
    assert [len(ax.get_lines()) for ax in fig.axes] == [1 + 1, 2 + 1, 1 + 1]  # traces + event line
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert any(t.startswith("event sensor.fired (") for t in legend)   # in the legend, not on a trace
    assert fig._suptitle.get_text() == "robot_pushes_mass (dead_time = 10 ms)"
    out = run.plot(path=tmp_path / "p.png")                            # default: the outputs
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(cd.UnknownNameError, match="Did you mean 'push_force'"):
        run.plot("push_forse")
    import matplotlib.pyplot as plt
    plt.close("all")


def test_reprs_name_what_a_notebook_user_looks_for(run):
    model = cd.load(PUSH).compile()
    assert repr(model).startswith("Model('robot_pushes_mass': ")
    html = model._repr_html_()
    assert "dead_time" in html and "<table" in html
    assert "6 metrics" in repr(run)
    html = run._repr_html_()
    assert "sensor.fired" in html and "peak_push_force" in html and "dead_time = 10 ms" in html


@pytest.mark.parametrize("table, words", [
    ("time,x\n0,1\n1\n", "not a result table: line 3 holds 1 value, but the header names 2 columns"),
    ("time,x\n0,abc\n", "not a result table: line 2, column 2 ('x'): 'abc' is not a number"),
    ("time,x\n0,1,2\n1,2,3\n", "not a result table: line 2 holds 3 values, but the header names 2 columns"),
    # a sweep's CSV (its failed row's empty metric) was "could not convert string ''"
    ("index,k,peak,error\n0,100,1.5,\n1,200,,SimulationError: no\n",
     "a sweep's CSV (index, parameters, metrics, error), not a result table: read it with SweepResult.read"),
])
def test_a_malformed_table_is_an_error_naming_the_file(tmp_path, table, words):
    # numpy's ValueError used to come out as it was, without the file; rows wider than
    # the header were read silently into the wrong columns
    path = tmp_path / "bad.csv"
    path.write_text(table, encoding="utf-8")
    with pytest.raises(cd.errors.ResultFileError) as err:
        cd.Result.from_csv(path)
    assert str(err.value).startswith(str(path)) and words in str(err.value)


@pytest.mark.parametrize("meta, words", [
    ("{not json", "the metadata is not JSON"),
    ("[1, 2]", "the metadata must be a JSON object, got list"),
    ('{"metrics": [1.0]}', "metadata entry 'metrics' must be a JSON object"),
    ('{"plot_names": "x"}', "metadata entry 'plot_names' must be a JSON list"),
])
def test_corrupt_metadata_is_an_error_naming_the_sidecar(run, tmp_path, capsys, meta, words):
    # a list or a wrong entry used to end in an AttributeError traceback, in 'plot' too
    path = run.to_csv(tmp_path / "r.csv")
    metadata_path(path).write_text(meta, encoding="utf-8")
    with pytest.raises(cd.errors.ResultFileError) as err:
        cd.Result.from_csv(path)
    assert str(err.value).startswith(str(metadata_path(path))) and words in str(err.value)
    from cedecouple.cli.main import main
    assert main(["plot", str(path), "-o", str(tmp_path / "r.png")]) == 1
    out = capsys.readouterr().err
    assert words in out and "Traceback" not in out


@pytest.mark.parametrize("call, words", [
    (lambda r: r.to_csv(3), "Result.to_csv: path must be a file name (text or a pathlib.Path), got int 3"),
    (lambda r: r.to_csv(None), "Result.to_csv: path must be a file name (text or a pathlib.Path), got NoneType"),
    (lambda r: cd.Result.from_csv(3.5), "Result.from_csv: path must be a file name"),
    (lambda r: r.plot("load.v", 3), "the image file must be a file name (text or a pathlib.Path), got int 3"),
])
def test_a_path_that_is_not_a_file_name_is_named(run, call, words):
    """to_csv(3) was "expected str, bytes or os.PathLike object, not int" from inside
    pathlib; now a FileNameError (still a TypeError) naming the argument."""
    from cedecouple.errors import CedecoupleError, FileNameError
    with pytest.raises(FileNameError) as err:
        call(run)
    assert words in str(err.value) and isinstance(err.value, (TypeError, CedecoupleError))


def test_a_reloaded_result_keeps_the_runs_metrics_and_recomputes_from_its_samples(tmp_path):
    """What docs/analysis.md says differs on a Result read back: ``metrics`` are the
    run's, bitwise; a metric evaluated again reduces the output samples (no knots; not the
    rows of the two sides of a switch), and on the hydraulic model the pull peak between
    two samples comes out 39.80 N, not 57.03 N."""
    from cedecouple.analysis.metrics import evaluate_metrics
    model = cd.load("models/paper/hydraulic_small_object.yaml").compile()
    run = model.simulate()
    back = cd.Result.read(run.to_csv(tmp_path / "h.csv"))
    assert back.metrics == run.metrics and back.knots is None
    with pytest.warns(cd.errors.MetricWarning) as caught:  # each located one, from its samples
        again = evaluate_metrics(back, model.flat.metrics)
    assert any("'peak_pull_force' (max)" in str(w.message) for w in caught)
    assert again["peak_pull_force"] == np.max(back["pull_force_nonneg"][back.is_sample])
    assert np.max(back["pull_force_nonneg"]) == pytest.approx(56.68, abs=0.01)  # past a switch
    assert again["peak_pull_force"] == pytest.approx(39.80, abs=0.01)
    assert run.metrics["peak_pull_force"] == pytest.approx(57.03, abs=0.01)
    t, v = back.t[back.is_sample], back["push_force"][back.is_sample]
    assert again["impulse_on_robot"] == pytest.approx(float(0.5 * np.sum(np.diff(t) * (v[1:] + v[:-1]))), rel=1e-12)
    assert again["impulse_on_robot"] == pytest.approx(run.metrics["impulse_on_robot"], rel=0.02)
    for same in ("detection_time", "object_final_velocity"):
        assert again[same] == run.metrics[same]


def test_a_saved_result_keeps_the_runs_settings_and_model_fingerprint(tmp_path):
    """A Result held rtol and atol (in its stats) but not t_end, the output grid or the
    model: now ``settings`` run it again bitwise, and ``model_digest`` is the sweeps'."""
    import pickle
    from cedecouple.compiler.compiled import model_digest
    model = cd.load(MODELS / "examples" / "oscillator.yaml").compile()
    run = model.simulate(params={"stiffness": 500.0}, t_end=0.3, n_out=61)
    assert run.settings == {"t_end": 0.3, "n_out": 61, "rtol": 1e-8, "atol": 1e-10}
    assert ("settings", "t_end 300 ms, n_out 61, rtol 1e-08, atol 1e-10") in run.summary()
    back = cd.Result.read(run.to_csv(tmp_path / "r.csv"))
    assert back.settings == run.settings and list(back.settings) == list(run.settings)
    assert back.model_digest == run.model_digest == model_digest(model) and len(back.model_digest) == 64
    assert pickle.loads(pickle.dumps(run)).model_digest == run.model_digest
    again = model.simulate(params=back.overrides, **back.settings)
    np.testing.assert_array_equal(again.t, back.t)
    assert again.metrics == back.metrics                          # the same run, bitwise
    t_eval = np.array([0.0, 1e-3, 0.1 / 3, 0.3])
    given = cd.Result.read(model.simulate(t_eval=t_eval).to_csv(tmp_path / "e.csv"))
    assert list(given.settings) == ["t_eval", "rtol", "atol"]
    assert given.settings["t_eval"].tobytes() == t_eval.tobytes()
    assert given.summary()[2] == ("settings", "t_eval 4 times from 0 to 0.3 s, rtol 1e-08, atol 1e-10")
    assert model.simulate(t_end=0.3).settings["dt"] == 1e-3       # the file's dt
    from conftest import damped_oscillator
    plain = damped_oscillator().compile().simulate(t_end=0.3)      # no grid given: 501 samples
    assert plain.settings == {"t_end": 0.3, "n_out": 501, "rtol": 1e-8, "atol": 1e-10}
    assert len(plain.t) == 501


def test_check_accuracy_refuses_a_reloaded_result_of_another_model(tmp_path):
    """check_accuracy(result=...) compares a run with a reference of the model it is
    given: a saved run of another model (or of the file before an edit) is refused,
    naming both fingerprints, instead of a report comparing two different models."""
    model = cd.load(MODELS / "examples" / "oscillator.yaml").compile()
    run = model.simulate(t_end=0.3, n_out=41)
    back = cd.Result.read(run.to_csv(tmp_path / "r.csv"))
    same = model.check_accuracy(result=back, t_end=0.3, n_out=41)
    assert same.metrics == model.check_accuracy(result=run, t_end=0.3, n_out=41).metrics
    edited = tmp_path / "oscillator.yaml"  # the file edited after the run
    edited.write_text((MODELS / "examples" / "oscillator.yaml").read_text().replace(
        "stiffness: 400 N/m", "stiffness: 900 N/m"))
    other = cd.load(edited).compile()
    assert other.defaults["stiffness"] == 900.0
    with pytest.raises(cd.ParameterError, match=rf"made by model 'oscillator' with fingerprint "
                                                rf"{back.model_digest[:12]}, not by model 'oscillator'"):
        other.check_accuracy(result=back, t_end=0.3, n_out=41)


def test_a_reloaded_results_metrics_are_the_runs_bit_for_bit_and_new_ones_say_so(tmp_path):
    """Read back from its CSV or unpickled, a Result's metrics are the run's located
    values bit for bit (a NaN and a -0.0 too); evaluating a max, a min or an integral on
    it again gives a MetricWarning naming the metric (the samples only), a final value
    and a live run none; its repr says it was read back."""
    import pickle
    import struct
    import warnings
    from cedecouple.analysis.metrics import evaluate_metrics
    from cedecouple.errors import MetricWarning
    model = cd.load(MODELS / "examples" / "oscillator.yaml").compile()
    run = model.simulate(t_end=0.5, n_out=51)
    run.metrics.update(never=float("nan"), signed=-0.0)
    bits = {k: struct.pack("<d", v) for k, v in run.metrics.items()}
    specs = {**model.flat.metrics, "impulse": ("", {"integral": "wall_force"})}
    for back in (cd.Result.read(run.to_csv(tmp_path / "r.csv")), pickle.loads(pickle.dumps(run))):
        assert {k: struct.pack("<d", v) for k, v in back.metrics.items()} == bits
        assert back.read_back and "read back" in repr(back) and "read back" not in repr(run)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            again = evaluate_metrics(back, specs)
        said = [str(w.message) for w in caught if issubclass(w.category, MetricWarning)]
        named = {m.split("'")[1]: m for m in said}
        assert sorted(named) == ["early_peak_speed", "impulse", "lowest_position", "peak_wall_force"], said
        assert "result.metrics['peak_wall_force']" in named["peak_wall_force"]
        assert "result.metrics" not in named["impulse"]  # an ad-hoc metric: the run has none
        assert again["peak_wall_force"] == np.max(back["wall_force"][back.is_sample])
        assert again["peak_wall_force"] <= run.metrics["peak_wall_force"]
        assert again["final_position"] == run.metrics["final_position"]
    with warnings.catch_warnings():
        warnings.simplefilter("error", MetricWarning)
        assert evaluate_metrics(run, specs)["peak_wall_force"] == run.metrics["peak_wall_force"]
