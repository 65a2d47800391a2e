"""The controller's answers (FORMATS.md, ``decisions.jsonl``): one object a line, ``t`` the
decision time, ``latency_s`` the wall seconds the decision took (the only field that
depends on the machine; everything else is the same for the same stream and seed)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from dtapp.formats import jsontext
from dtapp.model import UavPath

Outcome = Literal["accepted", "rejected", "replanned", "contingent", "cancelled", "cancel-refused"]
OUTCOMES: tuple[Outcome, ...] = (
    "accepted",
    "rejected",
    "replanned",
    "contingent",
    "cancelled",
    "cancel-refused",
)


@dataclass(frozen=True, eq=False)
class Decision:
    """One line of the decision log."""

    t: float
    id: str
    event: Outcome
    latency_s: float
    version: int | None = None
    path: UavPath | None = None
    reason: str | None = None

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"t": self.t, "id": self.id, "event": self.event}
        if self.version is not None:
            out["version"] = self.version
        if self.path is not None:
            out["path"] = path_rows(self.path)
        if self.reason is not None:
            out["reason"] = self.reason
        out["latency_s"] = self.latency_s
        return out

    def line(self) -> str:
        return jsontext.dumps_line(self.to_json())


def path_rows(path: UavPath) -> list[list[float | int]]:
    """The path as ``[x, y, z, t]`` rows (full double precision)."""
    # tolist() gives Python ints and floats already
    cells: list[list[int]] = np.asarray(path.cells, np.int64).tolist()
    times: list[float] = np.asarray(path.times, np.float64).tolist()
    return [[*c, t] for c, t in zip(cells, times, strict=True)]


def without_timing(line: str) -> str:
    """A decision line without its ``latency_s`` (to compare two replays byte for byte)."""
    head, _, _ = line.rpartition(', "latency_s": ')
    return head + "}" if head else line
