"""Shared builders and data readers for the core tests (no fixtures with side effects)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from cedecouple import System
from cedecouple.library import Fixed, Mass, Spring, SpringDamper

DATA = Path(__file__).parent / "data"


def read_reference(name: str) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A Modelica reference CSV from tests/data: (time, {signal: values}).

    The reference files repeat the final sample (an event at the stop time); repeated
    times are dropped, keeping the first occurrence.
    """
    path = DATA / f"{name}.csv"
    with open(path, encoding="utf-8") as fh:
        header = [h.strip().strip('"') for h in fh.readline().strip().split(",")]
        data = np.loadtxt(fh, delimiter=",", ndmin=2)
    t = data[:, 0]
    keep = np.concatenate([[True], np.diff(t) > 0])
    return t[keep], {h: data[keep, k] for k, h in enumerate(header) if k > 0}


def mass_spring_chain(n: int, damped: bool = False, name: str = "chain") -> System:
    """wall - spring1 - mass1 - spring2 - mass2 - ... - massN (the last mass free).

    With ``damped`` the springs are SpringDampers. Parameter values are distinct per
    element so a mix-up of indices shows in a comparison.
    """
    s = System(name)
    s.add("wall", Fixed())
    prev = "wall.flange"
    for i in range(1, n + 1):
        elem = SpringDamper(c=100.0 + i, d=0.5 * i) if damped else Spring(c=100.0 + i)
        s.add(f"spring{i}", elem)
        s.add(f"mass{i}", Mass(m=1.0 + 0.1 * i, s0=0.01 * i))
        s.connect(prev, f"spring{i}.flange_a")
        s.connect(f"spring{i}.flange_b", f"mass{i}.flange_a")
        prev = f"mass{i}.flange_b"
    return s
