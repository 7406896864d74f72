"""The component example of docs/writing-components.md runs and obeys its own law."""

import re
from pathlib import Path

import numpy as np

import cedecouple as cd
from cedecouple.library import Fixed, Mass

DOC = Path(__file__).resolve().parent.parent / "docs" / "writing-components.md"


def test_the_documented_component_works():
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    ns: dict = {}
    exec(compile(code, str(DOC), "exec"), ns)  # the doc's own code, nothing else
    s = cd.System("doc")
    s.add("wall", Fixed())
    s.add("k", ns["CubicSpring"](c=100.0, c3=1e4))
    s.add("m", Mass(m=0.5, s0=0.1))
    s.connect("wall.flange", "k.flange_a")
    s.connect("k.flange_b", "m.flange_a")
    r = s.compile().simulate(t_end=0.3, n_out=31, rtol=1e-10, atol=1e-12)
    d = r["m.s"]
    np.testing.assert_allclose(r["k.f"], 100.0 * d + 1e4 * d ** 3, rtol=1e-12, atol=1e-12)
    energy = 0.5 * 0.5 * r["m.v"] ** 2 + 50.0 * d ** 2 + 2500.0 * d ** 4  # conserved
    np.testing.assert_allclose(energy, energy[0], rtol=1e-7)
