"""Component options that are functions (a source's ``function`` of time) using parameters.

A function option may use the parameters of the system that holds the component (the
symbols :meth:`~cedecouple.core.system.System.parameter` returns, or a YAML file's
top-level parameters in ``{expression: ...}``), the same rule as a parameter value. When
the component is flattened, each such option is wrapped so that its result uses the flat
parameter symbols instead: they stay symbolic inputs of the compiled model, so a sweep
does not recompile and the sensitivities include them.
"""

from __future__ import annotations

import functools

import casadi as ca

from ..errors import ModelError

__all__ = ["bind_option_functions", "outside_parameter_error"]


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
