"""A parameter the compiled model does not depend on (one a component option leaves
out) is named: setting, sweeping,
differentiating or optimising it warns once, and ``validate --parameters`` marks it."""

import warnings
from pathlib import Path

import pytest

import cedecouple as cd
from cedecouple.cli.main import main
from cedecouple.errors import ParameterWarning

PAPER = Path(__file__).resolve().parents[1] / "models" / "paper" / "hydraulic_small_object.yaml"
#: the gauge gas law has no ambient pressure (the gripper's start, solved by the initial
#: equations, still takes its start values as Newton's guess: used)
UNUSED = {"effector.gas.p_amb"}


@pytest.fixture(scope="module")
def model():
    return cd.load(PAPER).compile()


def _no_effect_warnings(record) -> list[str]:
    return [str(w.message) for w in record if issubclass(w.category, ParameterWarning)
            and "has no effect" in str(w.message)]


def test_the_parameters_named_unused_change_nothing_and_a_used_one_does(model):
    """The names are those of the file's comments, and each, changed, leaves every metric
    bit for bit as it was, where the gas exponent (used) moves them."""
    assert set(model.unused_parameters) == UNUSED
    base = model.simulate().metrics
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ParameterWarning)
        for name in sorted(UNUSED):
            moved = model.simulate({name: model.defaults[name] * 1.5 + 1e-3}).metrics
            assert moved == pytest.approx(base, rel=0, abs=0), name
    assert model.simulate({"effector.gas.kappa": 1.3}).metrics["max_stroke"] != base["max_stroke"]


def test_the_absolute_gas_law_uses_the_ambient_pressure():
    system = cd.load(PAPER)
    system.set_option("effector.gas.absolute", True)
    m = system.compile()
    assert "effector.gas.p_amb" not in m.unused_parameters
    assert not m.unused_parameters


def test_setting_an_unused_parameter_warns_once_naming_it():
    m = cd.load(PAPER).compile()
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        m.simulate({"effector.gas.p_amb": 2e5}, t_end=0.01)
        m.simulate({"effector.gas.p_amb": 3e5, "effector.gas.kappa": 1.3}, t_end=0.01)
    messages = _no_effect_warnings(record)
    assert len(messages) == 1
    assert "'effector.gas.p_amb' has no effect" in messages[0] and "hydraulic_small_object" in messages[0]


def test_a_sweep_and_named_gradients_warn_every_parameter_not_the_full_gradient():
    m = cd.load(PAPER).compile()
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        res = m.sweep(grid={"effector.gas.p_amb": [1e5, 2e5]}, metrics=["max_stroke"], t_end=0.35,
                      workers=1, progress=False)
        grad = m.sensitivities(metrics=["max_stroke"], wrt=["orifice_radius", "effector.gas.p_amb"],
                               t_end=0.35).gradient
    assert grad["max_stroke"]["effector.gas.p_amb"] == 0.0 and grad["max_stroke"]["orifice_radius"] != 0.0
    assert res.array("max_stroke")[0] == res.array("max_stroke")[1]
    assert [s.split("'")[3] for s in _no_effect_warnings(record)] == ["effector.gas.p_amb"]
    fresh = cd.load(PAPER).compile()
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        fresh.sensitivities(metrics=["max_stroke"], t_end=0.35)  # every parameter: no word
    assert not _no_effect_warnings(record)


def test_validate_marks_the_parameters_without_effect(capsys):
    assert main(["validate", str(PAPER), "--parameters"]) == 0
    marked = {line.split()[0] for line in capsys.readouterr().out.splitlines()
              if line.endswith("(no effect on this model)")}
    assert marked == UNUSED
