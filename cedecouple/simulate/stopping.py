"""An integration that stops just past a time given as an input, its steps bit for bit
those of the whole integration (:mod:`cedecouple.simulate.lookahead`).

An integrator over fewer output points would end earlier, and CasADi sets CVODES's (and
IDAS's) stop time to the last output: its last steps would be clipped and differ from the
whole integration's. So the stopping integrator keeps the whole integration's output
grid, and its DAE is the model's with one term added to its first equation,
``if_else(t > t_stop, NaN, 0)`` (``t_stop`` the last entry of its p): where t <= t_stop
that term adds 0, the same numbers as before (its Jacobian is structurally zero); the
first step attempt that ends past t_stop evaluates a NaN, which CasADi's
``regularity_check`` turns into an error that ends the call. What was written before, the
outputs up to that step, is the whole integration's, bit for bit.

CasADi prints that error on ``sys.stderr`` too ("rhs failed: ... NaN detected"), from
the thread that made the call: :func:`quiet_stderr` drops the writes of that thread for
the duration of the call and passes every other thread's through. A CasADi built without
``CASADI_WITH_PYTHON_GIL_RELEASE`` writes from other threads than the main one straight to
the C stream, which no Python code can filter: there :func:`can_stop_quietly` is False
and neither the look-ahead nor a segment's own stop is made (the run is the same, bit for
bit, only slower).

With the condition indicators as states, the DAE's indicator rows carry this stop
themselves, and also stops at a watched crossing
(:func:`~cedecouple.simulate.indicators.indicator_dae`,
:mod:`cedecouple.simulate.segment_stops`).
"""

from __future__ import annotations

import sys
import threading
from contextlib import contextmanager

import casadi as ca
import numpy as np

__all__ = ["can_stop_quietly", "quiet_stderr", "stopping_dae", "STOPPING_OPTIONS"]

#: integrator options of a stopping integration: the NaN past t_stop is an error, and
#: CVODES's own warnings are off
STOPPING_OPTIONS = {"regularity_check": True, "disable_internal_warnings": True}


#: CasADi writes its messages through Python's sys.stderr from every thread
WRITES_THROUGH_PYTHON = "CASADI_WITH_PYTHON_GIL_RELEASE" in ca.CasadiMeta.swig_flags()


def can_stop_quietly() -> bool:
    """Can a stopping integration be made from the calling thread without CasADi's
    message for its end reaching the terminal?"""
    return WRITES_THROUGH_PYTHON or threading.current_thread() is threading.main_thread()


def stopping_dae(dae: ca.Function) -> ca.Function:
    """The DAE (t, x, z, [p; t_stop], u) -> outputs of ``dae`` (t, x, z, p, u), whose
    first equation is NaN where t > t_stop [s]: an integration of it ends at the first
    step past t_stop (with :data:`STOPPING_OPTIONS`)."""
    ins = [ca.SX.sym(dae.name_in(k), dae.sparsity_in(k)) for k in range(dae.n_in())]
    i_t, i_p, i_ode = dae.index_in("t"), dae.index_in("p"), dae.index_out("ode")
    p = ca.SX.sym("p", dae.nnz_in(i_p) + 1)
    outs = dae.call(ins[:i_p] + [p[:-1]] + ins[i_p + 1:])
    rows = ca.vertsplit(outs[i_ode])
    rows[0] = rows[0] + ca.if_else(ins[i_t] > p[-1], np.nan, 0.0)
    outs[i_ode] = ca.vertcat(*rows)
    return ca.Function(dae.name() + "_stopping", ins[:i_p] + [p] + ins[i_p + 1:], outs,
                       dae.name_in(), dae.name_out())


class _Filter:
    """sys.stderr for the threads in ``quiet``: their writes are dropped, every other
    thread's go to ``stream``."""

    def __init__(self, stream, quiet: dict):
        self.stream, self.quiet = stream, quiet

    def write(self, text):
        if threading.get_ident() in self.quiet:
            return len(text)
        return self.stream.write(text)

    def __getattr__(self, name):  # flush, fileno, isatty, encoding, ...: the stream's
        return getattr(self.stream, name)


_LOCK = threading.Lock()
_QUIET: dict = {}  # thread id -> depth of quiet_stderr blocks
_installed: list = []  # the _Filter in sys.stderr, while a thread is quiet


@contextmanager
def quiet_stderr():
    """Drop what the calling thread writes to ``sys.stderr`` inside the block (CasADi's
    message for a stopping integration's end); other threads write as before."""
    me = threading.get_ident()
    with _LOCK:
        if not _QUIET and sys.stderr is not None:
            _installed.append(_Filter(sys.stderr, _QUIET))
            sys.stderr = _installed[-1]
        _QUIET[me] = _QUIET.get(me, 0) + 1
    try:
        yield
    finally:
        with _LOCK:
            _QUIET[me] -= 1
            if not _QUIET[me]:
                del _QUIET[me]
            if not _QUIET and _installed:
                f = _installed.pop()
                if sys.stderr is f:  # not replaced meanwhile by someone else
                    sys.stderr = f.stream
