"""Stages 3-5: check well-posedness, simplify and generate CasADi functions.

Input: a :class:`~cedecouple.compiler.flatten.FlatModel`. Output: a :class:`~cedecouple.compiler.compiled.CompiledModel` (or the
``model_class`` the caller passes: :func:`cedecouple.model.compile_system` passes
:class:`cedecouple.Model`).

1. Bound parameters are substituted by expressions of the free ones. Every symbol in an
   equation must be a variable, a derivative, a free parameter, an event time or the time
   (:mod:`cedecouple.compiler.knowns`).
2. Alias elimination: every equation of the form ``a = +-b + c`` (or ``a = c``) where
   ``c`` is known (parameters, time, event times) is used to eliminate a variable. States
   tied rigidly together (two masses connected directly) merge into one state; a state
   tied to a known expression stops being a state (:mod:`cedecouple.compiler.aliases`).
3. Structural matching. A flange velocity that no component defines gets ``v = ds/dt``,
   with ``ds/dt`` from the state derivatives or from differentiating a known expression
   of time (a position source), or, for a massless node or a flange whose position no
   equation uses, by making its position a state. Equations left without an unknown,
   under- and over-determined subsets are reported by component and variable
   (:mod:`cedecouple.compiler.wellposed`).
4. Block-lower-triangular ordering; linear blocks are solved symbolically, nonlinear
   blocks become algebraic states (a semi-explicit index-1 DAE for IDAS); the Model is
   built from the solved expressions (:mod:`cedecouple.compiler.codegen`).

Cost: every stage works on whole vectors of equations (one CasADi call for the Jacobian,
the substitution or the solution of all equations of a BLT level), so compile time grows
about linearly with the number of equations.
"""

from __future__ import annotations

from .codegen import CodeGenerator
from ..errors import ModelError, suggest
from .compiled import CompiledModel
from .flatten import FlatModel, flatten, gc_paused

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


class _Compiler(CodeGenerator):
    """The compiler stages, run in order on one flat model."""

    def run(self, model_class):
        self.parameters()
        self.setup_variables()
        self.check_symbols(self.Rv)
        self.eliminate_aliases()
        self.substitute_aliases()
        self.unknowns()
        self.check_and_match()
        self.states()
        self.solve()
        return self.build(model_class)


def compile_flat(fm: FlatModel, model_class=CompiledModel, **options):
    """Compile a flat model into ``model_class`` (a :class:`CompiledModel` or a subclass).
    Options: see ``COMPILE_OPTIONS``."""
    for key in options:
        if key not in COMPILE_OPTIONS:
            raise ModelError(f"unknown compile option '{key}'." + suggest(key, COMPILE_OPTIONS)
                             + f" Options: {', '.join(COMPILE_OPTIONS)}")
    with gc_paused():
        return _Compiler(fm, **options).run(model_class)
