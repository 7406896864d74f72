"""Stage 2: flatten a hierarchical system into dotted-name symbols and equations.

The result, a :class:`FlatModel`, is plain data: parameters, variables (states and
algebraic unknowns, port variables included), residual equations labelled with the
component that wrote them, connection equations (across equal, through sum to zero,
unconnected through zero), state events, time events, modes and transitions.
"""

from __future__ import annotations

import contextlib
import gc
from dataclasses import dataclass, field
from typing import Any

import casadi as ca

from ..core.component import Component, Parameter, PortScope, Scope
from ..core.parameter import GivenQuantity
from ..errors import ModelError, ParameterError, PortConnectionError, suggest
from ..core.system import System
from .declarations import collect_initial, collect_outputs, si_unit
from .labels import check_labels, generated_label
from .signal_units import declare_input_units, propagate_signal_units
from .option_functions import bind_option_functions, check_option_units, outside_parameter_error
from .modes import FlatMode, FlatTransition, declare_modes, flat_transitions

__all__ = ["FlatParameter", "FlatVariable", "FlatEquation", "FlatEvent", "FlatModel", "flatten", "si_unit"]


@dataclass
class FlatParameter:
    """A parameter with its dotted name; ``expr`` is set when it is bound to others."""

    name: str
    symbol: ca.SX
    decl: Parameter
    value: float | None = None
    expr: ca.SX | None = None
    owner: str = ""
    #: the SI unit of the quantity given to a parameter of any dimension (a YAML
    #: ``threshold: 5 mm``: "m"), checked against its signal's (``signal_parameters.py``)
    given_unit: str | None = None

    @property
    def is_free(self) -> bool:
        return self.expr is None


@dataclass
class FlatVariable:
    """An unknown of the flat model. ``der`` is the derivative symbol of a state.

    ``derivative_of`` (flange velocities) names the variable whose time derivative this
    one is; the compiler uses it where no component equation defines the velocity.
    """

    name: str
    symbol: ca.SX
    unit: str
    is_state: bool
    start: Any = 0.0
    der: ca.SX | None = None
    doc: str = ""
    owner: str = ""
    derivative_of: str | None = None
    port: str | None = None
    follows: bool = False  #: a state that yields to the state it is joined to (State.follows)
    prefer: bool = False  #: a state index reduction keeps as long as it can (State.prefer)


@dataclass
class FlatEquation:
    """A residual equation ``residual = 0`` and where it came from."""

    residual: ca.SX
    owner: str
    label: str

    def describe(self) -> str:
        return f"{self.owner}: {self.label}"


@dataclass
class FlatEvent:
    """A once-firing state event: its time symbol, zero-crossing function and direction."""

    name: str
    symbol: ca.SX
    condition: ca.SX
    direction: int
    owner: str
    doc: str = ""


@dataclass
class FlatModel:
    """Everything the compiler needs, with dotted names."""

    name: str
    time: ca.SX
    parameters: dict[str, FlatParameter] = field(default_factory=dict)
    variables: dict[str, FlatVariable] = field(default_factory=dict)
    equations: list[FlatEquation] = field(default_factory=list)
    events: dict[str, FlatEvent] = field(default_factory=dict)
    time_events: list[tuple[str, ca.SX]] = field(default_factory=list)
    invariants: list[tuple[str, str, ca.SX]] = field(default_factory=list)
    port_aliases: dict[str, str] = field(default_factory=dict)  # exposed port -> leaf port
    open_ports: dict[str, str] = field(default_factory=dict)  # the top system's exposed ports
    switches: list[tuple[str, ca.SX, int]] = field(default_factory=list)
    modes: dict[str, FlatMode] = field(default_factory=dict)
    transitions: list[FlatTransition] = field(default_factory=list)
    holds: list[tuple] = field(default_factory=list)  # (flat state, held while > 0, rate of)
    leaves: dict[str, Component] = field(default_factory=dict)
    port_symbols: dict[str, dict[str, ca.SX]] = field(default_factory=dict)
    port_decls: dict[str, Any] = field(default_factory=dict)
    connection_sets: list[list[str]] = field(default_factory=list)
    outputs: dict[str, Any] = field(default_factory=dict)
    output_units: dict[str, str] = field(default_factory=dict)  # declared ones, by flat name
    output_docs: dict[str, str] = field(default_factory=dict)  # declared ones, by flat name
    metrics: dict[str, Any] = field(default_factory=dict)
    #: declared units of metrics, by flat name (``System.metric_units`` or a spec's ``unit``)
    metric_units: dict[str, str] = field(default_factory=dict)
    #: the declared initialization of every (sub)system, flat: steady prefixes ("" for
    #: all), (prefix, equation text), free state names, state name -> (prefix, Newton's guess)
    initial: dict[str, Any] = field(default_factory=lambda: {"steady": [], "equations": [],
                                                             "free": [], "guess": {}})
    source: str | None = None
    builder: Any = None  # System.builder: rebuilds the system in a worker process


@contextlib.contextmanager
def gc_paused():
    """Pause Python's cyclic garbage collector while a model is built.

    Flattening and compiling create hundreds of thousands of small, acyclic objects
    (CasADi proxies); without the pause, full collections make the build time grow
    faster than the model size. The previous state is restored on exit."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def flatten(system: System) -> FlatModel:
    """Flatten ``system``: instantiate every symbol and expand every connection."""
    with gc_paused():
        fm = FlatModel(system.name, ca.SX.sym("time"))
        fm.source = system.source
        fm.builder = system.builder
        fm.open_ports = dict(system.exposed_ports)  # nothing connects them (a subsystem file)
        connections: list[tuple[str, str]] = []
        _flatten_system(system, "", {}, fm, connections)
        _expand_connections(fm, connections)
        collect_outputs(system, "", fm)
        collect_initial(system, "", fm)
    return fm


def _subst(value, subs: dict):
    """Translate a value that may be an expression of template symbols to flat symbols."""
    if isinstance(value, ca.SX) and subs:
        keys = list(subs)
        value = ca.substitute(value, ca.vertcat(*keys), ca.vertcat(*[subs[k] for k in keys]))
    return value


def _flatten_system(sys: System, prefix: str, overrides: dict[str, Any], fm: FlatModel,
                    connections: list[tuple[str, str]], outer: dict | None = None) -> None:
    overrides = dict(overrides)
    local: dict = {}  # template symbol (as key object) -> flat symbol
    keys, flats = [], []
    for pname, decl in sys.parameters.items():
        flat_name = prefix + pname
        sym = ca.SX.sym(flat_name)
        if pname in overrides:
            value = overrides.pop(pname)
        else:
            value = sys.parameter_values.get(pname)
            value = _subst(value, dict(zip(keys, flats)))
        _add_param(fm, flat_name, sym, decl, value, prefix.rstrip("."))
        keys.append(sys.parameter_symbols[pname])
        flats.append(sym)
    local = dict(zip(keys, flats))

    for cname, comp in sys.components.items():
        path = prefix + cname
        inner = {k[len(cname) + 1:]: v for k, v in overrides.items() if k.startswith(cname + ".")}
        for k in [k for k in overrides if k.startswith(cname + ".")]:
            del overrides[k]
        at_add = {k: _subst(v, local) for k, v in sys.overrides.get(cname, {}).items()}
        merged = {**at_add, **inner}
        if isinstance(comp, System):
            _flatten_system(comp, path + ".", merged, fm, connections)
            for exposed, inner in comp.exposed_ports.items():
                fm.port_aliases[f"{path}.{exposed}"] = f"{path}.{comp.resolve_port(inner)}"
        else:
            _instantiate(comp, path, merged, local, fm)
    if overrides:
        name = next(iter(overrides))
        known = list(sys.parameters) + [f"{c}.{p}" for c, comp in sys.components.items()
                                        for p in (comp._parameters if isinstance(comp, Component)
                                                  else comp.parameters)]
        where = f"system '{prefix.rstrip('.') or sys.name}'"
        raise ParameterError(f"{where} has no parameter '{name}'." + suggest(name, known))

    declare_input_units(fm, prefix, sys.inputs)
    for a, b in sys.connections:
        connections.append((prefix + sys.resolve_port(a), prefix + sys.resolve_port(b)))


def _add_param(fm: FlatModel, name: str, sym, decl: Parameter, value, owner: str) -> None:
    if value is None:
        value = decl.default
    if value is None:
        raise ParameterError(f"parameter '{name}' has no value and no default; set it")
    fp = FlatParameter(name, sym, decl, owner=owner, given_unit=value.unit if isinstance(value, GivenQuantity) else None)
    if isinstance(value, ca.SX) and not value.is_constant():
        _check_bound(fm, name, value, owner)
        fp.expr = value
    else:
        fp.value = float(ca.DM(value)) if isinstance(value, ca.SX) else float(value)
        decl.check(name, fp.value)
    fm.parameters[name] = fp


def _check_bound(fm: FlatModel, name: str, value: ca.SX, owner: str) -> None:
    """A bound parameter may refer only to parameters flattened before it."""
    for s in ca.symvar(value):
        fp = fm.parameters.get(s.name())
        if fp is not None and fp.symbol.element_hash() == s.element_hash():
            continue
        raise outside_parameter_error(f"parameter '{name}'", value, s.name())


def _instantiate(comp: Component, path: str, overrides: dict[str, Any], local: dict,
                 fm: FlatModel) -> None:
    cls = type(comp)
    for key in overrides:
        if key not in cls._parameters:
            raise ParameterError(f"{cls.__name__} '{path}' has no parameter '{key}'."
                                 + suggest(key, cls._parameters))
    fm.leaves[path] = comp
    symbols: dict[str, Any] = {}
    values = {p: overrides[p] if p in overrides else _subst(comp.values.get(p), local)
              for p in cls._parameters}
    given = {p: v for p, v in values.items() if v is not None}  # the others: their defaults
    for pname in values:  # in declaration order: the order of the model's parameters
        flat_name = f"{path}.{pname}"
        sym = ca.SX.sym(flat_name)
        _add_param(fm, flat_name, sym, cls.declaration(pname, given), values[pname], path)
        symbols[pname] = sym
    ders: dict[str, ca.SX] = {}
    for vname, decl in cls._variables.items():
        flat_name = f"{path}.{vname}"
        sym = ca.SX.sym(flat_name)
        start = decl.start
        if isinstance(start, str):
            if start not in cls._parameters:
                raise ModelError(f"{cls.__name__}.{vname}: start refers to unknown parameter "
                                 f"'{start}'." + suggest(start, cls._parameters))
            start = symbols[start]
        fv = FlatVariable(flat_name, sym, decl.unit, decl.is_state, start, doc=decl.doc, owner=path,
                          follows=getattr(decl, "follows", False),
                          prefer=getattr(decl, "prefer", False))
        if decl.is_state:
            fv.der = ca.SX.sym(f"der({flat_name})")
            ders[vname] = fv.der
        fm.variables[flat_name] = fv
        symbols[vname] = sym
    for pname, pdecl in cls._ports.items():
        port_path = f"{path}.{pname}"
        psyms = {}
        for pv in pdecl.ptype.variables:
            flat_name = f"{port_path}.{pv.name}"
            sym = ca.SX.sym(flat_name)
            unit = pdecl.unit if (pv.kind == "signal" and pdecl.unit) else pv.unit
            derivative_of = f"{port_path}.{pv.derivative_of}" if pv.derivative_of else None
            fm.variables[flat_name] = FlatVariable(flat_name, sym, unit, False, 0.0, doc=pv.doc,
                                                   owner=path, derivative_of=derivative_of,
                                                   port=port_path)
            psyms[pv.name] = sym
        fm.port_symbols[port_path] = psyms
        fm.port_decls[port_path] = pdecl
        symbols[pname] = PortScope(port_path, psyms)
    for ename, edecl in cls._events.items():
        sym = ca.SX.sym(f"{path}.{ename}")
        symbols[ename] = sym
        fm.events[f"{path}.{ename}"] = FlatEvent(f"{path}.{ename}", sym, ca.SX(0), edecl.direction,
                                                 path, edecl.doc)
    declare_modes(comp, path, symbols, fm.modes)
    check_option_units(comp, path, local, fm.parameters)
    scope = Scope(path, symbols, ders, fm.time, bind_option_functions(comp.option_values, path, local))
    _add_equations(comp, path, scope, symbols, ders, fm)
    _crossings_of(comp, path, scope, fm)


def _add_equations(comp: Component, path: str, scope: Scope, symbols: dict, ders: dict,
                   fm: FlatModel) -> None:
    """The component's residuals as flat equations: labels checked where they state an
    equation, generated where the component gives none (a list)."""
    eqs = comp.equations(scope)
    items = [(label, res if isinstance(res, ca.SX) else ca.SX(res)) for label, res in
             (eqs.items() if isinstance(eqs, dict) else ((None, res) for res in eqs))]
    check_labels(comp, path, [(str(lb), res) for lb, res in items if lb is not None], symbols, ders, fm.time)
    for label, res in items:
        if res.numel() != 1:
            for k in range(res.numel()):
                text = generated_label(res[k], path) if label is None else f"{label}[{k}]"
                fm.equations.append(FlatEquation(res[k], path, text))
        else:
            fm.equations.append(FlatEquation(res, path, generated_label(res, path) if label is None
                                             else str(label)))


def _crossings_of(comp: Component, path: str, scope: Scope, fm: FlatModel) -> None:
    """The component's event conditions, switches, invariants, time events, transitions."""
    cls = type(comp)
    conds = comp.conditions(scope)
    for ename in cls._events:
        if ename not in conds:
            raise ModelError(f"{cls.__name__} '{path}': event '{ename}' has no condition")
        fm.events[f"{path}.{ename}"].condition = ca.SX(conds[ename])
    for sname, (expr, direction) in comp.switches(scope).items():
        fm.switches.append((f"{path}.{sname}", ca.SX(expr), int(direction)))
    for message, expr in comp.invariants(scope).items():
        fm.invariants.append((path, message, ca.SX(expr)))
    for k, te in enumerate(comp.time_events(scope)):
        fm.time_events.append((f"{path}#{k}", ca.SX(te)))
    fm.transitions.extend(flat_transitions(comp, path, scope))
    for name, held in comp.holds(scope).items():
        condition, other = held if isinstance(held, tuple) else (held, None)
        fm.holds.append((f"{path}.{name}", ca.SX(condition),
                         None if other is None else f"{path}.{other}"))


def _expand_connections(fm: FlatModel, connections: list[tuple[str, str]]) -> None:
    """The connection equations of every connection set, in the order of the ports.

    A port alone in its set has its through variables set to zero (a required port may
    not be alone); a signal set makes its one output drive the inputs; a physical set
    equates the across variables and sums the through variables to zero. The residuals
    are computed together at the end (:class:`_ConnectionResiduals`). A signal port that
    declares no unit gets the one its equal-valued ports declare (``signal_units.py``)."""
    pending = _ConnectionResiduals(fm)
    signal_sets = []
    for members in _connection_sets(fm, connections).values():
        fm.connection_sets.append(members)
        ptype = fm.port_decls[members[0]].ptype
        if len(members) == 1:
            _unconnected_port(fm, members[0])
        elif ptype.domain == "signal":
            _signal_connection(fm, members, pending)
            signal_sets.append(members)
        else:
            _physical_connection(fm, members, ptype, pending)
    pending.compute()
    propagate_signal_units(fm, signal_sets)


def _connection_sets(fm: FlatModel, connections: list[tuple[str, str]]) -> dict[str, list[str]]:
    """The ports joined by ``connections`` (union-find): root port -> its set, the sets
    and their members in the order of ``fm.port_symbols`` (deterministic)."""
    parent: dict[str, str] = {p: p for p in fm.port_symbols}

    def find(p):
        while parent[p] != p:
            parent[p] = parent[parent[p]]
            p = parent[p]
        return p

    for a, b in connections:
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[rb] = ra
    sets: dict[str, list[str]] = {}
    for p in fm.port_symbols:  # insertion order: deterministic
        sets.setdefault(find(p), []).append(p)
    return sets


class _ConnectionResiduals:
    """Connection equations listed in order now, their residuals computed at the end: all
    differences in one vector operation and all sums in one sparse product."""

    def __init__(self, fm: FlatModel):
        self.fm = fm
        self.diff_eqs, self.diff_a, self.diff_b = [], [], []
        self.sum_eqs, self.sum_rows, self.sum_syms = [], [], []

    def equal(self, a: ca.SX, b: ca.SX, label: str) -> None:
        """The equation ``a = b`` (residual ``a - b``), appended to the model's equations."""
        eq = FlatEquation(None, "connection", label)
        self.fm.equations.append(eq)
        self.diff_eqs.append(eq)
        self.diff_a.append(a)
        self.diff_b.append(b)

    def zero_sum(self, syms: list[ca.SX], label: str) -> None:
        """The equation ``sum(syms) = 0``, appended to the model's equations."""
        eq = FlatEquation(None, "connection", label)
        self.fm.equations.append(eq)
        self.sum_rows.extend([len(self.sum_eqs)] * len(syms))
        self.sum_eqs.append(eq)
        self.sum_syms.extend(syms)

    def compute(self) -> None:
        """Set the residual of every equation listed."""
        if self.diff_eqs:
            res = ca.vertsplit(ca.vertcat(*self.diff_a) - ca.vertcat(*self.diff_b))
            for eq, r in zip(self.diff_eqs, res):
                eq.residual = r
        if self.sum_eqs:
            n = len(self.sum_syms)
            S = ca.DM(ca.Sparsity.triplet(len(self.sum_eqs), n, self.sum_rows, list(range(n))), 1.0)
            res = ca.vertsplit(ca.mtimes(S, ca.vertcat(*self.sum_syms)))
            for eq, r in zip(self.sum_eqs, res):
                eq.residual = r


def _unconnected_port(fm: FlatModel, p: str) -> None:
    """A port connected to nothing: an error if it is required, else its through
    variables are zero (nothing flows out of an open flange)."""
    decl = fm.port_decls[p]
    if decl.required:
        raise PortConnectionError(f"port '{p}' is not connected; connect it ({decl.why})")
    for pv in decl.ptype.variables:
        if pv.kind == "through":
            fm.equations.append(FlatEquation(fm.port_symbols[p][pv.name], "connection",
                                             f"unconnected port {p}: {pv.name} = 0"))


def _signal_connection(fm: FlatModel, members: list[str], pending: _ConnectionResiduals) -> None:
    """A set of signal ports: exactly one output, whose value ``u`` every input takes."""
    outs = [m for m in members if fm.port_decls[m].ptype.direction == "out"]
    if len(outs) != 1:
        what = "no output" if not outs else f"{len(outs)} outputs ({', '.join(outs)})"
        raise PortConnectionError(f"signal connection {', '.join(members)} has {what}; "
                                  "exactly one output must drive the inputs")
    src = fm.port_symbols[outs[0]]["u"]
    for m in members:
        if m != outs[0]:
            pending.equal(fm.port_symbols[m]["u"], src, f"{m}.u = {outs[0]}.u")


def _physical_connection(fm: FlatModel, members: list[str], ptype,
                         pending: _ConnectionResiduals) -> None:
    """A set of physical ports: each across variable (a position [m], a pressure [Pa])
    equal to the first member's, each through variable (a force [N], a flow [m^3/s])
    summing to zero over the set."""
    names = ", ".join(members)
    for pv in ptype.variables:
        syms = [fm.port_symbols[m][pv.name] for m in members]
        if pv.kind == "across":
            for m, s in zip(members[1:], syms[1:]):
                pending.equal(s, syms[0], f"{m}.{pv.name} = {members[0]}.{pv.name}")
        elif pv.kind == "through":
            pending.zero_sum(syms, f"sum of {pv.name} at ({names}) = 0")
