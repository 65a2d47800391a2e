"""Hard constraints on one UAV's own actions, for a leg search (the low level of batch CBS
and ECBS, Ho et al. 2019, the baselines of the paper's Sec. 5).

The search honours them exactly (:mod:`dtapp.kernels.sfipp_constraints`): a *presence*
constraint keeps the UAV's centre off a voxel's centre during an open interval, a *move*
constraint forbids departing a voxel by one of the 26 moves during a half-open interval.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.sfipp_moves import OFFSETS

Cell = tuple[int, int, int]
_Rows = tuple[list[tuple[int, float, float]], list[tuple[int, int, float, float]]]


@dataclass(frozen=True)
class Presence:
    """Not at ``cell``'s centre at any instant of the open interval ``(t1, t2)``."""

    cell: Cell
    t1: float
    t2: float


@dataclass(frozen=True)
class Move:
    """No departure from ``cell`` to ``target`` (26-adjacent) at an instant of ``[t1, t2)``."""

    cell: Cell
    target: Cell
    t1: float
    t2: float

    @property
    def direction(self) -> int:
        """The move's index in ``OFFSETS``."""
        offset = np.subtract(self.target, self.cell)
        hits = np.flatnonzero(np.all(offset == OFFSETS, axis=1))
        if len(hits) != 1:
            raise ValueError(f"{self.cell} -> {self.target} is not a 26-connected move")
        return int(hits[0])


@dataclass(frozen=True)
class LegConstraints:
    """The constraints one leg search must keep."""

    presence: tuple[Presence, ...] = ()
    moves: tuple[Move, ...] = ()
    _flat: dict[tuple[int, int, int], _Rows] = field(
        default_factory=dict, compare=False, repr=False
    )

    @property
    def empty(self) -> bool:
        return not self.presence and not self.moves

    def presence_rows(self, shape: tuple[int, int, int]) -> list[tuple[int, float, float]]:
        """``(flat voxel, t1, t2)`` per presence constraint, on a grid of ``shape``."""
        return self._rows(shape)[0]

    def move_rows(self, shape: tuple[int, int, int]) -> list[tuple[int, int, float, float]]:
        """``(flat voxel, move index, t1, t2)`` per move constraint, on a grid of ``shape``."""
        return self._rows(shape)[1]

    def _rows(self, shape: tuple[int, int, int]) -> _Rows:
        rows = self._flat.get(shape)
        if rows is None:
            _, ny, nz = shape

            def flat(c: Cell) -> int:
                return (int(c[0]) * ny + int(c[1])) * nz + int(c[2])

            rows = (
                [(flat(p.cell), p.t1, p.t2) for p in self.presence],
                [(flat(m.cell), m.direction, m.t1, m.t2) for m in self.moves],
            )
            self._flat[shape] = rows
        return rows


def broken(
    constraints: LegConstraints,
    cells: NDArray[np.int64],
    times: NDArray[np.float64],
    hold: float = 0.0,
) -> list[Presence | Move]:
    """The constraints that a leg's rows break (none for a leg planned with them); ``hold``
    seconds are spent at the last voxel after the last row (the handover). Without a hold
    the last row is a landing, not a presence (the UAV is gone when it lands)."""
    out: list[Presence | Move] = []
    runs: list[tuple[Cell, float, float]] = []
    last = len(times) if hold > 0.0 else len(times) - 1
    for k in range(last):
        c = (int(cells[k, 0]), int(cells[k, 1]), int(cells[k, 2]))
        if runs and runs[-1][0] == c:
            runs[-1] = (c, runs[-1][1], float(times[k]))
        else:
            runs.append((c, float(times[k]), float(times[k])))
    if runs and hold > 0.0:
        c, a, b = runs[-1]
        runs[-1] = (c, a, b + hold)
    for p in constraints.presence:
        if any(c == p.cell and a < p.t2 and b > p.t1 for c, a, b in runs):
            out.append(p)
    departures = [
        (tuple(int(v) for v in cells[k]), tuple(int(v) for v in cells[k + 1]), float(times[k]))
        for k in range(len(times) - 1)
        if not np.array_equal(cells[k], cells[k + 1])
    ]
    for m in constraints.moves:
        if any(a == m.cell and b == m.target and m.t1 <= t < m.t2 for a, b, t in departures):
            out.append(m)
    return out
