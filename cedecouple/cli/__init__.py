"""The ``cedecouple`` command line: :func:`main` (see :mod:`cedecouple.cli.main`)."""

import sys

__all__ = ["main"]


def _entry(argv=None) -> int:
    """The console entry point: :func:`cedecouple.cli.main.main`, imported here so that a
    Ctrl-C while the libraries load also ends with status 130 and no traceback."""
    try:
        from .main import main as run
    except KeyboardInterrupt:
        print("cedecouple: interrupted", file=sys.stderr)
        return 130
    globals()["main"] = _entry  # importing the submodule rebinds the name to it
    return run(argv)


main = _entry
