"""Dimensions: exponents of the base dimensions mass [kg], length [m] and time [s], as a
tuple of Fractions (a Hunt-Crossley stiffness is N/m^1.5), with the arithmetic the unit
parser needs and the texts messages show: the SI-base text of a dimension
(``kg.m/s^2``), its name (``force``) and both together. Reading unit texts is
:mod:`cedecouple.core.units`; this module reads none.

>>> format_dimension((Fraction(1), Fraction(-3, 2), Fraction(-1)))
'kg/(m^1.5.s)'
>>> describe_dimension(_d(kg=1, s=-2), "N/m")
'N/m (stiffness, kg/s^2)'
"""

from __future__ import annotations

from fractions import Fraction

__all__ = ["Dims", "DIMENSIONLESS", "format_dimension", "dimension_name", "describe_dimension",
           "solve_dimension"]

Dims = tuple  # (kg, m, s) exponents as Fractions

_Z = Fraction(0)
DIMENSIONLESS: Dims = (_Z, _Z, _Z)


def _d(kg=0, m=0, s=0) -> Dims:
    return (Fraction(kg), Fraction(m), Fraction(s))


def _add(a: Dims, b: Dims, sign: int = 1) -> Dims:
    return tuple(x + sign * y for x, y in zip(a, b))


# dimensions with a name, for messages
_NAMED = {
    DIMENSIONLESS: "dimensionless",
    _d(m=1): "length",
    _d(s=1): "time",
    _d(kg=1): "mass",
    _d(m=1, s=-1): "velocity",
    _d(m=1, s=-2): "acceleration",
    _d(kg=1, m=1, s=-2): "force",
    _d(kg=1, m=-1, s=-2): "pressure",
    _d(kg=1, m=2, s=-2): "energy",
    _d(kg=1, m=2, s=-3): "power",
    _d(kg=1, s=-2): "stiffness",
    _d(kg=1, s=-1): "damping",
    _d(m=2): "area",
    _d(m=3): "volume",
    _d(m=3, s=-1): "volumetric flow",
    _d(kg=1, m=-3): "density",
    _d(s=-1): "frequency",
}
_BASE_NAMES = ("kg", "m", "s")


def _powers_text(pairs) -> str:
    """``kg.m/s^2`` from (symbol, exponent) pairs; zero exponents are left out."""
    pairs = list(pairs)
    num = [(s, e) for s, e in pairs if e > 0]
    den = [(s, -e) for s, e in pairs if e < 0]

    def one(s, e):
        return s if e == 1 else f"{s}^{_fmt_exp(e)}"

    text = ".".join(one(s, e) for s, e in num) or "1"
    if den:
        d = ".".join(one(s, e) for s, e in den)
        text += "/" + (f"({d})" if len(den) > 1 else d)
    return text


def _fmt_exp(e: Fraction) -> str:
    if e.denominator == 1:
        return str(e.numerator)
    f = float(e)
    return f"{f:g}" if f == round(f, 6) else f"{e.numerator}/{e.denominator}"


def format_dimension(dims: Dims) -> str:
    """An SI-base text for a dimension, e.g. ``kg.m/s^2``."""
    return _powers_text(zip(_BASE_NAMES, dims))


def dimension_name(dims) -> str:
    """The name of a dimension ("force", "velocity"...), or "" if it has none here."""
    return "" if dims is None else _NAMED.get(tuple(dims), "")


def describe_dimension(dims: Dims, unit_text: str | None = None) -> str:
    """``"N/m (stiffness, kg/s^2)"``-style text for messages."""
    base = format_dimension(dims)
    name = _NAMED.get(tuple(dims))
    if unit_text and unit_text.strip() not in (base,):
        inner = ", ".join(x for x in (name, base) if x)
        return f"{unit_text} ({inner})"
    return f"{base} ({name})" if name and name != base else base


def solve_dimension(dimension_with, target: Dims) -> Dims | None:
    """The dimension x of the one name of unknown unit in an expression that makes the
    expression's dimension ``target``; ``dimension_with(x)`` is the expression's dimension
    with that name of dimension x (None where unknown or inconsistent). A product, quotient
    or power is ``base + degree x``, solved for x; a sum (``p + body.L``) takes the other
    term's. None where no x, or every x, gives ``target`` (``p / p``, ``sign(p)``).

    >>> solve_dimension(lambda x: tuple(2 * e for e in x), _d(m=2)) == _d(m=1)
    True
    """
    target = tuple(Fraction(t) for t in target)
    base, probe = dimension_with(DIMENSIONLESS), dimension_with(_d(kg=1))
    candidates = [target]
    if base is not None and probe is not None and probe[0] != base[0]:
        degree = Fraction(probe[0]) - Fraction(base[0])
        candidates.insert(0, tuple((t - Fraction(b)) / degree for t, b in zip(target, base)))
    for x in candidates:
        if _same(dimension_with(x), target) and not (x != DIMENSIONLESS
                                                    and _same(base, target)):
            return x
    return None


def _same(a, b) -> bool:
    return a is not None and tuple(a) == tuple(b)
