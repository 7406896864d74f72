"""The ``cedecouple`` command line: :func:`main` (see :mod:`cedecouple.cli.main`)."""

from .main import main

__all__ = ["main"]
