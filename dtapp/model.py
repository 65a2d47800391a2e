"""In-memory model of a scenario and a solution (FORMATS.md; the paper's Section 3).

Frozen dataclasses over numpy structure-of-arrays, so that kernels can take the columns
directly: obstacle occupancy as one boolean grid, NFZs as voxel sets with their active
intervals, the fleet as one column per UAV attribute, a path as integer cells plus times.
Nothing here checks input: :mod:`dtapp.formats` builds these only from checked data.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

Status = Literal["solved", "partial", "failed"]
Mission = Literal["roundtrip", "outbound"]
STATUSES: tuple[Status, ...] = ("solved", "partial", "failed")
MISSIONS: tuple[Mission, ...] = ("roundtrip", "outbound")

SQRT2 = math.sqrt(2.0)
SQRT3 = math.sqrt(3.0)

Extensions = Mapping[str, Any]


@dataclass(frozen=True)
class GeoOrigin:
    """WGS84 position of the centre of voxel ``[0, 0, 0]``."""

    lat: float
    lng: float
    alt_m: float
    extensions: Extensions = field(default_factory=dict, compare=False)


@dataclass(frozen=True)
class Grid:
    """The voxel grid: ``shape`` voxels of edge ``voxel_size`` metres."""

    shape: tuple[int, int, int]
    voxel_size: float = 1.0
    corner_cutting: bool = True
    geo: GeoOrigin | None = None
    extensions: Extensions = field(default_factory=dict, compare=False)

    @property
    def n_voxels(self) -> int:
        return self.shape[0] * self.shape[1] * self.shape[2]

    def flat_index(self, cells: NDArray[np.int64]) -> NDArray[np.int64]:
        """Row-major (C order) flat index of ``(n, 3)`` integer cells."""
        cells = np.asarray(cells, dtype=np.int64)
        _, ny, nz = self.shape
        return (cells[..., 0] * ny + cells[..., 1]) * nz + cells[..., 2]

    def contains(self, cells: NDArray[np.int64]) -> NDArray[np.bool_]:
        """Whether each of the ``(n, 3)`` cells lies inside the grid."""
        cells = np.asarray(cells, dtype=np.int64)
        return np.all((cells >= 0) & (cells < np.asarray(self.shape)), axis=-1)


def _empty_int(cols: int) -> NDArray[np.int64]:
    return np.zeros((0, cols), dtype=np.int64)


@dataclass(frozen=True, eq=False)
class VoxelSet:
    """A union of single voxels ``(n, 3)`` and half-open boxes ``(m, 6)`` (numpy slices)."""

    voxels: NDArray[np.int64] = field(default_factory=lambda: _empty_int(3))
    boxes: NDArray[np.int64] = field(default_factory=lambda: _empty_int(6))
    extensions: Extensions = field(default_factory=dict, compare=False)

    def mask(self, shape: tuple[int, int, int]) -> NDArray[np.bool_]:
        """Boolean occupancy grid of this set."""
        out = np.zeros(shape, dtype=np.bool_)
        for x0, y0, z0, x1, y1, z1 in self.boxes.tolist():
            out[x0:x1, y0:y1, z0:z1] = True
        if len(self.voxels):
            out[self.voxels[:, 0], self.voxels[:, 1], self.voxels[:, 2]] = True
        return out

    def contains(self, cells: NDArray[np.int64], shape: tuple[int, int, int]) -> NDArray[np.bool_]:
        """Whether each of the ``(n, 3)`` cells (inside the grid) is in this set.

        Works box by box, so a huge box costs nothing more than a small one.
        """
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, 3)
        inside = np.zeros(len(cells), np.bool_)
        for box in self.boxes:
            inside |= np.all((cells >= box[:3]) & (cells < box[3:]), axis=1)
        if len(self.voxels):
            _, ny, nz = shape
            members = np.unique(
                (self.voxels[:, 0] * ny + self.voxels[:, 1]) * nz + self.voxels[:, 2]
            )
            flat = (cells[:, 0] * ny + cells[:, 1]) * nz + cells[:, 2]
            pos = np.minimum(np.searchsorted(members, flat), len(members) - 1)
            inside |= members[pos] == flat
        return inside

    def is_empty(self) -> bool:
        return len(self.voxels) == 0 and len(self.boxes) == 0


@dataclass(frozen=True, eq=False)
class NoFlyZone:
    """A temporal NFZ: ``region`` is closed to traffic on ``[t_start, t_end]`` (closed)."""

    id: str
    region: VoxelSet
    t_start: float
    t_end: float
    extensions: Extensions = field(default_factory=dict, compare=False)


@dataclass(frozen=True, eq=False)
class Fleet:
    """The UAVs as columns; ``nan`` in ``deadline`` / ``endurance`` means no limit."""

    ids: tuple[str, ...]
    hub: NDArray[np.int64]
    delivery: NDArray[np.int64]
    t_init: NDArray[np.float64]
    speed: NDArray[np.float64]
    radius: NDArray[np.float64]
    wait: NDArray[np.float64]
    deadline: NDArray[np.float64]
    endurance: NDArray[np.float64]
    outbound: NDArray[np.bool_]
    extensions: tuple[Extensions, ...] = ()

    def __len__(self) -> int:
        return len(self.ids)

    @cached_property
    def index(self) -> dict[str, int]:
        """Row of each UAV id."""
        return {uav: i for i, uav in enumerate(self.ids)}

    def mission(self, i: int) -> Mission:
        return "outbound" if bool(self.outbound[i]) else "roundtrip"

    def take(self, rows: Sequence[int]) -> Fleet:
        """The UAVs of ``rows``, in that order."""
        idx = np.asarray(rows, dtype=np.int64)
        ext = tuple(self.extensions[i] for i in rows) if self.extensions else ()
        return Fleet(
            ids=tuple(self.ids[i] for i in rows),
            hub=self.hub[idx],
            delivery=self.delivery[idx],
            t_init=self.t_init[idx],
            speed=self.speed[idx],
            radius=self.radius[idx],
            wait=self.wait[idx],
            deadline=self.deadline[idx],
            endurance=self.endurance[idx],
            outbound=self.outbound[idx],
            extensions=ext,
        )

    @staticmethod
    def concat(parts: Sequence[Fleet]) -> Fleet:
        """The UAVs of ``parts``, one after the other."""
        if not parts:
            return Fleet.empty()
        extended = any(p.extensions for p in parts)
        return Fleet(
            ids=tuple(uav for p in parts for uav in p.ids),
            hub=np.concatenate([p.hub for p in parts]).reshape(-1, 3),
            delivery=np.concatenate([p.delivery for p in parts]).reshape(-1, 3),
            t_init=np.concatenate([p.t_init for p in parts]),
            speed=np.concatenate([p.speed for p in parts]),
            radius=np.concatenate([p.radius for p in parts]),
            wait=np.concatenate([p.wait for p in parts]),
            deadline=np.concatenate([p.deadline for p in parts]),
            endurance=np.concatenate([p.endurance for p in parts]),
            outbound=np.concatenate([p.outbound for p in parts]),
            extensions=tuple(e for p in parts for e in (p.extensions or ({},) * len(p)))
            if extended
            else (),
        )

    @staticmethod
    def empty() -> Fleet:
        f = np.zeros(0, dtype=np.float64)
        return Fleet(
            ids=(),
            hub=_empty_int(3),
            delivery=_empty_int(3),
            t_init=f,
            speed=f,
            radius=f,
            wait=f,
            deadline=f,
            endurance=f,
            outbound=np.zeros(0, dtype=np.bool_),
        )


@dataclass(frozen=True, eq=False)
class Scenario:
    """A ``dtapp-scenario/1``: map, temporal NFZs and the fleet's operation requests."""

    grid: Grid
    fleet: Fleet
    name: str = ""
    safety_buffer: float = 0.0
    obstacles: VoxelSet = field(default_factory=VoxelSet)
    no_fly_zones: tuple[NoFlyZone, ...] = ()
    time_origin: str | None = None
    extensions: Extensions = field(default_factory=dict, compare=False)

    @cached_property
    def obstacle_mask(self) -> NDArray[np.bool_]:
        """Boolean ``grid.shape`` occupancy of static obstacles."""
        return self.obstacles.mask(self.grid.shape)


@dataclass(frozen=True, eq=False)
class UavPath:
    """One UAV's 4D path: ``cells`` ``(L, 3)`` integer voxels at ``times`` ``(L,)`` seconds."""

    uav: str
    cells: NDArray[np.int64]
    times: NDArray[np.float64]
    extensions: Extensions = field(default_factory=dict, compare=False)

    def __len__(self) -> int:
        return len(self.times)


@dataclass(frozen=True, eq=False)
class Solution:
    """A ``dtapp-solution/1``: one path per planned UAV, and what the planner claims."""

    scenario: str
    status: Status
    paths: tuple[UavPath, ...]
    rejected: tuple[str, ...] = ()
    reasons: Mapping[str, str] = field(default_factory=dict)
    stats: Mapping[str, Any] = field(default_factory=dict)
    extensions: Extensions = field(default_factory=dict, compare=False)


def octile3d(a: NDArray[np.int64], b: NDArray[np.int64]) -> NDArray[np.float64]:
    """Free-space 26-connected distance in voxels between cells ``a`` and ``b`` (rows)."""
    d = np.sort(np.abs(np.asarray(a, np.int64) - np.asarray(b, np.int64)), axis=-1)
    d = d.astype(np.float64)
    return (SQRT3 - SQRT2) * d[..., 0] + (SQRT2 - 1.0) * d[..., 1] + d[..., 2]


def lower_bound_times(fleet: Fleet, voxel_size: float) -> NDArray[np.float64]:
    """Per UAV, the flowtime lower bound of FORMATS.md (shortest free flight, plus the wait)."""
    one_way = octile3d(fleet.hub, fleet.delivery) * voxel_size / fleet.speed
    return np.where(fleet.outbound, one_way, 2.0 * one_way + fleet.wait)
