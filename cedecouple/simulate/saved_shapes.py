"""The shapes of saved results, checked when a file is read back: a JSON entry of another
kind than the writer's (a unit that is a list, a design that is a number, an iteration
without its objective) is a :class:`~cedecouple.errors.ResultFileError` naming the file
and the entry, not an AttributeError or a KeyError when the result is printed or
plotted. A shape is one of the names below (``NUMBER``: a number, NaN and the
infinities included, after :func:`~cedecouple.simulate.result.saved_numbers`), or made
of them by :func:`mapping`, :func:`listing`, :func:`pair`, :func:`record` and
:func:`nullable`.

>>> check_shape({"a": [1.0, 2.0]}, mapping(pair(NUMBER)), "bounds", "o.json")
>>> check_shape({"a": [1.0]}, mapping(pair(NUMBER)), "bounds", "o.json")
Traceback (most recent call last):
...
cedecouple.errors.ResultFileError: o.json: entry 'bounds.a' must be a list of two numbers, got [1.0]
"""

from __future__ import annotations

from ..errors import ResultFileError

__all__ = ["NUMBER", "TEXT", "FLAG", "COUNT", "mapping", "listing", "pair", "record", "nullable",
           "check_shape", "table_fault"]

NUMBER, TEXT, FLAG, COUNT = "a number", "text", "true or false", "a whole number"


def mapping(of):
    """A JSON object: text -> ``of``."""
    return ("mapping", of)


def listing(of):
    """A JSON list of ``of``."""
    return ("list", of)


def pair(of):
    """A list of exactly two ``of`` (a design variable's bounds)."""
    return ("pair", of)


def record(required: dict, optional: dict | None = None):
    """A JSON object with the ``required`` keys (key -> shape) and maybe the ``optional``
    ones; other keys are let through."""
    return ("record", required, optional or {})


def nullable(of):
    """``of`` or null."""
    return ("nullable", of)


def describe(shape) -> str:
    """What a shape is, for a message: 'a mapping of names to numbers'."""
    if isinstance(shape, str):
        return shape
    kind = shape[0]
    if kind == "mapping":
        return f"a mapping of names to {_plural(shape[1])}"
    if kind == "list":
        return f"a list of {_plural(shape[1])}"
    if kind == "pair":
        return f"a list of two {_plural(shape[1])}"
    if kind == "nullable":
        return f"{describe(shape[1])} or null"
    return "a mapping" + (" with " + ", ".join(f"'{k}'" for k in shape[1]) if shape[1] else "")


def _plural(shape) -> str:
    if isinstance(shape, str):
        return {NUMBER: "numbers", TEXT: "texts", FLAG: "true or false values",
                COUNT: "whole numbers"}[shape]
    if shape[0] == "nullable":
        return f"{_plural(shape[1])} or nulls"
    first, _, rest = describe(shape).removeprefix("a ").partition(" ")
    return f"{first}s {rest}"


def _fits(value, shape) -> bool:
    if shape == NUMBER:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if shape == COUNT:
        return isinstance(value, int) and not isinstance(value, bool)
    if shape == TEXT:
        return isinstance(value, str)
    if shape == FLAG:
        return isinstance(value, bool)
    kind = shape[0]
    if kind in ("mapping", "record"):
        return isinstance(value, dict)
    if kind == "pair":
        return isinstance(value, list) and len(value) == 2
    return isinstance(value, list)


def _inner(where: str, key) -> str:
    return f"{where}.{key}" if where else str(key)


def check_shape(value, shape, where: str, path) -> None:
    """A :class:`ResultFileError` naming ``path`` and the entry ``where`` (dotted, with
    list indices; "" for the whole file) where ``value`` is not of ``shape``."""
    if isinstance(shape, tuple) and shape[0] == "nullable":
        if value is not None:
            check_shape(value, shape[1], where, path)
        return
    if not _fits(value, shape):
        shown = repr(value)
        shown = shown if len(shown) <= 60 else shown[:57] + "..."
        what = f"entry '{where}'" if where else "the file"
        raise ResultFileError(f"{path}: {what} must be {describe(shape)}, got {shown}")
    if isinstance(shape, str):
        return
    kind = shape[0]
    if kind == "mapping":
        for k, v in value.items():
            check_shape(v, shape[1], _inner(where, k), path)
    elif kind in ("list", "pair"):
        for i, v in enumerate(value):
            check_shape(v, shape[1], f"{where}[{i}]", path)
    else:
        for k, sub in shape[1].items():
            if k not in value:
                what = f"entry '{where}'" if where else "the file"
                raise ResultFileError(f"{path}: {what} has no '{k}' ({describe(sub)})")
            check_shape(value[k], sub, _inner(where, k), path)
        for k, sub in shape[2].items():
            if k in value:
                check_shape(value[k], sub, _inner(where, k), path)


def table_fault(path, magic: str) -> str:
    """Why the result CSV at ``path`` is not a table of numbers under its header of column
    names (line 1, or line 2 after a first line of metadata starting with ``magic``, the
    earlier format), naming the first line that is not: of another number of values than
    the header's, a value that is not a number, bytes that are not UTF-8. Blank and ``#``
    lines are skipped, as numpy's reader skips them."""
    names = None
    with open(path, "rb") as fh:
        for number, raw in enumerate(fh, 1):
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as err:
                return f"line {number} is not UTF-8 text (byte {raw[err.start]:#04x})"
            if names is None:
                if not (number == 1 and line.startswith(magic)):
                    names = [h.strip().strip('"') for h in line.strip().split(",")]
                continue
            row = line.split("#")[0].rstrip("\r\n")
            values = row.split(",")
            if row and len(values) != len(names):
                return (f"line {number} holds {len(values)} value{'s' * (len(values) > 1)}, but the "
                        f"header names {len(names)} columns")
            for column, value in enumerate(values if row else ()):
                if not _is_number(value):
                    return (f"line {number}, column {column + 1} ('{names[column][:40]}'): "
                            f"'{value.strip()[:20]}' is not a number")
    return "its rows do not read as numbers"


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return "_" not in text
