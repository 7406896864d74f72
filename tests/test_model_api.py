"""Model-level behaviour: metric names checked at compile time, models without states,
consistent algebraic initial values, saved results that keep units and event values."""

from pathlib import Path

import numpy as np
import pytest

import cedecouple as cd
from conftest import charging_system
from cedecouple.library import Fixed, Mass, Position, Spring


def test_a_metric_typo_is_reported_when_compiling():
    s = cd.System("typo")
    s.add("m", Mass(v0=1.0))
    s.metrics["speed"] = {"max": "m.vv"}
    with pytest.raises(cd.ModelError, match=r"metric 'speed'.*'m\.vv'.*Did you mean 'm\.v'"):
        s.compile()


def test_a_model_without_states_is_evaluated_on_the_grid():
    # regression: CVODES refused a model with no states ("Ill-posed ODE - no state")
    s = cd.System("nostate")
    s.add("drive", Position(function=lambda t: 0.5 * t ** 2))
    s.add("k", Spring(c=10.0))
    s.add("ground", Fixed())
    s.connect("ground.flange", "k.flange_a")
    s.connect("k.flange_b", "drive.flange")
    m = s.compile()
    assert m.n_states == 0
    r = m.simulate(t_end=1.0, n_out=5)
    np.testing.assert_allclose(r["k.f"], 10.0 * 0.5 * r.t ** 2, rtol=1e-14)
    np.testing.assert_allclose(r["drive.flange.v"], r.t, rtol=1e-14)  # derived by the compiler


def test_algebraic_states_are_consistent_at_the_first_sample():
    # regression: the first sample held the initial guess (q = 0) instead of the orifice flow
    s = charging_system()
    m = s.compile()
    assert m.is_dae
    r = m.simulate(t_end=0.1, n_out=3)
    K = 864.0 / (2 * (np.pi * 5e-4 ** 2) ** 2)
    q0 = np.sqrt((2e5 - 1e5) / K)  # dp = K q^2 at t = 0
    assert r["orifice.q"][0] == pytest.approx(q0, rel=1e-9)


def test_saved_results_keep_units_events_and_event_values(tmp_path):
    s = cd.System("fall")
    s.add("m", Mass(v0=-1.0))
    m = s.compile()
    r = m.simulate(t_end=0.2, n_out=11)
    r.units = {"m.s": "m", "m.v": "m/s"}
    r.event_values = {"e": {"m.s": -0.1}}
    r.metrics = {"a": 1.5, "b": float("nan")}
    q = cd.Result.from_csv(r.to_csv(tmp_path / "r.csv"))
    np.testing.assert_array_equal(q["m.s"], r["m.s"])
    assert q.units == r.units and q.event_values == r.event_values
    assert q.metrics["a"] == 1.5 and np.isnan(q.metrics["b"])
    with pytest.raises(KeyError, match="Did you mean 'm.s'"):
        q["m.ss"]


def test_outputs_may_name_variables_through_exposed_ports():
    inner = cd.System("arm")
    inner.add("mass", Mass(m=2.0, v0=1.0))
    inner.expose("tip", "mass.flange_b")
    s = cd.System("outer")
    s.add("arm", inner)
    s.add("wall", Fixed(s0=0.5))
    s.add("k", Spring(c=50.0, s_rel0=0.5))
    s.connect("arm.tip", "k.flange_a")
    s.connect("k.flange_b", "wall.flange")
    s.outputs["tip_force"] = "-arm.tip.f"  # the exposed name, not arm.mass.flange_b.f
    s.metrics["peak_tip"] = {"max": "arm.tip.f"}  # metrics and results accept it too
    r = s.compile().simulate(t_end=0.3, n_out=31)
    np.testing.assert_array_equal(r["tip_force"], -r["arm.mass.flange_b.f"])
    np.testing.assert_array_equal(r["arm.tip.f"], r["arm.mass.flange_b.f"])
    assert r.metrics["peak_tip"] == r["arm.mass.flange_b.f"].max()
    assert np.abs(r["tip_force"]).max() > 0


def test_a_bound_parameter_out_of_its_bounds_is_refused_when_compiling():
    s = cd.System("neg")
    mass = s.parameter("mass", -2.0, unit="kg")
    s.add("m", Mass(m=mass))
    with pytest.raises(cd.ParameterError, match="'m.m' must be positive"):
        s.compile()


def test_a_start_value_overridden_by_a_rigid_joint_is_warned_about():
    from cedecouple.library import Force
    s = cd.System("two")
    s.add("push", Force(F=1.0))
    s.add("m1", Mass(L=1.0, s0=0.0))
    s.add("m2", Mass(L=1.0, s0=5.0))  # the joint puts it at 1.0
    s.connect("push.flange", "m1.flange_a")
    s.connect("m1.flange_b", "m2.flange_a")
    m = s.compile()
    with pytest.warns(UserWarning, match=r"'m2.s' is joined rigidly to 'm1.s'.*m2.s0 = 5"):
        r = m.simulate(t_end=1.0, n_out=2)
    assert r["m2.s"][0] == pytest.approx(1.0)


def test_a_python_outputs_declared_unit_is_checked_against_its_expression():
    """A YAML file's ``unit:`` of an output was checked against its expression's
    dimension; ``System.output_units`` was taken as it was (an energy labelled N)."""
    s = cd.System("units")
    s.add("m", Mass(v0=1.0))
    s.outputs["energy"] = "0.5 * m.m * m.v**2"
    s.output_units["energy"] = "N"
    with pytest.raises(cd.ParameterError, match=r"output 'energy': the expression has dimension "
                                                r"kg\.m\^2/s\^2 \(energy\), but the declared unit is N"):
        s.compile()
    s.output_units["energy"] = "J"
    assert s.compile().units["energy"] == "J"


@pytest.mark.parametrize("table, kind, known, value", [("output_units", "output", "energy", "J"),
                                                        ("output_docs", "output", "energy", "kinetic"),
                                                        ("metric_units", "metric", "top_speed", "m/s")])
def test_a_unit_or_doc_for_an_output_or_metric_that_does_not_exist_is_refused(table, kind, known, value):
    """``s.output_units["energx"] = "J"`` (a typo) was ignored: the output had no unit and
    nothing said so. It is an error when compiling, naming the name and the closest one;
    in a subsystem, under the subsystem's name."""
    typo = known[:-1] + "x"
    sub = cd.System("units")
    sub.add("m", Mass(v0=1.0))
    sub.outputs["energy"] = "0.5 * m.m * m.v**2"
    sub.metrics["top_speed"] = {"max": "m.v"}
    getattr(sub, table)[typo] = value
    with pytest.raises(cd.ModelError, match=rf"^system 'units': {table}\['{typo}'\] is given, "
                       rf"but there is no {kind} '{typo}'. Did you mean '{known}'\?"):
        sub.compile()
    top = cd.System("top")
    top.add("inner", sub)
    with pytest.raises(cd.ModelError, match=rf"^system 'inner': {table}\['{typo}'\]"):
        top.compile()
    getattr(sub, table)[known] = getattr(sub, table).pop(typo)
    assert getattr(sub.compile().flat, table)[known] == value


def test_simulate_options_dt_and_unknown_keywords():
    s = cd.System("free")
    s.add("m", Mass(v0=1.0))
    m = s.compile()
    r = m.simulate(t_end=0.5, dt=0.01)
    assert len(r.t) == 51 and r.t[1] == pytest.approx(0.01)
    with pytest.raises(cd.ParameterError, match="no option 'n_outt'.*Did you mean 'n_out'"):
        m.simulate(t_end=0.5, n_outt=10)


def test_a_typo_in_a_python_systems_simulation_settings_is_reported_when_compiling():
    """``System.simulation`` (a YAML file's section, filled by hand in Python) with a
    typo compiled and then failed in the first run with the simulator's TypeError."""
    s = cd.System("free")
    s.add("m", Mass(v0=1.0))
    s.simulation.update(tend=0.5, dt=0.01)
    with pytest.raises(cd.ParameterError, match="system 'free'.*'tend'.*Did you mean 't_end'"):
        s.compile()
    del s.simulation["tend"]
    s.simulation["t_end"] = 0.5
    assert len(s.compile().simulate().t) == 51


def test_an_integration_failure_names_the_time_reached_and_a_likely_cause():
    s = cd.System("stiff")
    s.add("wall", Fixed())
    s.add("k", Spring(c=1e8))
    s.add("m", Mass(m=1e-3, s0=0.01))
    s.connect("wall.flange", "k.flange_a")
    s.connect("k.flange_b", "m.flange_a")
    m = s.compile()
    with pytest.raises(cd.SimulationError) as err:
        m.simulate(t_end=1.0, n_out=11, max_num_steps=20)  # far too few steps per output
    msg = str(err.value)
    assert "'stiff': integration failed after t = " in msg and "Likely cause" in msg
    assert "Integrator said" in msg
    # the step budget spent: named, and not 'try a smaller max_step' (which spends it faster)
    assert "took max_num_steps = 20 steps without reaching the next output point" in msg
    assert "smaller max_step" not in msg
    with pytest.raises(cd.SimulationError, match=r"steps of at most max_step = 1e-09 s .*raise "
                       r"max_num_steps or max_step"):
        m.simulate(t_end=1.0, n_out=11, max_step=1e-9)


def test_a_failure_that_the_states_alone_do_not_reproduce_says_so():
    """Where the states integrated again on their own reach the segment's end, the failure
    lay in what was integrated beside them (a metric's quadrature, say): no time 'reached'
    that the states are known not to have reached is reported."""
    import numpy as np
    from cedecouple.simulate.failure import integration_failure
    from cedecouple.simulate.plan import IntegratorSettings
    m = cd.load(Path(__file__).resolve().parents[1] / "models/examples/oscillator.yaml").compile()
    p = m.parameter_vector({})
    settings = IntegratorSettings(1e-8, 1e-10)
    err = integration_failure(m.simulator, 0.0, np.array([0.1, 0.2]), m.initial_state(), np.zeros(0), p,
                              m.no_events(), settings, RuntimeError("CVodeGetQuad returned CV_BAD_T"))
    assert "integration failed in the segment 0 to 0.2 s" in str(err) and "after t" not in str(err)
    assert "CV_BAD_T" in str(err)


def test_result_units_are_filled_from_python():
    """Units are the model's (declared, else inferred from the expression), not the CLI's."""
    from cedecouple.core.units import unit_dimension
    s = cd.System("launch")
    k = s.parameter("k", 100.0, unit="N/m")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=k))
    s.add("mass", Mass(m=2.0, v0=1.0))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "mass.flange_a")
    s.outputs["power"] = "spring.f * mass.v"
    s.outputs["stiffness_times_time"] = "k * time"
    r = s.compile().simulate(t_end=0.1, n_out=3)
    assert (r.units["mass.s"], r.units["mass.v"], r.units["k"]) == ("m", "m/s", "N/m")
    assert unit_dimension(r.units["power"]) == unit_dimension("W")
    assert unit_dimension(r.units["stiffness_times_time"]) == unit_dimension("N*s/m")
    examples = Path(__file__).resolve().parent.parent / "models" / "examples"
    yaml = cd.load(examples / "oscillator.yaml").compile().simulate(t_end=0.3, n_out=3)
    assert yaml.units["wall_force"] == "N"                              # declared
    assert unit_dimension(yaml.units["energy"]) == unit_dimension("J")  # inferred
    nested = cd.load(examples / "two_masses.yaml").compile()
    assert unit_dimension(nested.units["upper.force"]) == unit_dimension("N")  # a subsystem's


def test_model_units_cannot_be_changed_through_the_mapping_it_hands_out():
    """Model.units handed out the model's own dict: a caller's change reached every later
    result, sweep and plot of the model. It is a read-only view now."""
    model = cd.load(Path(__file__).resolve().parent.parent / "models" / "examples"
                    / "oscillator.yaml").compile()
    with pytest.raises(TypeError):
        model.units["wall_force"] = "kN"
    with pytest.raises(AttributeError):
        model.units.update(wall_force="kN")
    mine = dict(model.units)
    mine["wall_force"] = "kN"  # a copy is the caller's own
    assert model.units["wall_force"] == "N"
    r = model.simulate(t_end=0.3, n_out=3)
    assert r.units["wall_force"] == "N" and isinstance(r.units, dict)
    r.units["wall_force"] = "kN"  # a result's units are its own copy
    assert model.units["wall_force"] == "N"


def test_json_safe_is_the_one_sanitiser():
    """Results, sensitivities and the CLI's JSON all go through json_safe."""
    import json
    from cedecouple.simulate.result import json_safe
    data = {"nan": float("nan"), "inf": np.float64(np.inf), "n": np.int64(3), "x": np.float32(0.5),
            "flag": np.bool_(True), "vec": np.array([1.0, np.nan]), "nested": [(1, None, "a")],
            2: "key"}
    clean = json_safe(data)
    assert clean == {"nan": None, "inf": "Infinity", "n": 3, "x": 0.5, "flag": True, "vec": [1.0, None],
                     "nested": [[1, None, "a"]], "2": "key"}
    assert json.loads(json.dumps(clean, allow_nan=False)) == clean
    assert type(clean["n"]) is int and type(clean["flag"]) is bool


def test_a_failed_integration_while_locating_a_metric_names_the_metric(monkeypatch):
    """The run succeeds, but locating the wall force's peak integrates again from a knot
    and that fails (CasADi's RuntimeError, as CVODES's CV_TOO_MUCH_WORK on a probe): a
    SimulationError naming the metric, not CasADi's error (found by the large Hypothesis
    profile, where max_step was wrongly a fraction of a probe's scaled time)."""
    from cedecouple.simulate.extrema import ExtremumSearch

    def failing(self, *args):
        raise RuntimeError("Error in Function::call for 'bridge' [IntegratorInternal] at .../cvodes:\n"
                           "CV_TOO_MUCH_WORK")
    monkeypatch.setattr(ExtremumSearch, "sample", failing)
    model = cd.load(Path(__file__).resolve().parents[1] / "models" / "examples" / "oscillator.yaml").compile()
    with pytest.raises(cd.SimulationError, match="metric 'peak_wall_force': the integration that locates"
                                                 ".*Integrator said: CV_TOO_MUCH_WORK"):
        model.simulate(t_end=0.5, rtol=1e-3, event_dt=1e-4)
