"""Stage 6: the initialization system (Modelica's initial equations).

By default every state starts at its start value. ``System.initial`` (YAML
``initial:``) releases start values and adds equations at t = 0 (no event fired, every
mode at its start):

- ``steady`` on a path: the states under it are released, and their derivatives
  (rows of the ODE) are zero;
- ``equations``: ``lhs = rhs`` of variables and parameters; ``der(name)`` is the time
  derivative of a variable by the chain rule on the compiled expressions;
- ``free``: a state's start value is released.

The unknowns are the released start values (and the algebraic states, with their
residuals, when the model has any). The system is checked structurally (as many
equations as unknowns, and a complete matching of the incidence), then solved by a
CasADi ``rootfinder`` (Newton) from the start values, so the start state stays a
differentiable function of the parameters (implicit function theorem):
:class:`StartSolver` makes ``p -> x0`` and ``p -> z0``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching

from ..core.component import Event
from ..core.expressions import parse_expression
from ..core.quantities import is_quantity, to_si
from ..errors import InitializationError, suggest
from .blocks import SolvedSystem
from .flatten import FlatModel
from .initial_dimensions import check_equation_dimensions, check_guess_dimension, name_dimensions
from .knowns import Knowns
from .sxvectors import _foreign, _vcat
from .aliases import KNOWN
from .wellposed import StructuralState

__all__ = ["InitializationSystem", "StartSolver", "initialization_system"]

_DER = re.compile(r"der\(\s*([A-Za-z_][A-Za-z0-9_.]*)\s*\)")


@dataclass
class InitializationSystem:
    """The initialization problem ``residual(w, p) = 0`` in the unknowns ``w``."""

    unknown_names: list[str]
    """The released states, then the algebraic states (n_w)."""
    unknowns: ca.SX
    """Their symbols (n_w x 1)."""
    guess: ca.SX
    """The start values, of p (n_w x 1): Newton's first iterate."""
    equation_labels: list[str]
    """One label per residual row: ``der(state) = 0``, the user's text, ``algebraic``."""
    residual: ca.SX
    """The residuals, of (w, p) (n_w x 1)."""
    start: ca.SX
    """The full start state x0, of (w, p) (n_x x 1)."""
    algebraic: ca.SX
    """The algebraic states z at t = 0, of (w, p) (n_z x 1)."""
    steady_rows: tuple[int, ...] = ()
    """The entries of x declared steady (``steady``: their derivatives are zero)."""


def initialization_system(fm: FlatModel, knowns: Knowns, st: StructuralState,
                          solved: SolvedSystem, ode: ca.SX, names: list[str],
                          values: ca.SX, x0: ca.SX, z0: ca.SX) -> InitializationSystem | None:
    """The initialization system of the declared ``fm.initial``, checked structurally;
    ``None`` when nothing is declared (the start values are the start). ``names`` and
    ``values``: every variable and its expression of (t, x, z, p, e)."""
    decl = fm.initial
    if not (decl["steady"] or decl["equations"] or decl["free"]):
        _guess(decl.get("guess", {}), [], fm, knowns, st)  # a guess for a start nothing releases
        return None
    state_names = [st.variables.names[u] for u in st.states]
    _released_once(decl["steady"], decl["free"])
    steady_rows = _steady_rows(decl["steady"], state_names, st)
    released = sorted(set(steady_rows) | set(_free_rows(decl["free"], state_names, st)))
    X, Z = st.state_vector, solved.algebraic_vector
    W = ca.vertcat(*[ca.SX.sym(f"init:{state_names[r]}") for r in released], Z) if (released or Z.numel()) \
        else ca.SX(0, 1)
    n_rel = len(released)
    x_start = ca.SX(x0)
    for k, r in enumerate(released):
        x_start[r] = W[k]
    rows = [ode[r] for r in steady_rows]
    labels = [f"der({state_names[r]}) = 0" for r in steady_rows]
    table = _names(fm, knowns, names, values)
    for prefix, text in decl["equations"]:
        rows.append(_user_equation(prefix, text, table, knowns, st, solved, ode, fm))
        labels.append(text if not prefix else f"{text} (in {prefix[:-1]})")
    if Z.numel():
        rows.append(solved.algebraic_residuals)
        labels += [f"algebraic state {Z[k].name()}" for k in range(Z.numel())]
    e0 = ca.DM(np.concatenate([np.full(len(knowns.events), Event.NOT_FIRED),
                               [float(md.start) for md in knowns.modes]]))
    res = knowns.in_free_parameters(_vcat([ca.SX(r) for r in rows]))
    res = ca.substitute(res, ca.vertcat(knowns.time, X, knowns.event_times),
                        ca.vertcat(ca.SX(0), x_start, e0)) if res.numel() else ca.SX(0, 1)
    # W[n_rel:, 0], not W[n_rel:]: CasADi slices a 1 x 1 matrix as a row (1 x 0)
    res = ca.substitute(res, Z, W[n_rel:, 0]) if Z.numel() else res
    unknown_names = [state_names[r] for r in released] + [Z[k].name() for k in range(Z.numel())]
    foreign = _foreign(res, [W, knowns.parameters])
    if foreign:
        raise InitializationError(f"initial equations depend on {', '.join(s.name() for s in foreign[:6])}, "
                                  "which is not a variable, parameter or the time")
    _check_structure(unknown_names, labels, res, W)
    guess = ca.vertcat(x0[released], z0) if W.numel() else ca.SX(0, 1)
    for k, value in _guess(decl.get("guess", {}), unknown_names, fm, knowns, st).items():
        guess[k] = value
    return InitializationSystem(unknown_names, W, guess, labels, res, x_start, W[n_rel:, 0], tuple(steady_rows))


#: Newton's options: the residual's own tolerance, and a step small enough to stop on
NEWTON_OPTIONS = {"abstol": 1e-12, "abstolStep": 1e-17, "max_iter": 100,
                  "error_on_fail": False, "show_eval_warnings": False}
#: a solution is accepted where Newton's next step is below this many roundings of the
#: unknowns (|w| eps, and the residual's rounding carried through the Jacobian) or 1e-17
STEP_ROUNDINGS = 1e3
#: the start is not locally unique where the initialization Jacobian's smallest singular
#: value is below this fraction of its largest
SINGULAR_RATIO = 1e-12


#: relative offsets of the further Newton starts where the first fails (also the first
#: ones of the consistent algebraic states after an event, simulate/algebraic.py, and the
#: FMU's start, fmi2_initial.c)
RETRY_OFFSETS = (1e-6, -1e-6, 1e-3, -1e-3)
#: the end of a failed initialization's message: what the user can change
_GUESS_HINT = (", or give Newton a first iterate nearer it (initial: guess), away from where the "
               "equations' Jacobian is singular (an orifice's square law at zero flow)")


class StartSolver:
    """The initialization's numeric functions, built once at compile time (a failed start
    is reported from any thread without building CasADi functions there)."""

    def __init__(self, init: InitializationSystem, P: ca.SX):
        self.system = init
        self.residual = ca.Function("initialization_residual", [init.unknowns, P], [init.residual])
        self.solver = ca.rootfinder("initialization", "newton", self.residual, NEWTON_OPTIONS)
        self.guess = ca.Function("initialization_guess", [P], [init.guess])
        self.start = ca.Function("initialization_start", [init.unknowns, P], [init.start, init.algebraic])
        self.excess = convergence_excess(init, P)
        self.jacobian = ca.Function("initialization_jacobian", [init.unknowns, P],
                                    [ca.densify(ca.jacobian(init.residual, init.unknowns))])
        self.solve = self._solve_function()

    def _solve_function(self, retries: bool = True) -> ca.Function:
        """``p -> w``: Newton from the guess, and where it fails (excess > 1: a Jacobian
        singular at the start values, as an orifice's square law at zero flow), Newton again
        from the guess moved by each of RETRY_OFFSETS (relative, at least absolute) in
        turn; each retry runs only where the ones before failed, and w stays a
        differentiable function of p (the rootfinder's implicit derivative at its root).
        Without ``retries``: Newton from the guess alone."""
        P = ca.MX.sym("p", self.guess.size1_in(0))
        guess = self.guess(P)
        w = self.solver(guess, P)
        for delta in RETRY_OFFSETS if retries else ():
            retry = self.solver(guess + delta * ca.fmax(1.0, ca.fabs(guess)), P)
            w = ca.if_else(self.excess(w, P)[0] <= 1.0, w, retry, True)
        return ca.Function("initialization_solve", [P], [self._polish(w, P)], ["p"], ["w"])

    def _polish(self, w: ca.MX, P: ca.MX) -> ca.MX:
        """w after the Newton step the rootfinder computed and did not take: where it stops
        on a step below abstolStep with a residual above abstol (the hydraulic files: 2.6e-18
        m of the gripper's 1.3 um, der(v) 5e-11 m/s^2 left), as the FMU's Newton takes it;
        only where Newton converged, the step is finite and no residual grows. At a root the
        step's derivative in p is the implicit one, -J^-1 dF/dp (differentiable start)."""
        if not w.numel():
            return w
        excess, step = self.excess(w, P)
        polished = w - step
        finite = ca.sum1(ca.fabs(step) < ca.inf) == w.numel()  # not NaN or inf (singular J)
        before, after = ca.mmax(ca.fabs(self.residual(w, P))), ca.mmax(ca.fabs(self.residual(polished, P)))
        take = ca.logic_and(ca.logic_and(excess <= 1.0, before > NEWTON_OPTIONS["abstol"]),
                            ca.logic_and(finite, after <= before))
        return ca.if_else(take, polished, w, True)

    def functions(self) -> dict[str, ca.Function]:
        """The start's functions of p, by attribute name of the compiled model: ``f_x0``,
        ``f_z0`` through the Newton rootfinder (differentiable in p), from the guess and
        where that fails with the retries; ``f_x0_first``, ``f_z0_first`` the same from the
        guess alone; ``f_start``, p -> [x0; z0; excess], one solve from the guess with its
        check (``excess`` <= 1 where Newton converged: :func:`convergence_excess`;
        :meth:`report` tells why not), and ``f_start_retries`` with the retries too. Where
        the first solve converges, the retries are not taken: the functions with them give
        its numbers and derivatives, bit for bit, at ten times the cost (the conditional's
        branches: 2.6 ms against 0.2 ms on the hydraulic paper files), so a run and its
        tangents take them only where that solve did not converge
        (:meth:`~cedecouple.compiler.compiled.CompiledModel.start_vector`)."""
        P = ca.MX.sym("p", self.guess.size1_in(0))
        out = {}
        for first, w in ((True, self._solve_function(retries=False)(P)), (False, self.solve(P))):
            x0, z0 = self.start(w, P)
            tail = "_first" if first else ""
            out["f_x0" + tail] = ca.Function("x0", [P], [x0], ["p"], ["x0"])
            out["f_z0" + tail] = ca.Function("z0", [P], [z0], ["p"], ["z0"])
            out["f_start" if first else "f_start_retries"] = ca.Function(
                "start", [P], [ca.vertcat(ca.vec(x0), ca.vec(z0), self.excess(w, P)[0])], ["p"], ["start"])
        return out

    def report(self, p: np.ndarray) -> str:
        """Why Newton did not converge at the parameter vector p: where it went from the
        start values, the unknowns it would still move most and the equations furthest
        from zero."""
        init = self.system
        w0 = np.asarray(self.guess(p)).ravel()
        w = np.asarray(self.solver(w0, p)).ravel()
        starts = ", ".join(f"{n} = {v:.6g}" for n, v in zip(init.unknown_names, w0))
        if not np.all(np.isfinite(w)):
            return (f"Newton's iterates left the finite numbers from the start values {starts}; "
                    f"equations: {'; '.join(init.equation_labels)}. Check that they have a "
                    f"solution near the start values{_GUESS_HINT}")
        dw = np.asarray(self.excess(w, p)[1]).ravel()
        r = np.asarray(self.residual(w, p)).ravel()
        moves = ", ".join(f"{init.unknown_names[j]} = {w[j]:.6g} by {-dw[j]:.3g}"
                          for j in np.argsort(-np.nan_to_num(np.abs(dw), nan=np.inf))[:3])
        worst = ", ".join(f"'{init.equation_labels[i]}' ({r[i]:.3g})" for i in np.argsort(-np.abs(r))[:3])
        return (f"from the start values {starts}, Newton's next step would still move {moves}; "
                f"residuals: {worst}. Check that the equations have a solution near the start "
                f"values{_GUESS_HINT}")


    def undetermined(self, p: np.ndarray) -> tuple[list[str], list[str]] | None:
        """Where the start at the parameter vector p is not locally unique (the
        initialization's Jacobian is singular at its solution): the unknowns the equations
        leave free and the equations that do not determine them; None where it is unique."""
        init = self.system
        if not init.unknowns.numel():
            return None
        w = np.asarray(self.solve(p)).ravel()
        J = np.asarray(self.jacobian(w, p))
        if not np.all(np.isfinite(J)):
            return None  # Newton did not converge: start_state reports that
        left, sv, right = np.linalg.svd(J)
        if sv[-1] > SINGULAR_RATIO * sv[0]:
            return None
        free, idle = np.abs(right[-1]), np.abs(left[:, -1])
        return ([init.unknown_names[j] for j in np.flatnonzero(free > 0.1 * free.max())],
                [init.equation_labels[i] for i in np.flatnonzero(idle > 0.1 * idle.max())])


def convergence_excess(init: InitializationSystem, P: ca.SX) -> ca.Function:
    """``(w, p) -> (excess, step)``: how far from converged the unknowns w are: the largest
    residual over Newton's abstol where that is <= 1 (Newton's own test), else the largest
    ratio of Newton's next step (n_w x 1) to what rounding allows (<= 1: converged; inf
    where the Jacobian is singular). A residual cannot fall below the rounding of its terms,
    eps (|dr/dw| |w| + |dr/dp| |p|), which grows with the distance from the origin (a stiff
    end-stop 3 m out: ~1e-8 m/s^2); Newton's step carries that through the Jacobian."""
    eps = float(np.finfo(float).eps)
    jac = ca.Function("j", [init.unknowns, P], [init.residual, ca.jacobian(init.residual, init.unknowns),
                                                ca.jacobian(init.residual, P)])
    w, p = ca.MX.sym("w", init.unknowns.numel()), ca.MX.sym("p", P.numel())
    r, J, Jp = jac(w, p)
    n = init.unknowns.numel()
    # LAPACK's QR: a (near-)singular Jacobian gives inf or huge steps, not a failed call
    step = ca.solve(J, r, "lapackqr")
    inverse = ca.solve(J, ca.DM.eye(n), "lapackqr")
    noise = eps * (ca.mtimes(ca.fabs(J), ca.fabs(w)) + ca.mtimes(ca.fabs(Jp), ca.fabs(p)))
    allowed = 1e-17 + STEP_ROUNDINGS * (eps * ca.fabs(w) + ca.mtimes(ca.fabs(inverse), noise))
    ratio = ca.fabs(step) / allowed
    finite = ca.sum1(ratio < ca.inf)  # not NaN (a singular Jacobian, no iterate): mmax skips NaN
    by_step = ca.if_else(finite < n, ca.inf, ca.mmax(ratio)) if n else ca.MX(0)
    # or, as Newton's own test, every residual within its abstol (where the Jacobian is
    # singular, a start that is not unique, Newton stays at the start values)
    within = ca.sum1(ca.fabs(r) <= NEWTON_OPTIONS["abstol"]) if n else ca.MX(0)  # NaN: not
    worst = ca.if_else(within == n, ca.mmax(ca.fabs(r)) / NEWTON_OPTIONS["abstol"], by_step) \
        if n else ca.MX(0)
    return ca.Function("initialization_excess", [w, p], [worst, step])


def _guess(guesses: dict, unknown_names: list[str], fm: FlatModel, knowns: Knowns,
           st: StructuralState) -> dict[int, ca.SX]:
    """{unknown's index: Newton's first iterate [SI], of p} of the declared ``initial``
    guesses (name -> (prefix, number, quantity or expression of parameters)); only
    Newton's unknowns take one: the released states, and a DAE's algebraic variables."""
    out = {}
    for name, (prefix, value) in guesses.items():
        if name not in unknown_names:
            known = name in fm.variables and fm.variables[name].is_state
            unknowns = f"Newton's unknowns: {', '.join(unknown_names) or 'none'}"
            why = _why_not_a_state(name, st)
            if why:
                raise InitializationError(f"initial guess '{name}' {why} ({unknowns})")
            raise InitializationError(
                f"initial guess '{name}': its start value is not released (initial: steady / free), so "
                f"Newton never starts from it ({unknowns})" if known else
                f"initial guess '{name}' is not a released state or an algebraic variable ({unknowns})."
                + suggest(name, unknown_names))
        what, variable = f"initial guess '{name}'", fm.variables.get(name)
        if isinstance(value, str) and not is_quantity(value):
            table = {n[len(prefix):]: p.symbol for n, p in fm.parameters.items() if n.startswith(prefix)}
            guess = knowns.in_free_parameters(parse_expression(value, table, what))
            check_guess_dimension(name, value, variable.unit if variable else None,
                                  name_dimensions(fm, {}, (), prefix))
        else:
            guess = ca.SX(to_si(value, variable.unit if variable else None, what))
        out[unknown_names.index(name)] = guess
    return out


def _released_once(steady: list[str], free: list[str]) -> None:
    """InitializationError where ``free`` (state names) releases a start value twice: a
    state listed twice, or one under a ``steady`` path (flat path prefixes, "" for all),
    which releases it with its derivative zero (both were accepted silently). Steady paths
    that overlap (a subsystem's own and the one of the system above) release their union."""
    label = lambda prefix: prefix[:-1] or "all"  # noqa: E731
    for k, name in enumerate(free):
        if name in free[:k]:
            raise InitializationError(f"initial free '{name}' is listed twice: a start value is released once")
        under = next((prefix for prefix in steady if name.startswith(prefix)), None)
        if under is not None:
            raise InitializationError(f"initial free '{name}' is released already by steady '{label(under)}' "
                                      "(which makes its derivative zero); drop it from free")


def _steady_rows(prefixes: list[str], state_names: list[str], st: StructuralState) -> list[int]:
    rows: list[int] = []
    for prefix in prefixes:
        hit = [r for r, n in enumerate(state_names) if n.startswith(prefix)]
        if not hit:
            fates = [(n, _fate(n, st)) for u, n in enumerate(st.variables.names)
                     if st.variables.declared_state[u] and n.startswith(prefix)]
            why = "; ".join(f"'{n}' {fate[0]}" for n, fate in fates if fate)
            raise InitializationError(
                f"initial steady '{prefix[:-1] or 'all'}': no state under this path"
                + (f" (the compiler kept none of its states: {why}; make the component "
                   "whose states are kept steady instead)" if why else "")
                + f". States: {', '.join(state_names) or 'none'}")
        rows += [r for r in hit if r not in rows]
    return rows


def _fate(name: str, st: StructuralState) -> tuple[str, str] | None:
    """What the compiler made of the declared state ``name`` where it is no state of the
    model: (what it is, what to do instead); None where it is a state or never was one."""
    names = st.variables.names
    u = names.index(name) if name in names else None
    if u is None or not st.variables.declared_state[u]:
        return None
    if u in st.demoted:
        return ("is an algebraic variable after index reduction (a constraint determines it "
                "from the states kept)", "release one of the states it follows instead")
    if u not in st.forest:
        return None
    root = st.forest.find(u)[0]
    if root == KNOWN:
        return ("is fixed by the model (a position source or a fixed point determines it)",
                "drop it from the initial section")
    return (f"is joined rigidly to '{names[root]}' (merged into one state)",
            f"release '{names[root]}' instead (an initial equation may still name '{name}')")


def _why_not_a_state(name: str, st: StructuralState) -> str | None:
    """:func:`_fate` as the rest of a sentence that starts with the name."""
    fate = _fate(name, st)
    return None if fate is None else f"{fate[0]}, so it has no start value of its own; {fate[1]}"


def _free_rows(free: list[str], state_names: list[str], st: StructuralState) -> list[int]:
    rows = []
    for name in free:
        why = _why_not_a_state(name, st)
        if why:
            raise InitializationError(f"initial free '{name}' {why}. States: {', '.join(state_names)}")
        if name not in state_names:
            raise InitializationError(f"initial free '{name}' is not a state."
                                      + suggest(name, state_names)
                                      + f" States: {', '.join(state_names)}")
        rows.append(state_names.index(name))
    return rows


def _names(fm: FlatModel, knowns: Knowns, names: list[str], values: ca.SX) -> dict:
    """Every name an initial equation may use: parameters, variables, modes, and the
    relative quantities of two-flange elements (:func:`relative_quantities`)."""
    table = {n: p.symbol for n, p in fm.parameters.items()}
    table.update({n: values[k] for k, n in enumerate(names)})
    table.update({md.name: md.symbol for md in knowns.modes})
    for name, (b, a) in relative_quantities(fm).items():
        table.setdefault(name, table[b] - table[a])
    return table


def relative_quantities(fm: FlatModel) -> dict[str, tuple[str, str]]:
    """``path.s_rel`` -> (flange_b.s, flange_a.s) and ``path.v_rel`` -> (flange_b.v,
    flange_a.v) for every component with two translational flanges named flange_a and
    flange_b (springs, dampers, contacts, end-stops, rods): the relative position [m] and
    velocity [m/s] as the translational library defines them, for initial equations
    such as ``spring.s_rel = 0.01`` (a component's own variable of that name wins)."""
    out = {}
    for path in fm.leaves:
        a, b = fm.port_symbols.get(f"{path}.flange_a"), fm.port_symbols.get(f"{path}.flange_b")
        if a is None or b is None or "s" not in a or "s" not in b:
            continue
        for q in ("s", "v"):
            out[f"{path}.{q}_rel"] = (f"{path}.flange_b.{q}", f"{path}.flange_a.{q}")
    return out


def _user_equation(prefix: str, text: str, table: dict, knowns: Knowns, st: StructuralState,
                   solved: SolvedSystem, ode: ca.SX, fm: FlatModel) -> ca.SX:
    """``lhs - rhs`` of an initial equation, of (t, x, z, p, e); its two sides of one
    dimension (:mod:`cedecouple.compiler.initial_dimensions`)."""
    if text.count("=") != 1:
        raise InitializationError(f"initial equation '{text}': write one 'lhs = rhs'")
    local = {n[len(prefix):]: v for n, v in table.items() if n.startswith(prefix)}
    derivatives = {}
    for k, name in enumerate(dict.fromkeys(_DER.findall(text))):
        if name not in local:
            raise InitializationError(f"initial equation '{text}': unknown variable '{name}' in "
                                      f"der()." + suggest(name, local))
        derivatives[f"der__{k}"] = _time_derivative(local[name], knowns, st, solved, ode)
    mapping = {name: f"der__{k}" for k, name in enumerate(dict.fromkeys(_DER.findall(text)))}
    body = _DER.sub(lambda m: mapping[m.group(1)], text)
    lhs, rhs = body.split("=")
    what = f"initial equation '{text}'"
    names = {**local, **derivatives, "time": knowns.time}
    equation = parse_expression(lhs, names, what) - parse_expression(rhs, names, what)
    dims = name_dimensions(fm, relative_quantities(fm), [md.name for md in knowns.modes], prefix)
    for name, der in mapping.items():  # d/dt: the variable's dimension per second
        dims[der] = None if dims.get(name) is None else tuple(d - (k == 2) for k, d in enumerate(dims[name]))
    check_equation_dimensions(text, lhs, rhs, dims)
    return equation


def _time_derivative(value: ca.SX, knowns: Knowns, st: StructuralState, solved: SolvedSystem,
                     ode: ca.SX) -> ca.SX:
    """d/dt of an expression of (t, x, z, p, e): dz/dt from the algebraic residuals."""
    X, Z, t = st.state_vector, solved.algebraic_vector, knowns.time
    d = ca.jtimes(value, X, ode) + ca.jacobian(value, t)
    if Z.numel() and ca.depends_on(value, Z):
        g = solved.algebraic_residuals
        zdot = -ca.solve(ca.jacobian(g, Z), ca.jtimes(g, X, ode) + ca.jacobian(g, t))
        d = d + ca.jtimes(value, Z, zdot)
    return d


def _check_structure(unknowns: list[str], labels: list[str], res: ca.SX, W: ca.SX) -> None:
    """As many equations as unknowns and a complete matching, else a named error."""
    n_eq, n_w = res.numel(), W.numel()
    if n_eq == 0 and n_w == 0:
        return
    sp = ca.jacobian_sparsity(res, W) if n_w else ca.Sparsity(n_eq, 0)
    rows, cols = sp.get_triplet()
    graph = csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_eq, n_w))
    match = maximum_bipartite_matching(graph, perm_type="column") if n_eq and n_w \
        else np.full(n_eq, -1)
    unmatched_eq = [labels[e] for e in range(n_eq) if match[e] < 0]
    matched_w = {int(c) for c in match if c >= 0}
    unmatched_w = [unknowns[j] for j in range(n_w) if j not in matched_w]
    if n_eq > n_w or (unmatched_eq and not unmatched_w):
        raise InitializationError(
            f"initialization over-specified: {n_eq} equation(s) for {n_w} released start "
            f"value(s) ({', '.join(unknowns) or 'none'}); equation(s) left without an unknown: "
            f"{'; '.join(unmatched_eq)}. Release a state with free=, or drop an equation")
    if unmatched_w:
        raise InitializationError(
            f"initialization under-specified: {n_eq} equation(s) for {n_w} released start "
            f"value(s); no equation determines {', '.join(unmatched_w)}"
            + (f" (equations not matched: {'; '.join(unmatched_eq)})" if unmatched_eq else "")
            + ". Add an initial equation or keep their start values")


def declared_start(init: InitializationSystem) -> ca.SX:
    """The start values as declared, of p (n_x x 1): Newton's first iterate, a scale of
    the states that does not depend on how exactly the start was solved."""
    return ca.substitute(init.start, init.unknowns, init.guess)
