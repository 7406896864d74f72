"""A located max or min that sits at a reset (a body stopped at a hard stop): its value is
the stop position and its gradient the stop position's, not that of the free flight at a
fixed time. The extremum search used to offer the last point of a probe's own bridge, the
interval's end (the knot just before the crossing), reached there with a different
integration error: it came out 1e-9 past the stop, beat the knots, and was differentiated
as an interior extremum (dy/dt = 0 assumed), which left out v dt*/dp: d/dsmax 0 instead
of 1, d/dv0 about -0.04 instead of 0 on models/examples/stick_slip.yaml."""

import pytest

import cedecouple as cd
from cedecouple.library import MassWithStopAndFriction
from cedecouple.simulate.extrema import located_extremum


def sliding_body():
    s = cd.System("slide")
    s.add("body", MassWithStopAndFriction(m=1.0, L=0.0, smin=-1.0, smax=0.5, s0=0.0, v0=2.0,
                                          F_prop=0.0, F_Coulomb=0.5, F_Stribeck=0.0, fexp=1.0))
    return s.compile()


SPECS = {"highest": {"max": "body.s"}}
WRT = ["body.v0", "body.smax", "body.F_Coulomb"]


@pytest.mark.parametrize("n_out", [11, 101])
def test_a_max_at_a_hard_stop_is_the_stop_with_its_gradient(n_out):
    m = sliding_body()
    r = m.simulate(metrics=SPECS, t_end=1.0, n_out=n_out)
    assert r.metrics["highest"] == 0.5
    found = located_extremum(r, "body.s", 1.0)
    assert found.tau == 0.0 and r.knots.refs[found.knot][0] in ("before", "after")
    for method in ("tangents", "replay"):
        S = m.sensitivities(metrics=SPECS, wrt=WRT, t_end=1.0, n_out=n_out, method=method)
        g = S.gradient["highest"]
        assert g["body.smax"] == pytest.approx(1.0, abs=1e-9), method
        assert g["body.v0"] == pytest.approx(0.0, abs=1e-9), method
        assert g["body.F_Coulomb"] == pytest.approx(0.0, abs=1e-9), method


def test_the_stick_slip_example_lowest_point_is_its_stop():
    """The slider's lowest point is its lower stop, smin + L/2, whatever the spring, the
    friction and the throw."""
    m = cd.load("models/examples/stick_slip.yaml").compile()
    S = m.sensitivities(metrics=["slider_lowest"], t_end=0.1,
                        wrt=["slider.smin", "slider.L", "slider.v0", "spring.c", "slider.F_Coulomb"])
    assert S.values["slider_lowest"] == pytest.approx(-0.4, abs=1e-12)
    expected = {"slider.smin": 1.0, "slider.L": 0.5, "slider.v0": 0.0, "spring.c": 0.0,
                "slider.F_Coulomb": 0.0}
    for name, value in expected.items():
        assert S.gradient["slider_lowest"][name] == pytest.approx(value, abs=1e-9), name
