"""Systems: components and subsystems wired by dotted port names.

A :class:`System` holds named components (leaf components or other systems), the
connections between their ports, its own parameters (CasADi symbols that component
parameters may be expressions of), and the inner ports and parameters it exposes when it
is used as a component of a larger system.
"""

from __future__ import annotations

import functools
from typing import Any, Mapping

import casadi as ca

from .component import Component, Parameter, _check_value
from .ports import RealOutput
from .dimensions import describe_dimension
from .quantities import is_quantity, to_si
from .units import DimensionError, UnitError, parse_unit, unit_dimension
from ..errors import ModelError, ParameterError, PortConnectionError, SimulationError, WellPosednessError, suggest

__all__ = ["System", "SignalSource", "register_pipeline", "unit_contradiction", "shadowed_setting"]

#: The later stages, registered by :mod:`cedecouple.model` when the package is imported:
#: ``compile`` (System -> Model) and ``flatten`` (System -> FlatModel). The core never
#: imports the compiler; this is how ``System.compile()`` reaches it.
_PIPELINE: dict = {}


def register_pipeline(*, compile, flatten) -> None:
    """Install the functions behind :meth:`System.compile` and :meth:`System.flatten`."""
    _PIPELINE.update(compile=compile, flatten=flatten)

_NAME_CHARS = set("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_")


def _check_name(kind: str, name: str) -> None:
    if not isinstance(name, str) or not name or not set(name) <= _NAME_CHARS or name[0].isdigit():
        raise ModelError(f"{kind} name '{name}' must be a Python-style identifier "
                         "(letters, digits and underscores, not starting with a digit)")


def unit_contradiction(where: str, first: tuple[str, str, str], second: tuple[str, str, str],
                       members=()) -> DimensionError:
    """The DimensionError of two signal ports joined into one value that declare units of
    different dimension; ``first``, ``second``: (path, unit, "input" or the declaring
    class); ``members``: the connection set's ports, where it has more than these two."""
    def shown(path, unit, kind):
        what = f"input '{path}'" if kind == "input" else f"port '{path}' ({kind})"
        return what, describe_dimension(unit_dimension(unit), unit)

    (a, unit_a), (b, unit_b) = shown(*first), shown(*second)
    inputs = [(path, other[1]) for (path, _, kind), other in ((first, second), (second, first))
              if kind == "input"]
    fix = (f"declare input '{inputs[0][0]}' in {inputs[0][1]} (or without a unit: it then takes "
           "that of its ports)" if inputs else
           "pass the signal through a Gain, whose k converts it (each side then keeps its unit)")
    joined = f" ({', '.join(members)})" if members else ""
    return DimensionError(f"{where}{a}, in {unit_a}, is connected to {b}, in {unit_b}: the ports of "
                          f"one connection{joined} carry one value; {fix}")


class SignalSource(Component):
    """The signal of a top-level input (:meth:`System.input`): ``y = u``, where ``u`` is
    bound to the input's symbol; ``y`` carries the input's declared unit, as a declared
    port does (:mod:`cedecouple.compiler.signal_units`)."""

    u = Parameter(0.0, unit="", doc="the input's value (any dimension)")
    y = RealOutput("the input's signal")

    SIGNAL_PARAMETERS = (("u", "y"),)

    def equations(self, x):
        return {"y = input": x.y.u - x.u}


class System:
    """A graph of components, usable as a component itself.

    >>> from cedecouple.library import Mass, Spring, Fixed
    >>> s = System("oscillator")
    >>> m = s.parameter("m", 1.0, unit="kg", doc="moving mass")
    >>> _ = s.add("mass", Mass(m=m))
    >>> _ = s.add("spring", Spring(c=100.0))
    >>> _ = s.add("wall", Fixed())
    >>> s.connect("wall.flange", "spring.flange_a")
    >>> s.connect("spring.flange_b", "mass.flange_a")
    """

    def __init__(self, name: str = "system", doc: str = ""):
        self.name = name
        self.doc = doc
        self.components: dict[str, Component | System] = {}
        self.overrides: dict[str, dict[str, Any]] = {}
        self.connections: list[tuple[str, str]] = []
        self.parameters: dict[str, Parameter] = {}
        self.parameter_symbols: dict[str, ca.SX] = {}
        self.parameter_values: dict[str, Any] = {}
        self.exposed_ports: dict[str, str] = {}
        self.outputs: dict[str, Any] = {}
        self.output_units: dict[str, str] = {}  # declared unit of an output, by name
        self.output_docs: dict[str, str] = {}  # one-line description of an output, by name
        self.inputs: dict[str, str] = {}  # input name -> its signal port (name.y)
        self.metrics: dict[str, Any] = {}
        self.metric_units: dict[str, str] = {}  # declared unit of a metric (or its spec's 'unit')
        #: default settings of ``Model.simulate`` for the compiled system (t_end [s], dt
        #: [s] or n_out, rtol, atol, ...); a YAML file's ``simulation`` section
        self.simulation: dict[str, Any] = {}
        self.source: str | None = None  # where the system was described (YAML file)
        #: a picklable function returning this system anew (set by the YAML loader), so
        #: that a worker process can rebuild the model; ``None`` for a system built in code
        self.builder = None
        #: the declared initialization (:meth:`initial`): steady paths, equations, free
        #: states, and Newton's first guesses (state name -> number or quantity text)
        self.initialization: dict[str, Any] = {"steady": [], "equations": [], "free": [], "guess": {}}

    # -- building ------------------------------------------------------------------
    def parameter(self, name: str, default: float | None, unit: str = "1", doc: str = "", **bounds):
        """Declare a system parameter and return its symbol, to use in component values.
        ``default`` and the bounds are in ``unit``; one with a factor to SI (``mm``) is
        converted, and the parameter is kept in SI (``m``), as in a YAML file. A bound
        (``min``, ``max``, an end of ``typical``) may be a quantity (``"5 mm"``) of the
        unit's dimension; a bound that is not finite, ``min`` above ``max`` or a
        ``positive`` that is not True or False is a ParameterError naming the parameter."""
        _check_name("parameter", name)
        if name in self.parameters:
            raise ModelError(f"system '{self.name}': parameter '{name}' is declared twice")
        try:  # a typo ('N/mmm') would pass here and fail at the first quantity given
            parse_unit(unit or "1")
        except UnitError as err:
            raise ModelError(f"system '{self.name}': parameter '{name}': {err}") from None
        try:
            p = Parameter(default, unit=unit, doc=doc, **bounds)
        except ParameterError as err:
            raise type(err)(f"system '{self.name}': parameter '{name}': {err}") from None
        p.name = name
        self.parameters[name] = p
        sym = ca.SX.sym(f"{self.name}:{name}")
        self.parameter_symbols[name] = sym
        if default is not None:  # p.default: in SI (Parameter converts mm, ms, ...)
            self.parameter_values[name] = _check_value(self.name, name, p.default)
        return sym

    def initial(self, steady=(), equations=(), free=(), guess=None) -> None:
        """Declare how the system starts, in addition to the start values.

        ``steady``: subsystem or component paths (dotted, relative to this system), or
        ``"all"``: the start values of their states are released and all their
        derivatives are zero at t = 0. ``equations``: initial equations as text, e.g.
        ``"der(gripper.v) = 0"`` or ``"stroke_sensor.s_rel.u = -1 mm"``-style expressions
        of variables and parameters (``der(name)`` is the time derivative of a variable).
        ``free``: state names whose start value is released (one more equation each).
        ``guess``: {released state: value} (a number in the state's SI unit, a quantity
        such as ``"10 um"``, or an expression of parameters in SI units such as
        ``"gripper.s0 + 1e-5"``), Newton's first iterate instead of the start value: where
        the equations have several solutions (a bi-stable spring's stable and neutral
        rests) it picks the one found, and only that. Calls accumulate; the compiler
        solves the initialization system with Newton's method from the guesses and start
        values (:mod:`cedecouple.compiler.initialization`); a state released twice, or
        guessed twice, is an error."""
        if guess is not None and not isinstance(guess, Mapping):
            raise ModelError(f"system '{self.name}': initial guess must map released states to "
                             f"values ({{'slider.s': '10 mm'}}), got {type(guess).__name__} {guess!r:.60}")
        for name, value in dict(guess or {}).items():
            if not isinstance(name, str) or not name.strip():
                raise ModelError(f"system '{self.name}': initial guess names must be state names, got {name!r}")
            if not (isinstance(value, str) and value.strip() and not is_quantity(value)):
                try:  # a number or a quantity; other text is an expression of parameters
                    to_si(value, None, f"initial guess '{name}'")
                except UnitError as err:
                    raise ModelError(f"system '{self.name}': {err}") from None
            if name.strip() in self.initialization["guess"]:
                raise ModelError(f"system '{self.name}': initial guess '{name.strip()}' is given twice; give one")
            self.initialization["guess"][name.strip()] = value
        for key, items in (("steady", steady), ("equations", equations), ("free", free)):
            items = [items] if isinstance(items, str) else list(items)
            for item in items:
                if not isinstance(item, str) or not item.strip():
                    raise ModelError(f"system '{self.name}': initial {key} entries must be "
                                     f"non-empty text, got {item!r}")
                if key != "equations" and item.strip() in self.initialization[key]:
                    raise ModelError(f"system '{self.name}': initial {key} '{item.strip()}' is "
                                     "listed twice; list it once")
                self.initialization[key].append(item.strip())

    def input(self, name: str, start: float = 0.0, unit: str | None = None, doc: str = ""):
        """Declare a top-level signal input and return its symbol.

        The input is a parameter marked as an input (so it stays symbolic and its value is
        set while the model runs: by another tool through an FMU, or by ``inputs=`` of
        :meth:`cedecouple.Model.simulate` as a function of time or a table) and the
        signal port ``name`` (or ``name.y``) to connect to a component's input. ``start``
        is its value when nothing drives it, in SI units of ``unit``. Its time
        derivative is not known to the model: to impose a motion, give the position and
        the velocity as two inputs (:class:`~cedecouple.library.PrescribedMotion`).

        ``unit`` is the unit of its signal, as a signal port declares one: it reaches the
        blocks it drives (a Gain's output), and connecting it to a port that declares
        another (:meth:`connect`) is an error. Without one (None) the input takes the unit of the ports it
        drives (a SignalForce's N), dimensionless if none has one.
        """
        sym = self.parameter(name, float(start), unit="" if unit is None else unit, doc=doc)
        self.parameters[name].is_input = True
        try:
            self.add(name, SignalSource(u=sym))
        except ModelError:
            del self.parameters[name], self.parameter_symbols[name], self.parameter_values[name]
            raise
        self.inputs[name] = f"{name}.y"
        return sym

    def add(self, name: str, component: Component | System, params: dict[str, Any] | None = None):
        """Add ``component`` under ``name``. For a subsystem, ``params`` overrides its
        parameters (its own names, or dotted paths of its inner parameters)."""
        _check_name("component", name)
        if name in self.components:
            raise ModelError(f"system '{self.name}': a component named '{name}' exists already")
        if not isinstance(component, (Component, System)):
            raise ModelError(f"system '{self.name}': '{name}' must be a Component or a System, "
                             f"got {type(component).__name__}")
        if params and not isinstance(component, System):
            raise ModelError(f"'{name}': pass a leaf component's parameter values to its "
                             "constructor, not to add()")
        if isinstance(component, System) and (component is self or component._contains(self)):
            raise ModelError(f"system '{self.name}': adding '{name}' ({component.name}) would "
                             "make the system contain itself")
        overrides = {k: _check_value(name, k, v) for k, v in (params or {}).items()}  # first:
        shadowed = shadowed_setting(component, overrides) if isinstance(component, System) else None
        if shadowed:  # k: 400 beside spring.c, which the subsystem gives from k
            fed, inner = shadowed
            raise ModelError(f"system '{self.name}': '{name}' is given both '{fed}' and '{inner}', "
                             f"but {component.name} gives '{inner}' from '{fed}': the value given "
                             f"for '{inner}' replaces that, so '{fed}' would not reach it; give "
                             "only one of them")
        self.components[name] = component  # a refused value adds nothing
        self.overrides[name] = overrides
        return component

    def connect(self, a: str, b: str) -> None:
        """Connect two ports given by dotted names, e.g. ``"robot.flange"``; two signal
        ports (or inputs) that declare units of different dimension are a DimensionError."""
        pa, pb = self.port(a), self.port(b)
        if pa.ptype.domain != pb.ptype.domain:
            raise PortConnectionError(
                f"system '{self.name}': cannot connect '{a}' ({pa.ptype.domain}) to "
                f"'{b}' ({pb.ptype.domain}): ports of different domains")
        if pa.ptype.domain == "signal" and pa.ptype.direction == pb.ptype.direction == "out":
            raise PortConnectionError(f"system '{self.name}': cannot connect output '{a}' "
                                      f"to output '{b}'; an output drives inputs only")
        if a == b:
            raise PortConnectionError(f"system '{self.name}': port '{a}' connected to itself")
        if pa.ptype.domain == "signal":
            ua, ub = self._declared_signal_unit(a), self._declared_signal_unit(b)
            if ua and ub and unit_dimension(ua[0]) != unit_dimension(ub[0]):
                raise unit_contradiction(f"system '{self.name}': ", (a, *ua), (b, *ub))
        self.connections.append((a, b))

    def _declared_signal_unit(self, path: str) -> tuple[str, str] | None:
        """(unit, "input" or the class declaring it) of the signal port ``path`` (an
        input's name, an exposed port, ``comp.port``); None where it declares none."""
        comp_name, _, port_name = path.partition(".")
        if not port_name:
            if comp_name in self.inputs:
                unit = self.parameters[comp_name].unit
                return (unit, "input") if unit_dimension(unit) is not None else None
            return self._declared_signal_unit(self.exposed_ports[comp_name])
        comp = self.components[comp_name]
        if isinstance(comp, System):
            return comp._declared_signal_unit(comp.exposed_ports[port_name])
        unit = type(comp)._ports[port_name].unit
        return (unit, type(comp).__name__) if unit_dimension(unit) is not None else None

    def expose(self, name: str, inner: str) -> None:
        """Make the inner port ``inner`` (dotted) available as this system's port ``name``."""
        _check_name("port", name)
        self.port(inner)
        if name in self.exposed_ports:
            raise ModelError(f"system '{self.name}': port '{name}' is exposed twice")
        self.exposed_ports[name] = inner

    def note_exposed_ports(self, err: Exception) -> Exception:
        """``err`` (an open port, a missing equation, a failed run) with a note that this
        system exposes ports, where it does: such a system is usually compiled as another's
        subsystem."""
        if self.exposed_ports and isinstance(err, (PortConnectionError, WellPosednessError, SimulationError)):
            err.args = (f"{err}{self.exposed_note()}",) + err.args[1:]
        return err

    def exposed_note(self) -> str:
        """' (system ... exposes ...: usually a subsystem ...)' where this system exposes
        ports, else ''."""
        if not self.exposed_ports:
            return ""
        return (f" (system '{self.name}' exposes {', '.join(self.exposed_ports)}: a system with "
                "exposed ports is usually a subsystem of another, which connects them; on its "
                "own they are open)")

    def options(self, prefix: str = "") -> dict[str, tuple[Any, str]]:
        """Every component option inside: dotted path ``component.option`` -> (its value,
        its doc)."""
        out: dict[str, tuple[Any, str]] = {}
        for cname, comp in self.components.items():
            if isinstance(comp, System):
                out.update(comp.options(f"{prefix}{cname}."))
            else:
                out.update({f"{prefix}{cname}.{o}": (comp.option_values[o], decl.doc)
                            for o, decl in type(comp)._options.items()})
        return out

    def set_option(self, path: str, value: Any) -> None:
        """Set the option ``component.option`` (dotted through subsystems) of a component
        inside, as its constructor would (checked by its ``validate_options``); a
        ModelError names a path that is not an option. Options shape the equations: set
        them before compiling."""
        *inside, name = path.split(".") if isinstance(path, str) else ["", ""]
        comp = self
        for part in inside:
            comp = comp.components.get(part) if isinstance(comp, System) else None
        if comp is None or isinstance(comp, System) or name not in type(comp)._options:
            known = list(self.options())
            raise ModelError(f"system '{self.name}' has no component option '{path}'."
                             + suggest(path, known)
                             + (f" Its options: {', '.join(known)}" if known else " It has none"))
        old = comp.option_values[name]
        comp.option_values[name] = value
        try:
            comp.validate_options()
        except Exception:  # refused: the component keeps the value it had
            comp.option_values[name] = old
            raise
        if self.builder is not None:  # a worker that rebuilds the system sets it too
            base, given = (self.builder.args if getattr(self.builder, "func", None) is built_with_options
                           else (self.builder, {}))
            self.builder = functools.partial(built_with_options, base, {**given, path: value})

    def _contains(self, other: System) -> bool:
        """True if ``other`` is one of this system's subsystems, at any depth."""
        return any(c is other or c._contains(other) for c in self.components.values()
                   if isinstance(c, System))

    # -- lookup --------------------------------------------------------------------
    def port(self, path: str):
        """The port declaration behind a dotted path; raise naming the offender."""
        if not isinstance(path, str):
            raise PortConnectionError(f"system '{self.name}': a port is named by a dotted path "
                                      f"such as 'spring.flange_a', got {path!r:.60}")
        comp_name, _, port_name = path.partition(".")
        if not port_name:
            if comp_name in self.inputs:
                return self.port(self.inputs[comp_name])
            if comp_name in self.exposed_ports:
                return self.port(self.exposed_ports[comp_name])
            raise PortConnectionError(f"system '{self.name}': '{path}' is not a port path; "
                                      "write component.port")
        if comp_name not in self.components:
            raise PortConnectionError(f"system '{self.name}': no component '{comp_name}' "
                                      f"(in port '{path}')." + suggest(comp_name, self.components))
        comp = self.components[comp_name]
        if isinstance(comp, System):
            if port_name not in comp.exposed_ports:
                raise PortConnectionError(
                    f"system '{self.name}': subsystem '{comp_name}' exposes no port "
                    f"'{port_name}'." + suggest(port_name, comp.exposed_ports)
                    + f" Exposed: {', '.join(comp.exposed_ports) or 'none'}")
            return comp.port(comp.exposed_ports[port_name])
        ports = type(comp)._ports
        if port_name not in ports:
            raise PortConnectionError(
                f"system '{self.name}': {type(comp).__name__} '{comp_name}' has no port "
                f"'{port_name}'." + suggest(port_name, ports)
                + f" Ports: {', '.join(ports)}")
        return ports[port_name]

    def resolve_port(self, path: str) -> str:
        """The leaf port's dotted path relative to this system (following exposed ports)."""
        comp_name, _, port_name = path.partition(".")
        if not port_name:
            return self.resolve_port(self.inputs.get(comp_name) or self.exposed_ports[comp_name])
        comp = self.components[comp_name]
        if isinstance(comp, System):
            return comp_name + "." + comp.resolve_port(comp.exposed_ports[port_name])
        return path

    def connection_table(self) -> str:
        """The connections as a printable table."""
        if not self.connections:
            return "(no connections)"
        w = max(len(a) for a, _ in self.connections)
        return "\n".join(f"{a:<{w}}  <->  {b}" for a, b in self.connections)

    def compile(self, **options):
        """Flatten, check, simplify and generate: return a :class:`~cedecouple.model.Model`."""
        return _PIPELINE["compile"](self, **options)

    def flatten(self):
        """The flat model (dotted names, connection equations); see :mod:`cedecouple.compiler.flatten`."""
        return _PIPELINE["flatten"](self)

    def __repr__(self):
        return (f"System({self.name!r}: {len(self.components)} components, "
                f"{len(self.connections)} connections)")


def built_with_options(builder, options: dict) -> System:
    """The system ``builder()`` makes, with ``options`` ({dotted path: value}) set: the
    builder of a system whose options were set after it was loaded (a Dask worker
    rebuilds it from its file, then sets them the same)."""
    system = builder()
    for path, value in options.items():
        system.set_option(path, value)
    return system


def shadowed_setting(sub: System, overrides: dict) -> tuple[str, str] | None:
    """``(fed, inner)``: two keys of a subsystem's ``overrides`` where ``inner`` (a dotted
    inner parameter, ``spring.c``) is given in the subsystem's files from ``fed`` (a
    parameter, ``k``): setting ``inner`` replaces that value, so ``fed`` would not reach
    it. None where no such pair is set."""
    for inner in (k for k in overrides if "." in k):
        for fed in sorted(_fed_by(sub, inner)):
            if fed in overrides:
                return fed, inner
    return None


def _fed_by(system: System, dotted: str) -> set[str]:
    """The parameters (keys relative to ``system``: ``k``, ``sub.p``) that the value of the
    inner parameter ``dotted`` is given from, through the values of the files and the
    ``parameters`` of the subsystems between."""
    head, _, rest = dotted.partition(".")
    comp = system.components.get(head)
    if not rest or comp is None:
        return set()
    names = {str(sym): name for name, sym in system.parameter_symbols.items()}
    overrides = system.overrides.get(head, {})
    if not isinstance(comp, System):
        return _symbol_names(comp.values.get(rest), names)
    if rest in overrides:
        return _symbol_names(overrides[rest], names)
    fed = set()
    for inner in _fed_by(comp, rest):
        fed.add(f"{head}.{inner}")
        if inner in overrides:  # the inner parameter, given from this system's
            fed |= _symbol_names(overrides[inner], names)
    return fed


def _symbol_names(value, names: dict[str, str]) -> set[str]:
    """The names (``names``: symbol text -> parameter) of the parameters in ``value``."""
    if not isinstance(value, ca.SX):
        return set()
    return {names[str(sym)] for sym in ca.symvar(value) if str(sym) in names}
