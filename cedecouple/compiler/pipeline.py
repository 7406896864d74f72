"""The compiler: the stages from a flat model to a compiled model, and the records
passed between them.

Input: a :class:`~cedecouple.compiler.flatten.FlatModel`. Output: a
:class:`~cedecouple.compiler.compiled.CompiledModel` (or the ``model_class`` the caller
passes: :func:`cedecouple.model.compile_system` passes :class:`cedecouple.Model`).

The stages, each a function of the records before it (module: function -> record):

- ``knowns``: :func:`~.knowns.resolve_knowns` -> :class:`~.knowns.Knowns` (free and
  bound parameters, event times, time);
- ``variables``: :func:`~.variables.number_model` -> :class:`~.variables.VariableTable`
  and :class:`~.variables.FlatResiduals`; :func:`~.variables.check_symbols` (raises);
- ``elimination``: :func:`~.elimination.eliminate_aliases` ->
  :class:`~.elimination.ReducedEquations` (holding the :class:`~.aliases.AliasForest`);
- ``wellposed``: :func:`~.wellposed.analyse_structure` -> :class:`~.wellposed.StructuralState`
  (unknowns, equations, matching, states; messages from :mod:`~.diagnostics`); when the
  matching fails on a higher-index model it calls ``indexreduction``:
  :func:`~.indexreduction.reduce_index` (Pantelides, dummy derivatives), which rebuilds
  the same record;
- ``blocks``: :func:`~.blocks.solve_blocks` -> :class:`~.blocks.SolvedSystem`;
- ``codegen``: :func:`~.codegen.model_expressions` -> :class:`~.codegen.ModelExpressions`;
- ``initialization``: :func:`~.initialization.initialization_system` ->
  :class:`~.initialization.InitializationSystem` (or ``None``: start values only);
- ``codegen``: :func:`~.codegen.build_model` -> the model.

Whether an expression vanishes for all values of the knowns is decided on random
samples by one :class:`~.knowns.Identities` shared by all stages (seeded: a model
always compiles the same way).

1. Bound parameters are substituted by expressions of the free ones. Every symbol in an
   equation must be a variable, a derivative, a free parameter, an event time or the time.
2. Alias elimination: every equation of the form ``a = +-b + c`` (or ``a = c``) where
   ``c`` is known (parameters, time, event times) is used to eliminate a variable. States
   tied rigidly together (two masses connected directly) merge into one state; a state
   tied to a known expression stops being a state.
3. Structural matching. A flange velocity that no component defines gets ``v = ds/dt``,
   with ``ds/dt`` from the state derivatives or from differentiating a known expression
   of time (a position source), or, for a massless node or a flange whose position no
   equation uses, by making its position a state. Equations left without an unknown,
   under- and over-determined subsets are reported by component and variable. A model
   of higher index (unknowns without an equation and as many equations without an
   unknown) is reduced first: equations are differentiated (Pantelides) and dummy
   derivatives chosen, so that some states become algebraic (docs/compiler.md).
4. Block-lower-triangular ordering; linear blocks are solved symbolically, nonlinear
   blocks become algebraic states (a semi-explicit index-1 DAE for IDAS).
5. The model is built from the solved expressions.

Cost: every stage works on whole vectors of equations (one CasADi call for the Jacobian,
the substitution or the solution of all equations of a BLT level), so compile time grows
about linearly with the number of equations.
"""

from __future__ import annotations

import numpy as np

from ..errors import ModelError, suggest
from .blocks import solve_blocks
from .codegen import build_model, model_expressions
from .compiled import CompiledModel
from .elimination import eliminate_aliases
from .flatten import FlatModel, flatten, gc_paused
from .initialization import initialization_system
from .knowns import Identities, resolve_knowns
from .variables import check_symbols, number_model
from .wellposed import analyse_structure

__all__ = ["compile_system", "compile_flat", "COMPILE_OPTIONS"]

#: Options accepted by System.compile, with their meaning.
COMPILE_OPTIONS = {
    "max_linear_block": "largest linear block solved symbolically (larger ones become algebraic states)",
    "jit": "compile Model.f_ode (Model.rhs, baselines) with CasADi's just-in-time C compiler "
           "(needs a C compiler); the integrators build their own functions and are not "
           "affected: measured in docs/performance.md, JIT does not pay for simulation",
}


def compile_system(system, model_class=CompiledModel, **options):
    """Flatten and compile a System; see :func:`compile_flat`."""
    return compile_flat(flatten(system), model_class, **options)


def _checked_options(max_linear_block: int = 24, jit: bool = False) -> tuple[int, bool]:
    if isinstance(max_linear_block, bool) or not isinstance(max_linear_block, (int, np.integer)) \
            or max_linear_block < 0:
        raise ModelError(f"compile option max_linear_block must be a non-negative integer, "
                         f"got {max_linear_block!r}")
    if not isinstance(jit, bool):
        raise ModelError(f"compile option jit must be True or False, got {jit!r}")
    return int(max_linear_block), jit


def compile_flat(fm: FlatModel, model_class=CompiledModel, **options):
    """Compile a flat model into ``model_class`` (a :class:`CompiledModel` or a subclass).
    Options: see ``COMPILE_OPTIONS``."""
    for key in options:
        if key not in COMPILE_OPTIONS:
            raise ModelError(f"unknown compile option '{key}'." + suggest(key, COMPILE_OPTIONS)
                             + f" Options: {', '.join(COMPILE_OPTIONS)}")
    max_linear_block, jit = _checked_options(**options)
    with gc_paused():
        knowns = resolve_knowns(fm)
        identities = Identities(knowns)
        variables, flat = number_model(fm, knowns)
        check_symbols(variables, flat, knowns)
        reduced = eliminate_aliases(variables, flat, identities)
        structural = analyse_structure(variables, reduced, knowns, identities)
        solved = solve_blocks(structural, identities, max_linear_block)
        expressions = model_expressions(fm, knowns, structural, solved)
        initial = initialization_system(fm, knowns, structural, solved, expressions.ode,
                                        expressions.variable_names, expressions.variable_values,
                                        expressions.x0, expressions.z0)
        model = build_model(model_class, fm, knowns, structural, solved, expressions, jit, initial)
    # how it was compiled: a Dask worker that compiles the model anew compiles it the same
    model.compile_options = {"max_linear_block": max_linear_block, "jit": jit}
    return model
