"""Physical units: parse unit texts such as ``"mm"``, ``"N/m"`` or ``"N.s/m^2.5"`` into a
factor to SI and a dimension (:mod:`cedecouple.core.dimensions`); quantities with a value
(``"8 mm"``) are read and converted by :mod:`cedecouple.core.quantities`.

Units are written as products and quotients of symbols, each with an optional SI prefix
and exponent:

``N/m``, ``N.s/m``, ``N*s/m``, ``kg m^-7`` (a space multiplies too), ``m^3/s``,
``N.s/m^2.5``, ``m/s^2``, ``kg/(m.s)``, ``1/s``, ``1`` (dimensionless).
Products and quotients are read left to right (``N/m.s`` is ``(N/m).s``); write
``N/(m.s)`` for the other meaning.

Symbols: ``kg g m s N Pa J W Hz L bar rad deg`` and ``1``; prefixes
``G M k c m u µ n`` (``mm``, ``ms``, ``kPa``, ``MPa``, ``um``, ``µm``, ``mg``...).

>>> parse_unit("mm").factor
0.001
>>> si_unit("N.s/m^2.5")
'N.s/m^2.5'
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from fractions import Fraction

from ..errors import ParameterError, suggest
from .dimensions import DIMENSIONLESS, Dims, _add, _d, _powers_text

__all__ = [
    "UnitError",
    "DimensionError",
    "Unit",
    "MAX_UNIT_EXPONENT",
    "MAX_UNIT_LENGTH",
    "parse_unit",
    "unit_dimension",
    "si_unit",
    "unit_powers",
]


class UnitError(ParameterError):
    """A unit or quantity could not be read (unknown symbol, bad syntax)."""


class DimensionError(UnitError):
    """A value has a dimension other than the one expected."""


@dataclass(frozen=True)
class Unit:
    """A unit: ``factor`` to SI, ``dims`` exponents of (kg, m, s), and the SI-coherent
    text (prefixes removed, e.g. ``"mm"`` -> ``"m"``) in ``si_text``."""

    factor: float
    dims: Dims
    si_text: str = "1"

    @property
    def dimensionless(self) -> bool:
        return all(d == 0 for d in self.dims)


MAX_UNIT_EXPONENT = 24  #: largest magnitude of a unit exponent (``m^24``)
MAX_UNIT_LENGTH = 200  #: longest unit or quantity text read


# symbol -> (factor to SI, dims, SI-coherent replacement text, prefixable)
_SYMBOLS: dict[str, tuple[float, Dims, str, bool]] = {
    "kg": (1.0, _d(kg=1), "kg", False),
    "g": (1e-3, _d(kg=1), "kg", True),
    "m": (1.0, _d(m=1), "m", True),
    "s": (1.0, _d(s=1), "s", True),
    "N": (1.0, _d(kg=1, m=1, s=-2), "N", True),
    "Pa": (1.0, _d(kg=1, m=-1, s=-2), "Pa", True),
    "J": (1.0, _d(kg=1, m=2, s=-2), "J", True),
    "W": (1.0, _d(kg=1, m=2, s=-3), "W", True),
    "Hz": (1.0, _d(s=-1), "Hz", True),
    "L": (1e-3, _d(m=3), "m^3", True),
    "bar": (1e5, _d(kg=1, m=-1, s=-2), "Pa", True),
    "rad": (1.0, DIMENSIONLESS, "rad", True),
    "deg": (math.pi / 180.0, DIMENSIONLESS, "rad", False),
}
_PREFIXES = {"G": 1e9, "M": 1e6, "k": 1e3, "c": 1e-2, "m": 1e-3, "u": 1e-6, "µ": 1e-6,
             "μ": 1e-6, "n": 1e-9}


class _UnitParser:
    """Recursive descent over: product := power (('.'|'*'|'/'|' ') power)*;
    power := atom ('^' number)?; atom := symbol | '1' | '(' product ')'."""

    def __init__(self, text: str, keep_prefixes: bool = False):
        self.text = text
        self.keep_prefixes = keep_prefixes  # parts name the symbols as written ("mm", "L")
        self.toks: list[tuple[str, str]] = []
        pos = 0
        s = text.strip()
        while pos < len(s):
            if s.startswith("**", pos):
                self.toks.append(("op", "^"))
                pos += 2
                continue
            if s[pos].isspace():
                # a space between two atoms multiplies
                while pos < len(s) and s[pos].isspace():
                    pos += 1
                self.toks.append(("space", " "))
                continue
            m = re.match(r"[+-]?\d+(?:\.\d+)?(?:/\d+)?|[A-Za-zµμ]+|[./*^()]", s[pos:])
            if not m:
                raise UnitError(f"unit '{text}': unexpected character '{s[pos]}'")
            tok = m.group(0)
            kind = "sym" if tok[0].isalpha() or tok[0] in "µμ" else ("op" if tok in "./*^()" else "num")
            self.toks.append((kind, tok))
            pos += len(tok)
        self.i = 0

    def peek(self):
        # spaces next to an operator carry no meaning
        while self.i < len(self.toks) and self.toks[self.i][0] == "space":
            nxt = self.toks[self.i + 1] if self.i + 1 < len(self.toks) else None
            prv = self.toks[self.i - 1] if self.i > 0 else None
            if (nxt is None or nxt[0] == "op" and nxt[1] in "./*^)"
                    or prv is None or prv[0] == "op" and prv[1] in "./*^("):
                self.i += 1
                continue
            break
        return self.toks[self.i] if self.i < len(self.toks) else None

    def take(self):
        tok = self.peek()
        self.i += 1
        return tok

    def parse(self):
        factor, dims, parts = self.product()
        if self.peek() is not None:
            raise UnitError(f"unit '{self.text}': unexpected '{self.peek()[1]}'")
        return factor, dims, parts

    def product(self):
        factor, dims, parts = self.power()
        while True:
            tok = self.peek()
            if tok is None or tok == ("op", ")"):
                return factor, dims, parts
            if tok in (("op", "."), ("op", "*"), ("space", " ")):
                self.take()
                f2, d2, p2 = self.power()
                factor, dims, parts = factor * f2, _add(dims, d2), parts + p2
            elif tok == ("op", "/"):
                self.take()
                f2, d2, p2 = self.power()
                factor, dims = factor / f2, _add(dims, d2, -1)
                parts = parts + [(s, -e) for s, e in p2]
            else:
                raise UnitError(f"unit '{self.text}': unexpected '{tok[1]}'")

    def power(self):
        factor, dims, parts = self.atom()
        tok = self.peek()
        if tok == ("op", "^"):
            self.take()
            num = self.take()
            if num is None or num[0] != "num":
                raise UnitError(f"unit '{self.text}': '^' must be followed by a number")
            try:
                e = Fraction(num[1]) if "/" in num[1] else Fraction(num[1]).limit_denominator(1000)
            except (ValueError, ZeroDivisionError):  # 1/0, 1.5/2
                raise UnitError(f"unit '{self.text}': the exponent {num[1]} is not a number or a "
                                "ratio of whole numbers with a non-zero denominator") from None
            if abs(e) > MAX_UNIT_EXPONENT:
                raise UnitError(f"unit '{self.text}': the exponent {num[1]} is larger than "
                                f"{MAX_UNIT_EXPONENT} in magnitude (the limit of a unit exponent)")
            factor = factor ** float(e)
            dims = tuple(d * e for d in dims)
            parts = [(s, x * e) for s, x in parts]
        return factor, dims, parts

    def atom(self):
        tok = self.take()
        if tok is None:
            raise UnitError(f"unit '{self.text}' ends too early")
        kind, val = tok
        if tok == ("op", "("):
            out = self.product()
            if self.take() != ("op", ")"):
                raise UnitError(f"unit '{self.text}': missing ')'")
            return out
        if kind == "num":
            if val != "1":
                raise UnitError(f"unit '{self.text}': a number ({val}) may appear only as an "
                                "exponent or as '1'")
            return 1.0, DIMENSIONLESS, []
        if kind == "sym":
            factor, dims, si = _symbol(val, self.text)
            return factor, dims, [(val if self.keep_prefixes else si, Fraction(1))]
        raise UnitError(f"unit '{self.text}': unexpected '{val}'")


def _symbol(sym: str, text: str):
    if sym in _SYMBOLS:
        f, d, si, _ = _SYMBOLS[sym]
        return f, d, si
    if len(sym) > 1 and sym[0] in _PREFIXES and sym[1:] in _SYMBOLS and _SYMBOLS[sym[1:]][3]:
        f, d, si, _ = _SYMBOLS[sym[1:]]
        return _PREFIXES[sym[0]] * f, d, si
    split = _split_product(sym)
    if split:
        hint = f" Separate the symbols of a product with '.' or '*': '{split}'."
    else:
        hint = suggest(sym, list(_SYMBOLS) + ["mm", "ms", "kPa", "MPa", "um"])
    raise UnitError(f"unknown unit '{sym}' in '{text}'.{hint} Known symbols: "
                    + ", ".join(_SYMBOLS) + "; prefixes: " + ", ".join(k for k in _PREFIXES if k != "μ"))


def _known_symbol(sym: str) -> bool:
    return sym in _SYMBOLS or (len(sym) > 1 and sym[0] in _PREFIXES and sym[1:] in _SYMBOLS
                               and _SYMBOLS[sym[1:]][3])


def _split_product(sym: str) -> str | None:
    """'Ns' -> 'N.s' when a run of letters is two known symbols written together."""
    for k in range(1, len(sym)):
        a, b = sym[:k], sym[k:]
        if _known_symbol(a) and _known_symbol(b) and _symbol(a, "")[1] != _symbol(b, "")[1]:
            return a + "." + b   # two symbols of different dimensions: a product ('Ns')
    return None


def _render(parts) -> str:
    """SI-coherent text from (symbol, exponent) factors, merging equal symbols."""
    acc: dict[str, Fraction] = {}
    for s, e in parts:
        if s == "m^3":
            s, e = "m", e * 3
        acc[s] = acc.get(s, Fraction(0)) + e
    return _powers_text(acc.items())


_UNIT_CACHE: dict[str, Unit] = {}


def parse_unit(text: str) -> Unit:
    """Parse a unit string into a :class:`Unit` (factor to SI and dimension).

    >>> parse_unit("kPa").factor
    1000.0
    >>> parse_unit("N/m^1.5").si_text
    'N/m^1.5'
    """
    if not isinstance(text, str):
        raise UnitError(f"a unit must be text, got {text!r}")
    key = text.strip()
    if key in _UNIT_CACHE:
        return _UNIT_CACHE[key]
    if key in ("", "1", "-"):
        u = Unit(1.0, DIMENSIONLESS, "1")
    else:
        if len(key) > MAX_UNIT_LENGTH:
            raise UnitError(f"unit '{key[:40]}...' is longer than {MAX_UNIT_LENGTH} characters")
        factor, dims, parts = _UnitParser(key).parse()
        if not (math.isfinite(factor) and factor > 0):
            raise UnitError(f"unit '{key}': its factor to SI ({factor:g}) is out of the range "
                            "of floating-point numbers")
        u = Unit(float(factor), tuple(Fraction(d) for d in dims), _render(parts))
    _UNIT_CACHE[key] = u
    return u


def unit_dimension(text: str | None) -> Dims | None:
    """The dimension of a declared unit, or None if it is empty/unchecked or unreadable."""
    if text is None or not str(text).strip() or str(text).strip() in ("?", "any"):
        return None
    try:
        return parse_unit(text).dims
    except UnitError:
        return None


def si_unit(text: str) -> str:
    """The SI-coherent unit text of a unit (``"mm"`` -> ``"m"``, ``"kPa"`` -> ``"Pa"``)."""
    return parse_unit(text).si_text


def unit_powers(text: str) -> dict[str, Fraction]:
    """The symbols of a unit as written, prefixes kept, with their summed exponents
    (``"m/(N/m)"`` -> ``{"m": 2, "N": -1}``; a zero exponent is kept)."""
    powers: dict[str, Fraction] = {}
    for sym, e in _UnitParser(text.strip(), keep_prefixes=True).parse()[2]:
        powers[sym] = powers.get(sym, Fraction(0)) + e
    return powers
