"""Reading a JSON document of the formats (FORMATS.md): the file's text, its JSON syntax
(the strict text rules of :mod:`dtapp.formats.jsontext`) and its ``format`` key, each
failure one error that names the file or the JSON path."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from dtapp.formats import jsontext
from dtapp.formats.checks import ROOT, Reader, describe


def read_text(path: str | os.PathLike[str], error: type[Exception]) -> str:
    try:
        return Path(path).read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise error(f"{os.fspath(path)}: not UTF-8 text") from None
    except OSError as err:
        raise error(f"{os.fspath(path)}: cannot read: {err.strerror or err}") from None


def loads(text: str, error: type[Exception]) -> Any:
    try:
        return jsontext.loads(text)
    except jsontext.JsonSyntaxError as err:
        raise error(str(err)) from None


def check_format(r: Reader, data: Any, expected: str) -> None:
    """The ``format`` key is judged before anything else: it says what the rest should be."""
    if not isinstance(data, dict):
        raise r.fail(ROOT, f"must be an object, got {describe(data)}")
    if "format" not in data:
        raise r.fail("format", f"required key is missing (expected {expected!r})")
    if data["format"] != expected:
        raise r.fail("format", f"must be {expected!r}, got {describe(data['format'])}")
