"""A run's statistics: its own counts, and the integrators' counts read when asked for.

Reading an integrator's statistics after a call converts CasADi's whole statistics
dictionary (33 entries) into a Python dict: ~20 us, about 25 times in a run of the paper
models (~0.5 ms of ~30 ms), for numbers that sweeps, optimisations and metrics never look
at. A run therefore counts its own steps (segments, integrator calls, root findings,
switches, ...) as it goes and leaves the solver's counts (:data:`STAT_KEYS`) out;
:class:`RunStats` fills them in when one of them is first read, by integrating the same
run again with the reads on (the steps are the same, so the counts are exactly those of
the run; that second run costs one simulation, once).
"""

from __future__ import annotations

__all__ = ["STAT_KEYS", "RUN_STATS", "RunStats", "count_integration"]

#: solver statistics summed over a run's integrator calls
STAT_KEYS = ("nsteps", "nfevals", "nlinsetups", "netfails", "nniters", "nncfails")
#: the run's own counts
RUN_STATS = ("segments", "integrator_calls", "root_findings", "switches", "transitions",
             "excursion_probes", "excursions_ignored", "lookaheads", "stops_past_crossing",
             "stops_without_crossing", "first_checks")


class RunStats(dict):
    """A run's statistics (a dict). ``solver``: the integrators' statistics are read after
    every call (:func:`count_integration`); without it they are left out until one of
    them, or the whole dict, is read: then ``fill()`` (the counts, from the same run
    integrated again) completes them, once."""

    def __init__(self, data=(), solver: bool = True, fill=None):
        super().__init__(data)
        self.solver = solver
        self._fill = fill

    def complete(self) -> "RunStats":
        """Fill in the solver's counts now (if they were left out)."""
        fill, self._fill = self._fill, None
        if fill is not None:  # the solver's counts first, as a run that read them has them
            data = dict(fill())
            data.update(super().items())
            super().clear()
            super().update(data)
        return self

    def __missing__(self, key):  # dict's own lookup first: a run counting pays nothing
        if key in STAT_KEYS and self._fill is not None:
            return self.complete()[key]
        raise KeyError(key)

    def get(self, key, default=None):
        if key in STAT_KEYS:
            self.complete()
        return super().get(key, default)

    def __contains__(self, key) -> bool:
        return (key in STAT_KEYS and self._fill is not None) or super().__contains__(key)

    def __iter__(self):
        return iter(self.complete().keys())

    def __len__(self) -> int:
        return super(RunStats, self.complete()).__len__()

    def keys(self):
        return super(RunStats, self.complete()).keys()

    def items(self):
        return super(RunStats, self.complete()).items()

    def values(self):
        return super(RunStats, self.complete()).values()

    def copy(self) -> dict:
        return dict(self.complete().items())

    def __eq__(self, other) -> bool:
        return dict(self.complete().items()) == other

    __hash__ = None

    def __repr__(self) -> str:
        return repr(dict(self.complete().items()))

    def __reduce__(self):
        return (dict, (dict(self.complete().items()),))


def count_integration(F, stats: dict) -> None:
    """Add one integrator call to ``stats`` and, unless it is a :class:`RunStats` without
    ``solver``, the solver statistics of that call."""
    stats["integrator_calls"] += 1
    if not getattr(stats, "solver", True):
        return
    try:
        st = F.stats()
    except RuntimeError:
        return
    for k in STAT_KEYS:
        if k in st:
            stats[k] += int(st[k])
