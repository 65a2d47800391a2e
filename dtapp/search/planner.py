"""The single-agent planner's interface (the paper's Sec. 4.2): a leg planner takes the
static search space of a scenario, one leg's request and the other UAVs' paths as soft
obstacles, and returns the leg (:class:`~dtapp.search.legs.LegResult`)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeAlias

from dtapp.kernels.occupancy import SoftObstacles
from dtapp.kernels.traffic import TrafficIndex
from dtapp.model import Scenario
from dtapp.search.intervals import safe_intervals
from dtapp.search.legs import LegRequest, LegResult, SearchOptions, SearchSpace

SoftStore: TypeAlias = TrafficIndex | SoftObstacles
"""The other UAVs' paths: the compiled index (what the solvers keep) or the NumPy store."""

LegPlanner = Callable[[SearchSpace, LegRequest, SearchOptions, SoftStore | None, int], LegResult]
"""``(space, request, options, soft obstacles, the UAV's own row) -> LegResult``; a planner
takes either store."""


def search_space(scenario: Scenario) -> SearchSpace:
    """The static search data of a scenario (free voxels, safe flight intervals)."""
    return SearchSpace(
        free=~scenario.obstacle_mask,
        intervals=safe_intervals(scenario),
        voxel_size=scenario.grid.voxel_size,
        corner_cutting=scenario.grid.corner_cutting,
    )
