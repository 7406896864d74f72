"""Units as a reader wants them: the named SI unit of a dimension (``N`` rather than
``kg.m/s^2``), a quantity with an SI prefix (``10 ms``) and the unit of a derivative
(``N/m`` for d force / d length), all on top of :mod:`cedecouple.core.units` and
:mod:`cedecouple.core.dimensions`."""

from __future__ import annotations

import math
import re

from .dimensions import DIMENSIONLESS, _powers_text, format_dimension
from .units import UnitError, parse_unit, unit_dimension, unit_powers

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
    ``EngFormatter``, 6 significant digits) where the unit parser reads it back (``G`` to
    ``n``: ``1e-12 m`` stays ``1e-12 m``, not ``1 pm``), else ``%.4g unit``. A finite value
    printed in a unit :func:`~cedecouple.core.units.parse_unit` reads parses back to the
    value shown.

    >>> format_quantity(0.008, "m"), format_quantity(2.19e5, "N/m"), format_quantity(0.048, "kg")
    ('8 mm', '219 kN/m', '0.048 kg')
    """
    v = float(value)
    plain = unit in ("", "1") or unit.startswith(("kg", "1/")) or "^" in unit.split("/")[0]
    prefixed = None if plain or not math.isfinite(v) else _prefixed(v, unit)
    number = f"{v:.4g}" if not math.isfinite(v) or math.isfinite(float(f"{v:.4g}")) else repr(v)
    return prefixed or number + ("" if unit in ("", "1") else f" {unit}")  # repr: 1.797e308


def _prefixed(value: float, unit: str) -> str | None:
    """``value`` in ``unit`` with the SI prefix ``EngFormatter`` picks, None where the unit
    parser does not read that prefix back on that unit as that power of ten (``p``, ``T``,
    a unit that takes none: ``deg``, ``mm``, ``(m/s)/Pa``)."""
    from matplotlib.ticker import EngFormatter
    text = EngFormatter(unit=unit, places=None, sep=" ")(value).replace("\u2212", "-")
    text = text.replace("\u00b5", MICRO).replace("\u03bc", MICRO)
    number, _, shown = text.partition(" ")
    prefix = shown[:len(shown) - len(unit)]
    if not shown.endswith(unit) or prefix not in _PREFIX_POWERS:
        return None
    if prefix:
        try:
            factor = parse_unit(shown).factor / parse_unit(unit).factor
        except UnitError:
            return None
        if not math.isclose(factor, 10.0 ** _PREFIX_POWERS[prefix], rel_tol=1e-12):
            return None
    return text if _NUMBER.fullmatch(number) else None


#: the prefixes EngFormatter writes that the unit parser reads, with their powers of ten
_PREFIX_POWERS = {"G": 9, "M": 6, "k": 3, "": 0, "m": -3, MICRO: -6, "u": -6, "\u00b5": -6,
                  "n": -9}
_NUMBER = re.compile(r"-?\d+(\.\d+)?")


def unit_quotient(numerator: str, denominator: str) -> str:
    """The unit of a derivative d(numerator)/d(denominator), as a reader writes it: "1"
    for equal units, ``N/Pa`` for two plain units, a named unit for a compound quotient
    that has one, else the shortest of the two texts divided, their symbols' powers
    merged (``m^2/N`` for m per N/m) and the SI-base text; "" if either is unknown. The
    text parses back to the quotient's dimension and factor to SI.

    >>> unit_quotient("N", "m"), unit_quotient("N", "Pa"), unit_quotient("m", "N/m"), unit_quotient("m/s", "Pa")
    ('N/m', 'N/Pa', 'm^2/N', '(m/s)/Pa')
    """
    num, den = unit_dimension(numerator or None), unit_dimension(denominator or None)
    if num is None or den is None:
        return ""
    dims = tuple(a - b for a, b in zip(num, den))
    den_factor = parse_unit(denominator).factor
    coherent = parse_unit(numerator).factor == den_factor  # the quotient's factor to SI is 1
    if dims == DIMENSIONLESS and coherent:
        return "1"
    if den == DIMENSIONLESS and den_factor == 1.0:
        return numerator
    if num != DIMENSIONLESS and _simple(numerator) and _simple(denominator):
        return f"{numerator}/{denominator}"
    named = unit_text(dims)
    if named in _PREFERRED and coherent:
        return named
    top = "1" if num == DIMENSIONLESS else numerator if "/" not in numerator else f"({numerator})"
    divided = f"{top}/{denominator}" if _simple(denominator) else f"{top}/({denominator})"
    powers = unit_powers(numerator) if num != DIMENSIONLESS else {}
    for sym, e in unit_powers(denominator).items():
        powers[sym] = powers.get(sym, 0) - e
    texts = [divided, _powers_text(powers.items())] + ([format_dimension(dims)] if coherent else [])
    return min(texts, key=len)  # the first of the shortest


def _simple(unit: str) -> bool:
    return not any(c in unit for c in "/.*^")
