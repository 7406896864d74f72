"""The usage lines in cedecouple.cli.analysis's docstring name only options that the
commands accept (``optimize`` once listed a ``--plot`` it does not have)."""

import re

import pytest

import cedecouple.cli.analysis as analysis
from cedecouple.cli.main import build_parser


def usage_blocks() -> dict[str, str]:
    """command -> its usage text in the module docstring (continuation lines joined)."""
    blocks, current = {}, None
    for line in analysis.__doc__.splitlines():
        m = re.match(r"\s+cedecouple (\w+) ", line)
        if m:
            current = m.group(1)
            blocks[current] = line
        elif current and line.startswith(" " * 20):
            blocks[current] += line
        else:
            current = None
    return blocks


def parser_options(command: str) -> set[str]:
    sub = next(a for a in build_parser()._actions if hasattr(a, "choices") and a.choices)
    return {o for action in sub.choices[command]._actions for o in action.option_strings}


@pytest.mark.parametrize("command", ["sensitivity", "sweep", "optimize"])
def test_docstring_usage_names_existing_options(command):
    text = usage_blocks()[command]
    named = set(re.findall(r"(?<![\w-])(--?[a-z][\w-]*)", text))
    assert named, text
    assert named <= parser_options(command), named - parser_options(command)
