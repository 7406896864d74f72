"""Kinks of a variable: the operations of its expression at which it, or its derivative,
jumps as the run moves (used by :mod:`.tangent_points` for a smooth maximum's stretch).

A stretch of ``ks_max``/``ks_min`` integrates exp(rho s y) with its tangents in the error
test; where the tangent of y jumps inside the stretch (``max(F, 0)`` as F turns positive)
that integration can stall (docs/analysis.md, "ks of a kinked variable"). Which variables
can have such a jump is read off the expression: an operation of :data:`KINK_OPS` with an
operand that depends on the time, the states or the algebraic states (not one of the
parameters or event times alone, constant within a stretch).
"""

from __future__ import annotations

import casadi as ca

from ..simulate.watch import variable_expression

__all__ = ["KINK_OPS", "has_kink", "variable_has_kink"]

#: SX operations not differentiable everywhere: max, min, abs, sign and rounding, and the
#: comparisons and conditional selections of ``if_else`` (a step)
KINK_OPS = frozenset({ca.OP_FMAX, ca.OP_FMIN, ca.OP_FABS, ca.OP_SIGN, ca.OP_FLOOR, ca.OP_CEIL,
                      ca.OP_FMOD, ca.OP_REMAINDER, ca.OP_COPYSIGN, ca.OP_LT, ca.OP_LE, ca.OP_EQ,
                      ca.OP_NE, ca.OP_IF_ELSE_ZERO})
_LEAVES = (ca.OP_CONST, ca.OP_PARAMETER)


def has_kink(f: ca.Function, moving: tuple[int, ...]) -> bool:
    """Does the SX function ``f`` apply an operation of :data:`KINK_OPS` to an operand that
    depends on its inputs ``moving`` (their indices)? An ``if_else`` counts by its
    condition alone (a selection by a fixed condition is smooth)."""
    moves: dict[int, bool] = {}  # work slot -> depends on a moving input
    for k in range(f.n_instructions()):
        op, ins, outs = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_OUTPUT:
            continue
        if op == ca.OP_INPUT:
            moves[outs[0]] = ins[0] in moving
            continue
        operands = [] if op in _LEAVES else [moves.get(i, False) for i in ins]
        if op in KINK_OPS and any(operands[:1] if op == ca.OP_IF_ELSE_ZERO else operands):
            return True
        for o in outs:
            moves[o] = any(operands)
    return False


def variable_has_kink(sim, name: str) -> bool:
    """Has the variable (or output) ``name`` of ``sim``'s model a kink in the time, states
    or algebraic states (:func:`has_kink`)? Kept per simulator."""
    cache = sim.thread_cache("variable_kinks")
    hit = cache.get(name)
    if hit is None:
        m = sim.model
        f = ca.Function("kinks", [m.t, m.X, m.Z, m.P, m.E], [variable_expression(m, name)])
        hit = cache[name] = has_kink(f, (0, 1, 2))
    return hit
