"""The Python API's result objects as a script uses them: round trips through files,
pickles and JSON keep what they hold; names that do not exist are errors naming them."""

import json
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.analysis.design_report import OptimizationResult
from cedecouple.analysis.optimize import Scenario, optimize
from cedecouple.errors import UnknownNameError

MODELS = Path(__file__).resolve().parents[1] / "models"
PUSH = MODELS / "examples" / "robot_pushes_mass.yaml"
OSCILLATOR = MODELS / "examples" / "oscillator.yaml"
#: a peak that never comes: the oscillator's 9th excursion above 9 mm (NaN)
NO_PEAK = {"max": "body.s", "peak": 9, "level": 0.009}


@pytest.fixture(scope="module")
def push():
    """robot_pushes_mass with its sensor firing at ~28 ms: two columns at the event."""
    return cd.load(PUSH).compile().simulate(params={"dead_time": "10 ms"})


@pytest.fixture(scope="module")
def oscillator():
    return cd.load(OSCILLATOR).compile()


def test_the_csv_round_trip_keeps_the_metric_units_and_which_rows_are_samples(push, tmp_path):
    assert push.metric_units["peak_push_force"] == "N" and (~push.is_sample).sum() == 2
    back = cd.Result.from_csv(push.to_csv(tmp_path / "r.csv"))
    assert back.metric_units == push.metric_units          # they were dropped: {}
    np.testing.assert_array_equal(back.is_sample, push.is_sample)  # they were all True
    assert back.summary() == push.summary()                # '16.7548 N', not '16.75'
    # a final value read off the samples is the same on the file's result
    assert back.t[back.is_sample][-1] == push.t[push.is_sample][-1] == pytest.approx(0.6, abs=1e-15)


def test_a_bad_row_index_in_the_metadata_names_the_file(push, tmp_path):
    path = push.to_csv(tmp_path / "r.csv")
    side = Path(str(path) + "-metadata.json")
    meta = json.loads(side.read_text())
    meta["event_columns"] = [10 ** 6]
    side.write_text(json.dumps(meta))
    with pytest.raises(cd.errors.ResultFileError, match="r.csv.*event_columns"):
        cd.Result.from_csv(path)


def test_a_result_and_its_sensitivities_pickle_with_their_data(oscillator):
    r = oscillator.simulate()
    back = pickle.loads(pickle.dumps(r))                   # it failed: a local function
    assert back.metrics == r.metrics and back.units == r.units and back.events == r.events
    np.testing.assert_array_equal(back["body.s"], r["body.s"])
    np.testing.assert_array_equal(back.is_sample, r.is_sample)
    assert back.stats["nsteps"] == r.stats["nsteps"] > 0 and back.simulator is None
    S = oscillator.sensitivities(wrt=["stiffness"])
    S2 = pickle.loads(pickle.dumps(S))
    assert S2.gradient == S.gradient and S2.units == S.units
    assert repr(S2).startswith("Sensitivities('oscillator': 5 metrics") and "stiffness" in repr(S2)


def test_an_unknown_sweep_column_is_an_error_with_a_suggestion(oscillator):
    sw = oscillator.sweep(grid={"stiffness": [100.0, 400.0]}, metrics=["final_position"], backend="serial")
    np.testing.assert_array_equal(sw.column("stiffness"), [100.0, 400.0])
    with pytest.raises(UnknownNameError, match="Did you mean 'final_position'"):
        sw.column("final_positon")                         # it returned [nan, nan]
    with pytest.raises(UnknownNameError, match="final_positon"):
        sw.array("final_positon")


def test_the_accuracy_report_dict_is_json_with_its_units(oscillator):
    acc = oscillator.check_accuracy(metrics={"none": NO_PEAK, "x": {"final": "body.s"}},
                                    t_eval=np.linspace(0.0, 1.0, 101))
    assert math.isnan(acc.metrics[0].value)
    d = json.loads(json.dumps(acc.to_dict(), allow_nan=False))  # NaN and an array failed
    assert d["metrics"]["none"]["value"] is None and d["units"] == {"none": "m", "x": "m"}
    assert d["metrics"]["x"]["value"] == acc.metrics[1].value and len(d["run"]["t_eval"]) == 101


def test_an_optimisation_file_with_an_undefined_metric_reads_back(oscillator, tmp_path):
    res = optimize([Scenario(oscillator, {})], vary={"stiffness": (100, 600)},
                   minimize="final_position", max_iter=2)
    res.metrics["oscillator"]["final_position"] = float("nan")  # a metric undefined there
    res.objective = res.history[-1]["objective"] = float("nan")
    res.write(tmp_path / "opt.json")
    back = OptimizationResult.read(tmp_path / "opt.json")
    assert math.isnan(back.objective) and math.isnan(back.metrics["oscillator"]["final_position"])
    assert repr(back) == repr(res) and back.report() == res.report()  # they raised TypeError
    assert back.best_feasible["objective"] == res.best_feasible["objective"]  # not None: kept
    back.plot(tmp_path / "opt.png")
    assert (tmp_path / "opt.png").stat().st_size > 0


def test_an_input_table_changed_in_place_drives_the_next_run():
    from test_inputs import base_driven_oscillator
    model = base_driven_oscillator()
    times, values = np.array([0.0, 1.0]), np.array([0.0, 0.01])
    signals = {"base_s": (times, values)}
    first = model.simulate(t_end=1.0, inputs=signals)["base.flange.s"][-1]
    values *= 3.0                                          # the notebook edits its table
    again = model.simulate(t_end=1.0, inputs=signals)["base.flange.s"][-1]
    assert first == pytest.approx(0.01, abs=1e-15)
    assert again == pytest.approx(0.03, abs=1e-15)        # it ran the old table: 0.01
    assert model.with_inputs(signals) is model.with_inputs({"base_s": (times, values)})  # still cached


def test_the_model_repr_counts_in_the_singular_for_one(oscillator):
    """'1 event', not '1 events' (robot_pushes_mass has one sensor event, the oscillator
    none): the counts are the model's own."""
    one = cd.load(PUSH).compile()
    assert len(one.event_names) == 1 and repr(one).endswith(f"{len(one.parameter_names)} parameters, 1 event)")
    assert len(oscillator.event_names) == 0 and repr(oscillator).endswith(" 0 events)")
    assert f"{oscillator.n_states} states, 0 algebraic" in repr(oscillator)
