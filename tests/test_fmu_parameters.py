"""The FMU's parameters as FMI 2.0 declares and guards them: a parameter that only sets
the start state is ``fixed``, one the equations use ``tunable``; fmi2SetReal follows the
Model Exchange state machine (fixed parameters until initialization ends, tunable ones
in Event Mode too, inputs in Continuous-Time Mode too) and refuses a parameter set out
of its bounds after initialization, each with fmi2Error and a message naming the
variable. The FMUs are built with the system's C compiler and called through FMPy."""

from pathlib import Path

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.export.layout import runtime_parameters
from cedecouple.library import Fixed, Mass, SignalForce, Spring

fmpy = pytest.importorskip("fmpy", reason="FMPy is needed to check the FMUs (pip install -e '.[test]')")
from fmpy import extract, instantiate_fmu, read_model_description  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from fmu_support import needs_cc  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
pytestmark = needs_cc


def oscillator():
    """wall -- spring (c = k) -- mass <- push (input): x_start only sets the start
    (through the bound m.s0 = 2 x_start), k acts through the bound spring.c."""
    s = cd.System("osc")
    x_start = s.parameter("x_start", 0.01, unit="m", doc="half the start position")
    k = s.parameter("k", 100.0, unit="N/m", doc="stiffness")
    s.input("push", 0.0, unit="N")
    s.add("wall", Fixed())
    s.add("spring", Spring(c=k))
    s.add("m", Mass(m=1.0, s0=2 * x_start))
    s.add("force", SignalForce())
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "m.flange_a")
    s.connect("m.flange_b", "force.flange")
    s.connect("push", "force.f")
    return s.compile()


@pytest.fixture(scope="module")
def osc_fmu(tmp_path_factory):
    model = oscillator()
    path = model.export_fmu(tmp_path_factory.mktemp("osc") / "osc.fmu", experiment={"t_end": 1.0, "rtol": 1e-10})
    md = read_model_description(str(path))
    return model, path, md, {v.name: v for v in md.modelVariables}


def test_start_only_parameters_are_fixed_the_others_tunable(osc_fmu):
    model, path, md, var = osc_fmu
    assert validate_fmu(str(path)) == []
    assert {n: var[n].variability for n in ("x_start", "m.v0", "k", "m.m", "m.L", "wall.s0")} == {
        "x_start": "fixed", "m.v0": "fixed", "k": "tunable", "m.m": "tunable", "m.L": "tunable",
        "wall.s0": "tunable"}
    assert var["m.s0"].causality == "calculatedParameter" and var["m.s0"].variability == "fixed"
    assert var["spring.c"].causality == "calculatedParameter" and var["spring.c"].variability == "tunable"
    assert var["push"].causality == "input" and var["push"].variability == "continuous"


def test_an_input_bound_to_a_signal_is_no_variable_of_the_fmu(tmp_path):
    """The input 'push' bound to a table (with_inputs): its signal is in the equations, so
    the FMU has no 'push' (it was a fixed parameter that did nothing when set), and the
    mass under the table's force moves as in cedecouple."""
    model = oscillator().with_inputs({"push": ([0.0, 1.0], [0.0, 3.0])})
    path = model.export_fmu(tmp_path / "pushed.fmu", experiment={"t_end": 1.0, "rtol": 1e-10})
    assert validate_fmu(str(path)) == []
    names = {v.name for v in read_model_description(str(path)).modelVariables}
    assert "push" not in names and {"k", "x_start", "m.s"} <= names
    r = fmpy.simulate_fmu(str(path), stop_time=1.0, output_interval=0.01, relative_tolerance=1e-10,
                          output=["m.s"])
    own = model.simulate(t_eval=np.asarray(r["time"]), rtol=1e-10, atol=1e-12)
    assert np.max(np.abs(r["m.s"] - own["m.s"][own.is_sample])) < 1e-6


def test_the_paper_models_fix_exactly_their_start_values():
    model = cd.load(ROOT / "models/paper/hydraulic_small_object.yaml").compile()
    fixed = [n for n, used in zip(model.parameter_names, runtime_parameters(model)) if not used]
    assert fixed == ["robot.flange.s0", "robot.flange.v0", "effector.gripper.s0",
                     "effector.gripper.v0", "effector.gas.p_amb", "object.s0", "object.v0"]


class Session:
    """An FMPy instance of the oscillator FMU with its log (errors are always logged; the
    rest with ``debug_logging``)."""

    def __init__(self, path, md, debug_logging=False):
        self.messages = []
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.fmu = instantiate_fmu(extract(str(path)), md, "ModelExchange", debug_logging=debug_logging,
                                   logger=lambda env, name, status, category, msg:
                                   self.messages.append(msg.decode()))
        self.fmu.setupExperiment(startTime=0.0)

    def set(self, **values):
        self.fmu.setReal([self.vr[n] for n in values], list(values.values()))

    def get(self, *names):
        return self.fmu.getReal([self.vr[n] for n in names])

    def refused(self, **values):
        """fmi2SetReal returns fmi2Error; the message it logged."""
        before = len(self.messages)
        with pytest.raises(Exception, match=r"fmi2SetReal failed with status 3") as err:
            self.set(**values)
        assert err.value.status == 3
        return " ".join(self.messages[before:])

    def initialize(self):
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def close(self):
        self.fmu.freeInstance()


def test_fixed_parameters_are_set_before_initialization_ends_only(osc_fmu):
    _, path, md, _ = osc_fmu
    s = Session(path, md)
    try:
        s.set(x_start=0.02)  # instantiated
        s.fmu.enterInitializationMode()
        s.set(x_start=0.03)  # initialization mode
        s.fmu.exitInitializationMode()
        assert s.get("m.s", "m.s0") == pytest.approx([0.06, 0.06], rel=1e-15)
        s.set(k=200.0)  # event mode: a tunable parameter
        assert s.get("spring.c") == [200.0]
        text = s.refused(x_start=0.04)
        assert "cannot set 'x_start' in Event Mode: a fixed parameter" in text
        assert s.get("x_start", "m.s") == pytest.approx([0.03, 0.06], rel=1e-15)  # unchanged
        s.refused(k=300.0)  # the instance is in its error state now
        s.fmu.reset()
        s.set(x_start=0.05)  # instantiated again
    finally:
        s.close()


def test_continuous_time_mode_takes_inputs_only(osc_fmu):
    _, path, md, _ = osc_fmu
    s = Session(path, md)
    try:
        s.initialize()
        s.fmu.newDiscreteStates()
        s.fmu.enterContinuousTimeMode()
        s.set(push=3.0)
        assert s.get("der(m.v)")[0] == pytest.approx(3.0 - 100.0 * 0.02, rel=1e-14)
        text = s.refused(k=50.0)
        assert "cannot set 'k' in Continuous-Time Mode: a tunable parameter can be set only in " \
               "Event Mode" in text
        assert s.get("k") == [100.0]
    finally:
        s.close()
    s = Session(path, md)
    try:
        s.initialize()
        s.fmu.terminate()
        assert "fmi2SetReal: not allowed in Terminated" in s.refused(push=1.0)
    finally:
        s.close()


@pytest.mark.parametrize("name,value,message", [
    ("m.m", 0.0, "parameter 'm.m' must be > 0, got 0"),
    ("k", -1.0, "parameter 'spring.c' must be >= 0, got -1"),  # the bound parameter's bound
])
def test_a_parameter_out_of_its_bounds_after_initialization_is_refused(osc_fmu, name, value, message):
    _, path, md, _ = osc_fmu
    s = Session(path, md)
    try:
        s.initialize()
        assert message in s.refused(**{name: value})
        assert s.get(name)[0] != value and s.get("spring.c") == [100.0]
    finally:
        s.close()
    s = Session(path, md)  # before the end of initialization: checked when it ends, as before
    try:
        s.set(**{name: value})
        s.fmu.enterInitializationMode()
        with pytest.raises(Exception, match="fmi2ExitInitializationMode"):
            s.fmu.exitInitializationMode()
        assert message in " ".join(s.messages)
    finally:
        s.close()


def test_a_run_through_fmpy_with_start_values_and_a_tunable_change(osc_fmu):
    """FMPy's own run: start values (fixed and tunable) are set before initialization."""
    model, path, _, _ = osc_fmu
    r = fmpy.simulate_fmu(str(path), output_interval=0.01, output=["m.s"],
                          start_values={"x_start": 0.02, "k": 400.0})
    ref = model.simulate({"x_start": 0.02, "k": 400.0}, t_eval=r["time"], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(r["m.s"], ref["m.s"], rtol=0, atol=1e-6)


def test_initialization_mode_solves_the_start_again_only_after_a_parameter_changed(osc_fmu):
    """Every getter in Initialization Mode used to solve the start state again; now a read
    solves it only after fmi2SetReal, and still reads the start of the parameters now."""
    _, path, md, _ = osc_fmu
    s = Session(path, md, debug_logging=True)
    solves = lambda: sum("start state solved" in m for m in s.messages)  # noqa: E731
    try:
        s.fmu.enterInitializationMode()
        first = solves()
        for _ in range(3):
            assert s.get("m.s") == [pytest.approx(0.02, rel=1e-15)]
        assert solves() == first
        s.set(x_start=0.03)
        assert s.get("m.s", "m.s") == [pytest.approx(0.06, rel=1e-15)] * 2
        assert solves() == first + 1
        s.fmu.exitInitializationMode()
        assert s.get("m.s") == [pytest.approx(0.06, rel=1e-15)]
    finally:
        s.close()
