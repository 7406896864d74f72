"""Every kind of YAML error: the message starts with file:line:, names the key, and
suggests the closest valid name."""

import os
import re
import textwrap

import pytest

from cedecouple.core import registry
from cedecouple.core.component import Component, Parameter
from cedecouple.errors import ModelError
from cedecouple.core.ports import Flange
from cedecouple.io.yamlio import YamlError, load

BASE = """\
parameters:
  stiffness: 100 N/m
components:
  wall: {type: Fixed}
  spring: {type: Spring, c: stiffness}
  body: {type: Mass, m: 1 kg}
connections:
  - [wall.flange, spring.flange_a]
  - [spring.flange_b, body.flange_a]
"""


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text), encoding="utf-8")
    return path


def error(path) -> str:
    with pytest.raises(YamlError) as err:
        load(path)
    assert isinstance(err.value, ModelError) and isinstance(err.value, ValueError)
    return str(err.value)


def check(msg, path, line, key, *fragments, suggests=None):
    """The message starts with file:line: key:, holds the fragments, and (suggests) offers
    that name first."""
    assert msg.startswith(f"{os.path.normpath(str(path))}:{line}: {key}: "), msg
    for f in fragments:
        assert f in msg, f"{f!r} not in {msg!r}"
    if suggests:
        assert re.search(rf"Did you mean (one of )?'{re.escape(suggests)}'", msg), msg


def test_the_base_file_is_valid(tmp_path):
    load(write(tmp_path, "ok.yaml", BASE)).compile()


def test_unknown_component_type(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("type: Mass", "type: Mas"))
    check(error(p), p, 6, "components.body.type", "unknown component type 'Mas'",
          suggests="Mass")


def test_unknown_component_type_in_other_case(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("type: Spring", "type: spring"))
    check(error(p), p, 5, "components.spring.type", suggests="Spring")


def test_unknown_parameter(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("c: stiffness", "cc: stiffness"))
    check(error(p), p, 5, "components.spring.cc", "Spring has no parameter or option 'cc'",
          "Parameters: c, s_rel0", suggests="c")


def test_missing_type(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("{type: Mass, m: 1 kg}", "{m: 1 kg}"))
    check(error(p), p, 6, "components.body", "missing 'type'")


def test_wrong_dimension(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("m: 1 kg", "m: 8 mm"))
    check(error(p), p, 6, "components.body.m", "value '8 mm' has dimension m (length)",
          "expected kg (mass)")


def test_wrong_dimension_of_an_expression_of_parameters(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("m: 1 kg", "m: 2 * stiffness"))
    check(error(p), p, 6, "components.body.m", "value '2 * stiffness' has dimension",
          "expected kg (mass)")


def test_wrong_dimension_of_a_top_level_parameter(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("stiffness: 100 N/m",
                                               "stiffness: {value: 3 kg, unit: N/m}"))
    check(error(p), p, 2, "parameters.stiffness.value", "'3 kg' has dimension kg (mass)",
          "expected N/m")


def test_unknown_unit(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("m: 1 kg", "m: 1 kgg"))
    check(error(p), p, 6, "components.body.m", "unknown unit 'kgg'", suggests="kg")


def test_value_out_of_bounds(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("m: 1 kg", "m: -1 kg"))
    check(error(p), p, 6, "components.body.m", "must be positive")


def test_unknown_name_in_a_parameter_expression(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("c: stiffness", "c: 2*stifness"))
    check(error(p), p, 5, "components.spring.c", "unknown name 'stifness'",
          suggests="stiffness")


@pytest.fixture
def pusher():
    class TestPusher(Component):
        """Test component: pushes its flange with a force that has no default."""

        F = Parameter(None, unit="N", doc="push force")
        flange = Flange()

        def equations(self, x):
            return {"flange.f = -F": x.flange.f + x.F}

    registry.register(TestPusher)
    yield TestPusher
    registry.unregister("TestPusher")


def test_missing_required_parameter(tmp_path, pusher):
    p = write(tmp_path, "x.yaml", BASE + "  - [body.flange_b, push.flange]\n"
              .replace("", "") + "") if False else None
    text = BASE.replace("  body: {type: Mass, m: 1 kg}\n",
                        "  body: {type: Mass, m: 1 kg}\n  push: {type: TestPusher}\n")
    text += "  - [body.flange_b, push.flange]\n"
    p = write(tmp_path, "x.yaml", text)
    check(error(p), p, 7, "components.push", "missing required parameter 'F' [N] of TestPusher",
          "push force")
    # given by the including file: fine
    write(tmp_path, "top.yaml", """
        subsystems:
          inner: {file: x.yaml, parameters: {push.F: 2 N}}
        """)
    load(tmp_path / "top.yaml").compile()


def test_missing_top_level_parameter_value(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("stiffness: 100 N/m", "stiffness: {unit: N/m}"))
    check(error(p), p, 2, "parameters.stiffness", "parameter 'stiffness' has no value")


def test_duplicate_yaml_key(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("  body: {type: Mass, m: 1 kg}\n",
                                               "  body: {type: Mass, m: 1 kg}\n  spring: {type: Spring}\n"))
    check(error(p), p, 7, "components.spring", "duplicate key 'spring' (first given at line 5)")


def test_duplicate_key_inside_a_component(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("{type: Mass, m: 1 kg}", "{type: Mass, m: 1 kg, m: 2 kg}"))
    check(error(p), p, 6, "components.body.m", "duplicate key 'm'")


def test_duplicate_name_of_component_and_subsystem(tmp_path):
    write(tmp_path, "sub.yaml", "components:\n  body: {type: Mass}\nexpose: {f: body.flange_a}\n")
    p = write(tmp_path, "x.yaml", BASE + "subsystems:\n  body: {file: sub.yaml}\n")
    check(error(p), p, 11, "subsystems.body", "duplicate name 'body'", "(line 6)")


def test_cyclic_include(tmp_path):
    a = write(tmp_path, "a.yaml", "subsystems:\n  b: {file: b.yaml}\n")
    write(tmp_path, "b.yaml", "components:\n  m: {type: Mass}\nsubsystems:\n  a: {file: a.yaml}\n")
    msg = error(a)
    check(msg, tmp_path / "b.yaml", 4, "subsystems.a.file", "cyclic include: ")
    assert "a.yaml -> " in msg and "b.yaml -> " in msg and msg.endswith("a.yaml")


def test_a_cyclic_include_names_the_files_as_given(tmp_path, monkeypatch):
    # docs/yaml.md: "cyclic include: models/a.yaml -> models/b.yaml -> models/a.yaml"
    # (the chain named the including files by absolute path, the last one as given)
    (tmp_path / "models").mkdir()
    write(tmp_path / "models", "a.yaml", "subsystems:\n  b: {file: b.yaml}\n")
    write(tmp_path / "models", "b.yaml", "subsystems:\n  a: {file: a.yaml}\n")
    monkeypatch.chdir(tmp_path)
    assert error("models/a.yaml") == ("models/b.yaml:2: subsystems.a.file: cyclic include: "
                                      "models/a.yaml -> models/b.yaml -> models/a.yaml")


def test_a_file_including_itself(tmp_path):
    a = write(tmp_path, "a.yaml", "subsystems:\n  me: {file: ./a.yaml}\n")
    check(error(a), a, 2, "subsystems.me.file", "cyclic include")


def test_missing_included_file(tmp_path):
    write(tmp_path, "mount.yaml", "components:\n  m: {type: Mass}\n")
    p = write(tmp_path, "x.yaml", "subsystems:\n  m: {file: mounts.yaml}\n")
    check(error(p), p, 2, "subsystems.m.file", "mounts.yaml'. Did you mean",
          suggests="mount.yaml")


def test_connection_to_a_port_that_does_not_exist(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("[spring.flange_b, body.flange_a]",
                                               "[spring.flange_b, body.flange]"))
    check(error(p), p, 9, "connections[1]", "Mass 'body' has no port 'flange'. Did you mean",
          "'flange_a'", "'flange_b'")


def test_connection_to_a_component_that_does_not_exist(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("[spring.flange_b, body.flange_a]",
                                               "[spring.flange_b, bdy.flange_a]"))
    check(error(p), p, 9, "connections[1]", "no component 'bdy'", suggests="body")


def test_connection_to_a_port_a_subsystem_does_not_expose(tmp_path):
    write(tmp_path, "sub.yaml", "components:\n  m: {type: Mass}\nexpose: {base: m.flange_a}\n")
    p = write(tmp_path, "x.yaml", BASE + "  - [body.flange_b, sub.bas]\nsubsystems:\n"
              "  sub: {file: sub.yaml}\n")
    check(error(p), p, 10, "connections[2]", "subsystem 'sub' exposes no port 'bas'",
          suggests="base")


def test_bad_connection_item(tmp_path):
    p = write(tmp_path, "x.yaml", BASE + "  - spring.flange_b\n")
    check(error(p), p, 10, "connections[2]", "expected a list of two (or more) dotted port names")


def test_exposing_a_port_that_does_not_exist(tmp_path):
    p = write(tmp_path, "x.yaml", BASE + "expose:\n  tip: body.flange_c\n")
    check(error(p), p, 11, "expose.tip", "has no port 'flange_c'", "Did you mean")


def test_unknown_subsystem_parameter(tmp_path):
    write(tmp_path, "sub.yaml", "parameters:\n  k: 1 N/m\ncomponents:\n  s: {type: Spring, c: k}\n"
          "expose: {a: s.flange_a}\n")
    p = write(tmp_path, "x.yaml", "subsystems:\n  sub:\n    file: sub.yaml\n    parameters:\n"
              "      kk: 2 N/m\n      s.cc: 3\n")
    check(error(p), p, 5, "subsystems.sub.parameters.kk", "has no parameter 'kk'",
          suggests="k")
    p = write(tmp_path, "y.yaml", "subsystems:\n  sub:\n    file: sub.yaml\n    parameters:\n"
              "      s.cc: 3\n")
    check(error(p), p, 5, "subsystems.sub.parameters.s.cc", "has no parameter 's.cc'",
          suggests="s.c")


def test_wrong_dimension_of_a_subsystem_override(tmp_path):
    write(tmp_path, "sub.yaml", "parameters:\n  k: 1 N/m\ncomponents:\n  s: {type: Spring, c: k}\n")
    p = write(tmp_path, "x.yaml", "subsystems:\n  sub: {file: sub.yaml, parameters: {k: 2 N}}\n")
    check(error(p), p, 2, "subsystems.sub.parameters.k", "'2 N' has dimension", "expected N/m")


def test_an_error_inside_an_included_file_names_that_file(tmp_path):
    sub = write(tmp_path, "sub.yaml", "components:\n  m: {type: Mass, mm: 1}\n")
    p = write(tmp_path, "x.yaml", "subsystems:\n  sub: {file: sub.yaml}\n")
    check(error(p), sub, 2, "components.m.mm", suggests="m")


@pytest.mark.parametrize("tagged", [
    "!!python/object:os.system {}",
    "!!python/object/apply:os.system ['echo unsafe']",
    "!!python/name:os.system",
    "!!python/object/new:os.system [echo unsafe]",
    "!custom 3",
    "!!binary aGVsbG8=",
    "!!set {a, b}",
])
def test_tags_are_refused(tmp_path, tagged):
    text = BASE.replace("  body: {type: Mass, m: 1 kg}\n",
                        f"  body:\n    type: Mass\n    m: {tagged}\n")
    p = write(tmp_path, "x.yaml", text)
    msg = error(p)
    check(msg, p, 8, "components.body.m", "is not allowed: cedecouple reads plain YAML")
    assert "'!" in msg   # the tag is named


def test_a_tagged_mapping_at_the_top_is_refused(tmp_path):
    p = write(tmp_path, "x.yaml", "!!python/object/new:os.system [echo unsafe]\n")
    msg = error(p)
    assert msg.startswith(f"{os.path.normpath(str(p))}:1: ") and "'!!python/object/new:os.system'" in msg


def test_unknown_top_level_key(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("connections:", "conections:"))
    check(error(p), p, 7, "conections", "unknown key 'conections'", suggests="connections")


def test_yaml_syntax_error(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("{type: Mass, m: 1 kg}", "{type: Mass, m: 1 kg"))
    msg = error(p)
    assert msg.startswith(f"{os.path.normpath(str(p))}:7: YAML syntax error"), msg


def test_empty_file(tmp_path):
    p = write(tmp_path, "x.yaml", "# nothing\n")
    assert error(p).startswith(f"{os.path.normpath(str(p))}:1: the file is empty")


def test_missing_file(tmp_path):
    assert "no such file" in error(tmp_path / "none.yaml")


def test_the_file_itself_is_named_once_without_a_line(tmp_path):
    """Not 'x.yaml:0: no such file 'x.yaml'': the file loaded first has no line to point at."""
    shown = os.path.normpath(str(tmp_path / "none.yaml"))
    assert error(tmp_path / "none.yaml") == f"{shown}: no such file"
    assert error(tmp_path) == f"{os.path.normpath(str(tmp_path))}: is a folder, not a YAML system file"
    (tmp_path / "sub").mkdir()
    p = write(tmp_path, "x.yaml", "subsystems:\n  a: {file: sub}\n")
    check(error(p), p, 2, "subsystems.a.file", "is a folder")


def test_output_with_an_unknown_name(tmp_path):
    p = write(tmp_path, "x.yaml", BASE + "outputs:\n  f: -spring.flange_b.ff\n")
    check(error(p), p, 11, "outputs.f", "unknown name 'spring.flange_b.ff'",
          suggests="spring.flange_b.f")


def test_output_in_an_included_file(tmp_path):
    sub = write(tmp_path, "sub.yaml", BASE + "outputs:\n  x: 2 * body.ss\n")
    p = write(tmp_path, "x.yaml", "subsystems:\n  inner: {file: sub.yaml}\n")
    check(error(p), sub, 11, "outputs.x", "unknown name 'body.ss'", suggests="body.s")


@pytest.mark.parametrize("expr, fragment", [
    ("__import__('os').system('echo unsafe')", "not allowed"),
    ("spring.f +", "invalid expression"),
    ("spring.f[0]", "subscripts"),
])
def test_output_expressions_are_restricted(tmp_path, expr, fragment):
    p = write(tmp_path, "x.yaml", BASE + f'outputs:\n  f: "{expr}"\n')
    check(error(p), p, 11, "outputs.f", fragment)


def test_metric_of_unknown_kind(tmp_path):
    p = write(tmp_path, "x.yaml", BASE + "metrics:\n  peak:\n    maximum: body.v\n")
    check(error(p), p, 12, "metrics.peak", "unknown key 'maximum'", suggests="max")


def test_metric_of_an_unknown_name(tmp_path):
    p = write(tmp_path, "x.yaml", BASE + "metrics:\n  peak: {max: body.vv}\n")
    check(error(p), p, 11, "metrics.peak", "no variable or output 'body.vv'",
          suggests="body.v")


def test_metric_of_an_unknown_event(tmp_path):
    p = write(tmp_path, "x.yaml", BASE + "metrics:\n  t: {event: sensor.fired}\n")
    check(error(p), p, 11, "metrics.t", "no event 'sensor.fired'", "The model has no events")


ROBOT = """\
components:
  flange: {type: Mass, m: 5 kg}
  arm: {type: Spring, c: 100 N/m}
connections:
  - [arm.flange_b, flange.flange_a]
expose:
  base: arm.flange_a
  flange: flange.flange_b
"""
WITH_ROBOT = """\
subsystems:
  robot: {file: robot.yaml}
components:
  wall: {type: Fixed}
  body: {type: Mass, m: 1 kg}
  buffer: {type: Spring, c: 1 N/m}
connections:
  - [wall.flange, robot.base]
  - [robot.flange, buffer.flange_a]
  - [buffer.flange_b, body.flange_a]
"""


@pytest.mark.parametrize("section, written, wrong, right", [
    ("outputs:\n  f: -robot.flange.ff\n", "-robot.flange.ff", "robot.flange.ff", "robot.flange.f"),
    ("outputs:\n  f: -robot.flang.f\n", "-robot.flang.f", "robot.flang.f", "robot.flange.f"),
    ("metrics:\n  f: {max: robot.flange.ff}\n", None, "robot.flange.ff", "robot.flange.f"),
])
def test_a_wrong_name_through_an_exposed_port_is_named_as_written(tmp_path, section, written,
                                                                  wrong, right):
    """Not the inner 'robot.flange.flange_b.ff' the loader resolves the port to, and the
    name through the port suggested first ('robot.flange.f', not the mass's
    'robot.flange.v')."""
    write(tmp_path, "robot.yaml", ROBOT)
    p = write(tmp_path, "x.yaml", WITH_ROBOT + section)
    kind = section.split(":")[0]
    msg = error(p)
    check(msg, p, 12, f"{kind}.f", (f"in '{written}': unknown name '{wrong}'" if written
                                   else f"no variable or output '{wrong}'"), suggests=right)
    assert "flange_b" not in msg


def test_unknown_simulation_setting(tmp_path):
    p = write(tmp_path, "x.yaml", BASE + "simulation: {t_end: 1 s, rtoll: 1e-6}\n")
    check(error(p), p, 10, "simulation.rtoll", "unknown key 'rtoll'", suggests="rtol")


def test_bad_simulation_values(tmp_path):
    p = write(tmp_path, "x.yaml", BASE + "simulation: {t_end: 1 m}\n")
    check(error(p), p, 10, "simulation.t_end", "expected s (time)")
    p = write(tmp_path, "y.yaml", BASE + "simulation: {t_end: 1, dt: 1 ms, n_out: 5}\n")
    check(error(p), p, 10, "simulation", "either dt or n_out")


def test_bad_option_expression(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace(
        "  wall: {type: Fixed}", "  wall: {type: Position, function: {expression: amp * time}}"))
    check(error(p), p, 4, "components.wall.function", "unknown name 'amp'",
          "'time', numbers and the top-level parameters: stiffness")


def test_bad_names(tmp_path):
    p = write(tmp_path, "x.yaml", BASE.replace("  body:", "  2body:").replace("body.", "2body."))
    check(error(p), p, 6, "components.2body", "must be a Python-style identifier")


def test_an_unconnected_required_port_is_reported_at_its_component(tmp_path):
    p = write(tmp_path, "x.yaml", BASE + "  - [body.flange_b, sense.flange_a]\n"
              .replace("", "") + "")
    text = BASE.replace("  body: {type: Mass, m: 1 kg}\n",
                        "  body: {type: Mass, m: 1 kg}\n  sensor: {type: ThresholdSensor}\n")
    p = write(tmp_path, "x.yaml", text)
    check(error(p), p, 7, "components.sensor", "is not connected")


def test_nested_aliases_do_not_blow_up(tmp_path):
    """A 'billion laughs' document (10^12 leaves if expanded): aliases are shared, never
    expanded, so it loads at once."""
    laughs = ["  - &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, 13):
        laughs.append(f"  - &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    text = BASE.replace("  wall: {type: Fixed}",
                        "  wall:\n    type: Fixed\n    doc:\n" + "\n".join("  " + x for x in laughs)
                        + "\n  stop: {type: KelvinVoigtStop, continuous: *a12}")
    p = write(tmp_path, "x.yaml", text)
    check(error(p), p, 19, "components.stop.continuous", "value too large: its aliases expand to")
    small = write(tmp_path, "y.yaml", text.replace("*a12", "*a1"))   # 111 items: read,
    check(error(small), small, 20, "components.stop", "must be True or False")  # then judged


@pytest.mark.parametrize("name, ports", [("robot", "flange, trigger"), ("mount", "base, top")])
def test_a_subsystem_file_on_its_own_says_it_exposes_ports(name, ports):
    """robot.yaml leaves its trigger input open, mount.yaml both flanges of its spring: the
    error says so, and that the file exposes them for a system that includes it."""
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / f"models/examples/{name}.yaml"
    with pytest.raises(ModelError, match=rf"system '{name}' exposes {ports}: a system with "
                                         r"exposed ports is usually a subsystem of another"):
        load(path).compile()


@pytest.mark.parametrize("section, line, key, words", [
    ('initial:\n  steady: [nobody]\n', 12, "initial.steady", "initial steady 'nobody'"),
    ('initial:\n  free: [body.s]\n  equations: ["body.s = 2 kg"]\n', 13, "initial.equations",
     "initial equation 'body.s = 2 kg'"),
    ('initial:\n  free: [body.a]\n  equations: ["body.a = 0"]\n', 12, "initial.free",
     "initial free 'body.a' is not a state"),
    ('initial:\n  steady: [body]\n  guess: {body.x: 1 m}\n', 13, "initial.guess",
     "initial guess 'body.x' is not a released state or an algebraic variable"),
])
def test_an_initial_entry_error_is_at_its_line_in_the_initial_section(tmp_path, section, line, key, words):
    """Used to point at line 1, or at the component the entry names (components.body)."""
    from cedecouple.cli.common import compile_system
    path = write(tmp_path, "m.yaml", BASE + "simulation: {t_end: 1 s}\n" + section)
    with pytest.raises(YamlError) as err:
        compile_system(load(path))
    assert (err.value.line, err.value.key) == (line, key) and words in str(err.value), str(err.value)


def test_an_initial_entry_of_a_subsystem_is_at_its_own_file(tmp_path):
    write(tmp_path, "sub.yaml", BASE + "initial:\n  free: [body.a]\n  equations: ['body.a = 0']\n")
    top = write(tmp_path, "top.yaml", "components:\n  w: {type: Fixed}\nsubsystems:\n  inner: {file: sub.yaml}\n")
    from cedecouple.cli.common import compile_system
    with pytest.raises(YamlError) as err:
        compile_system(load(top))
    assert (os.path.basename(err.value.file), err.value.line, err.value.key) == ("sub.yaml", 11, "initial.free")
