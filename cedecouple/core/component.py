"""Components: parameters, variables, states, ports, events and equations.

A component class declares its interface as class attributes and writes its equations
in residual form on CasADi symbols::

    class Mass(Component):
        m = Parameter(1.0, unit="kg", doc="mass", positive=True)
        s = State(start=0.0, unit="m", doc="position of the centre")
        v = State(start=0.0, unit="m/s", doc="velocity")
        flange_a = Flange()
        flange_b = Flange()

        def equations(self, x):
            return {
                "kinematics": x.der(x.s) - x.v,
                "newton": x.m * x.der(x.v) - (x.flange_a.f + x.flange_b.f),
                ...
            }

``x`` is a :class:`Scope`: its attributes are the symbols of this instance (dotted flat
names such as ``robot.mass.s``), created when the system is flattened.
"""

from __future__ import annotations

from typing import Any, Mapping

import casadi as ca

from ..errors import ArgumentError, CedecoupleError, ModelError, ParameterError, suggest
from .parameter import GivenQuantity, Parameter
from .ports import Port

__all__ = [
    "Parameter",
    "Option",
    "Variable",
    "State",
    "Event",
    "Mode",
    "Transition",
    "Component",
    "Scope",
    "PortScope",
    "of_time",
]


class Option:
    """A structural, non-symbolic setting (a flag, a function of time, a direction).

    Options change the equations, so changing one means recompiling; parameters do not.
    ``unit``: the SI unit of a function option's value (a position source's ``"m"``),
    against which a function given as an expression (a YAML ``{expression: ...}``) is
    checked when the component is flattened; None: not checked.
    """

    def __init__(self, default: Any = None, doc: str = "", unit: str | None = None):
        self.default = default
        self.doc = doc
        self.unit = unit
        self.name = ""

    def __set_name__(self, owner, name):
        self.name = name


class Variable:
    """An algebraic unknown; ``start`` is the initial guess where one is needed."""

    is_state = False

    def __init__(self, unit: str = "1", doc: str = "", start: float | str = 0.0):
        self.unit = unit
        self.doc = doc
        self.start = start
        self.name = ""

    def __set_name__(self, owner, name):
        self.name = name


class State(Variable):
    """A differential state; ``start`` is its initial value, a number or a parameter name.

    ``follows=True``: a state of an element that has no inertia of its own (a brake's
    relative velocity): where the compiler joins it to another state (the velocity of
    the body the element is connected to), that other state is kept, with its start.
    ``prefer=True`` (Modelica's ``stateSelect=prefer``): where index reduction must make
    one of several constrained states algebraic, this one is kept as a state (and its
    start value used) as long as another can go instead.
    """

    is_state = True

    def __init__(self, unit: str = "1", doc: str = "", start: float | str = 0.0, *,
                 follows: bool = False, prefer: bool = False):
        super().__init__(unit, doc, start)
        self.follows = follows
        self.prefer = prefer


class Event:
    """A state event that fires once, when ``condition`` crosses zero in ``direction``.

    The component returns the condition from :meth:`Component.conditions`. In the
    equations the event's name gives its time symbol: ``+inf`` (in practice 1e30 s)
    until the event fires, then the time at which it fired. Equations that depend on it
    change behaviour after the event without any Python in the right-hand side.
    """

    NOT_FIRED = 1e30

    def __init__(self, direction: int = 1, doc: str = ""):
        if direction not in (-1, 0, 1):
            raise ModelError(f"Event direction must be -1, 0 or +1, got {direction!r}")
        self.direction = direction
        self.doc = doc
        self.name = ""

    def __set_name__(self, owner, name):
        self.name = name


class Mode:
    """A discrete variable (a friction state, a gear): piecewise constant in time.

    It changes only when one of the component's :class:`Transition` s fires; between
    crossings it is an input of the equations, like an event time, so equations written
    with ``if_else`` on it keep one fixed structure in every mode. ``start`` is its value
    at t = 0 before the transitions that already hold there have fired.
    """

    def __init__(self, start: float = 0.0, doc: str = ""):
        if isinstance(start, bool) or not isinstance(start, (int, float)):
            raise ModelError(f"Mode start must be a number, got {start!r}")
        self.start = float(start)
        self.doc = doc
        self.name = ""

    def __set_name__(self, owner, name):
        self.name = name


class Transition:
    """A located change of discrete variables and a reset of states (``reinit``).

    Fires when ``condition`` crosses zero in ``direction`` (+1: from < 0 to >= 0, -1:
    from > 0 to <= 0), but only while every mode in ``when`` (mode name -> value) has
    that value. Firing sets the modes in ``set`` (mode name -> expression) and the
    states in ``reset`` (state name -> expression); the expressions are evaluated just
    before the transition (states, variables, parameters, time). A transition that
    holds already (``direction * condition > 0``) when it becomes watched, because
    another one changed a mode at that instant or at t = 0, fires at once (event
    iteration); more than :data:`MAX_CASCADE` at one instant is an error (chattering).
    """

    MAX_CASCADE = 20

    def __init__(self, condition, direction: int = 1, *, when: dict | None = None,
                 set: dict | None = None, reset: dict | None = None, doc: str = ""):
        if direction not in (-1, 1):
            raise ModelError(f"Transition direction must be -1 or +1, got {direction!r}")
        if not set and not reset:
            raise ModelError("a Transition must set a mode or reset a state")
        self.condition = condition
        self.direction = direction
        self.when = dict(when or {})
        self.set = dict(set or {})
        self.reset = dict(reset or {})
        self.doc = doc


class PortScope:
    """The symbols of one port of an instance: attribute access by variable name."""

    def __init__(self, path: str, symbols: dict[str, ca.SX]):
        self._path = path
        self._symbols = symbols

    def __getattr__(self, name):
        try:
            return self.__dict__["_symbols"][name]
        except KeyError:
            raise AttributeError(
                f"port '{self._path}' has no variable '{name}'."
                + suggest(name, self._symbols)) from None


class Scope:
    """Symbols of one component instance, handed to its ``equations`` method."""

    def __init__(self, path: str, symbols: dict[str, Any], ders: dict[str, ca.SX],
                 time: ca.SX, options: dict[str, Any]):
        self._path = path
        self._symbols = symbols
        self._ders = ders
        self.time = time
        self.options = options

    def __getattr__(self, name):
        d = self.__dict__
        if name in d["_symbols"]:
            return d["_symbols"][name]
        if name in d["options"]:
            return d["options"][name]
        raise AttributeError(f"component '{self._path}' has no symbol '{name}'."
                             + suggest(name, list(self._symbols) + list(self.options)))

    def der(self, state: ca.SX) -> ca.SX:
        """Time derivative of one of this component's states."""
        for name, sym in self._symbols.items():
            if isinstance(sym, ca.SX) and name in self._ders and ca.is_equal(sym, state):
                return self._ders[name]
        raise ModelError(f"component '{self._path}': der() of {state} which is not one of its "
                         f"states ({', '.join(self._ders) or 'it has none'})")


def _collect(cls, kind) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for klass in reversed(cls.__mro__):
        for name, value in vars(klass).items():
            if isinstance(value, kind):
                out[name] = value
    return out


def _misuse(cls, by_position: tuple) -> str:
    """The message of a component class called with values by position (``Mass(1)``), or
    of the base class itself called: what the class takes."""
    if cls is Component:
        return ("Component is the base class of the components: use one of the library's "
                "(Mass(m=1.5), Spring(c=100)) or a subclass of your own (docs/writing-components.md)")
    name, params, options = cls.__name__, list(cls._parameters), list(cls._options)
    takes = "; ".join(f"{kind}: {', '.join(names)}" for kind, names in
                      (("parameters", params), ("options", options)) if names) or "no parameters"
    shown = by_position[0] if isinstance(by_position[0], (int, float)) and not isinstance(
        by_position[0], bool) else "..."
    example = f" ({name}({(params + options)[0]}={shown}))" if params + options else ""
    count = len(by_position)
    named = (f" (a component's name is given where it is added: system.add('{by_position[0][:20]}', "
             f"{name}(...)))" if isinstance(by_position[0], str) else "")
    return (f"{name} takes its parameters and options by name{example}, got {count} "
            f"value{'s' * (count > 1)} by position{named}; {name}'s {takes}")


class Component:
    """Base class of every leaf component.

    Subclasses declare :class:`Parameter`, :class:`Option`, :class:`Variable`,
    :class:`State`, :class:`Event`, :class:`Mode` and :class:`~cedecouple.core.ports.Port` class attributes and
    implement :meth:`equations`. Instantiate with parameter values and options as keywords:
    numbers (SI), or CasADi expressions of the enclosing system's parameters.
    """

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls._parameters = _collect(cls, Parameter)
        cls._options = _collect(cls, Option)
        cls._variables = {k: v for k, v in _collect(cls, Variable).items()}
        cls._ports = _collect(cls, Port)
        cls._events = _collect(cls, Event)
        cls._modes = _collect(cls, Mode)
        _check_unit_links(cls)

    #: parameters whose value sets the unit of others (:meth:`unit_of`); a YAML file's
    #: values of these are read first
    UNIT_SETTERS: tuple[str, ...] = ()
    #: pairs of this component's signal ports whose values have the same unit, whatever it
    #: is (a dimensionless gain's ``("u", "y")``): a unit declared on, or carried to, one
    #: of them is the other's (:mod:`cedecouple.compiler.signal_units`)
    SIGNAL_UNIT_LINKS: tuple[tuple[str, str], ...] = ()
    #: ``(parameter, signal port)`` pairs: the parameter (declared ``unit=""``, any
    #: dimension) is in the unit of the port's value, whatever it is (a threshold compared
    #: with its input, a constant's level): a quantity given of another unit is an error,
    #: a bare number is SI of the port's unit (:mod:`cedecouple.compiler.signal_parameters`)
    SIGNAL_PARAMETERS: tuple[tuple[str, str], ...] = ()

    def __init__(self, *by_position, **values):
        if type(self) is Component or by_position:
            raise ArgumentError(_misuse(type(self), by_position))
        self.values: dict[str, Any] = {}
        self.option_values: dict[str, Any] = {k: o.default for k, o in self._options.items()}
        for key, value in values.items():
            if key in self._parameters:
                self.values[key] = _check_value(type(self).__name__, key, value)
            elif key in self._options:
                self.option_values[key] = value
            else:
                raise ParameterError(
                    f"{type(self).__name__} has no parameter or option '{key}'."
                    + suggest(key, list(self._parameters) + list(self._options)))
        for key in dict.fromkeys([k for k in self.UNIT_SETTERS if k in self.values] + list(self.values)):
            if isinstance(self.values[key], float):  # the unit setters' bounds first
                self.declaration(key, self.values).check(f"{type(self).__name__}.{key}",
                                                         self.values[key])
        self.validate_options()

    @classmethod
    def unit_of(cls, name: str, values: Mapping[str, Any]) -> str:
        """The SI unit of the parameter ``name`` of an instance given ``values`` (parameter
        name -> number, or expression of system parameters; a parameter not in it has its
        default). Default: the declared unit. A component whose units depend on another
        parameter (:class:`~cedecouple.library.contact.HuntCrossleyContact`'s ``n``) overrides
        it and lists that parameter in :attr:`UNIT_SETTERS`."""
        return cls._parameters[name].unit

    @classmethod
    def unit_note(cls, name: str, values: Mapping[str, Any]) -> str:
        """Why ``name`` has the unit :meth:`unit_of` gives, for the message of a value
        refused as a dimension error ("" where the unit is simply the declared one)."""
        return ""

    @classmethod
    def declaration(cls, name: str, values: Mapping[str, Any]) -> Parameter:
        """The :class:`Parameter` ``name`` with its unit for ``values`` (:meth:`unit_of`):
        what a YAML value, ``--set`` and the tables of the instance are in."""
        return cls._parameters[name].with_unit(cls.unit_of(name, values))

    def parameter_declaration(self, name: str) -> Parameter:
        """This instance's declaration of ``name``, with its unit (:meth:`declaration`)."""
        return self.declaration(name, self.values)

    # -- hooks for subclasses ------------------------------------------------------
    def validate_options(self) -> None:
        """Check option values; raise ModelError naming the option. Default: nothing."""

    def equations(self, x: Scope):
        """Return the residuals: a dict label -> SX expression, or a list of them."""
        raise NotImplementedError(f"{type(self).__name__} does not define equations()")

    def conditions(self, x: Scope) -> dict[str, ca.SX]:
        """Zero-crossing function of each declared Event (name -> SX)."""
        return {}

    def time_events(self, x: Scope) -> list[ca.SX]:
        """Times [s] known in advance (expressions of parameters and event times) at
        which the equations change form; integration restarts there."""
        return []

    def invariants(self, x: Scope) -> dict[str, ca.SX]:
        """Quantities that must stay positive (message -> SX). If one reaches zero the
        simulation stops with an error naming the component, the message and the time."""
        return {}

    def switches(self, x: Scope) -> dict[str, tuple]:
        """Surfaces where the equations are discontinuous (a force that jumps at first
        touch): name -> (zero-crossing SX, direction +1/-1/0). The simulator restarts the
        integration exactly there and the sensitivities include the jump they cause."""
        return {}

    def transitions(self, x: Scope) -> dict[str, Transition]:
        """The component's :class:`Transition` s (name -> Transition): mode changes and
        state resets at located crossings."""
        return {}

    def holds(self, x: Scope) -> dict:
        """States held while an expression is > 0 (name -> SX: rate zero; name ->
        (SX, other): rate that of the variable ``other``), e.g. a stuck friction's
        velocity. The equations must give that rate there already; this makes it exact,
        free of the rounding of the linear solve, so that a stuck body never creeps."""
        return {}

    def check_parameters(self, values: dict[str, float], path: str) -> None:
        """Cross-parameter checks on numeric values (name -> value); raise ParameterError."""

    #: whether :meth:`start_warnings` applies to a start the initial equations solve too
    #: (a contact's penetration is then what the declared equilibrium requires: no)
    WARNS_ON_SOLVED_START = False

    def start_warnings(self, value, path: str) -> list[str]:
        """Warnings about the state this component starts in: ``value(name)`` gives one of
        its variables (a local name such as ``"d"``) at the first sample of a run; ``path``
        is its dotted name. Default: none."""
        return []

    # -- introspection -------------------------------------------------------------
    @classmethod
    def describe(cls) -> str:
        """A multi-line summary of the interface, for ``cedecouple components``."""
        lines = [cls.__name__ + ": " + (cls.__doc__ or "").strip().splitlines()[0]]
        for p in cls._parameters.values():
            lines.append("  param  " + p.describe())
        for o in cls._options.values():
            lines.append(f"  option {o.name} = {o.default!r} {o.doc}".rstrip())
        for n, p in cls._ports.items():
            lines.append(f"  port   {n}: {p.describe()}")
        return "\n".join(lines)


def _check_unit_links(cls) -> None:
    """A ModelError naming the class and the entry if :attr:`Component.UNIT_SETTERS` names
    no parameter of ``cls``, :attr:`Component.SIGNAL_UNIT_LINKS` no pair of its signal
    ports or :attr:`Component.SIGNAL_PARAMETERS` no parameter and signal port of it (a
    misspelt name was ignored, or crashed the flattening with a KeyError)."""
    signals = [n for n, port in cls._ports.items() if port.domain == "signal"]
    for name in cls.UNIT_SETTERS:
        if name not in cls._parameters:
            raise ModelError(f"{cls.__name__}.UNIT_SETTERS: '{name}' is not one of its parameters."
                             + suggest(name, cls._parameters))
    for pair in cls.SIGNAL_UNIT_LINKS:
        if len(pair) != 2 or any(p not in signals for p in pair):
            raise ModelError(f"{cls.__name__}.SIGNAL_UNIT_LINKS: {pair!r} is not a pair of its signal "
                             f"ports ({', '.join(signals) or 'it has none'})")
    for pair in cls.SIGNAL_PARAMETERS:
        if len(pair) != 2 or pair[0] not in cls._parameters or pair[1] not in signals:
            raise ModelError(f"{cls.__name__}.SIGNAL_PARAMETERS: {pair!r} is not a pair (parameter, "
                             f"signal port) of its own (parameters: {', '.join(cls._parameters) or 'none'}; "
                             f"signal ports: {', '.join(signals) or 'none'})")


def _check_value(owner: str, key: str, value: Any):
    if isinstance(value, bool):
        raise ParameterError(f"{owner}.{key}: a boolean is not a parameter value")
    if isinstance(value, GivenQuantity):
        return value  # with the unit it was given in, checked at flattening
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, (ca.SX, ca.DM)):
        if value.numel() != 1:
            raise ParameterError(f"{owner}.{key}: parameter values are scalars")
        if isinstance(value, ca.DM) or value.is_constant():
            return float(ca.DM(value))
        return value
    if hasattr(value, "__float__"):
        return float(value)
    raise ParameterError(f"{owner}.{key}: expected a number or a CasADi expression of system "
                         f"parameters, got {type(value).__name__} {value!r}")


def of_time(what: str, fn, t: ca.SX, error=ModelError) -> ca.SX:
    """``fn(t)`` on the CasADi time symbol ``t`` [s], as one SX value (a source's
    ``function``, an input's signal); an exception of ``fn``, or a result that is not one
    number or expression of t, is an ``error`` naming ``what``; a project error (a
    parameter of another system in it) passes as it is."""
    try:
        out = fn(t)
    except CedecoupleError:
        raise
    except Exception as err:  # the user's function: any error is theirs
        raise error(f"{what}: the function raised {type(err).__name__}: {err} when called once "
                    "on the CasADi time symbol t; write it of t with casadi or numpy functions, "
                    "e.g. lambda t: 0.01 * ca.sin(10 * t)") from None
    try:
        expr = ca.SX(out)
    except (NotImplementedError, TypeError, ValueError):
        expr = None
    if expr is None or expr.numel() != 1:
        raise error(f"{what}: the function must return one number or expression of t, got "
                    f"{type(out).__name__} {out!r:.40}")
    return expr
