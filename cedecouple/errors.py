"""Project exception classes.

Every class subclasses a built-in exception, so ``except ValueError`` still catches a
bad model or parameter, and every message names the offender (a dotted component,
port, variable or parameter name) and, where possible, the fix.
"""

from __future__ import annotations

import difflib
import os
import sys
import warnings

__all__ = [
    "CedecoupleError",
    "ModelError",
    "PortConnectionError",
    "WellPosednessError",
    "StructuralSingularityError",
    "InitializationError",
    "ParameterError",
    "SimulationError",
    "UnknownNameError",
    "ExportError",
    "ParameterWarning",
    "StartWarning",
    "ExportWarning",
    "MetricWarning",
    "OutputWarning",
    "OutputFileError",
    "FileNameError",
    "ArgumentError",
    "ResultFileError",
    "Interrupted",
    "suggest",
    "warn",
]


class CedecoupleError(Exception):
    """Base class of every error raised by cedecouple."""


class ModelError(CedecoupleError, ValueError):
    """A component or system is described wrongly (unknown name, duplicate, bad type)."""


class PortConnectionError(ModelError):
    """A connection is invalid: unknown port, mismatched domains, or a port connected twice."""


class WellPosednessError(ModelError):
    """The flattened system does not have as many independent equations as unknowns."""


class StructuralSingularityError(WellPosednessError):
    """A subset of equations cannot determine its unknowns, whatever the parameter values."""


class InitializationError(WellPosednessError):
    """The declared initialization is over- or under-specified (names the states and the
    equations), refers to an unknown name, or Newton's method finds no consistent start."""


class ParameterError(CedecoupleError, ValueError):
    """A parameter value is missing, unknown, out of its bounds or of the wrong kind."""


class SimulationError(CedecoupleError, RuntimeError):
    """The integrator failed; the message gives the time reached and the likely cause."""


class UnknownNameError(CedecoupleError, KeyError):
    """A result, a metric or a plot asked for a name the model does not have."""

    def __str__(self):  # KeyError would print the message in quotes
        return str(self.args[0]) if self.args else ""


class OutputFileError(CedecoupleError, OSError):
    """A result file cannot be written; the message starts with the file's name."""


class FileNameError(CedecoupleError, TypeError):
    """A file was asked for with something that is not a file name (a number, None, a
    list); the message names the argument and what it got."""


class ArgumentError(CedecoupleError, TypeError):
    """A class or function was called with arguments of the wrong form (a component's
    parameter given by position, ``Mass(1)``); the message names it and what it takes."""


class ResultFileError(CedecoupleError, ValueError):
    """A saved result cannot be read back (a malformed table, metadata that is not what
    :meth:`~cedecouple.simulate.result.Result.to_csv` writes, a file that is not an
    optimisation result or not a sweep's CSV); the message starts with the file's name and
    says what it lacks."""


class ExportError(CedecoupleError, RuntimeError):
    """A model cannot be exported (an FMU): what is not supported, or the C compiler
    that is missing or failed."""


class ParameterWarning(UserWarning):
    """A parameter value is allowed but outside the range its declaration calls typical."""


class StartWarning(UserWarning):
    """A run starts in a state that is allowed but probably not meant (bodies inside each other)."""


class ExportWarning(UserWarning):
    """A model is exported, but the export is probably not what was meant (a subsystem
    whose exposed ports nothing connects)."""


class MetricWarning(UserWarning):
    """A metric is taken over less than it asks for: its window reaches past the run (t_end)
    and is clipped to it."""


class OutputWarning(UserWarning):
    """A run's output is inf or NaN on some samples (a division by zero, a root of a
    negative number): allowed, since no equation depends on an output, but probably not meant."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C stopped a command; the message says what was kept and how to resume.

    A KeyboardInterrupt (not an Exception), so that no ``except Exception`` swallows it."""


def suggest(name: str, candidates) -> str:
    """Return ``" Did you mean 'x'?"`` for the closest candidate, or an empty string."""
    if not isinstance(name, str):  # a number or None where a name belongs: nothing is close
        return ""
    close = difflib.get_close_matches(name, [str(c) for c in candidates], n=3, cutoff=0.6)
    if not close:
        return ""
    if len(close) == 1:
        return f" Did you mean '{close[0]}'?"
    return " Did you mean one of " + ", ".join(f"'{c}'" for c in close) + "?"


_PACKAGE = os.path.dirname(os.path.abspath(__file__)) + os.sep


def warn(message: str, category: type[Warning]) -> None:
    """``warnings.warn`` at the first caller outside the cedecouple package: a warning of a
    run points at the user's line however deep in the library it is found (a simulation
    under ``sensitivities``, a sweep, ``inputs=``)."""
    frame, level = sys._getframe(0), 1
    while frame is not None and os.path.abspath(frame.f_code.co_filename).startswith(_PACKAGE):
        frame, level = frame.f_back, level + 1
    warnings.warn(message, category, stacklevel=level)
