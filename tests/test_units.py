"""Units: quantities to SI, dimension checks, and every unit the library declares."""

import math

import pytest
import cedecouple as cd

from cedecouple.core import registry
from cedecouple.errors import ParameterError
from cedecouple.core.dimensions import DIMENSIONLESS, describe_dimension, format_dimension
from cedecouple.core.quantities import is_quantity, parse_quantity, to_si
from cedecouple.core.units import DimensionError, UnitError, parse_unit, si_unit


@pytest.mark.parametrize("text, unit, expected", [
    ("2.19e5 N/m", "N/m", 2.19e5),
    ("8 mm", "m", 0.008),
    ("8mm", "m", 0.008),
    ("70 ms", "s", 0.07),
    ("1 kPa", "Pa", 1000.0),
    ("7.63e-5 m^3", "m^3", 7.63e-5),
    ("1.35e6 N.s/m^2.5", "N.s/m^2.5", 1.35e6),
    ("0.6e6 N/m^1.5", "N/m^1.5", 0.6e6),
    ("5 m/s^2", "m/s^2", 5.0),
    ("64.7 N*s/m", "N.s/m", 64.7),
    ("64.7 N s/m", "N.s/m", 64.7),
    ("864 kg/m^3", "kg/m^3", 864.0),
    ("16875 kg m^-7", "kg/m^7", 16875.0),
    ("2 bar", "Pa", 2e5),
    ("1 L", "m^3", 1e-3),
    ("3 um", "m", 3e-6),
    ("3 µm", "m", 3e-6),
    ("246 g", "kg", 0.246),
    ("1 MPa", "N/m^2", 1e6),
    ("-1.5 mm", "m", -1.5e-3),
    ("1 N.m", "J", 1.0),
    ("2 cm", "m", 0.02),
    ("10 1/s", "Hz", 10.0),
    ("1e5", "Pa", 1e5),          # YAML reads 1e5 as text
    (42, "N", 42.0),
    (0.5, "1", 0.5),
])
def test_quantities_convert_to_si(text, unit, expected):
    assert to_si(text, unit) == pytest.approx(expected, rel=1e-14)


def test_degrees_are_dimensionless_radians():
    assert to_si("180 deg", "1") == pytest.approx(math.pi)
    assert to_si("180 deg", "rad") == pytest.approx(math.pi)


def test_a_plain_number_is_in_the_declared_unit():
    # the library declares SI units, so a plain number is SI; a declared 'mm' keeps mm
    assert to_si(8, "mm") == 8.0
    assert to_si("8 m", "mm") == pytest.approx(8000.0)


def test_dimension_error_names_the_value_and_the_expected_dimension():
    with pytest.raises(DimensionError) as err:
        to_si("8 mm/s", "m", what="parameter 'body.L'")
    msg = str(err.value)
    assert "parameter 'body.L' '8 mm/s'" in msg
    assert "m/s (velocity)" in msg and "expected m (length)" in msg
    with pytest.raises(DimensionError, match=r"expected N/m \(stiffness, kg/s\^2\)"):
        to_si("3 N", "N/m")
    with pytest.raises(DimensionError, match="expected 1 \\(dimensionless\\)"):
        to_si("2 kg", "1")


def test_unit_errors_are_parameter_errors_and_value_errors():
    assert issubclass(DimensionError, UnitError)
    assert issubclass(UnitError, ParameterError)
    assert issubclass(UnitError, ValueError)


@pytest.mark.parametrize("text", ["kg**0/0", "m^1/0", "m^1.5/2"])
def test_an_exponent_that_is_not_a_ratio_of_whole_numbers_is_a_unit_error(text):
    """The slow property test found kg**0/0: a ZeroDivisionError from Fraction, not a
    UnitError (1.5/2 was a plain ValueError)."""
    with pytest.raises(UnitError, match="the exponent .* is not a number or a ratio"):
        parse_unit(text)


def test_unknown_unit_suggests_the_closest_symbol():
    with pytest.raises(UnitError, match="unknown unit 'mx'.*Did you mean 'm'"):
        to_si("5 mx", "m")
    with pytest.raises(UnitError, match="'N.s'"):   # two symbols run together
        to_si("5 Ns/m", "N.s/m")
    with pytest.raises(UnitError, match="not a number or a quantity"):
        to_si("fast", "m/s")
    with pytest.raises(UnitError):
        parse_quantity(True)


def test_unit_syntax_errors():
    for bad in ("N/", "m^", "(m", "m)", "2 m", "m^x", "N-m"):
        with pytest.raises(UnitError):
            parse_unit(bad)


def test_an_empty_declared_unit_accepts_any_dimension_in_si():
    assert to_si("8 mm", "") == pytest.approx(0.008)
    assert to_si("8 mm", None) == pytest.approx(0.008)


def test_dimensions_and_their_text():
    assert parse_unit("N").dims == parse_unit("kg.m/s^2").dims
    assert parse_unit("Pa").dims == parse_unit("N/m^2").dims
    assert parse_unit("J").dims == parse_unit("N.m").dims
    assert parse_unit("W").dims == parse_unit("J/s").dims
    assert parse_unit("1").dims == DIMENSIONLESS
    assert parse_unit("N/m/s").dims == parse_unit("N/(m.s)").dims   # left to right
    assert format_dimension(parse_unit("N/m^1.5").dims) == "kg/(m^0.5.s^2)"
    assert describe_dimension(parse_unit("m/s").dims) == "m/s (velocity)"
    assert si_unit("kPa") == "Pa" and si_unit("mm") == "m" and si_unit("ms") == "s"
    assert si_unit("g/cm^3") == "kg/m^3"
    assert is_quantity("8 mm") and is_quantity("3") and not is_quantity("2*x")


def test_every_unit_the_library_declares_parses():
    """Guards the library: a unit string the parser cannot read makes values with units
    unusable for that parameter."""
    bad = []
    for name, cls in registry.component_types().items():
        units = [(p.name, p.unit) for p in cls._parameters.values()]
        units += [(v.name, v.unit) for v in cls._variables.values()]
        units += [(n, p.unit) for n, p in cls._ports.items() if p.unit]
        for what, unit in units:
            try:
                parse_unit(unit)
            except UnitError as err:
                bad.append(f"{name}.{what}: {err}")
    assert not bad, "\n".join(bad)


def test_a_python_parameter_declared_in_mm_is_kept_in_metres():
    """s.parameter('gap', 5.0, unit='mm') used to be 5 m to the Mass it set (the factor
    was dropped); it is now 0.005 m, bounds and typical range too, as in a YAML file."""
    from cedecouple.library import Fixed, Mass, Spring
    s = cd.System("p")
    gap = s.parameter("gap", 5.0, unit="mm", min=1.0, typical=(2.0, 9.0))
    s.add("wall", Fixed())
    s.add("spring", Spring(c=100.0))
    s.add("body", Mass(m=1.0, s0=gap))
    s.connect("wall.flange", "spring.flange_a")
    s.connect("spring.flange_b", "body.flange_a")
    m = s.compile()
    assert m.defaults["gap"] == pytest.approx(0.005, rel=1e-15) and m.units["gap"] == "m"
    assert list(m.initial_state()) == [pytest.approx(0.005, rel=1e-15), 0.0]
    decl = m.free_params["gap"].decl
    assert decl.min == pytest.approx(1e-3) and decl.typical == pytest.approx((2e-3, 9e-3))
    with pytest.raises(cd.ParameterError, match="must be >= 0.001 m"):
        m.simulate(params={"gap": 0.0005}, t_end=0.01)


def test_an_output_declared_in_a_unit_with_a_factor_is_refused(tmp_path):
    """An output is computed in SI: 'unit: mm' on a length in metres labelled 0.005 m as
    0.005 mm (and the FMU declared it so); it is an error at its line, naming the SI unit."""
    path = tmp_path / "mm.yaml"
    path.write_text("name: mm\ncomponents:\n  wall: {type: Fixed}\n  spring: {type: Spring, c: 100 N/m}\n"
                    "  body: {type: Mass, m: 1 kg, s0: 5 mm}\nconnections:\n  - [wall.flange, spring.flange_a]\n"
                    "  - [spring.flange_b, body.flange_a]\noutputs:\n  gap_out: {expr: body.s, unit: mm}\n")
    with pytest.raises(cd.ModelError, match=r"mm.yaml:10: outputs.gap_out: .*unit 'mm' is 0.001 m.*declare it in m"):
        cd.load(path)


SIGNAL_YAML = """
name: sig
components:
  c: {type: Constant, k: 2}
  f: {type: SignalForce}
  body: {type: Mass, m: 1 kg}
connections:
  - [c.y, f.f]
  - [f.flange, body.flange_a]
outputs:
  push: {expr: c.y.u, unit: N}
"""


def test_a_signal_port_without_a_unit_carries_the_unit_of_the_port_it_drives():
    """A Constant's y drives a SignalForce's f [N]: y.u is a force, not dimensionless
    "1", so an output of it declared in N compiled only as a DimensionError (1 against N)."""
    from cedecouple.io.yamlio import loads
    model = loads(SIGNAL_YAML).compile()
    assert model.units["c.y.u"] == "N" and model.units["f.f.u"] == "N"
    r = model.simulate(t_end=1.0, n_out=3)
    assert r["body.s"][-1] == pytest.approx(0.5 * 2.0 * 1.0**2, rel=1e-9)  # F t^2 / (2 m)
    free = loads(SIGNAL_YAML.replace("c.y, f.f", "c.y, f.f").replace("{expr: c.y.u, unit: N}",
                                                                      "{expr: c.y.u}"))
    assert free.compile().units["push"] == "N"  # the output's unit follows
