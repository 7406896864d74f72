"""A run's variables on its samples, each evaluated when it is first read.

Evaluating every variable of a model on every sample (one mapped call of the model's
``f_vars``) costs about as much as the Python side of a whole run on the paper models
(0.5 ms for 117 variables on 559 samples), and a run's result is mostly read for a few
of them (metrics, a plot). :class:`Samples` evaluates a variable on first reading from
its own expression (:func:`sample_function`: the same operations on the same inputs, so
the numbers are those of ``f_vars``, bit for bit).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping

import casadi as ca
import numpy as np

from .watch import variable_expression

__all__ = ["Samples", "run_samples", "sample_function"]


class Samples(Mapping):
    """Variables on a run's samples by name, each evaluated when it is first read.

    ``one(name)`` evaluates one variable, ``every()`` all of them (a dict); listing the
    values (``items()``, ``values()``) or reading more than :attr:`ONE_BY_ONE` names one
    at a time evaluates all at once. The numbers are those of ``every()``, bit for bit
    (each variable's own expression, on the same inputs)."""

    #: names evaluated one at a time before the rest are evaluated together
    ONE_BY_ONE = 8

    def __init__(self, names, one, every):
        self._names = list(dict.fromkeys(names))
        self._known = set(self._names)
        self._one, self._every = one, every
        self._cache: dict[str, np.ndarray] = {}

    def __getitem__(self, name: str) -> np.ndarray:
        v = self._cache.get(name)
        if v is None:
            if name not in self._known:
                raise KeyError(name)
            if len(self._cache) >= self.ONE_BY_ONE:
                self._fill()
                return self._cache[name]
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


def sample_function(sim, name: str, n: int) -> ca.Function:
    """The variable or output ``name`` of ``sim``'s model on n samples: (t [1 x n], X, Z,
    p (one column, shared), E) -> [1 x n], built once per name and n."""
    def build():
        m = sim.model
        digest = hashlib.sha1(name.encode("utf-8")).hexdigest()[:10]
        label = "sample_" + "".join(ch if ch.isalnum() else "_" for ch in name) + "_" + digest
        f = ca.Function(label, [m.t, m.X, m.Z, m.P, m.E], [variable_expression(m, name)])
        return f.map(n, [False, False, False, True, False], [False])
    return sim.shared_function(("sample", name, n), build)


def run_samples(sim, t, X, Z, p, E) -> Samples:
    """Every variable and output of ``sim``'s model at times t [s] (rows of X, Z, E: the
    states, algebraic states and event times there; p: the parameters), by name, each
    evaluated when first read; all at once by :meth:`Simulator.evaluate`."""
    m, n = sim.model, len(t)
    args = (t[None, :], X.T, Z.T, p, E.T)
    return Samples(m.var_names + m.out_names,
                   lambda name: sim.call_numeric(sample_function(sim, name, n), *args).ravel(),
                   lambda: sim.evaluate(t, X, Z, p, E))
