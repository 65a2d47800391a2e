"""Named parts of one kind, registered by plugins and picked by name from configuration."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

from dtapp.errors import DtappError


class UnknownPartError(DtappError, KeyError):
    """A configuration names a part that no plugin registered."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class Part:
    """One registered part: its name, what builds it, a one-line description, its origin."""

    name: str
    factory: Callable[..., Any]
    description: str
    plugin: str


class Registry:
    """The parts of one kind (e.g. ``"planner"``), in registration order."""

    def __init__(self, kind: str) -> None:
        self.kind = kind
        self._parts: dict[str, Part] = {}
        self.current_plugin = ""

    def add(self, name: str, factory: Callable[..., Any], description: str) -> None:
        """Register ``factory`` under ``name``; a name can be registered once only."""
        if not name or name != name.strip():
            raise ValueError(f"{self.kind} name {name!r} must be a non-empty word")
        if name in self._parts:
            other = self._parts[name].plugin
            raise ValueError(
                f"{self.kind} {name!r} is registered twice ({other}, {self.current_plugin})"
            )
        first_line = description.strip().splitlines()[0] if description.strip() else ""
        self._parts[name] = Part(name, factory, first_line, self.current_plugin)

    def get(self, name: str) -> Part:
        try:
            return self._parts[name]
        except KeyError:
            known = ", ".join(self._parts) or "none registered"
            raise UnknownPartError(f"unknown {self.kind} {name!r} (known: {known})") from None

    def create(self, name: str, *args: Any, **kwargs: Any) -> Any:
        """Build the part registered as ``name``."""
        return self.get(name).factory(*args, **kwargs)

    def names(self) -> list[str]:
        return list(self._parts)

    def __iter__(self) -> Iterator[Part]:
        return iter(self._parts.values())

    def __contains__(self, name: object) -> bool:
        return name in self._parts

    def __len__(self) -> int:
        return len(self._parts)
