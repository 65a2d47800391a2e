"""The controller's record of each operation (FORMATS.md, "Request streams"): an approved
flight with its current path and version, and what is kept of the day once a flight is over
(:class:`Archive`), so that the live state holds only the flights that can still meet a new
one."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from dtapp.formats import jsontext
from dtapp.formats.scenario import parse_uav, scenario_uav_json
from dtapp.model import Fleet, Grid, UavPath


@dataclass
class Operation:
    """An approved operation: its request (a one-row fleet, ``t_init`` as requested) and
    its current path; ``version`` counts its paths (1 when accepted)."""

    uav: Fleet
    path: UavPath
    version: int
    slot: int
    """Its row in the live traffic (:mod:`dtapp.controller.traffic`)."""
    contingent: str | None = None
    """Why a constraint made it impossible to keep valid (it then keeps its path)."""

    @property
    def id(self) -> str:
        return self.uav.ids[0]

    @property
    def takeoff(self) -> float:
        return float(self.path.times[0])

    @property
    def landing(self) -> float:
        return float(self.path.times[-1])

    def replace_path(self, path: UavPath) -> None:
        self.path = path
        self.version += 1


@dataclass(frozen=True, eq=False)
class Record:
    """What the final airspace keeps of one request: its UAV and its final path (``None``
    when rejected, with ``reason``), and its contingent reason if any."""

    uav: Fleet
    path: UavPath | None
    reason: str | None = None
    contingent: str | None = None


class Archive(Protocol):
    """Where the controller puts each decided request once it no longer matters to planning
    (a rejection, or a flight that has landed)."""

    def keep(self, record: Record) -> None: ...

    def records(self) -> Iterator[Record]: ...


class MemoryArchive:
    """The records in a list (the Python API's default)."""

    def __init__(self) -> None:
        self._records: list[Record] = []

    def keep(self, record: Record) -> None:
        self._records.append(record)

    def records(self) -> Iterator[Record]:
        return iter(list(self._records))


class SpoolArchive:
    """The records as JSON lines in a temporary file (``dtapp replay``): memory stays flat
    over a day however many flights it serves; read back once, for the final airspace."""

    def __init__(self, grid: Grid, folder: str | os.PathLike[str] | None = None) -> None:
        self._grid = grid
        self._file = tempfile.TemporaryFile("w+", encoding="utf-8", dir=folder)  # noqa: SIM115

    def keep(self, record: Record) -> None:
        row: dict[str, object] = {"uav": scenario_uav_json(record.uav, 0)}
        if record.path is not None:
            row["rows"] = _rows(record.path)
        if record.reason is not None:
            row["reason"] = record.reason
        if record.contingent is not None:
            row["contingent"] = record.contingent
        self._file.write(jsontext.dumps_line(row) + "\n")

    def records(self) -> Iterator[Record]:
        self._file.flush()
        self._file.seek(0)
        for line in self._file:
            row = json.loads(line)
            uav = parse_uav(row["uav"], "uav", self._grid, None)
            path = None
            if "rows" in row:
                rows = np.asarray(row["rows"], np.float64).reshape(-1, 4)
                path = UavPath(uav.ids[0], rows[:, :3].astype(np.int64), rows[:, 3].copy())
            yield Record(uav, path, row.get("reason"), row.get("contingent"))
        self._file.seek(0, os.SEEK_END)

    def close(self) -> None:
        self._file.close()


def _rows(path: UavPath) -> list[list[float]]:
    return [[*map(int, c), float(t)] for c, t in zip(path.cells.tolist(), path.times, strict=True)]
