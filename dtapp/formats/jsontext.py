"""Strict JSON text in and readable, deterministic JSON text out.

Reading keeps what the format checker needs to name the offending value: NaN / Infinity
literals become :class:`NonFinite` markers instead of floats, and objects remember keys that
were given twice. Writing puts every list of scalars on one line (a waypoint, a box) and
keeps full double precision (``repr`` of a float round-trips exactly).
"""

from __future__ import annotations

import json
import math
from json.encoder import encode_basestring_ascii
from typing import Any


class NonFinite:
    """A ``NaN`` / ``Infinity`` / ``-Infinity`` literal, which JSON does not allow."""

    def __init__(self, literal: str) -> None:
        self.literal = literal

    def __repr__(self) -> str:
        return self.literal


class JsonObject(dict[str, Any]):
    """A JSON object that remembers the keys that occurred more than once."""

    duplicates: tuple[str, ...] = ()


def _object_pairs(pairs: list[tuple[str, Any]]) -> JsonObject:
    obj = JsonObject()
    dupes: list[str] = []
    for key, value in pairs:
        if key in obj:
            dupes.append(key)
        obj[key] = value
    if dupes:
        obj.duplicates = tuple(dupes)
    return obj


def _number(text: str) -> float | NonFinite:
    value = float(text)
    return value if math.isfinite(value) else NonFinite(text)


class JsonSyntaxError(ValueError):
    """Text that is not JSON; the message starts with ``line L column C``."""


def loads(text: str) -> Any:
    """Parse JSON text strictly (see the module docstring)."""
    try:
        return json.loads(
            text,
            object_pairs_hook=_object_pairs,
            parse_constant=NonFinite,
            parse_float=_number,
        )
    except json.JSONDecodeError as err:
        where = f"line {err.lineno} column {err.colno}"
        raise JsonSyntaxError(f"{where}: not valid JSON: {err.msg}") from None
    except RecursionError:
        raise JsonSyntaxError("line 1 column 1: not valid JSON: nested too deeply") from None
    except ValueError as err:  # e.g. an integer literal beyond Python's digit limit
        raise JsonSyntaxError(f"line 1 column 1: not valid JSON: {err}") from None


def _is_scalar(value: Any) -> bool:
    return value is None or isinstance(value, str | int | float | bool)


def dumps(value: Any, level: int = 0) -> str:
    """Deterministic, readable JSON text ending in a newline (``level``: as nested that deep
    in a larger document, for writers that stream one)."""
    out: list[str] = []
    _dump(value, level, out)
    out.append("\n")
    return "".join(out)


def _dump(value: Any, level: int, out: list[str]) -> None:
    pad = "  " * (level + 1)
    if isinstance(value, dict):
        if not value:
            out.append("{}")
            return
        out.append("{\n")
        items = list(value.items())
        for k, (key, item) in enumerate(items):
            out.append(pad + json.dumps(key) + ": ")
            _dump(item, level + 1, out)
            out.append(",\n" if k + 1 < len(items) else "\n")
        out.append("  " * level + "}")
    elif isinstance(value, list | tuple):
        if all(_is_scalar(v) for v in value):
            out.append("[" + ", ".join(_scalar(v) for v in value) + "]")
            return
        out.append("[\n")
        for k, item in enumerate(value):
            out.append(pad)
            _dump(item, level + 1, out)
            out.append(",\n" if k + 1 < len(value) else "\n")
        out.append("  " * level + "]")
    else:
        out.append(_scalar(value))


def _scalar(value: Any) -> str:
    """``json.dumps(value)``, without its per-call set-up for the common scalars (a plan holds
    tens of thousands of numbers)."""
    if value is None:
        return "null"
    if value is True or value is False:
        return "true" if value else "false"
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"refusing to write a non-finite number: {value!r}")
        return float.__repr__(value)
    if isinstance(value, int):
        return int.__repr__(value)
    if isinstance(value, str):
        return encode_basestring_ascii(value)
    return json.dumps(value)


def dumps_line(value: Any) -> str:
    """Deterministic JSON on one line (JSON Lines; full double precision), no newline."""
    return json.dumps(value, allow_nan=False)
