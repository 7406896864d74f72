"""The dimensions of the ``initial`` section's equations and guesses, checked as an
output's are: ``body.s = k`` with ``k`` a stiffness (N/m) would start the body 100 m
away, and ``guess: {body.s: k}`` start Newton there. Names are those of the
initialization (:func:`~cedecouple.compiler.initialization.relative_quantities`
included), relative to the file's ``prefix``; a name of unknown unit (a parameter of
any dimension) leaves a side unchecked, and a number fits any dimension."""

from __future__ import annotations

from ..core.dimensions import describe_dimension
from ..core.expressions import infer_dimension
from ..core.unitformat import unit_text
from ..core.units import DimensionError, unit_dimension

__all__ = ["name_dimensions", "check_equation_dimensions", "check_guess_dimension"]

_DIMENSIONLESS = (0, 0, 0)


def name_dimensions(fm, relative: dict, modes, prefix: str) -> dict:
    """name (relative to ``prefix``) -> its dimension (None: unknown), of every variable,
    parameter, relative quantity (``spring.s_rel``: m; ``relative``: name -> (its
    flange_b variable, flange_a's)), mode (``modes``: names; dimensionless) and ``time``."""
    dims = {n: unit_dimension(v.unit) for n, v in fm.variables.items()}
    dims.update({n: unit_dimension(p.decl.unit) for n, p in fm.parameters.items()})
    for name, (b, _) in relative.items():
        dims.setdefault(name, dims.get(b))
    dims.update(dict.fromkeys(modes, _DIMENSIONLESS))
    local = {n[len(prefix):]: d for n, d in dims.items() if n.startswith(prefix)}
    local["time"] = unit_dimension("s")
    return local


def check_equation_dimensions(text: str, lhs: str, rhs: str, dims: dict) -> None:
    """A DimensionError naming the initial equation ``text`` whose sides ``lhs`` and
    ``rhs`` (``der(x)`` already replaced by names in ``dims``) have two dimensions."""
    what = f"initial equation '{text}'"
    try:
        infer_dimension(f"({lhs}) - ({rhs})", dims, what=what)
    except DimensionError:
        left, right = (infer_dimension(side, dims, what=what) for side in (lhs, rhs))
        raise DimensionError(f"{what}: its left side has dimension {_shown(left)} and its right "
                             f"side {_shown(right)}") from None


def check_guess_dimension(name: str, text: str, expected: str | None, dims: dict) -> None:
    """A DimensionError where the guess ``text`` (an expression of parameters) for the
    unknown ``name`` of unit ``expected`` has another dimension."""
    want = unit_dimension(expected)
    what = f"initial guess '{name}'"
    got = infer_dimension(text, dims, what=what)
    if want is not None and got is not None and tuple(got) != tuple(want) and got != _DIMENSIONLESS:
        raise DimensionError(f"{what} '{text}' has dimension {_shown(got)}, expected "
                             f"{describe_dimension(want, expected)}")


def _shown(dims) -> str:
    return describe_dimension(dims, unit_text(dims))
