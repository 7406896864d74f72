"""The integrators' parameter-only subexpressions, evaluated once per integrator call.

The DAE functions an integrator is built from take the parameters as an input, p =
[P; E; ...] (P the model's parameters, E the event times, both constant within one
integrator call; a bridge appends t0 and T, a smooth maximum's stretch also c), so that
a sweep or an optimisation never rebuilds an integrator. Every evaluation of the
right-hand side or of its Jacobian would then recompute what depends on P and E alone
(a piston's area from its radius, products of stiffnesses): on the paper models 15-20 %
of the right-hand side's instructions. :func:`hoisted_dae` splits them off with
CasADi's ``extract_parametric``: the integrator integrates the DAE in p' = [p; D],
D = extender([P; E]), and :class:`HoistedIntegrator` is called with the DAE's own p and
computes D once per call (:class:`~cedecouple.simulate.buffers.IntegratorCall` writes D
straight into the integrator's input). The floating-point operations are those of the
DAE, merely split between the two functions: the results are bitwise the same.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["hoisted_dae", "HoistedIntegrator"]

#: CasADi types: a p of these is extended symbolically
_CASADI = (ca.MX, ca.SX, ca.DM)


def hoisted_dae(dae: ca.Function, n_hoist: int) -> tuple[ca.Function, ca.Function | None]:
    """(the DAE ``dae`` (t, x, z, p, u) -> (ode, alg, quad, -) with p' = [p; D] in place of
    p, the extender [P; E] -> D) where D are the subexpressions of the first ``n_hoist``
    entries of p alone; (``dae``, None) where there are none or ``dae`` is not an SX
    function (a compiled one cannot be taken apart)."""
    if not dae.is_a("SXFunction") or n_hoist == 0:
        return dae, None
    ins = [dae.sx_in(i) for i in range(dae.n_in())]
    i_p = dae.index_in("p")
    p = ins[i_p]
    outs, symbols, parametric = ca.extract_parametric(dae.call(ins), p[:n_hoist])
    if not symbols:
        return dae, None
    ins[i_p] = ca.vertcat(p, *symbols)
    hoisted = ca.Function(dae.name() + "_hoisted", ins, outs, dae.name_in(), dae.name_out())
    extender = ca.Function(dae.name() + "_parametric", [p[:n_hoist]], [ca.vertcat(*parametric)])
    return hoisted, extender


class HoistedIntegrator(ca.Function):
    """A CasADi integrator of a :func:`hoisted_dae`, called like the integrator of the
    DAE itself: its ``p`` (numbers or CasADi symbols) is extended by :meth:`extend`.

    ``extender``: [P; E] (the first ``n_hoist`` entries of p) -> D."""

    def __init__(self, F: ca.Function, extender: ca.Function, n_hoist: int):
        super().__init__(F)
        self.extender, self.n_hoist = extender, int(n_hoist)
        #: the size of the DAE's own p (without D)
        self.n_p = F.nnz_in("p") - extender.nnz_out(0)

    def extend(self, p):
        """[p; D(p)]: what the integrator itself takes."""
        if isinstance(p, _CASADI):
            return ca.vertcat(p, self.extender(p[:self.n_hoist]))
        p = np.asarray(p, dtype=float).ravel()
        return np.concatenate([p, np.asarray(self.extender(p[:self.n_hoist])).ravel()])

    def __call__(self, *args, **kwargs):
        if "p" in kwargs:
            kwargs["p"] = self.extend(kwargs["p"])
        elif len(args) == 1 and isinstance(args[0], dict) and "p" in args[0]:
            args = (dict(args[0], p=self.extend(args[0]["p"])),)
        elif len(args) > self.index_in("p"):
            i = self.index_in("p")
            args = args[:i] + (self.extend(args[i]),) + args[i + 1:]
        return super().__call__(*args, **kwargs)
