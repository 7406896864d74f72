"""Parameters: the symbolic values a component or system declares, with units and bounds."""

from __future__ import annotations

import copy
import math

import casadi as ca
import numpy as np

from ..errors import ParameterError

__all__ = ["Parameter", "GivenQuantity"]


class Parameter:
    """A symbolic parameter: default value, unit, bounds and a one-line doc.

    ``positive`` / ``nonnegative`` / ``min`` / ``max`` are checked on every numeric value
    the parameter takes, with an error that names the flattened parameter. ``typical``
    ``(low, high)`` [declared unit] is the range a designer expects: a value outside it is
    allowed, with a :class:`~cedecouple.errors.ParameterWarning` (a bare number is in the
    declared unit, so ``orifice_radius = 8`` means 8 m).
    """

    def __init__(self, default: float | None = None, unit: str = "1", doc: str = "", *,
                 min: float | None = None, max: float | None = None,
                 positive: bool = False, nonnegative: bool = False,
                 typical: tuple[float, float] | None = None):
        declared = unit
        factor, unit = _si(unit)
        min, max = (_bound(b, v, declared, factor) for b, v in (("min", min), ("max", max)))
        if typical is not None:
            if isinstance(typical, (str, bytes)) or not hasattr(typical, "__len__") or len(typical) != 2:
                raise ParameterError(f"typical must be (low, high), got {typical!r:.60}")
            typical = tuple(_bound("typical", v, declared, factor) for v in typical)
        for flag, v in (("positive", positive), ("nonnegative", nonnegative)):
            if not isinstance(v, (bool, np.bool_)):
                raise ParameterError(f"{flag} must be True or False, got {v!r:.40}")
        if min is not None and max is not None and not min <= max:
            raise ParameterError(f"min ({min:g}) exceeds max ({max:g})")
        if factor != 1.0:  # declared in mm, ms, kPa, ...: kept in SI, as a YAML file's are
            if isinstance(default, ca.SX):
                raise ParameterError(f"a parameter bound to an expression is in SI units: declare "
                                     f"'{unit}', not a unit with a factor to it")
            default = None if default is None or isinstance(default, bool) else float(default) * factor
        self.default = default
        self.unit = unit
        self.doc = doc
        self.min = min
        self.max = max
        self.positive = bool(positive)
        self.nonnegative = bool(nonnegative)
        if typical is not None:
            lo, hi = typical
            if not lo <= hi:
                raise ParameterError(f"typical range [{lo:g}, {hi:g}]: low must not exceed high")
        self.typical = typical
        self.name = ""
        #: True for a top-level signal input (:meth:`cedecouple.System.input`): a value
        #: that another tool (or a function of time, a table) sets while the model runs
        self.is_input = False

    def __set_name__(self, owner, name):
        self.name = name

    def check(self, flat_name: str, value: float) -> None:
        """Raise ParameterError if ``value`` violates this parameter's bounds."""
        v = float(value)
        unit = "" if self.unit in ("1", "") else f" {self.unit}"
        if math.isnan(v):
            raise ParameterError(f"parameter '{flat_name}' is NaN")
        if math.isinf(v):
            raise ParameterError(f"parameter '{flat_name}' is infinite ({v}); give a finite value")
        if self.positive and not v > 0:
            raise ParameterError(f"parameter '{flat_name}' must be positive, got {v:g}{unit}")
        if self.nonnegative and not v >= 0:
            raise ParameterError(f"parameter '{flat_name}' must be non-negative, got {v:g}{unit}")
        if self.min is not None and v < self.min:
            raise ParameterError(f"parameter '{flat_name}' must be >= {self.min:g}{unit}, got {v:g}{unit}")
        if self.max is not None and v > self.max:
            raise ParameterError(f"parameter '{flat_name}' must be <= {self.max:g}{unit}, got {v:g}{unit}")

    def atypical(self, flat_name: str, value: float) -> str | None:
        """The warning for a ``value`` outside the ``typical`` range, or None."""
        if self.typical is None:
            return None
        lo, hi = self.typical
        v = float(value)
        if lo <= v <= hi:
            return None
        from .unitformat import format_quantity
        unit = "" if self.unit in ("1", "") else self.unit
        return (f"parameter '{flat_name}' = {format_quantity(v, unit)} is outside its typical range "
                f"{format_quantity(lo, unit)} to {format_quantity(hi, unit)}" + self._milli_hint(v, v))

    def _milli_hint(self, low: float, high: float) -> str:
        """'; a bare number is in m: did you mean 4 mm to 12 mm?' where ``low``..``high``
        [SI] is outside the typical range and a thousandth of it inside (the prefix left
        out), else ''."""
        from .unitformat import format_quantity
        unit = "" if self.unit in ("1", "") else self.unit
        lo, hi = self.typical
        if not unit or not lo <= low * 1e-3 <= high * 1e-3 <= hi:
            return ""
        meant = format_quantity(low * 1e-3, unit) + (
            "" if low == high else " to " + format_quantity(high * 1e-3, unit))
        return f"; a bare number is in {unit}: did you mean {meant}?"

    def atypical_points(self, flat_name: str, values) -> str | None:
        """One warning for the ``values`` of a study (a sweep's points) outside the
        ``typical`` range: at how many and between which; None where none is."""
        odd = [float(v) for v in values if self.atypical(flat_name, v)]
        if len(set(odd)) < 2:  # none, or one value (a value set for every point)
            return self.atypical(flat_name, odd[0]) if odd else None
        from .unitformat import format_quantity
        unit = "" if self.unit in ("1", "") else self.unit
        lo, hi = self.typical
        return (f"parameter '{flat_name}' is outside its typical range {format_quantity(lo, unit)} to "
                f"{format_quantity(hi, unit)} at {len(odd)} of {len(values)} points "
                f"({format_quantity(min(odd), unit)} to {format_quantity(max(odd), unit)})"
                + self._milli_hint(min(odd), max(odd)))

    def atypical_bounds(self, flat_name: str, lo: float, hi: float) -> str | None:
        """The warning for a design variable's bounds ``lo``..``hi`` reaching outside the
        ``typical`` range, or None."""
        if self.typical is None or self.typical[0] <= lo <= hi <= self.typical[1]:
            return None
        from .unitformat import format_quantity
        unit = "" if self.unit in ("1", "") else self.unit
        return (f"parameter '{flat_name}': the bounds {format_quantity(lo, unit)} to "
                f"{format_quantity(hi, unit)} reach outside its typical range "
                f"{format_quantity(self.typical[0], unit)} to {format_quantity(self.typical[1], unit)}"
                + self._milli_hint(lo, hi))

    def with_unit(self, unit: str) -> "Parameter":
        """This declaration with another SI-coherent ``unit`` (a component instance's,
        :meth:`Component.declaration`); the numbers (default, bounds) are kept as they are."""
        if unit == self.unit:
            return self
        other = copy.copy(self)
        other.unit = unit
        return other

    def describe(self) -> str:
        d = "required" if self.default is None else f"{self.default:g}"
        from .unitformat import declared_unit
        return f"{self.name} = {d} [{declared_unit(self.unit)}] {self.doc}".rstrip()


class GivenQuantity(float):
    """The SI number of a quantity given to a parameter of any dimension (a YAML
    ``threshold: 5 mm`` is 0.005), which keeps the SI ``unit`` it was given in (``"m"``):
    such a parameter's unit is known only once the model is flattened (that of the signal
    it is compared with, :attr:`~cedecouple.core.component.Component.SIGNAL_PARAMETERS`),
    and the flattening checks the quantity against it. Arithmetic gives plain floats."""

    def __new__(cls, value: float, unit: str):
        obj = super().__new__(cls, value)
        obj.unit = unit
        return obj

    def __reduce__(self):  # pickled (a worker's system) and copied with its unit
        return GivenQuantity, (float(self), self.unit)


def _bound(what: str, value, unit: str, factor: float) -> float | None:
    """A bound (``min``, ``max``, an end of ``typical``) in SI: a number in the declared
    ``unit`` (times its ``factor`` to SI), or a quantity text of its dimension; None for
    None. A boolean, NaN or a quantity of another dimension is a ParameterError."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{what}: a boolean ({value}) is not a bound")
    if isinstance(value, str):
        from .quantities import to_si
        si = to_si(value, unit, what=what) * factor
    else:
        try:
            si = float(value) * factor
        except (TypeError, ValueError):
            raise ParameterError(f"{what} must be a number or a quantity such as '1 mm', got "
                                 f"{value!r:.40}") from None
    if not math.isfinite(si):
        raise ParameterError(f"{what} must be a finite number, got {value!r:.40}")
    return si


def _si(unit: str) -> tuple[float, str]:
    """(factor to SI, the SI-coherent unit) of a declared unit (``mm`` -> 0.001, ``m``);
    (1, unit) for SI units and for texts that are not units."""
    from .units import UnitError, parse_unit
    try:
        u = parse_unit(unit or "1")
    except UnitError:
        return 1.0, unit
    return (1.0, unit) if u.factor == 1.0 else (u.factor, u.si_text)
