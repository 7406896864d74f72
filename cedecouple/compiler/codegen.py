"""Stage 5: code generation. From the solved system to the compiled model.

Every variable, output, condition, time event and start value is expressed in the
states, the algebraic states, the parameters, the event times and the time (a
:class:`ModelExpressions` record), checked to depend on nothing else, and the model
class (:class:`~cedecouple.compiler.compiled.CompiledModel` or the caller's subclass)
is built from these expressions.
"""

from __future__ import annotations

import functools

from dataclasses import dataclass, field

import casadi as ca

from ..core.component import Event
from ..core.expressions import parse_expression
from .aliases import KNOWN
from .blocks import SolvedSystem
from .conditions import Crossing, collect_crossings
from ..errors import ModelError
from .flatten import FlatModel
from .knowns import Knowns
from .modes import action_expressions, held_rates
from .sxvectors import _foreign, _split, _vcat
from .wellposed import StructuralState

__all__ = ["ModelExpressions", "model_expressions", "build_model"]


@dataclass
class ModelExpressions:
    """The expressions of the compiled model, of (t, x, z, p, e) unless noted."""

    ode: ca.SX
    """der(x) (n_x x 1)."""
    variable_names: list[str]
    """Every flat variable, then the exposed-port names of port variables."""
    variable_values: ca.SX
    """The value of each of ``variable_names`` (n_names x 1)."""
    output_names: list[str]
    """The outputs declared on the systems (dotted names)."""
    outputs: ca.SX
    """Their values (n_out x 1)."""
    conditions: ca.SX
    """Zero-crossing functions, in this order: events, invariants, switches, transitions
    (n_c x 1)."""
    crossings: list[Crossing]
    """One named record per condition (:mod:`~cedecouple.compiler.conditions`)."""
    time_events: ca.SX
    """Times [s] known in advance, of (p, e) only (n_te x 1)."""
    x0: ca.SX
    """Start of the states, of p only (n_x x 1)."""
    z0: ca.SX
    """Start guess of the algebraic states, of p only (n_z x 1)."""
    start_checks: list[tuple[str, tuple[str, ...], str | None, ca.SX]]
    """States merged into others or demoted: (state, the kept states it follows, its start
    parameter, its start value minus the value the joint gives it, of (p, x, z) at t = 0)."""
    actions: list = field(default_factory=list)
    """Each transition's action: (x after, e after) (:mod:`~cedecouple.compiler.modes`)."""


def model_expressions(fm: FlatModel, knowns: Knowns, st: StructuralState,
                      solved: SolvedSystem) -> ModelExpressions:
    """Every expression of the compiled model, checked to depend only on its inputs."""
    unk = st.unknowns
    ode = solved.solved([unk.column_of_root[u] for u in st.states])
    # the states a demoted state follows: worked out once, and only if a hold or a reset targets one
    followed = functools.cache(lambda: _followed_states(st, solved, knowns))
    target = _state_target(st, followed)
    ode = held_rates(fm.holds, ode, knowns.time, target, _state_target(st, followed, known=True))
    values = _variable_values(st, solved, *_optional_velocities(st, solved, ode, knowns))
    variable_names, variable_values = _with_exposed_names(fm, st.variables.names, values)

    def in_model_inputs(vec):
        return ca.substitute(knowns.in_free_parameters(vec), st.variables.vector, values)

    mode_names = [md.name for md in knowns.modes]
    variable_names = variable_names + mode_names
    variable_values = ca.vertcat(variable_values, *[md.symbol for md in knowns.modes])
    output_names, outputs = _outputs(fm, knowns, st.variables.vector, values)
    crossings, conditions = _conditions(fm, knowns, in_model_inputs)
    mode_slots = {name: len(knowns.events) + k for k, name in enumerate(mode_names)}
    actions = action_expressions(fm.transitions, st.state_vector, knowns.event_times, mode_slots,
                                 in_model_inputs, target)
    time_events = _time_events(fm, knowns, st, solved, in_model_inputs)
    x0 = knowns.in_free_parameters(_start_vector([st.variables.variables[u].start for u in st.states]))
    z0 = knowns.in_free_parameters(_start_vector(solved.algebraic_start))
    start_checks = _merged_start_checks(fm, knowns, st) + _demoted_start_checks(fm, knowns, st, values)
    args = [knowns.time, st.state_vector, solved.algebraic_vector, knowns.parameters, knowns.event_times]
    _check_free("output", output_names, outputs, args)
    _check_free("condition", [c.name for c in crossings], conditions, args)
    _check_free("time event", [n for n, _ in fm.time_events], time_events,
                [knowns.parameters, knowns.event_times])
    _check_free("start value of", [st.variables.names[u] for u in st.states], x0, [knowns.parameters])
    _check_free("start value of", [str(unk.symbols[k]) for k in solved.algebraic], z0, [knowns.parameters])
    for k, (x_new, e_new) in enumerate(actions):
        both = ca.vertcat(x_new, e_new)
        _check_free("action of", [fm.transitions[k].name] * both.numel(), both, args)
    return ModelExpressions(ode, variable_names, variable_values, output_names, outputs, conditions,
                            crossings, time_events, x0, z0, start_checks, actions)


def build_model(model_class, fm: FlatModel, knowns: Knowns, st: StructuralState,
                solved: SolvedSystem, ex: ModelExpressions, jit: bool, initialization=None):
    """The compiled model: ``model_class`` built from the expressions and their layout
    (``initialization``: an :class:`~.initialization.InitializationSystem` or ``None``)."""
    names = st.variables.names
    return model_class(
        name=fm.name, fm=fm, t=knowns.time, X=st.state_vector, Z=solved.algebraic_vector,
        P=knowns.parameters, E=knowns.event_times,
        ode=ex.ode, alg=solved.algebraic_residuals,
        state_names=[names[u] for u in st.states],
        alg_names=[str(st.unknowns.symbols[k]) for k in solved.algebraic],
        var_names=ex.variable_names, var_exprs=ex.variable_values,
        out_names=ex.output_names, out_exprs=ex.outputs,
        conditions=ex.conditions, time_events=ex.time_events,
        x0=ex.x0, z0=ex.z0,
        free_params=knowns.free_parameters, dep_params=knowns.bound_parameters,
        dep_exprs=knowns.bound_values,
        events=knowns.events, jit=jit,
        merged=[names[u] for u in range(len(names)) if st.is_state[u] and u in st.forest],
        promoted=[names[u] for u in st.promoted],
        crossings=ex.crossings,
        start_checks=ex.start_checks,
        modes=knowns.modes, actions=ex.actions, initialization=initialization,
    )


def _state_target(st: StructuralState, followed, known: bool = False):
    """name -> (row in x, sign, offset) of the state that a variable is (or is joined
    to, or follows rigidly: variable = sign * state + offset), None if it is none (for
    the resets and holds); with ``known``, a variable that is a known expression gives
    (None, 0, that expression). ``followed()``: :func:`_followed_states`."""
    row_of = {u: i for i, u in enumerate(st.states)}

    def target(name: str):
        u = st.variables.index.get(name)
        if u is None:
            return None
        root, sign, offset = st.forest.find(u)
        offset = ca.SX(0) if offset is None else offset
        if root in row_of:
            return row_of[root], sign, offset
        if known and root == KNOWN:
            return None, 0.0, offset
        if root in st.demoted and root in followed():  # a demoted state: root = k * state + c
            row, k, c = followed()[root]
            return row, sign * k, sign * c + offset
        return None
    return target


def _followed_states(st: StructuralState, solved: SolvedSystem, knowns: Knowns) -> dict:
    """The states that index reduction demoted and that follow one kept state rigidly
    (the second body of a rod pair: v2 = v1; behind a lever: v2 = ratio v1): u -> (row in
    x, k, c) with the demoted state = k * x[row] + c, k of the parameters alone and c
    free of x and z (of t, p, e)."""
    out = {}
    X, Z = st.state_vector, solved.algebraic_vector
    moving = ca.vertcat(knowns.time, X, Z, knowns.event_times)
    for u in st.demoted:
        j = st.unknowns.column_of_root.get(u)
        if j is None or j not in solved.solution_row or not X.numel():
            continue
        value = solved.solved([j])
        rows = sorted(set(ca.jacobian_sparsity(value, X).get_triplet()[1]))
        if len(rows) != 1 or (Z.numel() and ca.depends_on(value, Z)):
            continue
        k = ca.simplify(ca.jacobian(value, X[rows[0]]))
        c = ca.simplify(value - k * X[rows[0]])
        if not (ca.depends_on(k, moving) or ca.depends_on(c, X) or (k.is_zero())):
            out[u] = (rows[0], k, c)
    return out


def _optional_velocities(st: StructuralState, solved: SolvedSystem, ode: ca.SX, knowns: Knowns):
    """The flange velocities no equation needs, by the chain rule: (unknowns j, values)."""
    opt = sorted(st.optional)
    opt_vals: list[ca.SX] = []
    if not opt:
        return opt, opt_vals
    forest, unk, pos_of = st.forest, st.unknowns, st.variables.position_of_velocity
    X, t = st.state_vector, knowns.time
    state_row = {u: i for i, u in enumerate(st.states)}
    d_parts, alg_rows, alg_k = [], [], []
    for n, j in enumerate(opt):
        p = pos_of[st.velocity_member[unk.variable[j]]]
        rs, ss, _ = forest.find(p)
        d = ca.jacobian(forest.offset(p), t)
        if rs != KNOWN:
            if st.is_state[rs]:
                d = d + (ode[state_row[rs]] if ss == 1.0 else -ode[state_row[rs]])
            else:
                alg_rows.append((n, ss))
                alg_k.append(unk.column_of_root[rs])
        d_parts.append(d)
    if alg_k:
        S = solved.solved(alg_k)
        dS = ca.jtimes(S, X, ode) + ca.jacobian(S, t)
        Z = solved.algebraic_vector
        if Z.numel() and ca.depends_on(S, Z):
            # dz/dt from the time derivative of the algebraic equations g = 0
            g = solved.algebraic_residuals
            zdot = -ca.solve(ca.jacobian(g, Z), ca.jtimes(g, X, ode) + ca.jacobian(g, t))
            dS = dS + ca.jtimes(S, Z, zdot)
        for (n, ss), ds in zip(alg_rows, _split(dS)):
            d_parts[n] = d_parts[n] + (ds if ss == 1.0 else -ds)
    for j, d in zip(opt, d_parts):
        _, sw, ow = forest.find(st.velocity_member[unk.variable[j]])  # member = sw * root + ow
        val = d if ow is None else d - ow
        opt_vals.append(val if sw == 1.0 else -val)
    return opt, opt_vals


def _variable_values(st: StructuralState, solved: SolvedSystem, opt: list[int],
                     opt_vals: list[ca.SX]) -> ca.SX:
    """The value of every flat variable (n_var x 1) in the model inputs: states stand for
    themselves, the other roots are solved, optional velocities follow by the chain rule,
    eliminated variables follow their roots."""
    n_var = len(st.variables)
    n_sol = solved.solutions.numel()
    n_alg = solved.algebraic_vector.numel()
    # one source vector: [variables; solutions; algebraic states; optional velocities]
    src = ca.vertcat(st.variables.vector, solved.solutions, solved.algebraic_vector, _vcat(opt_vals))
    opt_row = {j: n for n, j in enumerate(opt)}
    pos: dict[int, int] = {}
    for u, j in st.unknowns.column_of_root.items():
        if st.is_state[u]:
            pos[u] = u
        elif j in opt_row:
            pos[u] = n_var + n_sol + n_alg + opt_row[j]
        elif j in solved.solution_row:
            pos[u] = n_var + solved.solution_row[j]
        else:
            pos[u] = n_var + n_sol + solved.algebraic_row[j]
    return st.forest.values(list(range(n_var)), src, pos.__getitem__)


def _with_exposed_names(fm: FlatModel, names: list[str], values: ca.SX) -> tuple[list[str], ca.SX]:
    """Variables of exposed ports under their exposed names too (robot.flange.f for
    robot.mass.flange_b.f), so results, metrics and plots accept either name."""
    var_names = list(names)
    index = {n: k for k, n in enumerate(names)}
    extra = []
    for alias, leaf in fm.port_aliases.items():
        for var in fm.port_symbols[leaf]:
            name = f"{alias}.{var}"
            if name not in index:
                index[name] = len(var_names)
                var_names.append(name)
                extra.append(index[f"{leaf}.{var}"])
    return var_names, (ca.vertcat(values, values[extra]) if extra else values)


def _outputs(fm: FlatModel, knowns: Knowns, V: ca.SX, values: ca.SX) -> tuple[list[str], ca.SX]:
    """The outputs declared on the system (expressions of flat variable symbols)."""
    out_names = list(fm.outputs)
    if not out_names:
        return out_names, ca.SX(0, 1)
    table = _name_table(fm, knowns)
    done: dict = {}
    out_list = []
    for n in out_names:
        expr = knowns.in_free_parameters(output_expr(n, fm.outputs[n], table, knowns.time, done))
        done[n] = expr
        out_list.append(expr)
    return out_names, ca.substitute(_vcat(out_list), V, values)


def _conditions(fm: FlatModel, knowns: Knowns, in_model_inputs) -> tuple[list[Crossing], ca.SX]:
    """Zero-crossing functions, one named Crossing each: events, invariants, switches."""
    slots = {md.name: len(knowns.events) + k for k, md in enumerate(knowns.modes)}
    crossings, cond = collect_crossings(knowns.events, fm.invariants, fm.switches,
                                        fm.transitions, slots)
    cond_v = in_model_inputs(_vcat(cond)) if cond else ca.SX(0, 1)
    return crossings, cond_v


def _time_events(fm: FlatModel, knowns: Knowns, st: StructuralState, solved: SolvedSystem,
                 in_model_inputs) -> ca.SX:
    """Times known in advance; they may depend only on parameters and event times."""
    tev = [ca.SX(te) for _, te in fm.time_events]
    tev_v = in_model_inputs(_vcat(tev)) if tev else ca.SX(0, 1)
    if tev and ca.depends_on(tev_v, ca.vertcat(st.state_vector, solved.algebraic_vector, knowns.time)):
        raise ModelError("a time event depends on a variable; it may depend only on "
                         "parameters and event times")
    return tev_v


def _check_free(what: str, names: list[str], vec: ca.SX, args) -> None:
    """Generated expressions may only depend on the function inputs."""
    foreign = _foreign(vec, args)
    if not foreign:
        return
    rows = sorted(set(ca.jacobian_sparsity(vec, _vcat(foreign)).get_triplet()[0]))
    shown = ", ".join(f"'{names[r]}'" for r in rows[:6])
    raise ModelError(f"{what} {shown} depend(s) on {', '.join(sorted({s.name() for s in foreign})[:6])}, "
                     "which the model cannot compute (not a variable, parameter, event time "
                     "or the time)")


def _merged_start_checks(fm: FlatModel, knowns: Knowns, st: StructuralState):
    """For each state merged into another (rigidly joined masses): its name, the
    representative's, the start parameter it declared, and the mismatch of its own
    start with the position the joint gives it from the representative (of (p, x))."""
    checks = []
    names, variables, forest = st.variables.names, st.variables.variables, st.forest
    row_of = {u: i for i, u in enumerate(st.states)}
    for u in range(len(names)):
        if not (st.is_state[u] and u in forest):
            continue
        r, s, o = forest.find(u)
        if r not in row_of:
            continue
        imposed = s * st.state_vector[row_of[r]] + (0 if o is None else o)
        mismatch = ca.substitute(knowns.in_free_parameters(ca.SX(variables[u].start) - imposed),
                                 knowns.time, ca.SX(0))
        checks.append((names[u], (names[r],), _start_parameter(fm, st, u), mismatch))
    return checks


def _start_parameter(fm: FlatModel, st: StructuralState, u: int) -> str | None:
    """The parameter that a state's declared start names (``State(start="s0")``), or None."""
    var = st.variables.variables[u]
    decl = type(fm.leaves[var.owner])._variables[st.variables.names[u].rsplit(".", 1)[1]]
    return f"{var.owner}.{decl.start}" if isinstance(decl.start, str) else None


def _demoted_start_checks(fm: FlatModel, knowns: Knowns, st: StructuralState, values: ca.SX):
    """For each state that index reduction made algebraic: its name, the states that
    determine it, its start parameter, and the mismatch of that start with the value the
    constraint gives at t = 0 (of (p, x, z): at the run's solved start it says where the
    state really starts)."""
    names, variables = st.variables.names, st.variables.variables
    if not st.demoted:
        return []
    value = values[st.demoted]
    e0 = ca.DM([Event.NOT_FIRED] * len(knowns.events) + [float(md.start) for md in knowns.modes])
    at_start = ca.substitute(value, ca.vertcat(knowns.time, knowns.event_times), ca.vertcat(ca.SX(0), e0))
    by: list[list[str]] = [[] for _ in st.demoted]
    if st.state_vector.numel():
        for r, c in zip(*ca.jacobian_sparsity(value, st.state_vector).get_triplet()):
            by[r].append(names[st.states[c]])
    checks = []
    for i, u in enumerate(st.demoted):
        mismatch = knowns.in_free_parameters(ca.SX(variables[u].start) - at_start[i])
        checks.append((names[u], tuple(by[i]), _start_parameter(fm, st, u), mismatch))
    return checks


def _name_table(fm: FlatModel, knowns: Knowns) -> dict:
    """Every name an output may use: variables, parameters, events, exposed-port names."""
    table = {n: v.symbol for n, v in fm.variables.items()}
    table.update({n: p.symbol for n, p in fm.parameters.items()})
    table.update({e.name: e.symbol for e in knowns.events})
    table.update({md.name: md.symbol for md in knowns.modes})
    # names through exposed ports: robot.flange.f for robot.mass.flange_b.f
    for alias, leaf in fm.port_aliases.items():
        for var, sym in fm.port_symbols[leaf].items():
            table.setdefault(f"{alias}.{var}", sym)
    return table


def output_expr(name, spec, table: dict, time: ca.SX, done=None):
    """An output: ``(prefix, spec)`` with spec an SX expression of flat symbols, or
    text naming variables, parameters and earlier outputs relative to the prefix."""
    prefix, spec = spec if isinstance(spec, tuple) else ("", spec)
    if not isinstance(spec, str):
        return ca.SX(spec)
    table = dict(table)
    table.update(done or {})
    names = {"time": time}
    if prefix:
        names.update({n[len(prefix):]: v for n, v in table.items() if n.startswith(prefix)})
    else:
        names.update(table)
    return parse_expression(spec, names, what=f"output '{name}'")


def _start_vector(starts) -> ca.SX:
    consts: dict[float, ca.SX] = {}
    items = []
    for s in starts:
        if isinstance(s, ca.SX):
            items.append(s)
        else:
            v = float(s)
            if v not in consts:
                consts[v] = ca.SX(v)
            items.append(consts[v])
    return _vcat(items)
