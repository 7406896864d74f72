"""The stretch of a ks metric over a variable with a kink (cedecouple/analysis/kinks.py):
the kink read off the expression, the stretch that would stall probed instead of stalled
(a probe with a smallest step fails at once), the same gradients as the stalled path."""

from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import pytest

from cedecouple.analysis import tangent_integrators
from cedecouple.analysis.kinks import has_kink, variable_has_kink
from cedecouple.io.yamlio import load, simulation_options

from test_smooth_max import _richardson_difference

MODELS = Path(__file__).resolve().parents[1] / "models" / "paper"
PULL = {"ks": {"ks_max": "pull_force_nonneg", "sharpness": 2.0}}

x, p = ca.SX.sym("x"), ca.SX.sym("p")


@pytest.mark.parametrize("expr,kinked", [
    (ca.fmax(x, 0), True), (ca.fabs(x - p), True), (ca.sign(x), True), (ca.floor(x), True),
    (ca.if_else(x > 0, p, 0), True), (ca.fmin(x, p) + x ** 2, True),
    (x ** 2 + ca.tanh(x), False), (ca.fmax(p, 0) * x, False), (ca.fabs(p) + x, False),
    (ca.if_else(p > 0, x, 2 * x), False), (ca.sqrt(ca.fmax(p, 1e-300)) * ca.exp(x), False)])
def test_a_kink_is_an_operation_of_the_states_that_is_not_smooth(expr, kinked):
    """x moves (a state), p does not (a parameter): max(p, 0) x is smooth in x, and an
    if_else whose condition is p's alone selects one smooth branch."""
    assert has_kink(ca.Function("f", [x, p], [expr]), (0,)) is kinked


@pytest.fixture(scope="module")
def small_object():
    system = load(MODELS / "bistable_small_object.yaml")
    return system.compile(), simulation_options(system)


def test_the_bistable_pull_force_has_a_kink_and_the_stroke_none(small_object):
    model, _ = small_object
    kinks = {name: variable_has_kink(model.simulator, name)
             for name in ("pull_force_nonneg", "push_force", "stroke", "slider_x", "object_velocity")}
    assert kinks == {"pull_force_nonneg": True, "push_force": True, "stroke": False,
                     "slider_x": False, "object_velocity": False}


def _counting(monkeypatch):
    """Count the controlled stretch integrations that fail (a stall met) and the probes
    made and failed."""
    counts = {"stalls": 0, "probes": 0, "probes_failed": 0}
    exp, probe = tangent_integrators.Integrators.exp, tangent_integrators.Integrators.probe

    def counted(F, failed, made=None):
        def call(**args):
            if made:
                counts[made] += 1
            try:
                return F(**args)
            except RuntimeError:
                counts[failed] += 1
                raise
        return call

    def exp_counted(self, integrand, settings, n, active, controlled=True):
        F = exp(self, integrand, settings, n, active, controlled)
        return counted(F, "stalls") if controlled else F

    def probe_counted(self, *a):
        F = probe(self, *a)
        return None if F is None else counted(F, "probes_failed", "probes")

    monkeypatch.setattr(tangent_integrators.Integrators, "exp", exp_counted)
    monkeypatch.setattr(tangent_integrators.Integrators, "probe", probe_counted)
    return counts


def test_a_kinked_stretch_is_probed_not_stalled_with_the_same_gradient(small_object, monkeypatch):
    """ks_max of max(F, 0) on the bi-stable small object: one stretch stalled (CV_TOO_MUCH_WORK
    after 10 000 steps) before its fallback. The probe fails at once there and the fallback
    is taken directly: no controlled integration fails, and the gradient is the stalled
    path's (the probe left out) to 1e-12 and the Richardson-extrapolated central
    differences' to 3e-4 (as tests/test_smooth_max.py)."""
    model, settings = small_object
    stalled = model.simulator.thread_cache("stalled_stretches")
    stalled.clear()
    counts = _counting(monkeypatch)
    new = model.sensitivities(wrt=["dead_time"], metrics=PULL, **settings).gradient["ks"]["dead_time"]
    assert counts["stalls"] == 0
    assert counts["probes"] == 5 and counts["probes_failed"] == 1
    again = model.sensitivities(wrt=["dead_time"], metrics=PULL, **settings).gradient["ks"]["dead_time"]
    assert again == new and counts["probes"] == 5  # probed once, remembered
    stalled.clear()
    monkeypatch.setattr(tangent_integrators.Integrators, "probe", lambda *a: None)
    old = model.sensitivities(wrt=["dead_time"], metrics=PULL, **settings).gradient["ks"]["dead_time"]
    assert counts["stalls"] == 1
    assert new == pytest.approx(old, rel=1e-12)
    assert new == pytest.approx(_richardson_difference(model, "dead_time", PULL, settings), rel=3e-4)


def test_a_stretch_without_a_kink_is_not_probed(small_object, monkeypatch):
    """The stroke has no kink: its stretches take the controlled integration at once."""
    model, settings = small_object
    counts = _counting(monkeypatch)
    metrics = {"ks": {"ks_max": "stroke", "sharpness": 500.0}}
    model.sensitivities(wrt=["dead_time"], metrics=metrics, **settings)
    assert counts == {"stalls": 0, "probes": 0, "probes_failed": 0}


def test_there_is_no_probe_with_idas():
    """IDAS has no smallest step: a DAE's stretches take the controlled integration."""
    ints = tangent_integrators.Integrators(SimpleNamespace(plugin="idas"), None)
    assert ints.probe(("y", 1.0, 2.0), None, 1, ()) is None
