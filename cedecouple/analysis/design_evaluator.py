"""One design point of the IPOPT design optimisation, evaluated in every scenario.

This module holds what :func:`cedecouple.analysis.optimize.optimize` calls at each point
of the scaled design ``u`` in [0, 1]: the evaluator (:class:`DesignEvaluator`), which
simulates each scenario once per point with forward-AD sensitivities of the metrics it
needs and keeps the values and their gradients in ``u`` for IPOPT's separate objective,
constraint and gradient calls; the CasADi callbacks through which IPOPT gets them
(:class:`MetricsCallback` and its Jacobian, no finite differences); and the forked worker
processes that run the scenarios of a point in parallel (:func:`scenario_workers`), with
the same result as in one process. Nothing here builds or solves the problem.
"""

from __future__ import annotations

import contextlib
import pickle
import sys
from typing import Iterator

import casadi as ca
import numpy as np

from ..errors import SimulationError
from ..interrupts import interrupted
from .design_space import d_unscaled, log_scaled, scaled, unscaled
from .sweep import _WORKER, forked_pool

__all__ = ["DesignEvaluator", "MetricsCallback", "scenario_workers"]


class DesignEvaluator:
    """Metric values and gradients of every scenario at a design point, cached: IPOPT asks
    for the objective, the constraints and their gradients at an iterate separately, and
    each of its points is simulated once. ``map`` evaluates the scenarios (in this
    process, or on the forked workers of
    :func:`~cedecouple.analysis.optimize.optimize`'s ``workers``)."""

    def __init__(self, scenarios, names, lo, hi, needed, log):
        self.scenarios, self.names, self.lo, self.hi = scenarios, names, lo, hi
        self.needed = needed
        self.log = log
        self.cache: dict[bytes, tuple] = {}
        self.exact: dict[bytes, np.ndarray] = {}  # scaled starts -> their designs, bit for bit
        self.count = 0
        self.failed: list[str] = []  # the errors of the iterates that did not simulate
        self.interrupted = False
        self.error: Exception | None = None  # an evaluation's other error, raised again after the solver
        self.map = self.serial

    @property
    def logscale(self) -> np.ndarray:
        """Which design variables are scaled logarithmically."""
        return log_scaled(self.lo, self.hi)

    def design(self, u):
        """The design at the scaled ``u``: a start given to :meth:`start` exactly."""
        x = self.exact.get(np.asarray(u, dtype=float).ravel().tobytes())
        return x.copy() if x is not None else unscaled(u, self.lo, self.hi)

    def start(self, x) -> np.ndarray:
        """The scaled design of the start ``x``, whose design is then ``x`` bit for bit
        (``unscaled(scaled(x))`` can differ from it in the last bit)."""
        u = scaled(x, self.lo, self.hi)
        self.exact[np.asarray(u, dtype=float).ravel().tobytes()] = np.array(x, dtype=float).ravel()
        return u

    def scaled(self, x):
        return scaled(x, self.lo, self.hi)

    def dx_du(self, x):
        """Derivative of the design with respect to its scaled variable."""
        return d_unscaled(x, self.lo, self.hi)

    def scenario(self, k, x) -> tuple[list, list]:
        """Scenario ``k`` at the design ``x`` (unscaled): the needed metrics' values and
        their gradients with respect to the design variables (one run and its tangents)."""
        sc = self.scenarios[k]
        params = {**sc.params, **dict(zip(self.names, x))}
        S = sc.model.sensitivities(metrics=self.metric_specs(sc), wrt=self.names, params=params, **sc.options)
        return ([S.values[m] for m in self.needed],
                [[S.gradient[m][n] for n in self.names] for m in self.needed])

    def serial(self, x) -> list:
        return [self.scenario(k, x) for k in range(len(self.scenarios))]

    def __call__(self, u):
        key = np.asarray(u, dtype=float).tobytes()
        if key not in self.cache:
            x = self.design(u)
            rows = self.map(x)
            du = self.dx_du(x)
            v = np.array([val for vals, _ in rows for val in vals])
            g = np.array([grad for _, grads in rows for grad in grads]) * du
            self.count += 1
            if self.log:
                print(f"  evaluation {self.count}: " + ", ".join(f"{n}={val:.6g}" for n, val in zip(self.names, x))
                      + " -> " + ", ".join(f"{val:.6g}" for val in v), file=sys.stderr)
            if len(self.cache) > 64:
                self.cache.clear()
            self.cache[key] = (v, g)
        return self.cache[key]

    def checked(self, u):
        """:meth:`__call__` from inside the solver, which swallows exceptions (IPOPT) or
        wraps them in a RuntimeError (sqpmethod): an interrupt (Ctrl-C) is remembered so
        that :func:`~cedecouple.analysis.optimize.optimize` can raise it again, and every
        later point is refused at once (the solver's line search would simulate more
        trial designs after it); another error is kept in ``error`` to be raised as
        itself; an iterate that does not simulate (a
        :class:`~cedecouple.errors.SimulationError`) is counted in ``failed`` and its
        values are NaN, which IPOPT takes as a failed evaluation and backtracks from,
        without a traceback or CasADi's warning on stderr."""
        if self.interrupted or interrupted():
            self.interrupted = True
            raise KeyboardInterrupt
        try:
            return self(u)
        except KeyboardInterrupt:
            self.interrupted = True
            raise
        except SimulationError as err:
            at = ", ".join(f"{n} = {v:.6g}" for n, v in zip(self.names, self.design(u)))
            self.failed.append(f"at {at}: {type(err).__name__}: {err}")  # the design, in SI
            n_out, n_in = len(self.needed) * len(self.scenarios), len(self.names)
            self.cache[np.asarray(u, dtype=float).tobytes()] = (np.full(n_out, np.nan),
                                                                 np.full((n_out, n_in), np.nan))
            return self.cache[np.asarray(u, dtype=float).tobytes()]
        except Exception as err:
            self.error = self.error or err
            raise

    def metric_specs(self, sc):
        """What scenario ``sc`` is asked for: the needed metrics by name (its model's own),
        or their specs from its ad-hoc ``metrics``."""
        if sc.metrics is None:
            return list(self.needed)
        return {m: sc.metrics[m] for m in self.needed}


class MetricsCallback(ca.Callback):
    """u -> the needed metrics of every scenario (scenario by scenario), for IPOPT; its
    Jacobian is the evaluator's gradients in u (:class:`_MetricsJacobian`)."""

    def __init__(self, ev, n_in, n_out):
        ca.Callback.__init__(self)
        self.ev, self.n_in, self.n_out = ev, n_in, n_out
        self.construct("metrics", {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n_in, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.n_out, 1)

    def eval(self, args):
        return [ca.DM(self.ev.checked(np.asarray(args[0]))[0])]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jac = _MetricsJacobian(self.ev, self.n_in, self.n_out, name, opts)
        return self._jac


class _MetricsJacobian(ca.Callback):
    """(u, the metrics) -> d metrics / du, from the evaluator's cache."""

    def __init__(self, ev, n_in, n_out, name, opts):
        ca.Callback.__init__(self)
        self.ev, self.n_in, self.n_out = ev, n_in, n_out
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n_in, 1) if i == 0 else ca.Sparsity.dense(self.n_out, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.n_out, self.n_in)

    def eval(self, args):
        return [ca.DM(self.ev.checked(np.asarray(args[0]))[1])]


def _pooled(task) -> tuple[list, list]:
    """In a forked worker: :meth:`DesignEvaluator.scenario` of the inherited evaluator. An
    error goes back to the parent, which raises it for the solver (a failed point);
    one that does not pickle as a RuntimeError naming it."""
    k, x = task
    try:
        return _WORKER["design_evaluator"].scenario(k, x)
    except Exception as err:
        try:
            pickle.dumps(err)
        except Exception:
            said = f"{type(err).__name__}: {err}"
        else:
            raise
    # raised outside the handler, so without the unpicklable error as its __context__
    # (which a pickler of exception chains, tblib as Dask installs it, would pickle too)
    raise RuntimeError(said)


@contextlib.contextmanager
def scenario_workers(evaluator: DesignEvaluator, workers: int) -> Iterator[None]:
    """Within the block, ``evaluator`` runs the scenarios of a design point on ``workers``
    forked processes (:func:`~cedecouple.analysis.sweep.forked_pool`: they inherit the
    compiled models, and their integrators built by the evaluations so far); each point's
    scenarios go out as one task each, the results come back in scenario order."""
    workers = min(workers, len(evaluator.scenarios))
    if workers <= 1:
        yield
        return
    ks = range(len(evaluator.scenarios))
    with forked_pool(workers, design_evaluator=evaluator) as pool:
        evaluator.map = lambda x: pool.map(_pooled, [(k, x) for k in ks], chunksize=1)
        try:
            yield
        finally:
            evaluator.map = evaluator.serial
