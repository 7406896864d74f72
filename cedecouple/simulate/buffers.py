"""Numeric calls of CasADi functions with little overhead, through ``Function.buffer``.

An ordinary call of a CasADi function from Python converts every numpy input to a DM
and every output back (for an integrator, all seven outputs): about 55 us per
integrator call and 20-30 us per small function, against 15 us and a few us through a
buffer (measured on the hydraulic paper model, whose run makes about 60 integrator calls
and 90 function calls). A buffer reads its inputs from, and writes its outputs to, numpy
memory; the numbers are those of the ordinary call, bit for bit (the same function is
evaluated). The objects here are kept per function and per thread (a buffer holds the
function's work memory, which must not be shared).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .stopping import quiet_stderr

__all__ = ["Evaluator", "IntegratorCall"]


class Evaluator:
    """The first output of a function with dense inputs and output, as a numpy array.

    Inputs are copied into arrays of the function's own (column-major, bound to the
    buffer once); an input whose size does not match is evaluated by an ordinary call.
    An array of the input's own shape, or of its length for a column or a row, and a
    float for an input of one entry are copied as they are (:meth:`copy_in`): the same
    numbers as through ``np.asarray`` and a reshape, without their ~1 us per input."""

    def __init__(self, f: ca.Function):
        self.f = f
        self.dense = f.sparsity_out(0).is_dense() and all(f.sparsity_in(i).is_dense()
                                                          for i in range(f.n_in()))
        self.shape_out = f.size_out(0)
        if self.dense:
            self.buf, self.run = f.buffer()
            self.ins = [np.zeros(f.size_in(i), order="F") for i in range(f.n_in())]
            # each input's memory as a vector (a view: column-major, as bound), and the
            # shape of an argument copied into it as it is: a column's or a row's length
            self.flat = [a.ravel(order="F") for a in self.ins]
            self.vector = [a.shape if min(dst.shape) <= 1 else None for a, dst in zip(self.flat, self.ins)]
            for i, a in enumerate(self.flat):
                self.buf.set_arg(i, memoryview(a))
            # bound once too (a set_res costs ~7 us, more than a copy of the result)
            self.out = np.zeros(self.shape_out, order="F")
            self.buf.set_res(0, memoryview(self.out.ravel(order="F")))

    def __call__(self, *args) -> np.ndarray:
        if not (self.dense and self.copy_in(args)):
            return self.fallback(args)
        self.run()
        if self.buf.ret():  # the evaluation failed (a singular linear solve, say): the
            return self.fallback(args)  # ordinary call raises it, not garbage returned
        return self.out.copy(order="F")

    def copy_in(self, args) -> bool:
        """Copy ``args`` into the buffer's inputs; False where one's size does not match."""
        for dst, flat, vector, a in zip(self.ins, self.flat, self.vector, args):
            if a.__class__ is np.ndarray:
                if a.shape == vector:
                    flat[...] = a
                    continue
                if a.shape == dst.shape:
                    dst[...] = a
                    continue
            elif isinstance(a, float) and flat.size == 1:
                flat[0] = a
                continue
            a = np.asarray(a, dtype=float)
            if a.size != dst.size:
                return False
            dst[...] = a.reshape(dst.shape)
        return True

    def fallback(self, args) -> np.ndarray:
        f = self.f
        return np.asarray(f(*args) if f.n_out() == 1 else f(*args)[0])


class IntegratorCall:
    """One CasADi integrator called on numbers: (x0, z0, p) -> {"xf", "zf", "qf"} as
    numpy arrays (one column per output time), like ``F(x0=..., z0=..., p=...)``;
    :meth:`stats` are those of the last call. For a
    :class:`~cedecouple.simulate.hoist.HoistedIntegrator` p is the DAE's own: the
    extender's buffer reads its first entries from, and writes D into, the integrator's
    input (no copy)."""

    def __init__(self, F: ca.Function):
        self.F = F
        self.buf, self.run = F.buffer()
        # CasADi prints IDAS's error messages whatever disable_internal_warnings says; the
        # run raises a failure with IDAS's return flag, or goes on past it (a look-ahead)
        self.quiet = F.class_name() == "IdasInterface"
        self.ins = []
        for name in ("x0", "z0", "p"):
            a = np.zeros(F.nnz_in(name))
            self.ins.append(a)
            if a.size:
                self.buf.set_arg(F.index_in(name), memoryview(a))
        self.extend = None
        extender = getattr(F, "extender", None)
        if extender is not None:
            p = self.ins[2]
            ext_buf, self.extend = extender.buffer()
            ext_buf.set_arg(0, memoryview(p[:F.n_hoist]))
            ext_buf.set_res(0, memoryview(p[F.n_p:]))
            self._ext_buf = ext_buf  # kept alive with the views it holds
            self.ins[2] = p[:F.n_p]
        self.outs = []  # (key, array bound to the output once)
        for key in ("xf", "zf", "qf"):
            out = np.zeros(F.size_out(key), order="F")
            if out.size:
                self.buf.set_res(F.index_out(key), memoryview(out.ravel(order="F")))
            self.outs.append((key, out))

    def __call__(self, x0, z0, p) -> dict[str, np.ndarray]:
        for dst, a in zip(self.ins, (x0, z0, p)):
            if dst.size:  # a vector of the input's length as it is (the same numbers)
                dst[:] = a if a.__class__ is np.ndarray and a.shape == dst.shape else np.asarray(a, dtype=float).ravel()
        if self.extend is not None:
            self.extend()
        if self.quiet:
            with quiet_stderr():
                self.run()
        else:
            self.run()
        # copies of the outputs (an empty one, never written, as it is)
        return {key: out.copy(order="F") if out.size else out for key, out in self.outs}

    def until_stopped(self, x0, z0, p) -> tuple[dict[str, np.ndarray], int]:
        """:meth:`__call__` for an integration that may stop with an error part of the way
        (:mod:`cedecouple.simulate.lookahead`): its outputs and how many output times
        were reached (the first columns, written before the error; NaN after them)."""
        for _, out in self.outs:
            out[...] = np.nan
        try:
            res = self(x0, z0, p)
        except RuntimeError:
            res = {key: out.copy(order="F") for key, out in self.outs}
        xf = res["xf"]
        bad = np.flatnonzero(~np.all(np.isfinite(xf), axis=0)) if xf.size else []
        return res, int(bad[0]) if len(bad) else (xf.shape[1] if xf.ndim == 2 else 0)

    def stats(self) -> dict:
        return self.buf.stats()
