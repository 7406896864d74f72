"""``initial: guess``: Newton's first iterate for a released start value, kept apart from
the start value. Closed forms: a chevron spring (L0, H) rests at x = 0 (unstable) and at
x = sqrt(L0^2 - H^2); the bi-stable paper effector rests on its forward stop, compressed
by the chevron's force."""

from __future__ import annotations

import warnings
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import cedecouple as cd
from cedecouple import System
from cedecouple.errors import InitializationError
from cedecouple.io.yamlio import loads
from cedecouple.library import ChevronSpring, Damper, Fixed, Mass

PAPER = Path(__file__).resolve().parents[1] / "models" / "paper"
L0, H = 0.05, 0.04


def snap_through(**initial) -> System:
    """A 0.1 kg slider on a chevron (N k_b = 1000 N/m, L0 = 50 mm, H = 40 mm) with a 1 N s/m
    damper, its start value 0: the neutral point, where Newton stays without a guess."""
    s = System("snap")
    s.add("wall", Fixed())
    s.add("chevron", ChevronSpring(N=1, k_b=1000.0, L0=L0, H=H))
    s.add("slider", Mass(m=0.1, s0=0.0))
    s.add("damper", Damper(d=1.0))
    s.connect("wall.flange", "chevron.flange_a")
    s.connect("chevron.flange_b", "slider.flange_a")
    s.connect("wall.flange", "damper.flange_a")
    s.connect("damper.flange_b", "slider.flange_b")
    s.initial(steady=["slider"], **initial)
    return s


@pytest.mark.parametrize("guess", [0.025, "25 mm", "-25 mm"])
def test_a_guess_picks_the_stable_rest_and_the_start_value_stays(guess):
    model = snap_through(guess={"slider.s": guess}).compile()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no StartWarning: a stable rest
        r = model.simulate(t_end=0.01, n_out=3)
    rest = np.sqrt(L0**2 - H**2) * np.sign(cd.core.quantities.to_si(guess, "m"))
    assert r["slider.s"][0] == pytest.approx(rest, rel=1e-12)
    assert r["slider.s"][-1] == pytest.approx(rest, rel=1e-9)
    # the start value keeps its value, and has no effect on this model any more
    assert model.parameter_vector({})[model.parameter_names.index("slider.s0")] == 0.0
    assert "slider.s0" in model.unused_parameters


def test_without_the_guess_newton_stays_on_the_neutral_point():
    with pytest.warns(cd.errors.StartWarning, match="unstable rest"):
        r = snap_through().compile().simulate(t_end=0.01, n_out=3)
    assert r["slider.s"][0] == 0.0


def test_the_start_from_a_guess_is_differentiable_in_the_parameters():
    """d x0 / d L0 = L0 / sqrt(L0^2 - H^2) (the rest x = sqrt(L0^2 - H^2))."""
    model = snap_through(guess={"slider.s": 0.025}).compile()
    P = ca.MX.sym("p", model.f_x0.size1_in(0))
    dx0 = ca.Function("dx0", [P], [ca.jacobian(model.f_x0(P), P)])
    p = model.parameter_vector({})
    row = model.state_names.index("slider.s")
    got = float(np.asarray(dx0(p))[row, model.parameter_names.index("chevron.L0")])
    assert got == pytest.approx(L0 / np.sqrt(L0**2 - H**2), rel=1e-9)


@pytest.mark.parametrize("guess, message", [
    ({"wall.s": 1.0}, r"initial guess 'wall\.s' is not a released state or an algebraic variable \(Newton's unknowns: slider\.s, slider\.v\)"),
    ({"slider.x": 1.0}, r"'slider\.x' is not a released state.*Did you mean.*slider\.s"),
])
def test_a_guess_for_no_released_state_names_it(guess, message):
    with pytest.raises(InitializationError, match=message):
        snap_through(guess=guess).compile()


def test_a_guess_for_a_state_that_is_not_released_says_so():
    s = snap_through()
    s.add("other", Mass(m=1.0))
    s.initial(guess={"other.s": 1.0})
    with pytest.raises(InitializationError, match=r"initial guess 'other\.s': its start value is not "
                                                  r"released .*Newton never starts from it"):
        s.compile()


def test_a_guess_in_the_wrong_unit_or_no_number_is_refused():
    with pytest.raises(cd.errors.CedecoupleError, match=r"initial guess 'slider\.s' '10 N' has dimension.*force.*"
                                                       r"expected m \(length\)"):
        snap_through(guess={"slider.s": "10 N"}).compile()
    with pytest.raises(cd.errors.CedecoupleError, match=r"initial guess 'slider\.s'.*unknown name 'ten'"):
        snap_through(guess={"slider.s": "ten"}).compile()
    with pytest.raises(cd.errors.CedecoupleError, match=r"initial guess 'slider\.s'.*unknown name 'slider\.v'"):
        snap_through(guess={"slider.s": "slider.v + 1"}).compile()  # parameters only
    with pytest.raises(cd.errors.ModelError, match=r"initial guess 'slider\.s'.*not a finite number"):
        snap_through(guess={"slider.s": float("nan")})


@pytest.mark.parametrize("guess", [["slider.s"], "slider.s", 0.025])
def test_a_guess_that_is_no_mapping_is_an_error_naming_it(guess):
    """initial(guess=["slider.s"]) (the free list's shape) or a bare number was a
    ValueError or TypeError of dict(), 'dictionary update sequence element #0'."""
    with pytest.raises(cd.errors.ModelError, match=r"system 'snap': initial guess must map released "
                                                   r"states to values .*got " + type(guess).__name__):
        snap_through(guess=guess)


def test_a_guess_may_be_an_expression_of_parameters():
    """Relative to the start value, so that it moves with the scene: s0 + 25 mm."""
    model = snap_through(guess={"slider.s": "slider.s0 + 0.025"}).compile()
    for s0 in (0.0, -0.004):
        x0 = dict(zip(model.state_names, model.initial_state({"slider.s0": s0})))
        assert x0["slider.s"] == pytest.approx(0.03, rel=1e-12)
    assert "slider.s0" not in model.unused_parameters  # it moves the guess


SNAP_YAML = """
name: snap
components:
  wall: {type: Fixed}
  chevron: {type: ChevronSpring, N: 1, k_b: 1000 N/m, L0: 50 mm, H: 40 mm}
  slider: {type: Mass, m: 0.1 kg}
  damper: {type: Damper, d: 1 N.s/m}
connections:
  - [wall.flange, chevron.flange_a, damper.flange_a]
  - [chevron.flange_b, slider.flange_a, damper.flange_b]
initial: {steady: [slider], guess: GUESS}
"""


def test_yaml_guess_section_and_its_errors():
    model = loads(SNAP_YAML.replace("GUESS", "{slider.s: 20 mm}")).compile()
    assert model.initial_state()[model.state_names.index("slider.s")] == pytest.approx(0.03, rel=1e-12)
    with pytest.raises(cd.errors.CedecoupleError, match=r"initial\.guess\.slider\.s.*expected a number"):
        loads(SNAP_YAML.replace("GUESS", "{slider.s: [1, 2]}"))
    with pytest.raises(cd.errors.CedecoupleError, match=r"initial\.guess.*expected a mapping"):
        loads(SNAP_YAML.replace("GUESS", "[slider.s]"))


def _stop_rest(model, params):
    x0 = dict(zip(model.state_names, model.initial_state(params)))
    return x0["effector.gripper.s"]


@pytest.mark.parametrize("name", ["bistable_small_object", "bistable_fixed_obstacle"])
def test_bistable_paper_files_start_on_the_stop_for_any_geometry(name):
    """From the stop's edge (the start value) Newton went to the chevron's neutral point,
    23.5 mm behind the stop, for L0 >= 68 mm or H <= 35 mm; the files' guess, 10 um into
    the stop, leads it to the stable rest: compressed by F/k_fe, a few um, at rest."""
    system = cd.load(PAPER / f"{name}.yaml")
    model = system.compile()
    for L0_, H_ in [(0.062, 0.05), (0.068, 0.05), (0.08, 0.05), (0.1, 0.02), (0.062, 0.035)]:
        params = {"effector.L0": L0_, "effector.H": H_}
        assert 0.0 < _stop_rest(model, params) < 5e-5, params
        p = model.parameter_vector(params)
        x0, z0 = model.f_x0(p), model.f_z0(p)
        xdot = np.asarray(model.f_ode(0.0, x0, z0, p, model.no_events())).ravel()
        assert np.max(np.abs(xdot)) <= 1e-6, params
    system.initialization["guess"].clear()  # the start value as the guess: the neutral point
    assert _stop_rest(system.compile(), {"effector.L0": 0.08}) == pytest.approx(-0.0235, abs=1e-9)


def test_a_dae_algebraic_variable_takes_a_guess_too():
    """Newton solves a DAE's algebraic variables at t = 0 with the released states; a
    guess for the orifice's flow is Newton's first iterate there, and the consistent
    start it reaches is the one from the start values: the released volume 1.1 V0, and
    the flow of the orifice law at that pressure drop (the residual zero)."""
    from conftest import charging_system

    def charging(**initial):
        s = charging_system()
        s.initial(free=["gas.V"], equations=["gas.V = gas.V0 * 1.1"], **initial)
        return s.compile()

    plain, guessed = charging(), charging(guess={"src.port.q": -1e-3, "gas.V": "gas.V0"})
    assert guessed.initialization.unknown_names == ["gas.V", "src.port.q"]
    p = plain.parameter_vector({})
    z0 = np.asarray(guessed.f_z0(p)).ravel()
    res = np.asarray(guessed.f_alg(0.0, guessed.f_x0(p), z0, p, guessed.no_events())).ravel()
    assert z0[0] < 0 and np.max(np.abs(res)) <= 1e-9 * max(1.0, abs(z0[0]))
    assert float(plain.f_z0(p)) == pytest.approx(z0[0], rel=1e-10)
    assert guessed.simulate(t_end=0.01, n_out=3)["gas.V"][0] == pytest.approx(1.1e-4, rel=1e-12)


def test_newton_from_a_singular_start_tries_again_from_nearby_and_stays_differentiable():
    """From the start values the orifice's flow starts at 0, where its square law's
    Jacobian is singular: Newton's iterates left the finite numbers and the model did not
    start. Newton now tries again from the guess moved by 1e-6 (relative, at least
    absolute) and on; the start is still differentiable: d q(0) / d R_o and the final
    flow's gradient against central differences of tight runs."""
    from conftest import charging_system
    s = charging_system()
    s.initial(free=["gas.V"], equations=["gas.V = gas.V0 * 1.1"])
    model = s.compile()
    metrics = {"q0": {"initial": "src.port.q"}, "qf": {"final": "src.port.q"}}
    tight = dict(t_end=0.01, rtol=1e-11, atol=1e-15, metrics=metrics)
    S = model.sensitivities(wrt=["orifice.R_o"], **tight)
    R, h = 5e-4, 5e-8
    up, down = (model.simulate(params={"orifice.R_o": R + d}, n_out=3, **tight).metrics for d in (h, -h))
    for name in metrics:
        fd = (up[name] - down[name]) / (2 * h)
        assert S.gradient[name]["orifice.R_o"] == pytest.approx(fd, rel=1e-5), name
    assert S.values["q0"] < 0
