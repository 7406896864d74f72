"""Quantities: a number with an optional unit (``"8 mm"``, ``"2.19e5 N/m"``) read from
text, and converted to a parameter's declared unit after checking its dimension. A
plain number is already in the declared unit. The units themselves are read by
:func:`cedecouple.core.units.parse_unit`; errors are its :class:`UnitError` and
:class:`DimensionError`, naming the value.

>>> to_si("8 mm", "m")
0.008
>>> to_si("70 ms", "s")
0.07
>>> to_si("1 kPa", "Pa")
1000.0
>>> to_si(5, "m/s^2")
5.0
"""

from __future__ import annotations

import math
import re

from .dimensions import describe_dimension
from .units import DimensionError, MAX_UNIT_LENGTH, Unit, UnitError, parse_unit, unit_dimension

__all__ = ["parse_quantity", "is_quantity", "to_si"]

_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_NUMBER_RE = re.compile(r"\s*(" + _NUMBER + r")\s*(.*?)\s*$", re.S)


def parse_quantity(text) -> tuple[float, Unit | None]:
    """Split ``"8 mm"`` into (8.0, Unit(mm)); a plain number has unit None.

    >>> parse_quantity("2.19e5 N/m")[0]
    219000.0
    >>> parse_quantity("3")
    (3.0, None)
    """
    if isinstance(text, bool):
        raise UnitError(f"expected a number or a quantity with a unit, got the boolean {text}")
    if isinstance(text, (int, float)):
        return _finite(text, text), None
    if not isinstance(text, str):
        raise UnitError(f"expected a number or a quantity such as '8 mm', got {_cut(repr(text))}")
    if len(text) > MAX_UNIT_LENGTH:
        raise UnitError(f"'{text[:40]}...' is longer than {MAX_UNIT_LENGTH} characters, "
                        "not a number or a quantity")
    m = _NUMBER_RE.match(text)
    if not m:
        raise UnitError(f"'{text}' is not a number or a quantity such as '8 mm'")
    value = _finite(m.group(1), text)
    rest = m.group(2)
    if not rest:
        return value, None
    if re.match(r"\s*,\d", rest):  # '1,5': a decimal comma, not a unit
        raise UnitError(f"a decimal comma? write '{text.replace(',', '.', 1)}'")
    return value, parse_unit(rest)


def _finite(number, shown) -> float:
    """``float(number)``, refusing infinities, NaN and integers beyond the float range."""
    big = isinstance(number, int) and abs(number) > int(1.7976931348623157e308)  # float max
    value = math.inf if big else float(number)
    if not math.isfinite(value):
        raise UnitError(f"'{_cut(shown)}' is not a finite number (the largest is about 1.8e308)")
    return value


def _cut(value, limit: int = 40) -> str:
    """``str(value)`` shortened to about ``limit`` characters, for messages."""
    text = str(value)
    return text if len(text) <= limit else f"{text[:limit // 2]}...({len(text)} characters)"


def is_quantity(text) -> bool:
    """True if ``text`` reads as a number with an optional unit."""
    try:
        parse_quantity(text)
        return True
    except UnitError:
        return False


def to_si(value, unit: str | None = None, what: str = "value") -> float:
    """Convert a number or quantity text into the declared unit ``unit``.

    A plain number is already in the declared unit. A quantity with a unit is converted
    (the library declares SI units, so this is the SI value) after checking that its
    dimension is the declared one; ``unit`` None, ``""`` or ``"any"`` accepts any
    dimension (the SI value is returned). ``what`` names the value in error messages
    (``"parameter 'mass.m'"``).

    >>> to_si("1.35e6 N.s/m^2.5", "N.s/m^2.5")
    1350000.0
    >>> to_si("7.63e-5 m^3", "m^3")
    7.63e-05
    """
    try:
        number, qunit = parse_quantity(value)
    except UnitError as err:
        text = str(err)
        if text.startswith(f"'{value}' ") or text.startswith(f"'{_cut(value)}' "):
            raise UnitError(f"{what} {text}") from None
        raise UnitError(f"{what} '{_cut(value)}': {text}") from None
    if qunit is None:
        return number
    expected = unit_dimension(unit)
    if expected is None:
        if unit is not None and str(unit).strip() not in ("", "?", "any"):
            # declared unit unreadable: accept only plain numbers
            parse_unit(unit)  # raises a UnitError naming the bad declared unit
        return _in_range(number * qunit.factor, what, value)
    if tuple(qunit.dims) != tuple(expected):
        raise DimensionError(
            f"{what} '{value}' has dimension {describe_dimension(qunit.dims)}, expected "
            f"{describe_dimension(expected, unit)}")
    return _in_range(number * qunit.factor / parse_unit(unit).factor, what, value)


def _in_range(si: float, what: str, value) -> float:
    if math.isfinite(si):
        return si
    raise UnitError(f"{what} '{value}' is out of the float range once converted")

