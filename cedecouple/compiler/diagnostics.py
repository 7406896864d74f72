"""The messages of the structural stages: what is wrong, by component and variable.

Every function here reads a :class:`~cedecouple.compiler.wellposed.StructuralState`
and either describes a variable, an unknown or an equation, or raises the project
exception that names the offenders (with the aliases that tied the variables together).
"""

from __future__ import annotations

import casadi as ca

from . import structure
from .aliases import KNOWN
from ..errors import StructuralSingularityError, WellPosednessError
from .variables import group

__all__ = ["variable_label", "unknown_label", "report_structure", "raise_conflicting",
           "raise_unused", "raise_singular", "check_redundant",
           "raise_index_failure", "raise_not_differentiable", "raise_no_dummies", "raise_new_state"]


def variable_label(st, u: int, why: bool = False) -> str:
    """A variable and its aliases, for messages; ``why`` adds the alias equations."""
    names = st.variables.names
    members = st.forest.members(u)
    if not members:
        return f"'{names[u]}'"
    shown = ", ".join(names[v] for v in members[:4]) + (", ..." if len(members) > 4 else "")
    if not why:
        return f"'{names[u]}' (= {shown})"
    eqs = []
    for v in members:
        k = st.forest.equation_of.get(v)
        if k is not None and st.flat_equations[k].describe() not in eqs:
            eqs.append(st.flat_equations[k].describe())
    by = f" by {'; '.join(eqs[:3])}" + ("; ..." if len(eqs) > 3 else "") if eqs else ""
    return f"'{names[u]}' (tied to {shown}{by})"


def unknown_label(st, j: int) -> str:
    """Unknown j for messages: der(state) or the variable with its aliases."""
    u = st.unknowns.variable[j]
    if st.unknowns.is_derivative[j]:
        return str(st.unknowns.symbols[j])
    return variable_label(st, u)


def _known_text(st, e: int) -> str:
    """For an equation without unknowns: what fixed each of its variables."""
    k = st.equations.origin[e]
    if k < 0:
        return ""
    res = st.flat_equations[k].residual
    names, forest = st.variables.names, st.forest
    parts = []
    for s in (ca.symvar(res) if isinstance(res, ca.SX) else []):
        u = st.variables.index.get(s.name())
        if u is None or u not in forest:
            continue
        r, _, o = forest.find(u)
        if r == KNOWN:
            k_by = forest.fixed_by(u)
            by = None if k_by is None else st.flat_equations[k_by].describe()
            value = str(forest.offset(u))
            if len(value) <= 30:
                parts.append(f"{names[u]} = {value}" + (f", by '{by}'" if by else ""))
            else:
                parts.append(f"{names[u]} fixed by '{by}'" if by else f"{names[u]} = {value}")
        elif st.is_state[r]:
            parts.append(f"{names[u]} moves with the state {names[r]}")
    return f" [{'; '.join(parts[:4])}]" if parts else ""


def _loop_text(st, e: int) -> str:
    """For an equation that contradicts the aliases: the loop of equations it closes."""
    loop = st.alias_loops.get(st.equations.origin[e])
    if not loop:
        return ""
    return f" (closes a loop with: {group([st.flat_equations[k].describe() for k in loop])})"


def _count_text(st) -> str:
    n_eq = len(st.equations)
    n_unk = len(st.unknowns) - len(st.optional)
    return f" ({n_eq} equations for {n_unk} unknowns after alias elimination)"


def raise_unused(st, bad: list[str]) -> None:
    """Unknowns that no equation holds (``bad``: their descriptions)."""
    n_unk_needed = len(st.unknowns) - len(st.optional)
    what = "under-determined" if len(st.equations) < n_unk_needed else "not well posed"
    raise WellPosednessError(f"the system is {what}{_count_text(st)}: " + group(bad))


def raise_conflicting(st, conflicting: list[int], used: set[int]) -> None:
    """Equations e without unknowns that do not hold for all parameter values."""
    unk = st.unknowns
    eq_text = [st.equations.labels[e].describe() + _known_text(st, e) + _loop_text(st, e)
               for e in conflicting]
    unused = [unknown_label(st, j) for j in range(len(unk)) if j not in used
              and not (not unk.is_derivative[j] and unk.variable[j] in st.velocity_member)]
    more = ""
    if unused:
        more = (f"; and these unknowns appear in no equation, so nothing determines them: "
                f"{group(unused)}")
    raise WellPosednessError(
        f"the system is over-determined{_count_text(st)}: {len(conflicting)} equation(s) "
        f"involve no unknown and do not hold for all parameter values: "
        f"{group(eq_text)}{more}. Is a variable given twice, or a position imposed "
        "on two sides (two fixed points or sources on one node)?")


def report_structure(st, note: str = "") -> None:
    """Raise if the matching leaves unknowns without an equation (under-determined or
    structurally singular), naming the unknowns and equations involved (``note``: why
    index reduction did not help)."""
    m, unk = st.matching, st.unknowns
    free_unk = [j for j in m.unmatched_unknowns if j not in st.optional]
    if not free_unk:
        return
    under_u, under_e = structure.underdetermined(st.equations.incidence, len(unk), m)
    under_u -= st.optional
    su, se = sorted(under_u), sorted(under_e)
    unk_text = [unknown_label(st, j) for j in su[:12]]
    eqs = [st.equations.labels[e].describe() for e in se[:12]]
    n_needed = len(unk) - len(st.optional)
    cls = StructuralSingularityError if len(st.equations) >= n_needed else WellPosednessError
    what = "structurally singular" if cls is StructuralSingularityError else "under-determined"
    promoted = ""
    if st.promoted:
        promoted = (". Positions made states because their velocity is needed: "
                    + ", ".join(f"'{st.variables.names[r]}'" for r in st.promoted[:6]))
    raise cls(f"the system is {what}{_count_text(st)}: "
              f"{len(free_unk)} more equation(s) needed to determine the unknowns "
              f"{group(unk_text, len(su))}"
              + (f". Equations involved: {group(eqs, len(se))}" if eqs else "")
              + promoted + note
              + ". Is a port left unconnected, or a source or mass missing?")


def raise_singular(st, block: list[int], unks: list[int]) -> None:
    """A block of equations that cannot be solved for its unknowns."""
    eqs = "; ".join(st.equations.labels[e].describe() for e in block)
    unk = ", ".join(unknown_label(st, k) for k in unks)
    what = "the unknown cancels out" if len(unks) == 1 else \
        "they are not independent (their Jacobian is singular for all values)"
    raise StructuralSingularityError(f"the equations {eqs} cannot be solved for {unk}: {what}")


def check_redundant(st, identities, redundant: list, Zalg: ca.SX) -> None:
    """The unmatched equations, with the solution substituted (``redundant``), must hold
    for all values; raise naming the over-determined equations and unknowns otherwise."""
    bad = [st.redundant_candidates[i] for i in identities.nonzero_rows(redundant, st.state_vector, Zalg)]
    if not bad:
        return
    unk = st.unknowns
    eqs, unks = structure.overdetermined(st.equations.incidence, len(unk), st.matching, bad)
    se, su = sorted(eqs), sorted(unks)
    eq_text = [st.equations.labels[e].describe() for e in se[:12]]
    unk_text = [unknown_label(st, j) for j in su[:12]]
    raise WellPosednessError(
        f"the system is over-determined{_count_text(st)}: {len(bad)} equation(s) too "
        f"many. These equations over-determine their unknowns: {group(eq_text, len(se))}"
        + (f"; unknowns involved: {group(unk_text, len(su))}" if unk_text else
           "; they involve no unknown at all")
        + ". Is a variable given twice, or a position imposed on two sides?")


def raise_index_failure(st, equations: list[int]) -> None:
    """Pantelides' algorithm gave up: the equations stay over-determined however often
    they are differentiated."""
    from .pantelides import MAX_DIFFERENTIATIONS
    eqs = [st.equations.labels[e].describe() for e in equations[:12]]
    report_structure(st, note=(
        f". Index reduction did not help: differentiating the equations {group(eqs, len(equations))} "
        f"(up to {MAX_DIFFERENTIATIONS} times) gives them no unknown of their own, so they "
        "over-determine their variables while the unknowns above have no equation: the "
        "system is structurally singular, not of higher index"))
    raise StructuralSingularityError("index reduction failed")  # not reached


def raise_not_differentiable(st, e: int, label, operations: list[str]) -> None:
    """Index reduction would differentiate an equation that is not differentiable."""
    raise StructuralSingularityError(
        f"index reduction must differentiate the equation {label.describe()} (it constrains "
        "variables whose derivatives are fixed elsewhere: a constraint between states), but "
        f"it holds {', '.join(operations)}: "
        + ("the model never differentiates a top-level input (give its derivative as an "
           "input of its own, as PrescribedMotion does)" if any(o.startswith("the input") for o in operations)
           else "a non-smooth function of variables or the time has no derivative where it "
           "switches")
        + ". Write the constraint with smooth functions, or give the joint some "
        "compliance (a stiff spring instead of a rigid constraint)")


def raise_no_dummies(st, labels: list, columns: list[str]) -> None:
    """No nonsingular choice of dummy derivatives: the differentiated equations are
    dependent in their highest derivatives."""
    raise StructuralSingularityError(
        "index reduction found no independent dummy derivatives: the differentiated "
        f"equations {group([lab.describe() for lab in labels])} are singular in "
        f"{', '.join(columns[:12])} (their Jacobian has rank below {len(labels)} for all "
        "values): the constraints are dependent or contradict each other")


def raise_new_state(st, u: int) -> None:
    """The reduction would need a derivative of a variable as a state of its own."""
    raise StructuralSingularityError(
        f"index reduction would make the derivative of '{st.variables.names[u]}' a state of "
        "its own (its second derivative is needed and no dummy derivative could be chosen "
        "for it); cedecouple does not support that: give the variable's owner a velocity "
        "state, or relax the constraint")
