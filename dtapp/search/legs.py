"""One leg of a roundtrip as a search problem, and its answer (the paper's Algorithm 1 I/O).

A leg starts at ``start`` at time ``depart`` with the UAV airborne there (the take-off time
of an outbound leg is chosen outside the search, see :mod:`dtapp.solve.roundtrip`), and ends at
the first arrival at ``goal``. Both ends are the UAV's own hub or delivery, which are exempt
from NFZs. Times are those of the UAV's centre at voxel centres (solution rows).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.sfi import SafeIntervals
from dtapp.search.constraints import LegConstraints
from dtapp.search.pruning import PruningTable

if TYPE_CHECKING:
    from dtapp.search.landmarks import LandmarkTable

Heuristic = Literal["octile", "euclidean"]
LegStatus = Literal["found", "unreachable", "deadline", "endurance", "budget"]
"""``budget``: the search stopped at ``SearchOptions.max_expansions`` (it proved nothing)."""


@dataclass(frozen=True, eq=False)
class SearchSpace:
    """The static part of every search on one scenario: free voxels and safe intervals."""

    free: NDArray[np.bool_]
    """``grid.shape``: not an obstacle."""
    intervals: SafeIntervals
    voxel_size: float
    corner_cutting: bool

    @property
    def shape(self) -> tuple[int, int, int]:
        s = self.free.shape
        return (int(s[0]), int(s[1]), int(s[2]))


@dataclass(frozen=True)
class LegRequest:
    """What to plan: from ``start`` (airborne at ``depart``) to the first arrival at ``goal``."""

    start: tuple[int, int, int]
    goal: tuple[int, int, int]
    depart: float
    speed: float
    exempt: tuple[tuple[int, int, int], ...]
    """Voxels free of NFZs for this UAV: its own hub and delivery."""
    latest_arrival: float = math.inf
    """Hard limit on the arrival time at ``goal`` (from the deadline)."""
    latest_arrival_endurance: float = math.inf
    """Hard limit on the arrival time at ``goal`` (from the endurance, take-off known)."""
    on_ground: bool = False
    """The UAV waits on the ground at ``start`` until its first move (an outbound leg): the
    wait is not airborne, conflicts with nobody, and the take-off time is that departure."""
    airborne_budget: float = math.inf
    """With ``on_ground``: the arrival at ``goal`` is at most take-off + this (endurance)."""
    radius: float = 0.0
    """The UAV's radius (for soft conflicts)."""
    goal_wait: float = 0.0
    """Seconds the UAV must stay at ``goal`` (the handover); conflicts during it count."""
    goal_blocks: NDArray[np.float64] | None = field(default=None, compare=False, repr=False)
    """:func:`dtapp.search.goal_windows.goal_blocks` of this request against the soft obstacles it
    is planned with, when the caller has them already (they do not depend on ``depart``);
    ``None``: the planner computes them."""
    constraints: LegConstraints | None = field(default=None, compare=False)
    """Hard constraints on this UAV's own actions (batch CBS/ECBS's branching)."""


@dataclass(frozen=True)
class SearchOptions:
    """How to search: the heuristic and the pruning rule (as a table)."""

    pruning: PruningTable
    heuristic: Heuristic = "octile"
    max_expansions: int = 50_000_000
    max_traffic_wait: float = 120.0
    """Longest wait (s) the search considers to let soft obstacles pass before a move."""
    heuristic_weight: float = 1.0
    """Weight ``w >= 1`` of the heuristic in the search order, ``(c, g + w h)``: 1 is the
    paper's order (earliest arrival among the fewest conflicts); above 1 the arrival is at
    most ``w`` times the optimal remaining flight time later, and far fewer states are
    expanded when traffic forces delays. Deadline and endurance pruning use the plain
    (admissible) ``g + h`` whatever the weight."""
    window_takeoff: bool = True
    """Outbound legs whose earliest arrival the traffic at the delivery blocks first try a
    take-off delayed to the delivery's first clear window (:mod:`dtapp.solve.roundtrip`);
    ``False``: the paper's take-off at ``t_init`` (or an NFZ's closing)."""
    window_expansions: int = 50_000
    """Expansion cap of each window or hub take-off try (:mod:`dtapp.solve.takeoff`); the
    full search that follows a failed try keeps ``max_expansions``."""
    landmarks: LandmarkTable | None = None
    """Distance fields that strengthen the heuristic to ``max(h, landmark bound)``
    (:mod:`dtapp.search.landmarks`); ``None``: the plain heuristic (the paper)."""
    blocked_arrivals: bool = True
    """Raise conflict-free states to the goal's first clear arrival in the order (see
    :mod:`dtapp.search.sfipp_reference`); ``False``: the paper's order ``(c, f)``, with no goal
    blocks whatever the request carries."""
    late_entries: bool = False
    """Also try each conflict-free move into a voxel near the goal at its first free
    departure after the traffic it would next meet has passed (see
    :mod:`dtapp.search.sfipp_reference`): the hover that waits out a neighbour's handover. Off by
    default; the solver turns it on for the second of two neighbouring handovers."""


@dataclass(frozen=True, eq=False)
class LegResult:
    """The leg's rows (``cells`` at ``times``) or why there is none, and search counters."""

    status: LegStatus
    cells: NDArray[np.int64]
    times: NDArray[np.float64]
    expanded: int
    generated: int
    conflicts: int = 0
    """The path's soft conflict count ``c`` (see :mod:`dtapp.search.sfipp_reference`)."""

    @property
    def found(self) -> bool:
        return self.status == "found"

    @property
    def arrival(self) -> float:
        return float(self.times[-1])


def move_duration(
    offset: NDArray[np.int64], voxel_size: float, speed: float
) -> NDArray[np.float64]:
    """Duration of each 26-connected move, exactly as the validator computes it."""
    return np.linalg.norm(np.asarray(offset, np.float64), axis=-1) * voxel_size / speed


def heuristic_time(
    cell: NDArray[np.int64],
    goal: NDArray[np.int64],
    kind: Heuristic,
    voxel_size: float,
    speed: float,
    landmark: float = 0.0,
) -> float:
    """Admissible estimate of the flight time from ``cell`` to ``goal``; ``landmark`` is a
    lower bound of the distance in voxel edges
    (:meth:`dtapp.search.landmarks.LandmarkTable.bound`)."""
    d = np.sort(np.abs(np.asarray(cell, np.int64) - np.asarray(goal, np.int64)))
    if kind == "octile":
        dist = (math.sqrt(3.0) - math.sqrt(2.0)) * d[0] + (math.sqrt(2.0) - 1.0) * d[1] + d[2]
    else:
        dist = math.sqrt(float(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]))
    return max(float(dist), landmark) * voxel_size / speed
