"""What a run integrates beside the states: CasADi quadratures along the trajectory.

A :class:`Watch` names them; :func:`quadrature_expression` builds their integrands as
one SX vector of (t, x, z, p, e), in this order:

* condition indicators (when ``indicators``): for every condition g, the integrals of
  max(0, g) and of max(0, -g) [unit of g times s]. Over an interval whose two ends lie
  on the same side of zero, an integral of the other side above a noise floor (the
  condition's tolerance times the interval,
  :func:`~cedecouple.simulate.crossings.noise_floor`) reveals an excursion past zero
  between the two points however brief it was (as long as the integrator stepped into
  it, which it does where the excursion changes the dynamics);
* total variations (``located``): for every variable y whose extrema are located, the
  integral of |dy/dt|. Over an interval from a to b the values stay within
  [(y_a + y_b - V)/2, (y_a + y_b + V)/2] (V: the variation), which bounds the interior
  extremum and tells where to look for it (:mod:`cedecouple.simulate.extrema`);
* integrands (``integrands``): the variables whose time integrals are metrics.

The indicators and variations are not part of the integrator's error test: the steps
are those of the states alone, so a run with them takes exactly the steps of one without
(the differentiable replay integrates without them and reproduces an ``exact_plan`` run
bitwise). By default the grid integrators carry the indicators as states instead
(:mod:`cedecouple.simulate.indicators`: no quadrature call per step, steps equal to the
states' own only within the integration error); the bridges and ``exact_plan`` runs
integrate them as the quadratures described here. The
integrands are integrated in a second integration of each stretch from the same states,
with their quadratures in the error test (:meth:`Watch.split`): without it, an integral
across a contact's kink was off by ~1e-4 relative and its central differences by 6 %
from the forward-AD gradient (measured on the triggered stop, ``stop.F``); with it they
agree to 1e-6.
"""

from __future__ import annotations

from dataclasses import dataclass
import hashlib
import math
from functools import cached_property

import casadi as ca

__all__ = ["Watch", "quadrature_expression", "variable_expression", "rate_expression", "function_label"]


@dataclass(frozen=True)
class Watch:
    """The quadratures of a run (hashable: part of the integrators' cache key)."""

    indicators: bool = False
    located: tuple[str, ...] = ()
    integrands: tuple[str, ...] = ()

    def size(self, n_conditions: int) -> int:
        return 2 * n_conditions * self.indicators + len(self.located) + len(self.integrands)

    def indicator_rows(self, n_conditions: int) -> tuple[slice, slice]:
        """Rows of the integrals of max(0, g) and of max(0, -g)."""
        n = n_conditions if self.indicators else 0
        return slice(0, n), slice(n, 2 * n)

    def variation_row(self, name: str, n_conditions: int) -> int:
        return 2 * n_conditions * self.indicators + self.located.index(name)

    def integral_row(self, name: str, n_conditions: int) -> int:
        return 2 * n_conditions * self.indicators + len(self.located) + self.integrands.index(name)

    def split(self) -> tuple["Watch | None", "Watch | None"]:
        """(indicators and variations, integrands): the first part is integrated with
        the states and left out of the error test (the steps stay the states' own), the
        second in an integration of its own with its quadratures in the error test (an
        integral metric to the tolerances); None for an empty part. Made once per watch
        (it is asked on every integrator call)."""
        return self._parts

    @cached_property
    def _parts(self) -> tuple["Watch | None", "Watch | None"]:
        free = Watch(self.indicators, self.located, ())
        controlled = Watch(False, (), self.integrands)
        return (None if free.empty else free), (None if controlled.empty else controlled)

    @property
    def empty(self) -> bool:
        return not (self.indicators or self.located or self.integrands)


def function_label(prefix: str, name: str) -> str:
    """A CasADi function name for the variable ``name``: readable, and unique by the name's
    digest (``m.s`` and an output ``m_s`` must not share a function: Simulator.mapped keys
    its mapped functions by name)."""
    digest = hashlib.sha1(name.encode("utf-8")).hexdigest()[:10]
    return f"{prefix}_" + "".join(ch if ch.isalnum() else "_" for ch in name) + "_" + digest


def variable_expression(model, name: str) -> ca.SX:
    """A variable or output of ``model`` as an SX of (model.t, X, Z, P, E)."""
    m = model
    args = (m.t, m.X, m.Z, m.P, m.E)
    if name in m.var_names:
        return m.f_vars(*args)[m.var_names.index(name)]
    if name in m.out_names:
        return m.f_out(*args)[m.out_names.index(name)]
    from ..errors import UnknownNameError, suggest
    raise UnknownNameError(f"model '{m.name}' has no variable or output '{name}'."
                           + suggest(name, m.var_names + m.out_names))


def rate_expression(model, y: ca.SX) -> ca.SX:
    """dy/dt along the trajectory: dy/dx f + dy/dt, plus dy/dz dz/dt for a DAE (dz/dt
    from the algebraic equations' derivative, -(dA/dz)^-1 (dA/dx f + dA/dt))."""
    m = model
    rate = ca.mtimes(ca.jacobian(y, m.X), m.ode_expr) + ca.jacobian(y, m.t)
    if m.Z.numel():
        A = m.alg_expr
        z_dot = -ca.solve(ca.jacobian(A, m.Z), ca.mtimes(ca.jacobian(A, m.X), m.ode_expr)
                          + ca.jacobian(A, m.t))
        rate = rate + ca.mtimes(ca.jacobian(y, m.Z), z_dot)
    return rate


def quadrature_expression(model, watch: Watch) -> ca.SX:
    """The integrands of ``watch`` (see the module docstring), one dense SX column: an
    integrand that is structurally zero (the rate of a constant output, whose extremum a
    ``max`` metric locates) is a zero entry, not a hole CVODES refuses."""
    parts = []
    if watch.indicators and model.conditions_expr.numel():
        g = model.conditions_expr
        parts += [ca.fmax(0, g), ca.fmax(0, -g)]
    for name in watch.located:  # a rate that is inf or NaN (an output's sqrt of a negative
        rate = ca.fabs(rate_expression(model, variable_expression(model, name)))  # number)
        parts.append(ca.if_else(rate < math.inf, rate, 0))  # counts 0: the run goes on
    for name in watch.integrands:
        parts.append(variable_expression(model, name))
    return ca.densify(ca.vertcat(*parts)) if parts else ca.SX(0, 1)
