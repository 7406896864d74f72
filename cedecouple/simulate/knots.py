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
        """Knots at the times ``ts`` with states X, Z (one row each), event times e (one
        vector for all), quadratures Q (rows; None: zeros), references ``refs`` (of one
        kind)."""
        n = len(ts)
        Q = np.zeros((n, self.nq)) if Q is None else np.asarray(Q, dtype=float).reshape(n, self.nq)
        self.blocks.append((np.asarray(ts, dtype=float), np.asarray(X, dtype=float).reshape(n, -1),
                            np.asarray(Z, dtype=float).reshape(n, -1),
                            np.asarray(e, dtype=float).reshape(1, -1).repeat(n, axis=0), Q,
                            np.asarray(joins, dtype=bool), np.asarray(shown, dtype=bool)))
        self.refs.extend(refs)
        self.kinds.append(refs[0][0])

    def freeze(self) -> "Knots":
        """Stack the blocks into arrays (once, when the run ends)."""
        parts = list(zip(*self.blocks))
        self.t, self.X, self.Z, self.E, self.Q, self.joins_arr, self.shown_arr = (
            np.concatenate(p) for p in parts)
        self.kind_arr = np.repeat(self.kinds, [len(t) for t in parts[0]])
        del self.blocks, self.kinds
        return self

    def __len__(self) -> int:
        return len(self.refs)

    def index_after(self, t: float) -> int:
        """The last knot at or before time t [s] (of a pair at t: the one past it)."""
        return int(max(0, np.searchsorted(self.t, t, side="right") - 1))
