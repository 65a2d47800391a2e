"""Who is calling: bearer tokens from ``--tokens FILE``, a JSON object
``{"<token>": {"name": "uss-a", "role": "operator" | "authority"}}``.

A token is compared with every known one in constant time (``hmac.compare_digest``), so the
time an answer takes says nothing of how much of a guess was right; tokens are never
logged. Operators file and cancel their own operations; the authority announces
constraints and sets the clock, and may also file and cancel operations (it replays whole
streams with ``dtapp replay --server``); both read. ``--no-auth`` makes every caller
``local``, with both roles (the server then listens on 127.0.0.1 only).
"""

from __future__ import annotations

import hmac
import json
import os
from dataclasses import dataclass
from typing import Literal

from dtapp.errors import DtappError

Role = Literal["operator", "authority", "local"]


@dataclass(frozen=True)
class Caller:
    name: str
    role: Role

    @property
    def governs(self) -> bool:
        return self.role in ("authority", "local")


LOCAL = Caller("local", "local")


class Tokens:
    def __init__(self, entries: dict[str, Caller]) -> None:
        self._entries = [(token.encode(), caller) for token, caller in entries.items()]

    def caller(self, token: str) -> Caller | None:
        given = token.encode()
        found = None
        for known, caller in self._entries:
            if hmac.compare_digest(known, given):
                found = caller
        return found


def load_tokens(path: str | os.PathLike[str]) -> Tokens:
    """The tokens file, checked; a fault names the file and the JSON path."""
    where = f"--tokens {os.fspath(path)}"
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except OSError as err:
        raise DtappError(f"{where}: cannot read: {err.strerror or err}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DtappError(f"{where}: not JSON: {err}") from None
    if not isinstance(data, dict) or not data:
        raise DtappError(f"{where}: must be a non-empty object of tokens")
    entries: dict[str, Caller] = {}
    names: set[str] = set()
    for k, (token, entry) in enumerate(data.items()):
        at = f"{where}: token #{k + 1}:"  # never the token itself
        if len(token) < 16:
            raise DtappError(f"{at} tokens must be at least 16 characters")
        if not isinstance(entry, dict) or set(entry) != {"name", "role"}:
            raise DtappError(f"{at} must be an object with exactly 'name' and 'role'")
        name, role = entry["name"], entry["role"]
        if not isinstance(name, str) or not name or name == LOCAL.name:
            raise DtappError(f"{at} name: must be a non-empty string other than 'local'")
        if role not in ("operator", "authority"):
            raise DtappError(f"{at} role: must be 'operator' or 'authority', got {role!r}")
        if name in names:
            raise DtappError(f"{at} name: {name!r} is given to two tokens")
        names.add(name)
        entries[token] = Caller(name, role)
    return Tokens(entries)
