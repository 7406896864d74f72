"""The epigraph form: ``{max: NAME, peak: K, level: L}`` is the largest value of the K-th
excursion of NAME above L (``min``: below L), one smooth constraint per local peak.
Checked on a damped oscillator (closed-form ratio of successive peaks, grid independence,
gradients against central differences) and on the hydraulic paper model's pull force."""

import math

import numpy as np
import pytest

import cedecouple as cd
from cedecouple.analysis.metrics import MetricError, parse_metric
from conftest import damped_oscillator

TIGHT = dict(rtol=1e-11, atol=1e-13)
K, M, D = 400.0, 1.0, 2.0  # N/m, kg, N.s/m: zeta omega = 1/s, omega_d = sqrt(399) rad/s


@pytest.fixture(scope="module")
def damped():
    return damped_oscillator(k=K, m=M, d=D, s0=0.1).compile()


PEAKS = {f"top{k}": {"max": "mass.s", "peak": k, "level": 0.0} for k in (1, 2, 3, 4)}
PEAKS.update({f"low{k}": {"min": "mass.s", "peak": k, "level": 0.0} for k in (1, 2)})
RUN = dict(t_end=1.0, n_out=7, **TIGHT)  # samples 0.167 s apart, the period is 0.315 s


def test_each_peak_of_a_damped_oscillation(damped):
    r = damped.simulate(metrics=PEAKS, **RUN)
    decay = math.exp(2 * math.pi * (D / (2 * M)) / math.sqrt(K / M - (D / (2 * M)) ** 2))
    assert r.metrics["top1"] == pytest.approx(0.1, rel=1e-12)  # the start (a window edge)
    for k in (2, 3):  # interior maxima, one period apart
        assert r.metrics[f"top{k}"] / r.metrics[f"top{k + 1}"] == pytest.approx(decay, rel=1e-7)
    assert r.metrics["low1"] / r.metrics["low2"] == pytest.approx(decay, rel=1e-7)
    assert r.metrics["low1"] < 0 < r.metrics["top4"] < r.metrics["top3"]
    fine = damped.simulate(metrics=PEAKS, t_end=1.0, dt=5e-4, **TIGHT)
    for name in PEAKS:
        assert r.metrics[name] == pytest.approx(fine.metrics[name], rel=1e-8), name
    # a fifth maximum above 0 does not exist within 1 s (four periods: 0, 0.31, 0.63, 0.94)
    again = damped.simulate(metrics={"top5": {"max": "mass.s", "peak": 5, "level": 0.0}}, **RUN)
    assert math.isnan(again.metrics["top5"])


def test_peak_gradients_equal_central_differences(damped):
    specs = {k: PEAKS[k] for k in ("top2", "top3", "low1")}
    S = damped.sensitivities(metrics=specs, wrt=["d"], **RUN)
    h = 1e-4 * D
    rp = damped.simulate(params={"d": D + h}, metrics=specs, **RUN)
    rm = damped.simulate(params={"d": D - h}, metrics=specs, **RUN)
    for name in specs:
        fd = (rp.metrics[name] - rm.metrics[name]) / (2 * h)
        assert S.gradient[name]["d"] == pytest.approx(fd, rel=1e-5), name


def test_peak_and_level_go_together():
    with pytest.raises(MetricError, match="go together"):
        parse_metric("m", {"max": "y", "peak": 1})
    with pytest.raises(MetricError, match="whole number"):
        parse_metric("m", {"max": "y", "peak": 0, "level": 1.0})
    with pytest.raises(MetricError, match="does not apply"):
        parse_metric("m", {"final": "y", "peak": 1, "level": 1.0})
    spec = parse_metric("m", {"max": "y", "peak": 2, "level": 5}).to_spec()
    assert spec == {"max": "y", "peak": 2, "level": 5.0}


@pytest.mark.slow
def test_the_pull_force_peaks_of_the_hydraulic_model():
    """Three forward-stop impacts pull the robot (57.0, 13.7, 1.9 N at 70 ms): each found
    on the 1 ms grid as on a 10 us one, and differentiable on its own."""
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "models" / "paper" / "hydraulic_small_object.yaml"
    model = cd.load(path).compile()
    specs = {f"pull{k}": {"max": "pull_force_nonneg", "peak": k, "level": 1.0} for k in (1, 2, 3)}
    coarse = model.simulate(metrics=specs, dt=1e-3)
    fine = model.simulate(metrics=specs, dt=1e-5)
    assert coarse.metrics["pull1"] > coarse.metrics["pull2"] > coarse.metrics["pull3"] > 1.0
    for name in specs:
        # the 1.9 N peak is within 1-2e-4 of an rtol 1e-12 run on either grid (measured:
        # 1 ms 1.97e-4, 10 us 0.93e-4 low; with quadrature indicators 1.95e-4, 1.09e-4): the
        # integration error at rtol 1e-8, so the grids agree to 3e-4 there, 1e-4 elsewhere
        rel = 3e-4 if name == "pull3" else 1e-4
        assert coarse.metrics[name] == pytest.approx(fine.metrics[name], rel=rel), name
    S = model.sensitivities(metrics=specs, wrt=["orifice_radius"], dt=1e-3, rtol=1e-10, atol=1e-12)
    p0 = S.result.parameters["orifice_radius"]
    h = 1e-4 * p0
    rp = model.simulate(params={"orifice_radius": p0 + h}, metrics=specs, dt=1e-3, rtol=1e-12, atol=1e-14)
    rm = model.simulate(params={"orifice_radius": p0 - h}, metrics=specs, dt=1e-3, rtol=1e-12, atol=1e-14)
    for name in specs:
        fd = (rp.metrics[name] - rm.metrics[name]) / (2 * h)
        assert S.gradient[name]["orifice_radius"] == pytest.approx(fd, rel=1e-4), name
