"""Every saved JSON (a Result's metadata, sensitivities, an optimisation, a sweep's
sidecar) is strict JSON that keeps +-inf, NaN, -0.0 and subnormals bitwise: NaN as null,
the infinities as "Infinity"/"-Infinity" (they were null and read back as NaN); the
files of the earlier format (every non-finite number null) still read."""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.analysis.design_report import OptimizationResult
from cedecouple.analysis.sensitivity_result import Sensitivities
from cedecouple.analysis.sweepfile import RowFile, read_sweep
from cedecouple.simulate.result import json_safe, metadata_path, saved_numbers

#: the numbers whose bits a round trip must keep (the smallest subnormal, a subnormal
#: with many digits, the largest float, the negative zero, a NaN, the two infinities)
NUMBERS = [math.inf, -math.inf, math.nan, -0.0, 5e-324, 2.2250738585072014e-308 / 3,
           1.7976931348623157e308, 0.1]


def bits(x) -> bytes:
    return struct.pack("<d", x)


def same_bits(got, expected) -> None:
    assert [bits(v) for v in got] == [bits(v) for v in expected], (got, expected)


def strict(text: str):
    """JSON as a strict parser reads it: NaN, Infinity and -Infinity are refused."""
    def refuse(name):
        raise ValueError(f"not strict JSON: {name}")
    return json.loads(text, parse_constant=refuse)


def test_json_safe_writes_the_infinities_as_text_that_saved_numbers_reads_back():
    clean = json_safe({"x": NUMBERS, "event": None, "name": "Infinity stop"})
    assert clean["x"][:3] == ["Infinity", "-Infinity", None]
    back = saved_numbers(strict(json.dumps(clean, allow_nan=False)))
    same_bits(back["x"], NUMBERS)
    assert back["event"] != back["event"] and back["name"] == "Infinity stop"  # null: NaN; text kept
    assert saved_numbers([None, "-inf"], null=None) == [None, -math.inf]


def test_a_results_metadata_keeps_every_number_bitwise(tmp_path):
    named = {f"n{i}": v for i, v in enumerate(NUMBERS)}
    r = cd.Result([0.0, 1.0], {"x": [0.0, 1.0]}, events={"hit": 0.5, "never": None},
                  parameters=named, stats={"integrator": "cvodes", "wall_time": math.inf},
                  metrics=named, model_name="m")
    r.overrides, r.event_values = dict(named), {"hit": dict(named)}
    path = r.to_csv(tmp_path / "r.csv")
    strict(metadata_path(path).read_text(encoding="utf-8"))
    back = cd.Result.read(path)
    for got in (back.metrics, back.parameters, back.overrides, back.event_values["hit"]):
        assert list(got) == list(named)
        same_bits(got.values(), named.values())
    assert back.events == {"hit": 0.5, "never": None}  # null: the event did not fire
    assert back.stats == {"integrator": "cvodes", "wall_time": math.inf}


def test_a_results_metadata_of_the_earlier_format_reads_its_nulls_as_nan(tmp_path):
    path = tmp_path / "old.csv"
    path.write_text("time,x\n0,1\n")
    metadata_path(path).write_text(json.dumps({
        "model": "m", "events": {"e": None}, "metrics": {"a": None, "b": 2.5},
        "parameters": {"k": None}, "event_values": {"e": {"x": None}}}))
    back = cd.Result.read(path)
    assert math.isnan(back.metrics["a"]) and back.metrics["b"] == 2.5 and back.events == {"e": None}
    assert math.isnan(back.parameters["k"]) and math.isnan(back.event_values["e"]["x"])
    assert back.settings == {} and back.model_digest is None


def test_sensitivities_keep_every_number_bitwise(tmp_path):
    values = {f"m{i}": v for i, v in enumerate(NUMBERS)}
    gradient = {m: {"k": v, "c": v if math.isnan(v) else -v} for m, v in values.items()}
    S = Sensitivities(values, gradient, ["k", "c"], None, math.inf)
    path = S.write(tmp_path / "s.json")
    strict(path.read_text(encoding="utf-8"))
    back = Sensitivities.read(path)
    same_bits(back.values.values(), NUMBERS)
    same_bits([back.gradient[m][p] for m in values for p in ("k", "c")],
              [g for m in values for g in (gradient[m]["k"], gradient[m]["c"])])
    assert back.wall_time == math.inf


def _optimisation(numbers) -> OptimizationResult:
    named = {f"n{i}": v for i, v in enumerate(numbers)}
    return OptimizationResult(
        status="Maximum_Iterations_Exceeded", finished=True, feasible=False, optimum=dict(named),
        objective=-math.inf, metrics={"s": dict(named)},
        violated_constraints=[{"scenario": "s", "constraint": "c <= 1", "value": math.nan, "bound": 1.0,
                               "violation": math.inf}],
        active_constraints=[], at_bounds=[], best_feasible=None, initial=dict(named),
        metrics_initial={"s": dict(named)}, bounds={n: [0.0, 1.0] for n in named},
        iterations=2, evaluations=3, wall_time=0.5, units={}, minimize="c",
        history=[{"iteration": 0, "objective": v, "worst_violation": math.inf, "feasible": False,
                  "design": dict(named)} for v in numbers],
        start=None, starts=None)


def test_an_optimisation_keeps_every_number_bitwise(tmp_path):
    """A constraint whose metric is NaN is violated by inf: it read back as NaN."""
    res = _optimisation(NUMBERS)
    res.write(tmp_path / "o.json")
    strict((tmp_path / "o.json").read_text(encoding="utf-8"))
    back = OptimizationResult.read(tmp_path / "o.json")
    assert bits(back.objective) == bits(-math.inf)
    violated = back.violated_constraints[0]
    assert violated["violation"] == math.inf and math.isnan(violated["value"])
    for got in (back.optimum, back.initial, back.metrics["s"], back.metrics_initial["s"]):
        same_bits(got.values(), NUMBERS)
    same_bits([h["objective"] for h in back.history], NUMBERS)
    assert back.bounds["n0"] == [0.0, 1.0] and back.best_feasible is None


def test_a_sweeps_grid_keeps_its_numbers_bitwise(tmp_path):
    grid = {"k": np.array([-0.0, 5e-324, math.inf])}
    described = {"model": "m", "parameters": ["k"], "metrics": ["y"], "units": {}, "grid": grid}
    out = RowFile(tmp_path / "s.csv", ["k"], ["y"], result=described)
    rows = out.open()
    for i, k in enumerate(grid["k"]):
        rows[i] = {"index": i, "k": k, "y": -k, "error": ""}
        out.write(rows[i])
    out.close()
    out.rewrite_in_order(rows, runs=[{"wall_time": 1.0, "computed": 3}])
    strict(metadata_path(tmp_path / "s.csv").read_text(encoding="utf-8"))
    saved = read_sweep(tmp_path / "s.csv")
    same_bits(saved["grid"]["k"], grid["k"])
    same_bits([r["y"] for r in saved["rows"]], -grid["k"])


@pytest.mark.parametrize("text, expected", [("null", math.nan), ('"Infinity"', math.inf),
                                            ('"-Infinity"', -math.inf), ("1e-320", 1e-320)])
def test_saved_number_reads_null_text_and_numbers(text, expected):
    from cedecouple.simulate.result import saved_number
    assert bits(saved_number(json.loads(text))) == bits(expected)
