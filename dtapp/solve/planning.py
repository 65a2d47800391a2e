"""The entry point of planning: the solver that ``config.solver`` names, with the kernels
compiled (or loaded from the cache) before the clock starts."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from dtapp.config import PlanConfig
from dtapp.kernels.conflicts import Segments
from dtapp.kernels.traffic import TrafficIndex
from dtapp.model import Scenario, Solution
from dtapp.plugin_manager import Parts, default_parts
from dtapp.search.legs import LegRequest, SearchOptions
from dtapp.search.planner import LegPlanner, search_space
from dtapp.solve.run import Progress

Solver = Callable[[Scenario, PlanConfig, "Parts | None", "Progress | None"], Solution]
"""``(scenario, config, parts, progress) -> Solution``: what a solver plugin's factory returns."""


def plan(
    scenario: Scenario, config: PlanConfig | None = None, progress: Progress | None = None
) -> Solution:
    """Plan every UAV of ``scenario`` with the solver ``config.solver`` names.

    The kernels are compiled (or loaded from the cache) before the clock starts: the
    solution's ``stats.compile_s`` is that time, ``stats.runtime_s`` the planning time."""
    config = config or PlanConfig()
    parts = default_parts()
    solver = parts["solver"].create(config.solver)
    compile_s = warm_up(scenario, parts["planner"].create(config.planner))
    solution: Solution = solver(scenario, config, parts, progress)
    stats = dict(solution.stats)
    stats["compile_s"] = compile_s
    return Solution(
        scenario=solution.scenario,
        status=solution.status,
        paths=solution.paths,
        rejected=solution.rejected,
        reasons=solution.reasons,
        stats=stats,
    )


def warm_up(scenario: Scenario, leg_planner: LegPlanner) -> float:
    """Run two trivial legs, alone and beside traffic, so that loading or compiling the
    kernels (the traffic kernel's load alone takes seconds) is not counted as planning."""
    started = time.perf_counter()
    fleet = scenario.fleet
    if len(fleet):
        hub = tuple(int(c) for c in fleet.hub[0])
        request = LegRequest(start=hub, goal=hub, depart=1.0, speed=1.0, exempt=(hub,))  # type: ignore[arg-type]
        space = search_space(scenario)
        options = SearchOptions(default_parts()["pruning"].create("none"))
        leg_planner(space, request, options, None, -1)
        # one segment of UAV 0, far from the hub in time: the index is busy, nobody is met
        traffic = TrafficIndex(fleet.radius, scenario.safety_buffer)
        point = np.array([hub], np.float64) * scenario.grid.voxel_size
        far = Segments(np.zeros(1, np.int32), np.array([1e6]), np.array([1e6 + 1]), point, point)
        traffic.insert(0, far)
        leg_planner(space, request, options, traffic, -1)
    return time.perf_counter() - started
