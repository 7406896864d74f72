"""Units as a reader wants them: the named SI unit of a dimension (``N`` rather than
``kg.m/s^2``), a quantity with an SI prefix (``10 ms``) and the unit of a derivative
(``N/m`` for d force / d length), all on top of :mod:`cedecouple.core.units` and
:mod:`cedecouple.core.dimensions`."""

from __future__ import annotations

import math

from .dimensions import DIMENSIONLESS, format_dimension
from .units import parse_unit, unit_dimension

__all__ = ["unit_text", "format_quantity", "unit_quotient", "declared_unit", "MICRO"]

#: how the micro prefix is written: the command line sets "u" where its streams cannot
#: write the micro sign (PYTHONIOENCODING=ascii, a C locale)
MICRO = "\u00b5"

_PREFERRED = ("N", "Pa", "J", "W", "m", "s", "kg", "m/s", "m/s^2", "m^2", "m^3", "m^3/s", "N/m",
              "N.s/m", "kg/m^3", "1/s", "1")


def unit_text(dims) -> str:
    """A readable SI unit for a dimension: ``N`` rather than ``kg.m/s^2``; "" if None.

    >>> unit_text(parse_unit("kg.m/s^2").dims)
    'N'
    """
    if dims is None:
        return ""
    for u in _PREFERRED:
        if parse_unit(u).dims == tuple(dims):
            return u
    return format_dimension(dims)


def declared_unit(unit: str | None) -> str:
    """A declared unit as a reference shows it: ``"any"`` for a parameter declared with
    ``unit=""`` (it takes a value of any dimension, a signal source's level), not an
    empty ``[]`` beside the ``[1]`` of a dimensionless one; other units as they are."""
    return "any" if unit in ("", None) else str(unit)


def format_quantity(value: float, unit: str = "") -> str:
    """``0.01, "s"`` -> ``"10 ms"``: an SI prefix for a simple unit (matplotlib's
    ``EngFormatter``), else ``%.4g unit``.

    >>> format_quantity(0.008, "m"), format_quantity(2.19e5, "N/m"), format_quantity(0.048, "kg")
    ('8 mm', '219 kN/m', '0.048 kg')
    """
    v = float(value)
    plain = unit in ("", "1") or unit.startswith(("kg", "1/")) or "^" in unit.split("/")[0]
    if plain or not math.isfinite(v):
        return f"{v:.4g}" + ("" if unit in ("", "1") else f" {unit}")
    from matplotlib.ticker import EngFormatter
    text = EngFormatter(unit=unit, places=None, sep=" ")(v).replace("\u2212", "-")
    return text.replace("\u00b5", MICRO).replace("\u03bc", MICRO)


def unit_quotient(numerator: str, denominator: str) -> str:
    """The unit of a derivative d(numerator)/d(denominator), as a reader writes it: "1"
    for equal dimensions, ``N/Pa`` for two plain units, a named unit for a compound
    quotient that has one, else the two texts divided; "" if either is unknown.

    >>> unit_quotient("N", "m"), unit_quotient("N", "Pa"), unit_quotient("s", "s"), unit_quotient("m/s", "Pa")
    ('N/m', 'N/Pa', '1', '(m/s)/Pa')
    """
    num, den = unit_dimension(numerator or None), unit_dimension(denominator or None)
    if num is None or den is None:
        return ""
    dims = tuple(a - b for a, b in zip(num, den))
    if dims == DIMENSIONLESS:
        return "1"
    if den == DIMENSIONLESS:
        return numerator
    if num != DIMENSIONLESS and _simple(numerator) and _simple(denominator):
        return f"{numerator}/{denominator}"
    named = unit_text(dims)
    if named in _PREFERRED:
        return named
    top = "1" if num == DIMENSIONLESS else numerator if "/" not in numerator else f"({numerator})"
    return f"{top}/{denominator}" if _simple(denominator) else f"{top}/({denominator})"


def _simple(unit: str) -> bool:
    return not any(c in unit for c in "/.*^")
