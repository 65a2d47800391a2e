"""Typed access to parsed JSON that names the JSON path of whatever is wrong.

Every getter either returns a value of the asked-for type or raises the given error class
with a message ``<path>: <what is wrong>``, e.g. ``uavs[12].speed: must be > 0, got -1``.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable
from typing import Any

from dtapp.formats.jsontext import JsonObject, NonFinite

ROOT = "$"


_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")


def join(path: str, key: str | int) -> str:
    """JSON path of ``key`` under ``path`` (``uavs[3].hub``; odd keys quoted: ``a["x y"]``)."""
    base = "" if path == ROOT else path
    if isinstance(key, int):
        return f"{base}[{key}]"
    if not _PLAIN_KEY.fullmatch(key):
        return f"{base}[{json.dumps(key)}]"
    return key if path == ROOT else f"{path}.{key}"


INT_LIMIT = 2**62
"""Largest magnitude accepted for a JSON integer (voxel indices, counts): fits int64 math."""


def number_text(value: float) -> str:
    """A bound or value for a message: ``0`` for 0.0, full precision otherwise."""
    value = float(value)
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


def describe(value: Any) -> str:
    """Short rendering of an offending value for an error message."""
    if isinstance(value, NonFinite):
        return value.literal
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, dict):
        return "an object"
    if isinstance(value, list):
        return "a list"
    if isinstance(value, str):
        text = value if len(value) <= 40 else value[:37] + "..."
        return repr(text)
    if isinstance(value, int) and abs(value) > 10**15:
        return f"an integer of {len(str(abs(value)))} digits"
    if isinstance(value, float):
        return number_text(value)
    return repr(value)


class Reader:
    """Checks parsed JSON, raising ``error(message)`` with the JSON path on the first problem."""

    def __init__(self, error: type[Exception]) -> None:
        self.error = error

    def fail(self, path: str, message: str) -> Exception:
        return self.error(f"{path}: {message}")

    def obj(
        self,
        value: Any,
        path: str,
        required: Iterable[str] = (),
        optional: Iterable[str] = (),
    ) -> dict[str, Any]:
        """A JSON object with these keys; other keys only with an ``x-`` prefix."""
        if not isinstance(value, dict):
            raise self.fail(path, f"must be an object, got {describe(value)}")
        if isinstance(value, JsonObject) and value.duplicates:
            raise self.fail(join(path, value.duplicates[0]), "key given more than once")
        required = tuple(required)
        allowed = set(required) | set(optional)
        for key in value:
            if key not in allowed and not key.startswith("x-"):
                raise self.fail(join(path, key), "unknown key (extensions must start with 'x-')")
        for key in required:
            if key not in value:
                raise self.fail(join(path, key), "required key is missing")
        return value

    def mapping(self, value: Any, path: str) -> dict[str, Any]:
        """A JSON object with free-form keys (given once each)."""
        if not isinstance(value, dict):
            raise self.fail(path, f"must be an object, got {describe(value)}")
        if isinstance(value, JsonObject) and value.duplicates:
            raise self.fail(join(path, value.duplicates[0]), "key given more than once")
        return value

    def extensions(self, value: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in value.items() if k.startswith("x-")}

    def lst(self, value: Any, path: str, length: int | None = None) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(path, f"must be a list, got {describe(value)}")
        if length is not None and len(value) != length:
            raise self.fail(path, f"must be a list of {length} items, got {len(value)}")
        return value

    def string(self, value: Any, path: str, nonempty: bool = False) -> str:
        if not isinstance(value, str):
            raise self.fail(path, f"must be a string, got {describe(value)}")
        if nonempty and not value:
            raise self.fail(path, "must be a non-empty string")
        return value

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, f"must be true or false, got {describe(value)}")
        return value

    def number(
        self,
        value: Any,
        path: str,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
    ) -> float:
        """A finite JSON number (not a boolean) within the given bounds."""
        if isinstance(value, NonFinite):
            raise self.fail(path, f"must be a finite number, got {value.literal}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(path, f"must be a number, got {describe(value)}")
        try:
            number = float(value)
        except OverflowError:
            number = math.inf
        if not math.isfinite(number):
            raise self.fail(path, f"must be a finite number, got {describe(value)}")
        if gt is not None and not number > gt:
            raise self.fail(path, f"must be > {number_text(gt)}, got {describe(value)}")
        if ge is not None and not number >= ge:
            raise self.fail(path, f"must be >= {number_text(ge)}, got {describe(value)}")
        if le is not None and not number <= le:
            raise self.fail(path, f"must be <= {number_text(le)}, got {describe(value)}")
        return number

    def integer(self, value: Any, path: str, *, ge: int | None = None) -> int:
        """A JSON integer (``1.0`` is not one) of magnitude below 2^62."""
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(path, f"must be an integer, got {describe(value)}")
        if abs(value) >= INT_LIMIT:
            raise self.fail(path, f"must be an integer of magnitude < 2^62, got {describe(value)}")
        if ge is not None and value < ge:
            raise self.fail(path, f"must be >= {ge}, got {value}")
        return value

    def integers(self, value: Any, path: str, length: int) -> list[int]:
        items = self.lst(value, path, length)
        return [self.integer(v, join(path, k)) for k, v in enumerate(items)]
