"""A run's variables on its samples, each evaluated when it is first read.

Evaluating every variable of a model on every sample (one mapped call of the model's
``f_vars``, sample by sample) cost 0.6 ms on the hydraulic paper model (117 variables,
559 samples), a fifth of the Python side of its run, and a result is mostly read for a
few variables (metrics, a plot, the contacts' start warnings, the outputs' check for
non-finite values: :meth:`Samples.outputs`, one call for them all). :class:`Samples`
evaluates a variable on first reading from its own expression, :data:`BLOCK` samples per
call (:func:`on_samples`): the same operations on the same inputs, so the numbers are
those of ``f_vars``, bit for bit. Seven variables of that model: 0.22 ms; all of them,
blocked: 0.40 ms.
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import numpy as np

from .watch import function_label, variable_expression

__all__ = ["Samples", "Columns", "run_samples", "on_samples", "conditions_at", "block_function", "BLOCK"]

#: samples per call of a variable's function: a serial map costs ~0.12 us per call, more
#: than a small variable's own arithmetic (2 instructions for a velocity), so each call
#: evaluates this many samples (its function unrolled B times)
BLOCK = 16
#: a function larger than this many instructions unrolled is mapped sample by sample
MAX_BLOCK_INSTRUCTIONS = 20000


class Samples(Mapping):
    """Variables on a run's samples by name, each evaluated when it is first read.

    ``one(name)`` evaluates one variable, ``every()`` all of them (a dict); listing the
    values (``items()``, ``values()``) or reading more than :attr:`ONE_BY_ONE` names one
    at a time evaluates all at once. The numbers are those of ``every()``, bit for bit
    (each variable's own expression, on the same inputs)."""

    #: names evaluated one at a time before the rest are evaluated together
    ONE_BY_ONE = 8

    def __init__(self, names, one, every, first=None, outputs=None):
        self._names = list(dict.fromkeys(names))
        self._known = set(self._names)
        self._one, self._every, self._first = one, every, first
        self._cache: dict[str, np.ndarray] = {}
        self._start: dict | None = None
        self._n_one = 0  # names evaluated one at a time so far
        #: (the model's output names, a function evaluating them all at once)
        self._outputs = outputs

    def outputs(self) -> dict[str, np.ndarray]:
        """The model's outputs by name, evaluated together (one call of the model's
        ``f_out``, as :meth:`every` does) unless read already."""
        names, evaluate = self._outputs or ((), None)
        if evaluate is not None and any(n not in self._cache for n in names):
            for k, v in evaluate().items():
                self._cache.setdefault(k, np.asarray(v, dtype=float))
        return {n: self[n] for n in names}

    def first(self, name: str) -> float:
        """The value at the first sample; ``first()`` (every variable there, by name, an
        array of one sample each) evaluates that sample alone unless the variable was
        read already."""
        if name in self._cache or self._first is None:
            return float(self[name][0])
        if name not in self._known:
            raise KeyError(name)
        if self._start is None:
            self._start = self._first()
        return float(self._start[name][0])

    def __getitem__(self, name: str) -> np.ndarray:
        v = self._cache.get(name)
        if v is None:
            if name not in self._known:
                raise KeyError(name)
            if self._n_one >= self.ONE_BY_ONE:
                self._fill()
                return self._cache[name]
            self._n_one += 1
            v = self._cache[name] = np.asarray(self._one(name), dtype=float)
        return v

    def _fill(self) -> None:
        if self._every is not None:
            every = self._every()
            for k in self._names:
                self._cache.setdefault(k, np.asarray(every[k], dtype=float))
            self._one = self._every = None  # the run's arrays are no longer needed

    def __iter__(self):
        return iter(self._names)

    def __len__(self) -> int:
        return len(self._names)

    def __contains__(self, name) -> bool:
        return name in self._known

    def items(self):
        self._fill()
        return {k: self._cache[k] for k in self._names}.items()

    def values(self):
        self._fill()
        return [self._cache[k] for k in self._names]


def block_function(sim, key, build_one) -> tuple[ca.Function, int]:
    """(``f`` on :data:`BLOCK` samples at once: (t [1 x B], X, Z, p (shared), E) -> one
    column per sample, B), with ``f = build_one()`` a function of (t, x, z, p, e); B = 1
    where B copies of f would exceed :data:`MAX_BLOCK_INSTRUCTIONS`. Built once per key."""
    def build():
        m = sim.model
        f = build_one()
        n = BLOCK if f.n_instructions() * BLOCK <= MAX_BLOCK_INSTRUCTIONS else 1
        tb, Xb = ca.SX.sym("t", 1, n), ca.SX.sym("x", m.n_states, n)
        Zb, Eb = ca.SX.sym("z", len(m.alg_names), n), ca.SX.sym("e", len(m.discrete_names), n)
        cols = [f(tb[i], Xb[:, i], Zb[:, i], m.P, Eb[:, i]) for i in range(n)]
        return ca.Function(f.name() + "_block", [tb, Xb, Zb, m.P, Eb], [ca.horzcat(*cols)]), n
    return sim.shared_function(("sample_block", key), build)


class Columns:
    """Samples as function inputs, filled up to whole blocks of B (copies of the last
    sample) once for every function evaluated on them: times t [s], columns of X, Z, E
    (one per sample), p the parameters."""

    def __init__(self, t, X, Z, p, E):
        self.n, self.p = len(t), p
        self.raw = [np.asarray(a, dtype=float) for a in (np.asarray(t, dtype=float).reshape(1, -1), X, Z, E)]
        self.filled: dict[int, list] = {}

    def blocks(self, B: int) -> list:
        args = self.filled.get(B)
        if args is None:
            extra = -self.n % B
            last = np.minimum(np.arange(self.n + extra), self.n - 1)  # the last sample repeated
            args = self.filled[B] = self.raw if not extra else [a[:, last] for a in self.raw]
        return args


def on_samples(sim, key, build_one, cols: Columns) -> np.ndarray:
    """``build_one()``'s function (see :func:`block_function`) at the samples ``cols``,
    one column per sample."""
    f, B = block_function(sim, key, build_one)
    x = cols.blocks(B)
    return _mapped_blocks(sim, key, f, B, x[0], x[1], x[2], cols.p, x[3], cols.n)


def _mapped_blocks(sim, key, f, B: int, T, X, Z, p, E, n: int) -> np.ndarray:
    """The block function ``f`` (B samples a call) mapped over the columns of T, X, Z, E
    (whole blocks), p shared: the first n columns of its output."""
    n_blocks = T.shape[1] // B
    mapped = sim.shared_function(("sample_map", key, n_blocks),
                                 lambda: f.map(n_blocks, [False, False, False, True, False], [False]))
    out = sim.call_numeric(mapped, T, X, Z, p, E)
    return out[:, :n] if out.shape[1] != n else out


def conditions_at(sim, t, X, Z, p, e) -> np.ndarray:
    """Every condition of ``sim``'s model (rows) at the times t [s] with states X, Z (one
    column each), parameters p and event times e: ``model.f_cond`` mapped, bit for bit
    (the arrays padded to whole blocks here, as :class:`Columns` pads them)."""
    key = ("conditions",)
    f, B = block_function(sim, key, lambda: sim.model.f_cond)
    n = len(t)
    m = n + (-n % B)
    E = np.asarray(e, dtype=float).reshape(-1, 1).repeat(m, axis=1)
    if m == n:
        return _mapped_blocks(sim, key, f, B, np.asarray(t, dtype=float).reshape(1, -1), X, Z, p, E, n)
    last = np.minimum(np.arange(m), n - 1)  # the last sample repeated
    return _mapped_blocks(sim, key, f, B, np.asarray(t, dtype=float)[None, last], X[:, last], Z[:, last], p, E, n)


def run_samples(sim, t, X, Z, p, E) -> Samples:
    """Every variable and output of ``sim``'s model at times t [s] (rows of X, Z, E: the
    states, algebraic states and event times there; p: the parameters), by name, each
    evaluated when first read, or all together."""
    m = sim.model
    cols = Columns(t, X.T, Z.T, p, E.T)

    def one(name):
        build = lambda: ca.Function(function_label("sample", name), [m.t, m.X, m.Z, m.P, m.E], [variable_expression(m, name)])
        return on_samples(sim, ("one", name), build, cols).ravel()

    def outputs():
        Y = on_samples(sim, ("outs",), lambda: m.f_out, cols) if m.out_names else ()
        return {name: Y[i] for i, name in enumerate(m.out_names)}

    def every():
        V = on_samples(sim, ("vars",), lambda: m.f_vars, cols)
        return {**{name: V[i] for i, name in enumerate(m.var_names)}, **outputs()}

    return Samples(m.var_names + m.out_names, one, every, lambda: sim.evaluate(t[:1], X[:1], Z[:1], p, E[:1]),
                   (m.out_names, outputs))
