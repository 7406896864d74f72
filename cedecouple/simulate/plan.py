"""What one simulation integrated, so that it can be replayed as a differentiable graph."""

from __future__ import annotations

import numpy as np

__all__ = ["Plan"]


class Plan:
    """What one run integrated: segments between fixed times, time events and state
    events, with the detection grid and the trajectory. Rebuilt symbolically by
    :mod:`cedecouple.analysis.sensitivity`."""

    def __init__(self, steps, det, is_out, p, key_opts, XS, ZS, ES, exact=True):
        self.exact = exact  # the run integrated exactly what the replay integrates
        self.steps = steps
        self.det = det
        self.is_out = is_out
        self.p = p
        self.key_opts = key_opts
        self.XS, self.ZS, self.ES = XS, ZS, ES

    def signature(self) -> tuple:
        """The plan's structure without its numeric values: runs with equal signatures
        are replayed by the same graph (``cedecouple.analysis.sensitivity`` caches it)."""
        def ref(r):
            return ("c", r[1]) if r[0] == "c" else tuple(r[:2])

        sig = [self.key_opts, hash((self.det.tobytes(), self.is_out.tobytes()))]
        for st in self.steps:
            if st[0] == "seg":
                sig.append(("seg", ref(st[1]), tuple(st[2][:-1]), ref(st[3])))
            else:
                t_cross = float(st[2][-1]) + float(st[3])
                k = int(np.searchsorted(self.det, t_cross - 1e-13))
                on_grid = k < len(self.det) and abs(self.det[k] - t_cross) <= 1e-13
                sig.append((st[0], st[1], ref(st[2]), k if on_grid else None))
        return tuple(sig)
