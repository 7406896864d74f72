"""docs/paper-reproduction.md says what the simulations say.

The metrics table is read back and compared with the metrics of the eight runs; the
verdict tables are compared with what examples/paper_claims.py concludes from the runs
(every verdict word for word, every number to one unit of its last printed digit). A
slow check does both on runs with output every 0.1 ms (the doc does not depend on the
output grid) and checks the numbers the doc gives for the continuous forward stop.
"""

from __future__ import annotations

import importlib.util
import re
import shutil
from pathlib import Path

import pytest

import cedecouple

ROOT = Path(__file__).resolve().parent.parent
DOC = ROOT / "docs" / "paper-reproduction.md"
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?")
#: unit in a column heading -> factor from SI
SCALE = {"s": 1.0, "N": 1.0, "mm": 1e3, "m/s": 1.0, "kPa": 1e-3, "N.s": 1.0, "mJ": 1e3}
REGENERATE = "run python examples/reproduce_paper.py --doc"


def _reproduce_paper():
    spec = importlib.util.spec_from_file_location("reproduce_paper", ROOT / "examples" / "reproduce_paper.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def rp():
    return _reproduce_paper()


@pytest.fixture(scope="module")
def results(rp):
    return rp.run_all()


def same_text_and_numbers(doc: str, expected: str, where: str) -> None:
    """``doc`` and ``expected`` are the same text, and their numbers agree to one unit
    of the last digit printed (integers exactly)."""
    assert NUMBER.sub("#", doc) == NUMBER.sub("#", expected), f"{where}: the text differs; {REGENERATE}"
    for a, b in zip(NUMBER.findall(doc), NUMBER.findall(expected)):
        if "." in a:
            ulp = 10.0 ** -len(a.split(".")[1])
            assert abs(float(a) - float(b)) <= 1.01 * ulp, f"{where}: {a} in the doc, {b} now; {REGENERATE}"
        else:
            assert int(a) == int(b), f"{where}: {a} in the doc, {b} now; {REGENERATE}"


def table_rows(text: str) -> list[list[str]]:
    lines = [line for line in text.strip().splitlines() if line.startswith("|")]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines if "---" not in line]


def test_the_metrics_table_holds_the_metrics_of_the_runs(rp, results):
    head, *rows = table_rows(rp.generated_part(DOC.read_text(encoding="utf-8"), "metrics"))
    assert head[:3] == ["Fig.", "model", "DT [ms]"]
    by_heading = {fmt[0]: m for m, fmt in rp.FORMATS.items()}
    every = {m for r in results.values() for m in r.metrics}
    assert every <= {by_heading.get(h, h.split(" [")[0]) for h in head[3:]}, "a metric has no column"
    assert len(rows) == len(results) == 8
    for row in rows:
        name, dt = row[1], float(row[2]) / 1e3
        assert row[0] == rp.figures_of(name, dt)
        r = results[(name, dt)]
        for heading, cell in zip(head[3:], row[3:]):
            metric = by_heading.get(heading, heading.split(" [")[0])
            value = r.metrics.get(metric)
            if cell == "-":
                assert value is None or value != value, f"{name} {row[2]} ms {metric}: '-' but {value}"
                continue
            unit = heading.split("[")[1].rstrip("]") if "[" in heading else ""
            scale = SCALE.get(unit, 1.0) if metric in rp.FORMATS else 1.0
            digits = len(cell.split(".")[1]) if "." in cell and "e" not in cell else None
            tol = 1.01 * 10.0 ** -digits if digits is not None else 5e-4 * abs(value * scale)
            assert abs(float(cell) - value * scale) <= tol, f"{name} {row[2]} ms {metric}: {cell} vs {value}"


def check_claims(rp, results) -> None:
    doc = DOC.read_text(encoding="utf-8")
    sections = rp.doc_sections(results)
    for key, body in sections.items():
        if key == "metrics":
            continue
        ours, theirs = table_rows(rp.generated_part(doc, key)), table_rows(body)
        assert [row[0] for row in ours] == [row[0] for row in theirs], f"{key}: other claims; {REGENERATE}"
        for mine, now in zip(ours, theirs):
            assert mine[1:3] == now[1:3], f"claim {mine[0]}: the doc says {mine[2]!r}, the runs {now[2]!r}"
            same_text_and_numbers(mine[3], now[3], f"claim {mine[0]}")


def test_every_verdict_and_its_numbers_follow_from_the_runs(rp, results):
    check_claims(rp, results)


def test_the_claim_28_reversal_is_reported(rp, results):
    """The abstract's force claim is the one the exact peaks reversed: the hydraulic pull
    peak (the forward-stop impact) exceeds the bi-stable push peak with 70 ms."""
    hyd, bis = results[("hydraulic_small_object", 0.07)], results[("bistable_small_object", 0.07)]
    assert hyd.metrics["peak_pull_force"] > bis.metrics["peak_push_force"] > hyd.metrics["peak_push_force"]
    row = [r for r in table_rows(rp.generated_part(DOC.read_text(encoding="utf-8"), "claims conclusions"))
           if r[0] == "28"][0]
    assert row[2] == "partly" and "reversed" in row[3]


def test_the_second_contact_is_dated_where_the_penetration_crosses_zero(rp, results):
    """Claim 13 dates the second gripper-object contact of the bi-stable small-object run
    with 10 ms: it gave the episode's first output point, 0.3210 s on the files' 0.5 ms
    grid, for a contact that begins at 0.32093 s (rtol 1e-11, output every 10 us: the
    penetration rises through zero at 0.320934 s); now where contact.d crosses zero."""
    claims = rp.paper_claims
    runs = claims.Runs(results)
    start = runs.contact_start(claims.BS, 10, runs.episodes(claims.BS, 10, "contact.F")[1])
    assert start == pytest.approx(0.320934, abs=5e-6)
    row = [c for c in claims.claim_rows(runs) if c.number == 13][0]
    assert "the second contact starts at 0.3209 s" in row.evidence


def test_the_numbers_quoted_outside_the_tables_are_in_them(rp):
    """The doc's "What changed" paragraph and the README quote metrics (two decimals):
    each of them is in the generated metrics table."""
    doc = DOC.read_text(encoding="utf-8")
    table = rp.generated_part(doc, "metrics")
    changed = doc.split("**What changed", 1)[1].split("\n\n", 1)[0]
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    quoted = re.findall(r"\b\d+\.\d\d\b", changed) + re.findall(r"(\d+\.\d\d) N, than the bi-stable", readme)
    quoted += re.findall(r"bi-stable one pushes it, (\d+\.\d\d) N", readme)
    assert len(quoted) >= 7
    for number in quoted:
        assert f"| {number} |" in table, f"{number} is quoted but not in the metrics table; {REGENERATE}"


@pytest.mark.slow
def test_the_doc_holds_on_a_finer_output_grid(rp):
    """The same doc from runs with output every 0.1 ms instead of the files' 0.5 ms."""
    fine = rp.run_all(dt=1e-4)
    test_the_metrics_table_holds_the_metrics_of_the_runs(rp, fine)
    check_claims(rp, fine)


@pytest.mark.slow
def test_the_continuous_forward_stop_as_the_doc_says(tmp_path, results):
    """docs/paper-reproduction.md: the continuous forward stop raises the pull peak to
    68.09 N (70 ms) and 67.89 N (10 ms); the other small-object metrics stay within 1e-5
    (the orifice energy within 1e-3)."""
    models = tmp_path / "models"
    shutil.copytree(ROOT / "models", models)
    effector = models / "effectors" / "hydraulic.yaml"
    text = effector.read_text(encoding="utf-8")
    old = "forward_stop: {type: KelvinVoigtStop, k: k_fe, c: c_fe}"
    assert old in text
    effector.write_text(text.replace(old, old[:-1] + ", continuous: true}"), encoding="utf-8")
    model = cedecouple.load(models / "paper" / "hydraulic_small_object.yaml").compile()
    doc = DOC.read_text(encoding="utf-8")
    for dt, pull in ((0.07, 68.09), (0.01, 67.89)):
        assert f"{pull:.2f} N" in doc
        r, paper = model.simulate(params={"dead_time": dt}), results[("hydraulic_small_object", dt)]
        assert r.metrics["peak_pull_force"] == pytest.approx(pull, abs=0.006)
        for name, value in paper.metrics.items():
            if name != "peak_pull_force":
                assert r.metrics[name] == pytest.approx(value, rel=1e-3 if name == "orifice_energy" else 1e-5), name
