"""The state of one multi-agent run (the paper's Alg. 3): the paths so far, the other UAVs'
paths as soft obstacles in a :class:`~dtapp.kernels.traffic.TrafficIndex`, and how one UAV's
roundtrip is planned and kept (:meth:`Run.plan_one`), with the leg searches capped so that
the time limit is checked between tries.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from dtapp.config import PlanConfig
from dtapp.kernels.traffic import TrafficIndex
from dtapp.model import Scenario, UavPath
from dtapp.plugin_manager import Parts
from dtapp.search.landmarks import hub_landmarks
from dtapp.search.legs import SearchOptions, SearchSpace
from dtapp.search.planner import LegPlanner, search_space
from dtapp.segments import path_segments
from dtapp.solve.handover_clashes import handover_clashes, missing_separation
from dtapp.solve.priority import priority_order
from dtapp.solve.roundtrip import (
    RoundtripResult,
    plan_roundtrip,
    replan_return,
    until_handover_end,
)

CAPPED = "its repair search ran out of expansions"
FIRST_EXPANSION_CAP = 250_000
"""Expansions a leg search may take before the time limit is checked again (then 4x more)."""


class Progress(Protocol):
    """Where a run reports how it is going (the CLI draws it on stderr)."""

    def initial(self, planned: int, total: int) -> None: ...

    def iteration(self, iteration: int, conflicts: int, elapsed: float) -> None: ...

    def improvement(self, iteration: int, flowtime: float, elapsed: float) -> None: ...


class Silent:
    """The progress of a run nobody watches."""

    def initial(self, planned: int, total: int) -> None:
        pass

    def iteration(self, iteration: int, conflicts: int, elapsed: float) -> None:
        pass

    def improvement(self, iteration: int, flowtime: float, elapsed: float) -> None:
        pass


@dataclass
class Run:
    """Mutable state of one run."""

    scenario: Scenario
    config: PlanConfig
    leg_planner: LegPlanner
    options: SearchOptions
    rng: np.random.Generator
    started: float
    soft: TrafficIndex
    space: SearchSpace
    order: list[int]
    """The planning order (:func:`~dtapp.solve.priority.priority_order`)."""
    paths: dict[int, UavPath] = field(default_factory=dict)
    conflicts: dict[int, int] = field(default_factory=dict)
    return_conflicts: dict[int, int] = field(default_factory=dict)
    rejected: dict[int, str] = field(default_factory=dict)
    expanded: int = 0

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def plan_one(
        self, row: int, cap: int | None = None, late_entries: bool = False
    ) -> UavPath | None:
        # Leg searches are capped so that the time limit is checked between tries: a capped
        # try that proved nothing is repeated with a 4x cap (same result as one uncapped
        # search, at most a third more work) unless its likely cost overruns the limit.
        # With ``cap``, one try of at most that many expansions (the reason says CAPPED).
        base = replace(self.options, late_entries=True) if late_entries else self.options
        if cap is not None:
            options = replace(base, max_expansions=cap)
            result = plan_roundtrip(
                self.scenario, self.space, row, options, self.leg_planner, self.soft
            )
            self.expanded += result.expanded
            return self._keep(row, result, CAPPED)
        cap = min(FIRST_EXPANSION_CAP, base.max_expansions)
        while True:
            started = time.perf_counter()
            options = replace(base, max_expansions=cap)
            result = plan_roundtrip(
                self.scenario, self.space, row, options, self.leg_planner, self.soft
            )
            self.expanded += result.expanded
            if not result.stopped or cap >= base.max_expansions:
                break
            cap = min(4 * cap, base.max_expansions)
            if self.elapsed() + 4 * (time.perf_counter() - started) > self.config.time_limit:
                self.rejected[row] = "not planned within the time limit"
                return None
        return self._keep(row, result, result.reason)

    def plan_in_order(self, progress: Progress, hard: bool = False) -> None:
        """The initial plan: every UAV in :attr:`order`, each against the paths before it (a
        handover clash settled before planning, a UAV past the time limit rejected). With
        ``hard`` (PP) a UAV whose best path still has a conflict is rejected."""
        self.plan_rows(self.order, progress, hard)

    def plan_rows(self, rows: list[int], progress: Progress, hard: bool = False) -> None:
        """:meth:`plan_in_order` over ``rows`` alone, in the order given."""
        for k, row in enumerate(rows):
            if row in self.rejected:
                pass
            elif self.elapsed() >= self.config.time_limit:
                self.rejected[row] = "not planned within the time limit"
            elif self.plan_one(row) is not None and hard and self.conflicts[row] > 0:
                self.soft.remove(row)
                del self.paths[row]
                self.rejected[row] = "no conflict-free path meets its deadline and endurance"
            progress.initial(k + 1, len(rows))

    def _keep(self, row: int, result: RoundtripResult, stopped_reason: str) -> UavPath | None:
        if result.path is None:
            self.rejected[row] = stopped_reason if result.stopped else result.reason
            return None
        self.paths[row] = result.path
        self.conflicts[row] = result.conflicts
        self.return_conflicts[row] = result.return_conflicts
        self.soft.insert(row, path_segments(result.path, row, self.scenario.grid.voxel_size))
        return result.path

    def show_until_handover_end(self, row: int, then: int) -> None:
        """Leave only ``row``'s outbound flight and handover in the soft obstacles, before
        ``then`` is planned. When ``then`` is the faster, the handover is shown longer, by the
        difference of the times the two need to fly the missing separation: ``then``, coming
        in as soon as it may, arrives when ``row``, leaving at the handover's end straight
        away from it, is out of reach."""
        fleet, vs = self.scenario.fleet, self.scenario.grid.voxel_size
        need = missing_separation(self.scenario, row, then)
        linger = max(0.0, need / float(fleet.speed[row]) - need / float(fleet.speed[then]))
        shown = until_handover_end(self.scenario, row, self.paths[row], linger)
        self.soft.insert(row, path_segments(shown, row, vs))

    def replan_return(self, row: int) -> None:
        """Plan ``row``'s return leg again against the other UAVs as they are now, from the
        end of the same handover (one try, capped as a first try is); without a new return,
        the old one stays."""
        vs = self.scenario.grid.voxel_size
        self.soft.remove(row)
        capped = replace(
            self.options, max_expansions=min(FIRST_EXPANSION_CAP, self.options.max_expansions)
        )
        result = replan_return(
            self.scenario, self.space, row, self.paths[row], capped, self.leg_planner, self.soft
        )
        self.expanded += result.expanded
        if result.path is not None:
            self.conflicts[row] += result.return_conflicts - self.return_conflicts[row]
            self.return_conflicts[row] = result.return_conflicts
            self.paths[row] = result.path
        self.soft.insert(row, path_segments(self.paths[row], row, vs))


def search_options(config: PlanConfig, parts: Parts) -> SearchOptions:
    """The leg search's options that ``config`` sets (no landmarks)."""
    return SearchOptions(
        pruning=parts["pruning"].create(config.pruning),
        heuristic=config.heuristic,
        max_traffic_wait=config.max_traffic_wait,
        heuristic_weight=config.heuristic_weight,
        window_takeoff=config.window_takeoff,
        blocked_arrivals=config.blocked_arrivals,
    )


def start_run(scenario: Scenario, config: PlanConfig, parts: Parts) -> Run:
    """A run's state before anything is planned: the search space and options, the planning
    order (:attr:`Run.order`), and each UAV of a handover clash already rejected."""
    started = time.perf_counter()
    space = search_space(scenario)
    landmarks = None
    if config.landmarks == "auto":
        landmarks = hub_landmarks(space.free, scenario.fleet.hub, space.corner_cutting)
    options = replace(search_options(config, parts), landmarks=landmarks)
    run = Run(
        scenario=scenario,
        config=config,
        leg_planner=parts["planner"].create(config.planner),
        options=options,
        rng=np.random.default_rng(config.seed),
        started=started,
        soft=TrafficIndex(scenario.fleet.radius, scenario.safety_buffer),
        space=space,
        order=priority_order(scenario, config.seed, config.priority),
    )
    _reject_clashes(run)
    return run


def _reject_clashes(run: Run) -> None:
    """Reject one UAV of each pair that cannot both be served (``config.handover_clashes``)."""
    if run.config.handover_clashes != "reject":
        return
    space = run.space
    scenario = run.scenario
    for clash in handover_clashes(
        scenario, space.free, space.corner_cutting, run.order, run.options.landmarks
    ):
        run.rejected[clash.rejected] = clash.reason(scenario.fleet.ids)
