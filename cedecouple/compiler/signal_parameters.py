"""Parameters in the unit of a signal: a threshold compared with its input, a level.

A component lists them in :attr:`~cedecouple.core.component.Component.SIGNAL_PARAMETERS`
as ``(parameter, signal port)`` pairs (``ThresholdSensor``'s ``("threshold", "u")``,
``Constant``'s ``("k", "y")``); such a parameter is declared of any dimension
(``unit=""``), since its unit is that of the port, known only once the ports' units
have been propagated (:mod:`cedecouple.compiler.signal_units`). A parameter's given
unit is that of the quantity a YAML file gave it (kept beside its SI number as a
:class:`~cedecouple.core.parameter.GivenQuantity`), or the dimension of the expression
of parameters it is bound to (a top-level input, ``2 * x0``); a bare number has none.

- port of known unit, parameter given another: a :class:`DimensionError` naming the
  parameter, its component, both units;
- port of no unit: the given unit is the port's, and that of every port its value is
  equal to (a ``Constant``'s ``k: 5 N`` makes its chain of gains carry N); two such
  parameters given in different units there are an error naming both;
- then the parameter takes its port's unit (a bare number is SI of it), and so does a
  parameter of any dimension it is bound to alone (an input declared without a unit):
  the parameter tables, ``--set`` and ``Model.parameter_value`` read it in that unit. A
  signal that nothing gives a unit is dimensionless ("1"), and so are its parameters
  (and a top-level input left without one). The one parameter of any dimension in an
  expression such a parameter is bound to takes the unit that makes the expression the
  signal's (``2 * p`` on a position: p in m), and the links are read again with it. A
  parameter of any dimension bound to parameters of signals of two dimensions (a
  threshold on a position and one on a force) is an error naming it; an expression of dimensionless parameters (Python's default
  unit "1") is taken as a bare number is, unless a quantity was given to one of them
  (a subsystem's ``thr: 3.0 1``): that is checked as a quantity given directly is.

The value itself is untouched: the parameter stays a symbolic input of the model.
"""

from __future__ import annotations

from fractions import Fraction

import casadi as ca

from ..core.system import SignalSource
from ..core.dimensions import DIMENSIONLESS, describe_dimension, solve_dimension
from ..core.unitformat import unit_text
from ..core.units import DimensionError, unit_dimension

__all__ = ["link_signal_parameters", "given_unit", "sx_dimension"]

_ANY = "any"  # a number: fits any dimension in sums, dimensionless in products


def link_signal_parameters(fm, known: dict[str, str], regions: dict[str, list[str]]) -> None:
    """Check and set the units of the flat model's parameters in a signal's unit.
    ``known``: port -> unit of the signal ports whose unit is declared or carried
    (completed here by the units the parameters give); ``regions``: port of no unit ->
    the ports a unit given to it reaches. A parameter of no unit that takes one here
    (``threshold: p`` on a position) gives it to the other values it appears in (``2 * p``
    elsewhere), so the links are read again until no parameter takes a unit."""
    links = [(fm.parameters[f"{path}.{param}"], f"{path}.{port}", comp)
             for path, comp in fm.leaves.items()
             for param, port in getattr(type(comp), "SIGNAL_PARAMETERS", ())]
    taken: dict[str, str] = {}  # bound parameter -> what gave it its unit, for a message
    changed = True
    while changed:
        _give_units(links, known, regions, fm.parameters)
        changed = False
        for fp, port, comp in links:
            if port in known:
                what = f"its signal {port}" if isinstance(comp, SignalSource) else f"'{fp.name}'"
                changed |= _take_unit(fm, fp, known[port], taken, what)
    for fp, port, _ in links:  # a signal of no unit is dimensionless (its ports' "1"), and so
        if port not in known:  # is an input nothing else gives a unit (its SignalSource.u)
            _take_unit(fm, fp, "1", None, "")


def _give_units(links, known: dict[str, str], regions: dict[str, list[str]], parameters) -> None:
    """Check the unit each parameter of ``links`` is given against its signal's, where that
    is known; give it to the ports of its region where not (two given in different units
    there are an error naming both)."""
    pending: dict[int, tuple[list[str], list]] = {}
    for fp, port, comp in links:
        unit = given_unit(fp, parameters)
        if unit is None:
            continue
        if port in known:
            _check_given(fp, unit, port, known[port], comp, parameters)
        else:
            pending.setdefault(id(regions[port]), (regions[port], []))[1].append((fp, unit))
    for ports, given in pending.values():
        fp, unit = given[0]
        for other, other_unit in given[1:]:
            if unit_dimension(other_unit) != unit_dimension(unit):
                raise DimensionError(
                    f"parameters '{fp.name}' and '{other.name}' are in the unit of one signal "
                    f"({', '.join(ports)}), but are given in {_described(unit)} and "
                    f"{_described(other_unit)}: give them in one unit")
        known.update(dict.fromkeys(ports, unit))


def _check_given(fp, unit: str, port: str, expected: str, comp, parameters: dict) -> None:
    """A DimensionError where the parameter ``fp`` was given in ``unit`` (a quantity, or
    the expression it is bound to) and its signal ``port`` carries ``expected`` of another
    dimension. Where the unit came from a quantity given to a parameter it is bound to (a
    subsystem's parameter of no unit, set from the file around it), that parameter is
    named first, so that the error points at the line that gave the quantity."""
    if unit_dimension(unit) == unit_dimension(expected):
        return
    path, _, local = port.rpartition(".")
    what = f"parameter '{fp.name}' of {type(comp).__name__} '{path}'"
    carries = f"the unit of its signal {local}, which carries {_described(expected)}"
    if fp.given_unit is None and fp.expr is not None:  # bound to parameters of another unit
        symbols = [s.name() for s in ca.symvar(fp.expr)]
        names = ", ".join(f"'{n}'" for n in symbols)
        given = [parameters[n] for n in symbols if _given_not_declared(parameters.get(n))]
        verb = "give" if given else "declare"
        fix = (f"{verb} {names} in {expected}" if fp.expr.is_symbolic() else
               f"{verb} {names} in units that make it {expected}")
        if given:
            raise DimensionError(
                f"parameter '{given[0].name}' is given in {_described(given[0].given_unit)}, but "
                f"{what} is bound to {fp.expr}, and it is in {carries}: {fix}")
        raise DimensionError(f"{what} is bound to {fp.expr}, in {_described(unit)}, but it is in "
                             f"{carries}: {fix}")
    raise DimensionError(f"{what} is given in {_described(unit)}, but it is in {carries}: give it "
                         f"in {expected} (a bare number is SI, in {expected})")


def _given_not_declared(fp) -> bool:
    """Is the flat parameter ``fp`` of no declared dimension, and given a quantity?"""
    return fp is not None and unit_dimension(fp.decl.unit) is None and fp.given_unit is not None


def _take_unit(fm, fp, unit: str, taken: dict[str, str] | None, what: str) -> bool:
    """``fp`` of any dimension declared in ``unit`` from now on (the system's declaration
    is not changed), and so is the one parameter of any dimension in the expression it is
    bound to, in the unit that makes the expression ``unit`` (``p`` alone, or ``2 * p``).
    ``taken``: bound parameter -> what gave it its unit (``what``: ``fp`` for a message),
    so that one bound to signals of two dimensions (a threshold on a position and one on
    a force) is an error; None for the "1" of a signal of no unit, which yields to any
    other. Whether a parameter took a unit."""
    if unit_dimension(fp.decl.unit) is not None:
        bound = _bound_alone(fm, fp)
        if taken is not None and bound is not None and bound.name in taken:
            _check_taken(bound, unit, taken, what)
        return False
    bound, bound_unit = _bound_unit(fm, fp, unit) if fp.expr is not None else (None, None)
    if taken is not None and bound is not None and bound.name in taken:
        _check_taken(bound, bound_unit, taken, what)
    fp.decl = fp.decl.with_unit(unit)
    if bound is not None and unit_dimension(bound.decl.unit) is None:
        bound.decl = bound.decl.with_unit(bound_unit)
        if taken is not None:
            taken[bound.name] = what
    if taken is not None and fp.expr is not None and bound is None:
        _check_expression(fm, fp, unit, taken, what)
    return True


def _bound_alone(fm, fp):
    return fm.parameters.get(fp.expr.name()) if fp.expr is not None and fp.expr.is_symbolic() else None


def _bound_unit(fm, fp, unit: str):
    """(the one parameter of any dimension in ``fp``'s expression, the unit that makes the
    expression ``unit``); (None, None) if there is not one such, or no such unit."""
    if fp.expr.is_symbolic():
        return _bound_alone(fm, fp), unit
    symbols = [s.name() for s in ca.symvar(fp.expr)]
    free = [n for n in symbols if n in fm.parameters and _dimension_of(fm.parameters[n]) is None]
    if len(free) != 1:
        return None, None

    def dimension_with(x):
        dims = sx_dimension(fp.expr, lambda n: x if n == free[0] else _dimension_of(fm.parameters.get(n)))
        return None if dims is None else DIMENSIONLESS if dims is _ANY else dims

    solved = solve_dimension(dimension_with, unit_dimension(unit))
    return (None, None) if solved is None else (fm.parameters[free[0]], unit_text(solved))


def _check_taken(bound, unit: str, taken: dict[str, str], what: str) -> None:
    if unit_dimension(bound.decl.unit) != unit_dimension(unit):
        raise DimensionError(
            f"parameter '{bound.name}' is the value of {taken[bound.name]}, in "
            f"{_described(bound.decl.unit)}, and of {what}, in {_described(unit)}: "
            "give each its own parameter")


def _check_expression(fm, fp, unit: str, taken: dict[str, str], what: str) -> None:
    """An expression of parameters that took their units here (``2 * p`` with ``p`` the
    threshold of a position) must have the dimension of ``fp``'s signal, ``unit``."""
    dims = sx_dimension(fp.expr, lambda n: _dimension_of(fm.parameters.get(n)))
    if dims is None or dims is _ANY or not any(dims) or tuple(dims) == tuple(unit_dimension(unit)):
        return
    names = [s.name() for s in ca.symvar(fp.expr) if s.name() in taken]
    if names:
        raise DimensionError(
            f"parameter '{names[0]}' is the value of {taken[names[0]]}, in "
            f"{_described(fm.parameters[names[0]].decl.unit)}, and {what} is bound to {fp.expr}, "
            f"in {_described(unit_text(dims))}, but it is in the unit of its signal, which carries "
            f"{_described(unit)}: give each its own parameter")


def given_unit(fp, parameters: dict) -> str | None:
    """The unit the flat parameter ``fp`` was given in: its declared one if it has a
    dimension, that of a quantity given to it (``fp.given_unit``), or that of the
    expression of ``parameters`` (flat name -> FlatParameter) it is bound to, with their
    units (or the units they were given in); None for a bare number, an expression of
    unknown dimension or a dimensionless one (taken as a bare number is), "1" for one
    dimensionless through a quantity given to a parameter of no unit (a subsystem's
    ``thr: 3.0 1``), which is refused on a signal of a unit as ``threshold: 3.0 1`` is."""
    if unit_dimension(fp.decl.unit) is not None:
        return fp.decl.unit
    if fp.given_unit is not None:
        return fp.given_unit
    if fp.expr is None:
        return None
    dims = sx_dimension(fp.expr, lambda name: _dimension_of(parameters.get(name)))
    if dims is None or dims is _ANY:
        return None
    if not any(dims):  # of dimensionless parameters (Python's default unit "1"): a number,
        given = any(_given_not_declared(parameters.get(s.name())) for s in ca.symvar(fp.expr))
        return "1" if given else None  # unless one was given a quantity ('3.0 1'), as given directly
    return unit_text(dims)


def _dimension_of(fp):
    """The dimension of a flat parameter in an expression: its declared unit's, else that
    of the quantity given to it (a subsystem's ``thr: 3 N`` over a ``thr`` of no unit)."""
    if fp is None:
        return None
    dims = unit_dimension(fp.decl.unit)
    return dims if dims is not None or fp.given_unit is None else unit_dimension(fp.given_unit)


def sx_dimension(expr: ca.SX, dims_of):
    """The dimension of the scalar SX ``expr`` (a tuple of (kg, m, s) exponents), ``"any"``
    for a number, None where unknown: a symbol whose ``dims_of(name)`` is None, an
    operation other than + - * / neg abs min max sq sqrt and a constant power, or a
    sum of two different dimensions (refused elsewhere, not here)."""
    if expr.is_constant():
        return _ANY
    if expr.is_symbolic():
        return dims_of(expr.name())
    op = expr.op()
    args = [sx_dimension(expr.dep(i), dims_of) for i in range(expr.n_dep())]
    if any(a is None for a in args):
        return None
    if op in (ca.OP_ADD, ca.OP_SUB, ca.OP_FMIN, ca.OP_FMAX):
        a, b = args
        return b if a is _ANY else a if b is _ANY or a == b else None
    if op in (ca.OP_NEG, ca.OP_FABS, ca.OP_TWICE):
        return args[0]
    if op in (ca.OP_MUL, ca.OP_DIV):
        sign = 1 if op == ca.OP_MUL else -1
        a, b = (None if d is _ANY else d for d in args)
        if a is None and b is None:
            return _ANY
        return tuple(x + sign * y for x, y in zip(a or (0, 0, 0), b or (0, 0, 0)))
    powers = {ca.OP_SQ: 2, ca.OP_SQRT: Fraction(1, 2), ca.OP_INV: -1}
    if op in (ca.OP_POW, ca.OP_CONSTPOW) and expr.dep(1).is_constant():
        powers[op] = Fraction(float(ca.DM(expr.dep(1)))).limit_denominator(1000)
    if op in powers:
        base = args[0]
        return _ANY if base is _ANY else tuple(Fraction(x) * powers[op] for x in base)
    return None


def _described(unit: str) -> str:
    return describe_dimension(unit_dimension(unit), unit)
