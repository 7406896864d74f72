"""The repository stands on its own: its conventions are written in docs/modelling.md,
every pointer leads there, and the numbers the page states are the models' numbers."""

import math
import re
import subprocess
from pathlib import Path

import pytest

import cedecouple as cd

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "modelling.md"


def _tracked_text_files():
    names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True).stdout.split()
    if not names:  # not a git checkout: every text file
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if p.is_file() and ".git" not in p.parts]
    return [ROOT / n for n in names if n.endswith((".py", ".md", ".yaml", ".yml", ".toml", ".txt", ".cfg"))]


def test_nothing_points_outside_the_repository():
    offenders = []
    for path in _tracked_text_files():
        text = path.read_text(encoding="utf-8", errors="replace")
        # the patterns are assembled so that this file does not match itself
        for pattern in ("NOTES" + ".md", "shared" + "/paper", "../" + "shared"):
            if pattern in text:
                offenders.append(f"{path.relative_to(ROOT)}: {pattern}")
    assert not offenders, offenders


def test_the_modelling_page_covers_the_conventions():
    text = DOC.read_text(encoding="utf-8")
    headings = re.findall(r"^## (.+)$", text, re.M)
    for needed in ("Coordinates and signs", "Robot and drive", "Contacts", "Hydraulic end-effector",
                   "Bi-stable end-effector", "What the paper leaves open, and the defaults chosen"):
        assert any(h.startswith(needed) for h in headings), needed
    for name in ("16875", "H = 0.05 m", "v_s = 1 mm/s", "push_force", "flange_a", "gap"):
        assert name in text
    for path in ("models/paper/hydraulic_small_object.yaml", "models/effectors/hydraulic.yaml",
                 "models/effectors/bistable.yaml", "models/robots/compliant_robot.yaml"):
        assert "docs/modelling.md" in (ROOT / path).read_text(encoding="utf-8").splitlines()[0] + \
            (ROOT / path).read_text(encoding="utf-8").splitlines()[1]


def test_the_orifice_reading_of_c_is_the_models_orifice():
    # docs/modelling.md: C = (rho / 2) (A_p / A_o)^2 = 16875 kg/m^3 with the model's values
    model = cd.load(ROOT / "models" / "paper" / "hydraulic_small_object.yaml").compile()
    p = model.all_parameters(model.parameter_vector())
    A_p = math.pi * p["effector.R_p"] ** 2
    A_o = math.pi * p["effector.orifice.R_o"] ** 2
    C = p["effector.orifice.rho"] / (2 * p["effector.orifice.Cd"] ** 2) * (A_p / A_o) ** 2
    assert C == pytest.approx(16875.0, rel=1e-12)
    assert "(rho / 2) (A_p / A_o)^2 = 432 kg/m^3 x (20 / 8)^4 = 16875 kg/m^3" in DOC.read_text()


def test_the_contact_picture_states_the_libraries_sign():
    # d = (flange_a.s - flange_b.s) - gap, as the page says: the force 600 N quoted for a
    # gap of -10 mm is k d^1.5 with the paper's k_c
    text = DOC.read_text(encoding="utf-8")
    assert "d  = (flange_a.s - flange_b.s) - gap" in text
    from cedecouple.library import HuntCrossleyContact
    k = HuntCrossleyContact._parameters["k"].default
    assert k * 0.010 ** 1.5 == pytest.approx(600.0, rel=1e-12) and "600 N" in text
