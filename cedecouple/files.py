"""Writing result files safely: the one helper every writer uses (CSV, JSON, plots,
sweep rows).

- :func:`atomic_path` / :func:`atomic_write`: the content goes to a temporary file with
  a unique name in the target's folder, renamed over the target only once complete, so
  two runs writing the same file never collide, a failed write leaves neither a
  half-written file nor a temporary behind, and an earlier file survives a failure.
- A symbolic link is written through (its target is replaced, the link stays); a
  character device such as ``/dev/null`` is written directly; a directory, a FIFO, a
  socket or a block device is refused.
- :func:`open_output` opens a file to write or append in place (a sweep's rows, written
  as they finish), with the same checks.
- :func:`metadata_path`: the sidecar of a CSV (``run.csv`` -> ``run.csv-metadata.json``,
  the W3C CSV-on-the-Web name), the same for results and sweeps.
- Every error is an :class:`~cedecouple.errors.OutputFileError` whose message starts with
  the file's name (``out.csv: cannot write: No space left on device``).
"""

from __future__ import annotations

import collections
import contextlib
import os
import stat
import tempfile
from pathlib import Path
from typing import IO, Iterator

from .errors import FileNameError, OutputFileError

__all__ = ["file_path", "atomic_path", "atomic_write", "open_output", "check_output", "metadata_path", "written",
           "written_count"]

_UMASK = os.umask(0o022)
os.umask(_UMASK)

#: the newest files completed by atomic_path, in order (see written()): at most this many
#: (a notebook's thousands of sweeps each add their CSV's sidecar)
MAX_WRITTEN = 1000
_written: collections.deque[str] = collections.deque(maxlen=MAX_WRITTEN)
_n_written = 0  # how many were ever recorded (written_count())


def _record(shown: str) -> None:
    """Add a completed file to :func:`written`; a file rewritten straight after itself (an
    optimisation's checkpoint, every iteration) once."""
    global _n_written
    if not _written or _written[-1] != shown:
        _written.append(shown)
        _n_written += 1


def written_count() -> int:
    """How many files :func:`written` has recorded so far: a mark for ``written(since)``."""
    return _n_written


def written(since: int = 0) -> list[str]:
    """The files this process has completed with :func:`atomic_path` (and so
    :func:`atomic_write`), in order, as they were named (the newest MAX_WRITTEN); with
    ``since`` (a :func:`written_count`), those completed after it: the command line lists
    those of an interrupted command."""
    return list(_written)[max(0, len(_written) - (_n_written - since)):]


def file_path(path, what: str = "the file") -> Path:
    """``path`` (text, bytes or an os.PathLike) as a Path; anything else (a number, None)
    or an empty text (which Path reads as the current folder) a
    :class:`~cedecouple.errors.FileNameError` naming ``what`` and what it got, instead of
    a TypeError from deep inside (``os.stat(3)`` would even read file descriptor 3)."""
    if not isinstance(path, (str, bytes, os.PathLike)):
        raise FileNameError(f"{what} must be a file name (text or a pathlib.Path), got "
                            f"{type(path).__name__} {path!r:.60}")
    if os.fsdecode(path) == "":  # Path("") is the current folder
        raise FileNameError(f"{what} must be a file name, got an empty text ''")
    return Path(os.fsdecode(path))


def check_output(path) -> tuple[Path, bool]:
    """(the real file to write, True if it is a character device written directly).

    Follows symbolic links; refuses a directory, FIFO, socket or block device, and a
    folder that does not exist."""
    file_path(path, "the output file")
    shown = str(path)
    if shown == "-":
        raise OutputFileError("-: '-' (standard output) is not a file this output can be written "
                              "to; give a file name (./- for a file named '-')")
    real = Path(os.path.realpath(path))
    try:  # path, not real: /dev/stdout on a pipe resolves to no file ('/proc/N/fd/pipe:[M]')
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        mode = None
    except OSError as err:
        raise OutputFileError(f"{shown}: cannot write: {err.strerror or err}") from None
    if mode is not None and not stat.S_ISREG(mode):
        if stat.S_ISCHR(mode):
            return real, True
        kind = ("a directory" if stat.S_ISDIR(mode) else "a FIFO" if stat.S_ISFIFO(mode)
                else "a socket" if stat.S_ISSOCK(mode) else "a special file")
        raise OutputFileError(f"{shown}: is {kind}, not a regular file; give a file name")
    if not real.parent.is_dir():
        raise OutputFileError(f"{shown}: cannot write: the folder '{real.parent}' does not exist")
    return real, False


@contextlib.contextmanager
def atomic_path(path) -> Iterator[str]:
    """A temporary file name to write, renamed over ``path`` when the block ends without
    an error (removed otherwise); a character device's own name is given instead."""
    shown = str(path)
    real, direct = check_output(path)
    if direct:
        try:
            yield str(real)
        except OutputFileError:
            raise
        except OSError as err:
            raise OutputFileError(f"{shown}: cannot write: {err.strerror or err}") from None
        _record(shown)
        return
    try:
        fd, tmp = tempfile.mkstemp(dir=real.parent, prefix=f".{real.name}.", suffix=".tmp")
        os.close(fd)
    except OSError as err:
        raise OutputFileError(f"{shown}: cannot write in '{real.parent}': "
                              f"{err.strerror or err}") from None
    try:
        yield tmp
        keep = os.stat(real).st_mode & 0o7777 if real.exists() else 0o666 & ~_UMASK
        os.chmod(tmp, keep)
        os.replace(tmp, real)
        _record(shown)
    except OutputFileError:
        _remove(tmp)
        raise
    except OSError as err:
        _remove(tmp)
        raise OutputFileError(f"{shown}: cannot write: {err.strerror or err}") from None
    except BaseException:
        _remove(tmp)
        raise


@contextlib.contextmanager
def atomic_write(path, mode: str = "w", encoding: str | None = "utf-8",
                 newline: str | None = None) -> Iterator[IO]:
    """An open file (text, or binary with ``mode="wb"``) that replaces ``path`` once the
    block ends without an error; see :func:`atomic_path`."""
    shown = str(path)
    binary = "b" in mode
    with atomic_path(path) as tmp:
        try:
            with open(tmp, mode, encoding=None if binary else encoding,
                      newline=None if binary else newline) as fh:
                yield fh
        except OutputFileError:
            raise
        except OSError as err:
            raise OutputFileError(f"{shown}: cannot write: {err.strerror or err}") from None


def open_output(path, mode: str = "w", encoding: str = "utf-8", newline: str | None = "") -> IO:
    """``path`` opened in place to write (``"w"``) or append (``"a"``), checked as by
    :func:`check_output`; a write error later names the file too (see :class:`_Named`)."""
    shown = str(path)
    real, _ = check_output(path)
    try:
        return _Named(open(real, mode, encoding=encoding, newline=newline), shown)
    except OSError as err:
        raise OutputFileError(f"{shown}: cannot open: {err.strerror or err}") from None


class _Named:
    """A text file whose write, flush and close errors name the file."""

    def __init__(self, fh, shown: str):
        self._fh, self.name = fh, shown

    def _call(self, method, *args):
        try:
            return getattr(self._fh, method)(*args)
        except OSError as err:
            raise OutputFileError(f"{self.name}: cannot write: {err.strerror or err}") from None

    def write(self, text):
        return self._call("write", text)

    def flush(self):
        return self._call("flush")

    def close(self):
        return self._call("close")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _remove(tmp: str) -> None:
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def metadata_path(csv_path) -> Path:
    """The sidecar of a CSV file, results or sweep: ``run.csv`` -> ``run.csv-metadata.json``."""
    csv_path = file_path(csv_path)
    return csv_path.with_name(csv_path.name + "-metadata.json")
