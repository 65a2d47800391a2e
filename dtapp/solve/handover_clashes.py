"""Pairs of UAVs that no plan can serve together: handovers too close in space and time.

An extension of the rejection rule of the paper's Sec. 4.4 (a UAV that no path can serve is
rejected) from one UAV to two. Two roundtrip UAVs ``i`` and ``j`` whose delivery voxels are
closer than their separation ``D = r_i + r_j + safety_buffer`` (FORMATS.md rule 5) conflict
whenever both hand over at once, so in any valid plan one handover ends before the other
starts. If ``i`` goes first and leaves its delivery at ``t_d >= a_i + w_i``:

- at ``t_d`` UAV ``j`` is still on the ground (it then needs the whole flight from its hub,
  at least ``|hub_j - delivery_j|`` metres) or in the air at least ``D`` from ``delivery_i``,
  hence at least ``D - |delivery_i - delivery_j|`` metres from its own delivery;
- when ``j`` arrives, ``i`` has landed (it flew at least ``|delivery_i - hub_i|``) or is at
  least ``D`` from ``delivery_j``, so it flew at least ``D - |delivery_i - delivery_j|``.

So ``a_j >= e_i + w_i + s`` with ``e_i`` the earliest arrival of ``i`` (take-off at
``t_init``, shortest static flight) and ``s`` the larger of the two flight times; with
``a_j <= deadline_j`` this order is impossible when ``e_i + w_i + s > deadline_j``. When
both orders are impossible, the pair is a *handover clash*: whatever the other UAVs do, one
of the two must go unserved. The planner then rejects the one later in the priority order,
naming the other, instead of searching for a plan that cannot exist (the paper's method
would repair the pair until its time runs out).

Decisions:

- the test is a proof, never a guess: only roundtrip UAVs with a handover and a deadline
  qualify, every bound is a lower bound (shortest static flight from the hubs' distance
  fields, ignoring NFZs and traffic, which only delay), and each order is ruled out only
  when it misses the deadline by more than :data:`MARGIN` (far above the validator's
  tolerances);
- of a clashing pair the UAV later in the priority order is rejected; a UAV already rejected
  for one clash settles every other clash it is part of.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from dtapp.formats.tolerances import SEPARATION_TOL
from dtapp.kernels.distance_field import FieldBuilder
from dtapp.model import Scenario, octile3d
from dtapp.search.landmarks import LandmarkTable

MARGIN = 1e-3
"""Seconds by which an order must miss a deadline before it is ruled out."""

NEAR_OCTILE = 2.0
"""Voxel edges over the octile distance that a first, cheap flight query explores."""


def missing_separation(scenario: Scenario, a: int, b: int) -> float:
    """Metres by which fleet rows ``a`` and ``b``'s deliveries are closer than their
    separation (negative: farther)."""
    fleet = scenario.fleet
    gap = float(np.linalg.norm((fleet.delivery[a] - fleet.delivery[b]) * scenario.grid.voxel_size))
    return float(fleet.radius[a] + fleet.radius[b] + scenario.safety_buffer) - gap


def neighbouring_handovers(scenario: Scenario, a: int, b: int) -> bool:
    """Whether fleet rows ``a`` and ``b`` are roundtrip UAVs with handovers whose delivery
    voxels are closer than their separation: one must leave before the other arrives."""
    fleet = scenario.fleet
    if fleet.outbound[a] or fleet.outbound[b] or fleet.wait[a] <= 0 or fleet.wait[b] <= 0:
        return False
    return missing_separation(scenario, a, b) > 0.0


ORDER_GROUP = 5
"""Most neighbouring handovers whose orders :func:`handover_order` enumerates."""


def neighbouring_group(scenario: Scenario, seed: int, among: Sequence[int]) -> list[int]:
    """``seed`` and the rows of ``among`` linked to it by chains of neighbouring handovers
    whose handovers may overlap in time (from the earliest arrival by the octile bound to
    the deadline plus the wait), nearest links first, at most :data:`ORDER_GROUP`."""
    fleet = scenario.fleet
    rows = np.asarray(sorted(set(among) | {seed}), np.int64)
    opens = _earliest_arrivals(scenario, rows)
    closes = fleet.deadline[rows] + fleet.wait[rows]
    where = {int(r): k for k, r in enumerate(rows)}
    group, todo = [seed], [seed]
    while todo and len(group) < ORDER_GROUP:
        k = where[todo.pop(0)]
        overlap = (opens <= closes[k]) & (closes >= opens[k])
        offsets = (fleet.delivery[rows] - fleet.delivery[rows[k]]).astype(np.float64)
        gaps = np.linalg.norm(offsets, axis=1)
        for m in np.argsort(gaps, kind="stable").tolist():
            row = int(rows[m])
            if len(group) >= ORDER_GROUP:
                break
            if overlap[m] and row not in group and neighbouring_handovers(scenario, rows[k], row):
                group.append(row)
                todo.append(row)
    return group


def handover_order(scenario: Scenario, rows: Sequence[int]) -> list[int]:
    """The order in which the neighbouring handovers ``rows`` (at most :data:`ORDER_GROUP`)
    should hand over: of all orders, the one that leaves the most slack to the tightest
    deadline, each UAV arriving at its earliest by the octile bound or, if later, once every
    neighbour before it has handed over and cleared (the bound of the module docstring);
    ties: the earlier deadlines first. A guide for the repair, not a proof: the bounds
    ignore obstacles."""
    fleet = scenario.fleet
    vs = scenario.grid.voxel_size
    by_deadline = sorted(rows, key=lambda r: (float(fleet.deadline[r]), r))[:ORDER_GROUP]
    bounds = _earliest_arrivals(scenario, by_deadline).tolist()
    earliest = dict(zip(by_deadline, bounds, strict=True))
    home = {r: float(np.linalg.norm((fleet.delivery[r] - fleet.hub[r]) * vs)) for r in by_deadline}
    best: tuple[int, ...] = ()
    best_slack = -np.inf
    for order in itertools.permutations(by_deadline):
        arrive: dict[int, float] = {}
        slack = np.inf
        for j in order:
            a = earliest[j]
            for i, at in arrive.items():
                if not neighbouring_handovers(scenario, i, j):
                    continue
                need = missing_separation(scenario, i, j)
                clear = max(
                    min(need, home[j]) / float(fleet.speed[j]),
                    min(need, home[i]) / float(fleet.speed[i]),
                )
                a = max(a, at + float(fleet.wait[i]) + clear)
            arrive[j] = a
            slack = min(slack, float(fleet.deadline[j]) - a)
        if slack > best_slack:
            best, best_slack = order, slack
    return [int(r) for r in best]


def _earliest_arrivals(scenario: Scenario, rows: Sequence[int] | NDArray[np.int64]) -> Any:
    """Lower bounds of the rows' arrivals at their deliveries: take-off at ``t_init`` and
    the octile distance, obstacles ignored."""
    fleet = scenario.fleet
    rows = np.asarray(rows, np.int64)
    flight = octile3d(fleet.hub[rows], fleet.delivery[rows]) * scenario.grid.voxel_size
    return fleet.t_init[rows] + flight / fleet.speed[rows]


@dataclass(frozen=True)
class Clash:
    """Two UAVs (fleet rows) that cannot both be served: ``rejected`` yields to ``kept``."""

    kept: int
    rejected: int
    gap: float
    """Metres between the two delivery voxels' centres."""
    separation: float
    """``r_i + r_j + safety_buffer``: the distance they must keep."""

    def reason(self, ids: Sequence[str]) -> str:
        return (
            f"cannot be served together with {ids[self.kept]}: the deliveries are "
            f"{self.gap:.2f} m apart, closer than their separation of {self.separation:.2f} m, "
            "and neither handover can end before the other's deadline"
        )


class _Flights:
    """Whether a UAV's shortest static flight from hub to delivery is at most some length.

    From a hub's distance field when ``landmarks`` has one (exact, a lookup); otherwise an
    A* from the hub guided by the octile distance to the delivery and stopped at the length
    asked about (:meth:`FieldBuilder.towards`: exact below it, a proven lower bound above),
    so a query settles only the voxels of shorter flights."""

    def __init__(
        self,
        scenario: Scenario,
        free: NDArray[np.bool_],
        corner_cutting: bool,
        landmarks: LandmarkTable | None,
    ) -> None:
        self.scenario = scenario
        self.free = free
        self.corner_cutting = corner_cutting
        self.landmarks = landmarks
        self._builder: FieldBuilder | None = None
        self._cells: NDArray[np.int64] | None = None

    def within(self, row: int, limit: float) -> bool:
        """Whether UAV ``row`` can fly from its hub to its delivery in ``limit`` metres."""
        fleet = self.scenario.fleet
        edges = limit / self.scenario.grid.voxel_size
        hub = tuple(int(c) for c in fleet.hub[row])
        _, ny, nz = self.free.shape
        x, y, z = (int(c) for c in fleet.delivery[row])
        delivery = (x * ny + y) * nz + z
        if self.landmarks is not None and (landmark := self.landmarks.row_of(hub)) >= 0:
            distance = float(self.landmarks.distance[landmark, delivery])
            return 0.0 <= distance <= edges
        if not self.free[x, y, z]:
            return False
        if self._builder is None or self._cells is None:
            self._builder = FieldBuilder(self.free, self.corner_cutting)
            self._cells = np.indices(self.free.shape).reshape(3, -1).T
        guide = np.ascontiguousarray(octile3d(self._cells, fleet.delivery[row]))
        start = (hub[0] * ny + hub[1]) * nz + hub[2]
        # most flights are within a few edges of the octile estimate: try that first
        for slack in dict.fromkeys((min(NEAR_OCTILE, edges - guide[start]), edges - guide[start])):
            field = self._builder.towards(hub, guide, float(slack))
            if 0.0 <= field[delivery] <= guide[start] + slack:
                return True
        return False


def handover_clashes(
    scenario: Scenario,
    free: NDArray[np.bool_],
    corner_cutting: bool,
    order: Sequence[int],
    landmarks: LandmarkTable | None = None,
) -> list[Clash]:
    """The clashes to settle, each naming the UAV to reject (see the module docstring).

    ``order`` is the priority order (earlier rows are kept); ``free`` and ``corner_cutting``
    are the search space's; ``landmarks``, when given, supplies the hubs' fields."""
    fleet = scenario.fleet
    vs = scenario.grid.voxel_size
    rank = np.empty(len(fleet), np.int64)
    rank[np.asarray(order, np.int64)] = np.arange(len(order))
    eligible = np.flatnonzero(~fleet.outbound & (fleet.wait > 0) & np.isfinite(fleet.deadline))
    if len(eligible) < 2:
        return []
    point = fleet.delivery[eligible].astype(np.float64) * vs
    reach = 2.0 * float(fleet.radius[eligible].max()) + scenario.safety_buffer
    candidates = cKDTree(point).query_pairs(reach, output_type="ndarray")
    flights = _Flights(scenario, free, corner_cutting, landmarks)
    delivery_m = fleet.delivery.astype(np.float64) * vs
    home = np.linalg.norm(delivery_m - fleet.hub.astype(np.float64) * vs, axis=1)
    clashes: list[Clash] = []
    settled: set[int] = set()
    pairs = []
    for a, b in eligible[candidates].tolist():
        first, second = (a, b) if rank[a] < rank[b] else (b, a)
        pairs.append((int(rank[second]), int(rank[first]), first, second))
    # each UAV, in priority order, yields to any clashing UAV kept before it
    for _, _, first, second in sorted(pairs):
        if first in settled or second in settled:
            continue
        separation = float(fleet.radius[first] + fleet.radius[second] + scenario.safety_buffer)
        gap = float(np.linalg.norm(delivery_m[first] - delivery_m[second]))
        reach_needed = separation - SEPARATION_TOL - gap
        if reach_needed <= 0.0:
            continue
        if _order_possible(first, second, reach_needed, scenario, flights, home):
            continue
        if _order_possible(second, first, reach_needed, scenario, flights, home):
            continue
        if not (_servable(first, scenario, flights) and _servable(second, scenario, flights)):
            continue  # the planner rejects the unservable one on its own; the other may fly
        clashes.append(Clash(kept=first, rejected=second, gap=gap, separation=separation))
        settled.add(second)
    return clashes


def _servable(row: int, scenario: Scenario, flights: _Flights) -> bool:
    """Whether the shortest static flight alone meets the deadline."""
    fleet = scenario.fleet
    budget = fleet.deadline[row] + MARGIN - fleet.t_init[row]
    return flights.within(row, float(budget * fleet.speed[row]))


def _order_possible(
    i: int,
    j: int,
    reach_needed: float,
    scenario: Scenario,
    flights: _Flights,
    home: NDArray[np.float64],
) -> bool:
    """Whether ``i`` handing over before ``j`` is not ruled out (cheap bound first)."""
    fleet = scenario.fleet
    vs = scenario.grid.voxel_size
    clear = max(
        min(reach_needed, float(home[j])) / float(fleet.speed[j]),
        min(reach_needed, float(home[i])) / float(fleet.speed[i]),
    )
    latest = float(fleet.deadline[j]) + MARGIN - float(fleet.wait[i]) - clear
    if fleet.deadline[i] <= latest:
        return True  # a servable ``i`` arrives by its deadline, early enough
    octile = float(octile3d(fleet.hub[i], fleet.delivery[i])) * vs
    budget = float((latest - fleet.t_init[i]) * fleet.speed[i])
    return octile <= budget and flights.within(i, budget)
