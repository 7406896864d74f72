"""docs/yaml.md cannot drift: its component reference is generated, its worked example is
the example file, and it documents every key the loader accepts."""

import importlib.util
import re
from pathlib import Path

import numpy as np

from cedecouple.core import registry
from cedecouple.analysis.metrics import KINDS
from cedecouple.io.yamlio import SIMULATION_KEYS, TOP_KEYS

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "yaml.md"


def gen_module():
    spec = importlib.util.spec_from_file_location("gen_components", ROOT / "docs" / "gen_components.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_component_reference_is_up_to_date():
    gen = gen_module()
    text = DOC.read_text(encoding="utf-8")
    assert gen.update(text) == text, ("docs/yaml.md is out of date with the library: "
                                      "run python docs/gen_components.py")
    for name in registry.component_types():
        assert f"\n### {name}\n" in text


def test_the_worked_example_is_the_example_file():
    text = DOC.read_text(encoding="utf-8")
    blocks = re.findall(r"```yaml\n(.*?)```", text, re.S)
    shown = {re.match(r"name: (\w+)", b).group(1): b for b in blocks if b.startswith("name: ")}
    assert {"robot", "robot_pushes_mass"} <= set(shown)
    for name, block in shown.items():
        source = (ROOT / "models" / "examples" / f"{name}.yaml").read_text(encoding="utf-8")
        body = "".join(line for line in source.splitlines(keepends=True)
                       if not line.startswith("#"))
        assert block == body, f"docs/yaml.md shows an outdated models/examples/{name}.yaml"


def test_every_key_is_documented():
    text = DOC.read_text(encoding="utf-8")
    for key in list(TOP_KEYS) + list(SIMULATION_KEYS) + list(KINDS) + ["window", "after", "of"]:
        assert f"`{key}`" in text or f"{key}:" in text, key


def test_the_snippets_of_the_format_description_load():
    """Each YAML fragment of docs/yaml.md is valid on its own (names not checked)."""
    from cedecouple.io.yamlio import loads
    text = DOC.read_text(encoding="utf-8")
    blocks = re.findall(r"```yaml\n(.*?)```", text, re.S)
    tried = 0
    for block in blocks:
        if block.startswith(("name: ", "connections:")) or "file:" in block:
            continue  # whole files (tested above) and fragments naming absent components
        loads(block, filename="snippet.yaml", check=False)
        tried += 1
    assert tried >= 5


def test_the_python_counterpart_builds_the_example_file():
    """'The same in Python' builds models/examples/oscillator.yaml: the same parameters,
    outputs, units and metrics, the same run."""
    import cedecouple as cd
    text = DOC.read_text(encoding="utf-8")
    section = text.split("## The same in Python", 1)[1]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    scope: dict = {}
    exec(compile(code, "docs/yaml.md", "exec"), scope)
    model = scope["model"]
    ref = cd.load(ROOT / "models" / "examples" / "oscillator.yaml").compile()
    assert model.name == ref.name and dict(model.units) == dict(ref.units)
    assert model.parameter_names == ref.parameter_names
    assert np.array_equal(model.parameter_vector(), ref.parameter_vector())
    assert model.simulation_defaults == ref.simulation_defaults
    assert scope["result"].metrics == ref.simulate().metrics
    for line in section.split("\n## ", 1)[0].splitlines():  # every Python call named exists
        for call in re.findall(r"`s\.(\w+)\(", line):
            assert hasattr(cd.System, call), call


def test_every_code_fence_of_the_docs_stands_on_its_own_line():
    """A closing fence followed by text (docs/yaml.md had '``` An option set through ...')
    is no fence: the code block ran on into the prose below it, down to the next fence."""
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for number, line in enumerate(doc.read_text(encoding="utf-8").splitlines(), 1):
            if line.lstrip().startswith("```"):
                assert re.fullmatch(r"\s*```[\w+-]*\s*", line), f"{doc.name}:{number}: {line[:60]}"
        fences = sum(line.lstrip().startswith("```") for line in doc.read_text(encoding="utf-8").splitlines())
        assert fences % 2 == 0, f"{doc.name}: an unclosed code block"
