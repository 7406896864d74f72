"""A located max whose variable drops through a kink at a steep slope right after its
peak: y = max(A s - F, 0) for a body in free flight (s = v0 t) onto a stiff
Hunt-Crossley wall (F = k d^1.5), so y rises at A v0 up to the touch and falls to 0
within microseconds after it, its slope jumping from about -1e5 N/s to 0 at the kink.
The total variation of y that bounds the search is a quadrature outside the error test,
and across that kink it fell far short of the drop (on the bi-stable fixed-obstacle paper
model, L0 = 70 mm, the pull force's variation over the output interval of its peak came
out as -0.32 N for a 2.67 N drop): the interval was not probed and the max was the last
sample before the touch, 1e-4 to 4e-3 low, depending on the grid and the tolerance.
Checked against the closed form on the grids and tolerances where it was missed; and,
for a peak just past a stiff touch, its gradient against the envelope theorem's, by
both methods."""

import pytest

import cedecouple as cd
from cedecouple.library import Fixed, HuntCrossleyContact, Mass

A, K, GAP, V0 = 100.0, 1e8, 0.0113, 1.0  # N/m, N/m^1.5, m, m/s


def build(a, k):
    """y = max(a s - F, 0) [N], a [N/m], k [N/m^1.5]; the wall's position is ``gap``."""
    s = cd.System("ramp_into_wall")
    gap = s.parameter("gap", GAP, unit="m")
    s.add("body", Mass(m=0.05, s0=0.0, v0=V0))
    s.add("contact", HuntCrossleyContact(k=k, chi=0.0))
    s.add("wall", Fixed(s0=gap))
    s.connect("body.flange_b", "contact.flange_a")
    s.connect("contact.flange_b", "wall.flange")
    s.outputs["y"] = f"max({a} * body.s - contact.F, 0)"
    return s.compile()


@pytest.fixture(scope="module")
def ramp_into_wall():
    return build(A, K)


def closed_form_max(a=A, k=K):
    """y = a (gap + d) - k d^1.5 just past the touch (v = V0, no force before it) peaks
    where a = 1.5 k sqrt(d): a gap + (4/27) a^3 / k^2 [N]."""
    return a * GAP + (4 / 27) * a ** 3 / k ** 2


# grids and tolerances where the search used to stop at the sample before the touch
MISSED = [(4e-4, 1e-10), (5e-4, 1e-10), (1e-3, 1e-11), (2e-3, 1e-9), (2e-3, 1e-11), (4e-3, 1e-9)]


@pytest.mark.parametrize("dt, rtol", MISSED)
def test_the_peak_before_a_steep_kink_is_found_on_any_grid(ramp_into_wall, dt, rtol):
    r = ramp_into_wall.simulate(t_end=0.02, dt=dt, rtol=rtol, atol=1e-2 * rtol, metrics={"peak": {"max": "y"}})
    assert r.metrics["peak"] == pytest.approx(closed_form_max(), rel=1e-12)


@pytest.mark.parametrize("method", ["tangents", "replay"])
@pytest.mark.parametrize("dt, rtol", [(5e-4, 1e-8), (1e-3, 1e-8), (5e-4, 1e-10)])
def test_the_gradient_of_a_peak_just_past_a_touch_is_the_envelope_theorems(dt, rtol, method):
    """The peak sits 4.4e-9 m into the contact (a = 1000 N/m, k = 1e7 N/m^1.5), within the
    integration error of the position. At the peak dy/dgap = 1.5 k sqrt(d) = a. Both
    methods evaluate it at the run's own state there (where dy/dt = 0); the tangents took
    their own bridge's, off by its integration error: 1047.6 and 947.7 at rtol 1e-8."""
    model = build(1000.0, 1e7)
    S = model.sensitivities(metrics={"peak": {"max": "y"}}, wrt=["gap"], t_end=0.02, dt=dt, rtol=rtol,
                            atol=1e-2 * rtol, method=method)
    assert S.values["peak"] == pytest.approx(closed_form_max(1000.0, 1e7), rel=1e-12)
    assert S.gradient["peak"]["gap"] == pytest.approx(1000.0, rel=1e-6)


def tent():
    """y = min(s, 2 b - s) for a body in free flight (s = v0 t, v0 = 1 m/s): its max is b
    exactly, at the kink t = b / v0, so d max / d b = 1 and d max / d v0 = 0; the envelope
    theorem's dy/dp at the kink is a one-sided one (0 or 2 for b, +-b / v0 for v0)."""
    s = cd.System("tent")
    s.parameter("b", 0.3, unit="m")
    s.add("body", Mass(m=1.0, s0=0.0, v0=1.0))
    s.outputs["y"] = "min(body.s, 2 * b - body.s)"
    return s.compile()


TENT = dict(metrics={"peak": {"max": "y"}}, wrt=["b", "body.v0"], t_end=1.0, dt=0.07, rtol=1e-10,
            atol=1e-12)


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_the_gradient_of_a_max_at_a_kink_is_the_closed_forms(method):
    """Nothing marks the kink (no switch), and dy/dt jumps there from +1 to -1 m/s: the
    envelope theorem's dy/dp at the point was a one-sided one, 0 and 0.3 for the 1 and 0
    of the closed form. y* = y(t_k(p), p) on either side gives dy*/dp = w_l dy_l/dp +
    w_r dy_r/dp with w_l = r_r / (r_r - r_l) from the one-sided rates r."""
    S = tent().sensitivities(method=method, **TENT)
    assert S.values["peak"] == pytest.approx(0.3, rel=1e-12)
    assert S.gradient["peak"]["b"] == pytest.approx(1.0, rel=1e-6)
    assert S.gradient["peak"]["body.v0"] == pytest.approx(0.0, abs=1e-6)


@pytest.mark.parametrize("method", ["tangents", "replay"])
def test_the_push_peak_on_a_clamping_stop_matches_central_differences(method):
    """The driven hydraulic effector, its mount at 0.5 m/s from the steady start: the
    push on the mount peaks 14 us in, where the forward stop's max(0, k d + c d') clamps
    to 0 (its rate from +4.7e5 to -3.0e3 N/s). The gradients were -2640.05 N/m and
    1.25371e-3 for -2622.90 and 1.24560e-3 by differences (and +9646 for -3441 with the
    mount at 0.6 m/s, tests/test_stopping.py)."""
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "models" / "examples" / "hydraulic_effector_driven.yaml"
    model = cd.load(path).compile().with_inputs({"mount_s": lambda t: 0.005 + 0.5 * t, "mount_v": 0.5})
    metrics, opts = {"pk": {"max": "push_force"}}, dict(t_end=0.05, rtol=1e-10, atol=1e-12)
    wrt = ["orifice_radius", "gas_preload"]
    S = model.sensitivities(metrics=metrics, wrt=wrt, method=method, **opts)
    for p in wrt:
        p0 = S.result.parameters[p]
        h = 1e-5 * p0
        up, down = (model.simulate(params={p: p0 + d * h}, metrics=metrics, **opts).metrics["pk"]
                    for d in (1, -1))
        assert S.gradient["pk"][p] == pytest.approx((up - down) / (2 * h), rel=1e-5), p
