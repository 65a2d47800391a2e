"""Landmark (ALT) lower bounds on flight distance: the hubs' fields and a goal row.

An improvement on the paper's Sec. 4.3 heuristic. The octile distance ignores buildings: in
a city a leg round a block expands every state the octile estimate under-rates (hundreds of
thousands on a 400 x 400 x 25 map). A *distance field* ``D_L`` (the shortest static flight
distance from a landmark ``L`` to every voxel, :mod:`dtapp.kernels.distance_field`) gives, by
the triangle inequality, ``d(v, goal) >= |D_L(v) - D_L(goal)|`` for every voxel ``v``: an
admissible and consistent bound. The leg search uses ``max(octile, landmark bounds)``.

- **Hub fields**: the landmarks are the scenario's distinct hubs. A return leg's goal is a
  landmark, so its bound is exact and the search expands little more than its path.
- **Goal row**: an outbound leg flies *from* a landmark, whose field says nothing about
  direction. Before it, :meth:`LandmarkTable.towards` runs an A* from the delivery guided by
  the hub's exact field (a static search, far cheaper per voxel than the leg search) over
  the voxels within a small detour of the shortest flights between the two, and stores their
  exact distance to the delivery; every other voxel gets the bound that A* proves, derived
  where it is read (``LAZY``), not written. That row then guides the outbound leg as
  sharply as the hub's field guides the return.

Decisions:

- hub fields only when there are at most :data:`FEW_HUBS` distinct hubs (``landmarks="auto"``):
  a city has a few depots; the MCS instances have a hub per UAV, over open terrain where the
  octile estimate is already close. The controller, whose days reuse one map's depots for
  hours, takes up to ``MAX_LANDMARKS - 1``: each field costs a Dijkstra once and 8 bytes a
  voxel for the day, and on the 8-hub city day they halve the search work;
- fields ignore NFZs and other UAVs (they only lengthen flights), so the hub fields are
  computed once per scenario and a goal row once per outbound leg planned;
- every bound is lowered by a constant margin (``2^-40`` of the longest field distance) so
  that float rounding in the search's summed move durations can never make it exceed the
  true remaining time; a constant, not a factor, keeps equal estimates equal;
- a landmark at the search's start is left out of that search
  (:meth:`LandmarkTable.goal_distances`); with ``exact_only`` (the controller's), a search
  towards a landmark reads that landmark's exact field alone;
- voxels that a landmark cannot reach contribute nothing for it (no ``inf``);
- with ``goal_detour`` (the controller's), an outbound leg gets no goal row when the hub's
  field says its shortest flight is within that many voxel edges of the octile distance:
  nothing stands in the way, the octile estimate is already near exact along it, and the
  row's A* (about 14 ms on the 8-hub city day) would cost more than the search it guides
  (a median 300 expansions, 5 ms). On that day's first 1,500 requests it left out half the
  rows and the replay took 86 s instead of 109 s, with the same acceptances.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.distance_field import MOVE_LENGTHS, UNREACHABLE, FieldBuilder
from dtapp.kernels.sfipp import MAX_LANDMARKS
from dtapp.kernels.sfipp_layout import LAZY
from dtapp.search.legs import heuristic_time
from dtapp.search.pruning import OFFSETS

FEW_HUBS = 7
"""The batch planner's most distinct hubs with fields (:func:`hub_landmarks`' default)."""
MARGIN = 2.0**-40
"""Relative safety margin of the bounds (see :attr:`LandmarkTable.margin`)."""
GOAL_SLACK = 1.0
"""Voxel edges of detour within which a goal row is exact (:meth:`LandmarkTable.towards`).
Beyond it the row's bound still holds every voxel's ``g + h`` above the optimum plus this
slack. Measured on city-500 alone-planned roundtrips: 0.5, 1, 2 and 4 voxel edges expand
the same states; the A* behind the row settles a median 9k, 14k, 32k and 97k voxels."""


@dataclass(frozen=True, eq=False)
class LandmarkTable:
    """Distance fields of a few landmark voxels over one grid, and one row for a goal.

    Rows ``0 .. L-1`` are the landmarks' exact fields. Row ``L`` holds, after
    :meth:`towards`, a lower bound of the distance to one goal (exact near the flights
    between it and a landmark); it serves only searches to that goal. It is written only
    where it is exact: elsewhere it holds ``LAZY``, and its readers derive the bound there
    from the guiding landmark's row (:attr:`lazy`), so that a goal costs its A* alone, not
    a pass over every voxel of the grid.
    """

    cells: NDArray[np.int64]
    """``(L, 3)`` the landmark voxels."""
    distance: NDArray[np.float64]
    """``(L + 1, nx ny nz)`` distances in voxel edges (``-1``: unreachable), the last row
    the goal row."""
    shape: tuple[int, int, int]
    margin: float
    """Voxel edges taken off every bound: :data:`MARGIN` of the longest field distance,
    more than the rounding of any summed flight (a constant, so equal estimates stay equal
    and the search's tie-break still runs deepest first)."""
    builder: FieldBuilder
    goal_slack: float = GOAL_SLACK
    """:meth:`towards` makes the goal row exact within this many voxel edges of the
    shortest flights."""
    goal_detour: float | None = None
    """When set, :meth:`towards` leaves the goal row as it is for a goal whose exact
    distance from the guiding landmark exceeds the octile distance by at most this many
    voxel edges (see the module docstring); ``None``: every goal gets its row."""
    exact_only: bool = False
    """Hand a search towards a landmark that landmark's own field alone: it is exact, so
    every other row can only tie it (or pass it by a rounding), and each bound the search
    computes reads one row instead of every landmark's. Off for the batch planner, whose
    plans stay bit for bit as they were."""
    _goal: list[tuple[int, int, int] | None] = field(default_factory=lambda: [None])
    _lazy: list[tuple[int, float]] = field(default_factory=lambda: [(-1, math.inf)])
    _written: list[NDArray[np.int64]] = field(default_factory=lambda: [np.zeros(0, np.int64)])

    def __len__(self) -> int:
        return int(self.cells.shape[0])

    @property
    def goal(self) -> tuple[int, int, int] | None:
        """The goal whose bound row ``L`` holds now (``None``: none yet)."""
        return self._goal[0]

    @property
    def lazy(self) -> tuple[int, float]:
        """``(row, k)``: a ``LAZY`` value of the goal row stands for ``max(0, k -
        distance[row])`` (``-1`` where that is ``< 0`` or ``k`` is infinite)."""
        return self._lazy[0]

    def flat(self, cell: Iterable[int]) -> int:
        x, y, z = (int(c) for c in cell)
        _, ny, nz = self.shape
        return (x * ny + y) * nz + z

    def row_of(self, cell: Iterable[int]) -> int:
        """The landmark row of ``cell``, or ``-1`` when it is no landmark."""
        hits = np.flatnonzero(np.all(self.cells == np.asarray(tuple(cell), np.int64), axis=1))
        return int(hits[0]) if len(hits) else -1

    def at(self, cell: Iterable[int]) -> NDArray[np.float64]:
        """``(L,)`` each landmark's distance to ``cell`` (``-1``: unreachable)."""
        return np.ascontiguousarray(self.distance[: len(self), self.flat(cell)])

    def towards(self, goal: Iterable[int], start: Iterable[int]) -> LandmarkTable:
        """Fill the goal row for flights to ``goal`` guided by the landmark at ``start``
        (nothing happens when ``start`` is no landmark or cannot reach ``goal``, or when
        :attr:`goal_detour` says the row is not worth its A*); returns ``self``. The
        previous goal row is overwritten: one goal at a time."""
        x, y, z = (int(v) for v in goal)
        target = (x, y, z)
        row = self.row_of(start)
        if row < 0 or self.goal == target:
            return self
        guide = self.distance[row]
        exact = float(guide[self.flat(target)])
        if exact < 0:
            return self
        if self.goal_detour is not None:
            octile = heuristic_time(np.asarray(target), self.cells[row], "octile", 1.0, 1.0)
            if exact - octile <= self.goal_detour:
                return self
        self._goal[0] = None
        cells, settled, k = self.builder.settled_towards(target, guide, self.goal_slack)
        goal_row = self.distance[len(self)]
        goal_row[self._written[0]] = LAZY
        goal_row[cells] = settled
        self._written[0], self._lazy[0] = cells, (row, k)
        self._goal[0] = target
        return self

    def goal_distances(self, start: Iterable[int], goal: Iterable[int]) -> NDArray[np.float64]:
        """What a search from ``start`` to ``goal`` hands the heuristic, one value per row:
        :meth:`at` of the goal, with ``-1`` (unused) for a landmark at ``start``, and ``0``
        for the goal row when it holds this goal (else ``-1``). A landmark at the start
        bounds every voxel ``v`` by ``D(goal) - D(v)``, so ``g + h`` is the optimum all
        over its shadow: no guidance, only ties (the octile estimate steers better)."""
        start_cell = tuple(int(v) for v in start)
        goal_cell = tuple(int(v) for v in goal)
        values = np.append(self.at(goal_cell), 0.0 if self.goal == goal_cell else UNREACHABLE)
        row = self.row_of(start_cell)
        if row >= 0:
            values[row] = UNREACHABLE
        own = self.row_of(goal_cell) if self.exact_only else -1
        if own >= 0 and own != row:
            values[:] = UNREACHABLE
            values[own] = 0.0
        return values

    def bound(self, cell: Iterable[int], goal_distances: NDArray[np.float64]) -> float:
        """Lower bound in voxel edges of the flight from ``cell`` to the goal whose
        :meth:`goal_distances` are given (at most 0 without a usable row)."""
        f = self.flat(cell)
        here = self.distance[:, f]
        best = 0.0
        for a, b in zip(here.tolist(), goal_distances.tolist(), strict=True):
            if a == LAZY:
                row, k = self.lazy
                guide = float(self.distance[row, f]) if row >= 0 else UNREACHABLE
                a = max(k - guide, 0.0) if guide >= 0.0 and k < math.inf else UNREACHABLE
            if a >= 0.0 and b >= 0.0:
                best = max(best, abs(a - b))
        return best - self.margin


def hub_landmarks(
    free: NDArray[np.bool_],
    hubs: NDArray[np.int64],
    corner_cutting: bool,
    *,
    limit: int = FEW_HUBS,
    goal_slack: float = GOAL_SLACK,
    known: LandmarkTable | None = None,
    exact_only: bool = False,
    goal_detour: float | None = None,
) -> LandmarkTable | None:
    """The distance fields of the distinct ``hubs`` (``(n, 3)``), or ``None`` when there are
    more than ``limit`` of them (or none). The fields of a ``known`` table over the same
    grid are taken from it, not computed again (a controller whose hubs appear one by one)."""
    cells = np.unique(np.asarray(hubs, np.int64).reshape(-1, 3), axis=0)
    if not 0 < len(cells) <= min(limit, MAX_LANDMARKS - 1):
        return None
    shape = (int(free.shape[0]), int(free.shape[1]), int(free.shape[2]))
    builder = FieldBuilder(free, corner_cutting) if known is None else known.builder
    distance = np.full((len(cells) + 1, free.size), UNREACHABLE)
    distance[len(cells)] = LAZY  # the goal row (nothing reads it before its first goal)
    for row, cell in enumerate(cells.tolist()):
        old = -1 if known is None else known.row_of(cell)
        distance[row] = (
            known.distance[old] if known is not None and old >= 0 else builder.full(tuple(cell))
        )
    return LandmarkTable(
        cells=cells,
        distance=distance,
        shape=shape,
        margin=float(distance.max(initial=0.0)) * MARGIN,
        builder=builder,
        goal_slack=goal_slack,
        goal_detour=goal_detour,
        exact_only=exact_only,
    )


def _astar_reference(
    free: NDArray[np.bool_],
    source: tuple[int, int, int],
    corner_cutting: bool,
    guide: NDArray[np.float64],
    bound: float,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], float]:
    """The kernel's search in Python: (distances, settled, smallest key left open)."""
    nx, ny, nz = (int(s) for s in free.shape)
    n = nx * ny * nz
    dist = np.full(n, np.inf)
    done = np.zeros(n, np.bool_)
    corners = [(1, 1, 1)] if corner_cutting else list(itertools.product((0, 1), repeat=3))
    moves = [
        (tuple(int(v) for v in o), float(w)) for o, w in zip(OFFSETS, MOVE_LENGTHS, strict=True)
    ]

    def inside(x: int, y: int, z: int) -> bool:
        return 0 <= x < nx and 0 <= y < ny and 0 <= z < nz and bool(free[x, y, z])

    def flat(x: int, y: int, z: int) -> int:
        return (x * ny + y) * nz + z

    s = flat(*source)
    dist[s] = 0.0
    heap = [(float(guide[s]), s)]
    while heap and heap[0][0] <= bound:
        _, v = heapq.heappop(heap)
        if done[v]:
            continue
        done[v] = True
        x, y, z = v // (ny * nz), (v // nz) % ny, v % nz
        for (dx, dy, dz), w in moves:
            if not all(inside(x + a * dx, y + b * dy, z + c * dz) for a, b, c in corners):
                continue
            u = flat(x + dx, y + dy, z + dz)
            if guide[u] >= 0.0 and not done[u] and dist[v] + w < dist[u]:
                dist[u] = dist[v] + w
                heapq.heappush(heap, (dist[u] + float(guide[u]), u))
    while heap and done[heap[0][1]]:
        heapq.heappop(heap)
    return dist, done, heap[0][0] if heap else math.inf


def distance_field_reference(
    free: NDArray[np.bool_], source: tuple[int, int, int], corner_cutting: bool
) -> NDArray[np.float64]:
    """Pure-Python specification of :meth:`~dtapp.kernels.distance_field.FieldBuilder.full`
    (equal to it bit for bit)."""
    dist, done, _ = _astar_reference(free, source, corner_cutting, np.zeros(free.size), math.inf)
    return np.where(done, dist, UNREACHABLE)


def goal_field_reference(
    free: NDArray[np.bool_],
    goal: tuple[int, int, int],
    corner_cutting: bool,
    guide: NDArray[np.float64],
    slack: float,
) -> NDArray[np.float64]:
    """Pure-Python specification of :meth:`~dtapp.kernels.distance_field.FieldBuilder.towards`
    (equal to it bit for bit)."""
    _, ny, nz = free.shape
    g = (goal[0] * ny + goal[1]) * nz + goal[2]
    dist, done, k = _astar_reference(free, goal, corner_cutting, guide, float(guide[g]) + slack)
    low = np.where((guide >= 0) & (k < math.inf), np.maximum(k - guide, 0.0), UNREACHABLE)
    return np.where(done, dist, low)
