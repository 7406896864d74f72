"""The sensitivity table gives each gradient its unit and never prints a negative zero."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import cedecouple as cd
from cedecouple.analysis.sensitivity import Sensitivities
from cedecouple.core.unitformat import unit_quotient

OSC = Path(__file__).resolve().parents[1] / "models" / "examples" / "oscillator.yaml"


@pytest.mark.parametrize("num, den, unit", [
    ("N", "m", "N/m"), ("N", "Pa", "N/Pa"), ("s", "s", "1"), ("N", "N/m", "m"),
    ("m/s", "Pa", "(m/s)/Pa"), ("m", "1", "m"), ("1", "m", "1/m"), ("N", "", ""),
    ("m", "N/m", "m^2/N"), ("Pa", "N/m", "1/m"), ("N", "m^3", "N/m^3"), ("J", "N.s/m", "m^2/s"),
    ("mm", "N/mm", "mm^2/N"), ("kN/mm", "mm", "kN/mm^2"), ("mm", "m", "mm/m"), ("N", "deg", "N/deg"),
])
def test_the_unit_of_a_derivative(num, den, unit):
    assert unit_quotient(num, den) == unit


def _paper_units():
    """Every metric unit and every free parameter unit of the paper models."""
    from cedecouple.analysis.metrics import metric_unit
    metrics, params = set(), set()
    for path in sorted((OSC.parents[1] / "paper").glob("*.yaml")):
        model = cd.load(path).compile()
        metrics |= {metric_unit(spec, model.units) for spec in model.metrics.values()}
        params |= {model.units.get(p, "") for p in model.free_params}
    return sorted(metrics), sorted(params)


def test_gradient_units_parse_back_to_the_quotient():
    """Over every pair of a paper model's metric and parameter units (and prefixed ones),
    the gradient unit parses back to the quotient's dimension and factor to SI, and has no
    symbol in both its numerator and its denominator, nor a quotient under a quotient where
    its units are SI (m/(N/m) is m^2/N)."""
    from cedecouple.core.units import parse_unit, unit_powers
    metrics, params = _paper_units()
    assert len(metrics) >= 5 and len(params) >= 10 and "N/m" in params and "m" in metrics
    pairs = [(m, p) for m in metrics + ["mm", "kN", "bar"] for p in params + ["mm", "N/mm", "L/s"]]
    for num, den in pairs:
        text, a, b = unit_quotient(num, den), parse_unit(num), parse_unit(den)
        back = parse_unit(text)
        assert back.dims == tuple(x - y for x, y in zip(a.dims, b.dims)), (num, den, text)
        assert back.factor == pytest.approx(a.factor / b.factor, rel=1e-12), (num, den, text)
        if "(" not in text:  # a plain quotient: no symbol cancels
            assert all(e != 0 for e in unit_powers(text).values()), (num, den, text)
        if num in metrics and den in params:
            assert "/(" not in text or "/" not in text.split("/(", 1)[1], (num, den, text)


def test_gradients_carry_units():
    model = cd.load(OSC).compile()
    S = model.sensitivities(metrics=["peak_wall_force", "final_position"], wrt=["stiffness", "mass"],
                            t_end=0.3)
    assert S.units["values"] == {"peak_wall_force": "N", "final_position": "m"}
    assert S.units["gradient"]["peak_wall_force"] == {"stiffness": "m", "mass": "N/kg"}
    assert S.units["gradient"]["final_position"] == {"stiffness": "m^2/N", "mass": "m/kg"}
    lines = S.table().splitlines()
    assert lines[0].split()[:3] == ["metric", "value", "unit"]
    assert "[N/kg]" in lines[3] and "[m/kg]" in lines[5]
    data = S.to_dict()  # the JSON names them as simulate --json does
    assert data["metrics"] == S.values and "values" not in data
    assert data["units"]["metrics"] == S.units["values"] and data["units"]["gradient"] == S.units["gradient"]


def test_no_negative_zero_in_the_table():
    S = Sensitivities({"x": -0.0}, {"x": {"a": -0.0, "b": -1e-300 * 0}}, ["a", "b"], None, 0.0)
    assert "-0" not in S.table()


def test_the_sensitivity_command_prints_and_writes_units(tmp_path):
    out = tmp_path / "g.json"
    done = subprocess.run([sys.executable, "-m", "cedecouple", "sensitivity", str(OSC), "--wrt",
                           "stiffness", "mass", "--metric", "peak_wall_force", "--t-end", "0.3",
                           "--json", str(out)], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, MPLBACKEND="Agg"))
    assert done.returncode == 0, done.stderr
    assert "[N/kg]" in done.stdout and "-0 " not in done.stdout
    data = json.loads(out.read_text())
    assert data["units"]["gradient"]["peak_wall_force"]["mass"] == "N/kg"


def test_sensitivities_write_and_read_back_equal(tmp_path):
    """write gives JSON that read turns back into equal Sensitivities (values, gradient,
    units; NaN through null); the command line's --json reads the same way; a file of
    another kind is a ResultFileError naming it."""
    model = cd.load(OSC).compile()
    S = model.sensitivities(metrics=["peak_wall_force", "final_position"], wrt=["stiffness", "mass"],
                            t_end=0.3)
    S.values["final_position"] = float("nan")  # as a metric that failed
    back = Sensitivities.read(S.write(tmp_path / "s.json"))
    assert back == S and back.result is None and back.model_name == "oscillator"
    assert back.table() == S.table() and "oscillator" in repr(back)
    cli = tmp_path / "cli.json"
    subprocess.run([sys.executable, "-m", "cedecouple", "sensitivity", str(OSC), "--wrt", "stiffness",
                    "--metric", "final_position", "--t-end", "0.3", "--json", str(cli), "-q"],
                   check=True, env={**os.environ, "PYTHONPATH": str(OSC.parents[2])})
    read = Sensitivities.read(cli)
    assert read.gradient["final_position"]["stiffness"] == pytest.approx(  # one metric, not two:
        S.gradient["final_position"]["stiffness"], rel=1e-5)  # another run, within its tolerance
    assert read.units["gradient"]["final_position"] == {"stiffness": "m^2/N"}
    (tmp_path / "other.json").write_text(json.dumps({"status": "Solve_Succeeded"}))
    with pytest.raises(cd.errors.ResultFileError, match=r"other.json: not sensitivities"):
        Sensitivities.read(tmp_path / "other.json")
