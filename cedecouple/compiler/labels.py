"""Equation labels: generated where a component gives none, checked where they state an
equation.

A component's ``equations`` returns residuals, labelled by the keys of a dict or
unlabelled in a list. An unlabelled residual gets the text of the residual itself in
the component's own names (``m*a-(flange_a.f+flange_b.f) = 0``). A label that reads as
an equation of the component's names (``flange_a.s = s - L/2``, ``der(v) = a``: the
expression language of outputs, with ``der(x)`` of a state, ``t`` or ``time``, a port
variable as ``port.var``, a one-variable port by its name, ``^`` for a power) must agree with its
residual: the residual must be the label's ``lhs - rhs`` times a factor that does not
depend on the unknowns (``a - f/m`` agrees with ``m*a = f``). This is decided on random
samples, once per component class. A label that does not parse (``force law``,
``m a = f_a + f_b``) is a description and is not checked.
"""

from __future__ import annotations

import re

import casadi as ca
import numpy as np

from ..core.component import PortScope
from ..core.expressions import parse_expression
from ..errors import ModelError

__all__ = ["generated_label", "check_labels", "label_equation"]

_DER = re.compile(r"\bder\(\s*([A-Za-z_]\w*)\s*\)")
_MAX_TEXT = 80
_checked: set = set()  # (component class, options) already checked


def generated_label(residual: ca.SX, path: str) -> str:
    """A label for an unlabelled residual: its text in the component's names, ``= 0``."""
    text = str(residual).replace(path + ".", "")
    if len(text) > _MAX_TEXT:
        text = text[:_MAX_TEXT - 3] + "..."
    return f"{text} = 0"


def _names(symbols: dict, ders: dict, time: ca.SX) -> dict:
    """The names a label may use, each with its symbol."""
    names = {"t": time, "time": time}
    for name, sym in symbols.items():
        if isinstance(sym, PortScope):
            port_vars = sym.__dict__["_symbols"]
            for var, s in port_vars.items():
                names[f"{name}.{var}"] = s
            if len(port_vars) == 1:
                names[name] = next(iter(port_vars.values()))
        elif isinstance(sym, ca.SX):
            names[name] = sym
    for name, d in ders.items():
        names[f"der__{name}"] = d
    return names


def label_equation(label: str, names: dict) -> ca.SX | None:
    """``lhs - rhs`` of a label that reads as an equation of ``names``, else None."""
    if label.count("=") != 1 or any(op in label for op in ("<=", ">=", "==", "!=")):
        return None
    lhs, rhs = label.split("=")
    try:
        sides = [parse_expression(_DER.sub(r"der__\1", side.strip()).replace("^", "**"), names)
                 for side in (lhs, rhs)]
    except (ModelError, SyntaxError, ValueError, TypeError):
        return None
    return ca.SX(sides[0] - sides[1])


def _agree(residual: ca.SX, stated: ca.SX, parameters: list, rng) -> bool:
    """Is ``residual`` = factor * ``stated`` with a nonzero factor independent of every
    symbol but the parameters? Decided on samples; no finite sample: no verdict (True)."""
    both = ca.vertcat(residual, stated)
    syms = ca.symvar(both)
    if not syms:
        return True
    keys = {p.element_hash() for p in parameters}
    is_param = np.array([s.element_hash() in keys for s in syms])
    f = ca.Function("label_check", [ca.vertcat(*syms)], [both])
    for _ in range(2):
        point = rng.uniform(0.5, 2.0, len(syms))
        ratios = []
        for _ in range(3):
            point = np.where(is_param, point, rng.uniform(0.5, 2.0, len(syms)))
            r, d = np.asarray(f(point)).ravel()
            if not (np.isfinite(r) and np.isfinite(d)):
                continue
            scale = max(abs(r), abs(d), 1e-300)
            if abs(d) <= 1e-12 * scale or abs(r) <= 1e-12 * scale:
                if abs(d) > 1e-9 or abs(r) > 1e-9:
                    return False
                continue
            ratios.append(r / d)
        if ratios and np.ptp(ratios) > 1e-8 * max(abs(q) for q in ratios):
            return False
    return True


def check_labels(comp, path: str, items: list[tuple[str, ca.SX]], symbols: dict, ders: dict,
                 time: ca.SX) -> None:
    """Check the labels that state an equation against their residuals (once per class
    and options); raise :class:`ModelError` naming the component and the label."""
    key = (type(comp), repr(sorted(comp.option_values.items())))
    if key in _checked:
        return
    names = _names(symbols, ders, time)
    params = [symbols[p] for p in type(comp)._parameters]
    rng = np.random.default_rng(2024)
    for label, res in items:
        stated = label_equation(label, names)
        if stated is None or res.numel() != 1:
            continue
        if not _agree(res, stated, params, rng):
            raise ModelError(
                f"{type(comp).__name__} '{path}': the equation labelled '{label}' does not agree "
                f"with its residual {generated_label(res, path)}; correct the label or the "
                "residual (a label that is not an equation of the component's names, such "
                "as 'force law', is not checked)")
    _checked.add(key)
