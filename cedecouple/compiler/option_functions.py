"""Component options that are functions (a source's ``function`` of time) using parameters.

A function option may use the parameters of the system that holds the component (the
symbols :meth:`~cedecouple.core.system.System.parameter` returns, or a YAML file's
top-level parameters in ``{expression: ...}``), the same rule as a parameter value. When
the component is flattened, each such option is wrapped so that its result uses the flat
parameter symbols instead: they stay symbolic inputs of the compiled model, so a sweep
does not recompile and the sensitivities include them.

A function given as an expression (a YAML ``{expression: ...}``, made by
:func:`~cedecouple.core.expressions.time_function`) is checked against the unit its option
feeds (:attr:`~cedecouple.core.component.Option.unit`: a position source's metres):
:func:`check_option_units`.
"""

from __future__ import annotations

import functools

import casadi as ca

from ..core.expressions import infer_dimension
from ..core.dimensions import describe_dimension
from ..core.unitformat import unit_text
from ..core.units import DimensionError, unit_dimension
from ..errors import ModelError

__all__ = ["bind_option_functions", "outside_parameter_error", "check_option_units"]


def outside_parameter_error(subject: str, value, symbol_name: str) -> ModelError:
    """The error for ``subject`` (``"parameter 'x.c'"``) set to ``value``, which uses
    ``symbol_name``, a symbol that is not a parameter of the system holding it."""
    sys_name, colon, pname = symbol_name.partition(":")
    what = f"parameter '{pname}' of system '{sys_name}'" if colon else f"the symbol '{symbol_name}'"
    return ModelError(
        f"{subject} is set to {value}, which uses {what}, not a parameter of "
        "the system that holds it. A value may use only the parameters of its own system "
        "(declared before it, with System.parameter); pass an outer parameter down "
        "with add(name, subsystem, params={...})")


def bind_option_functions(options: dict, path: str, local: dict) -> dict:
    """``options`` (name -> value) of the component ``path``, every callable wrapped so that
    its SX result uses the flat symbols ``local`` maps the system's parameter symbols to."""
    return {name: _bound(fn, f"option '{name}' of '{path}'", local) if callable(fn) else fn
            for name, fn in options.items()}


def _bound(fn, subject: str, local: dict):
    """``fn`` with its result's parameter symbols substituted; a parameter of another
    system (a symbol ``system:name`` left over) is refused, naming it."""
    keys = list(local)
    old = ca.vertcat(*keys) if keys else None
    new = ca.vertcat(*[local[k] for k in keys]) if keys else None

    @functools.wraps(fn)
    def call(*args, **kwargs):
        out = fn(*args, **kwargs)
        if not isinstance(out, ca.SX) or out.is_constant():
            return out  # numbers need nothing; other types are the caller's to refuse
        if keys:
            out = ca.substitute(out, old, new)
        for s in ca.symvar(out):
            if ":" in s.name():  # a System.parameter symbol no substitution mapped
                raise outside_parameter_error(subject, out, s.name())
        return out
    return call


def check_option_units(comp, path: str, local: dict, parameters: dict) -> None:
    """Raise a :class:`DimensionError` naming the component ``path``, the option and both
    dimensions where a function option given as an expression has another dimension than
    its option's unit. Its names are ``time`` [s] and the parameters of the system holding
    the component, whose dimensions are those of the flat parameters (``parameters``, by
    name) that ``local`` maps their symbols to. A number may carry any unit there
    (``0.01 * sin(10 * time)``: :func:`~cedecouple.core.expressions.infer_dimension`'s
    ``free_numbers``); a name of unknown unit makes the dimension unknown: not checked."""
    for name, option in type(comp)._options.items():
        text = getattr(comp.option_values.get(name), "expression", None)
        expected = unit_dimension(option.unit)
        if expected is None or not isinstance(text, str):
            continue
        dims = {}
        for template, flat in local.items():
            fp = parameters.get(flat.name())
            if fp is not None:
                dims[template.name().partition(":")[2]] = unit_dimension(fp.decl.unit)
        dims["time"] = unit_dimension("s")
        what = f"option '{name}' of '{path}' ({type(comp).__name__})"
        try:
            got = infer_dimension(text, dims, what, free_numbers=True)
        except DimensionError as err:
            hint = (" (a number may carry a unit there: in '0.01 * sin(10 * time)', 10 is "
                    "in 1/s)" if "must be dimensionless" in str(err) else "")
            raise DimensionError(f"{err}{hint}") from None
        if got is not None and tuple(got) != tuple(expected):
            raise DimensionError(f"{what}: the expression '{text}' has dimension "
                                 f"{describe_dimension(got, unit_text(got))}, expected "
                                 f"{describe_dimension(expected, option.unit)}")
