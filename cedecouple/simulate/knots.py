"""The points a run integrated to, in order: its knots.

Every point the integrators stopped at is a knot: the start, each point of a segment
(output samples, the ends of segments at time events), and both sides of every located
crossing (the state just before the root and just past it, the time repeated). Each
knot carries the states, the event times, the run's quadratures accumulated from the
start (:mod:`cedecouple.simulate.watch`) and a reference that the differentiable replay
resolves to the same point (:meth:`cedecouple.analysis.sensitivity.Graph.knot`):

* ``("start",)``: the initial state;
* ``("seg", s, k)``: column k of the segment that is plan step s;
* ``("before", s)`` and ``("after", s)``: the two sides of the crossing that is step s.

``joins[i]`` says that the trajectory is smooth from knot i - 1 to knot i (False across a
crossing, where the equations or the event times jump).
"""

from __future__ import annotations

import numpy as np

__all__ = ["Knots"]


class Knots:
    """Knots appended as a run proceeds (in blocks); arrays ``t``, ``X``, ``Z``, ``E``,
    ``Q`` (one row per knot), ``joins_arr``, ``shown_arr`` and ``kind_arr`` (each knot's
    kind, the first entry of its reference: "start", "seg", "before", "after") after
    :meth:`freeze`."""

    def __init__(self, nq: int):
        self.nq = nq
        self.blocks: list[tuple] = []
        self.refs: list[tuple] = []
        self.kinds: list[str] = []  # one per block

    def add(self, t, x, z, e, q, ref: tuple, joins: bool, shown: bool) -> None:
        """One knot."""
        row = lambda v: np.asarray(v, dtype=float).reshape(1, -1)
        self.add_block([t], row(x), row(z), e, None if q is None else row(q), [ref], [joins], [shown])

    def add_block(self, ts, X, Z, e, Q, refs, joins, shown) -> None:
        """Knots at the times ``ts`` with states X, Z (2-D: one row each), event times e
        (one vector for all), quadratures Q (rows; None: zeros), references ``refs`` (of
        one kind). Kept as given (arrays the run no longer changes), stacked by
        :meth:`freeze`."""
        self.blocks.append((ts, X, Z, e, Q, joins, shown))
        self.refs.extend(refs)
        self.kinds.append(refs[0][0])

    def freeze(self) -> "Knots":
        """Stack the blocks into arrays (once, when the run ends)."""
        ts, X, Z, E, Q, joins, shown = zip(*self.blocks)
        counts = [len(t) for t in ts]
        self.t = np.concatenate(ts, dtype=float)
        n = len(self.t)
        self.X = np.concatenate(X, dtype=float).reshape(n, -1)
        self.Z = np.concatenate(Z, dtype=float).reshape(n, -1)
        rows = np.array([np.asarray(e, dtype=float).ravel() for e in E]).reshape(len(E), -1)
        self.E = rows.repeat(counts, axis=0)
        self.Q = np.concatenate([np.zeros((k, self.nq)) if q is None else np.asarray(q, dtype=float).reshape(k, self.nq)
                                 for k, q in zip(counts, Q)])
        self.joins_arr, self.shown_arr = np.concatenate(joins, dtype=bool), np.concatenate(shown, dtype=bool)
        self.kind_arr = np.repeat(self.kinds, counts)
        del self.blocks, self.kinds
        return self

    def __len__(self) -> int:
        return len(self.refs)

    def index_after(self, t: float) -> int:
        """The last knot at or before time t [s] (of a pair at t: the one past it)."""
        return int(max(0, np.searchsorted(self.t, t, side="right") - 1))
