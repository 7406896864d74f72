"""docs/reliability.md states the limits the code enforces: every row of its table of
limits names a constant with the value the code has."""

import re
from pathlib import Path

from cedecouple.analysis import multistart, sweep
from cedecouple.core import expressions, units
from cedecouple.io import yamlbuild, yamlnodes, yamlsubsystems
from cedecouple.simulate import settings

DOC = Path(__file__).resolve().parents[1] / "docs" / "reliability.md"


def test_the_table_of_limits_matches_the_code():
    rows = re.findall(r"^\| `(MAX_\w+)` \| ([0-9.e]+) \|", DOC.read_text(encoding="utf-8"), re.M)
    assert len(rows) >= 12
    modules = (yamlbuild, yamlsubsystems, yamlnodes, expressions, units, settings, sweep, multistart)
    for name, value in rows:
        owners = [m for m in modules if hasattr(m, name)]
        assert owners, f"{name} is not a constant of the code"
        assert float(getattr(owners[0], name)) == float(value), name
