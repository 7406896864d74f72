#!/usr/bin/env python
"""Regenerate the component reference of docs/yaml.md from the library.

Usage::

    python docs/gen_components.py          # rewrite the section between the markers
    python docs/gen_components.py --check  # exit 1 if the section is out of date

The section is the output of ``cedecouple components --markdown``
(:func:`cedecouple.core.registry.markdown`), so it cannot drift from the code: a test fails
when it does.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

BEGIN = "<!-- BEGIN GENERATED COMPONENT REFERENCE (python docs/gen_components.py) -->"
END = "<!-- END GENERATED COMPONENT REFERENCE -->"
DOC = Path(__file__).resolve().parent / "yaml.md"
# the library of this checkout, not whichever cedecouple is installed (a worktree's
# reference was generated from the main checkout's package)
sys.path.insert(0, str(DOC.parent.parent))


def generated() -> str:
    from cedecouple.core import registry
    return registry.markdown(heading="###")


def update(text: str) -> str:
    """``text`` with the generated section replaced by the current reference."""
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{DOC}: markers {BEGIN!r} / {END!r} not found")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return head + BEGIN + "\n\n" + generated() + "\n" + END + tail


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check; exit 1 if stale")
    parser.add_argument("--doc", default=str(DOC), help="the Markdown file (default docs/yaml.md)")
    args = parser.parse_args(argv)
    path = Path(args.doc)
    old = path.read_text(encoding="utf-8")
    new = update(old)
    if args.check:
        if new != old:
            print(f"{path}: the component reference is out of date; run python docs/gen_components.py",
                  file=sys.stderr)
            return 1
        return 0
    if new != old:
        path.write_text(new, encoding="utf-8")
        print(f"updated {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
