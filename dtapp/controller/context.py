"""What every batch of one controller plans with, built once and kept while it holds: the
map and the no-fly zones announced so far, the safe intervals (rebuilt only when a zone is
announced), the hubs' landmark fields (rebuilt only when a new hub appears), and the
planner's parts."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from dtapp.config import PlanConfig
from dtapp.kernels.sfipp import MAX_LANDMARKS
from dtapp.model import Fleet, NoFlyZone, Scenario
from dtapp.plugin_manager import Parts, default_parts
from dtapp.search.landmarks import GOAL_SLACK, LandmarkTable, hub_landmarks
from dtapp.search.legs import SearchOptions, SearchSpace
from dtapp.search.planner import LegPlanner, search_space
from dtapp.solve.run import search_options

GOAL_DETOUR = GOAL_SLACK
"""Voxel edges of detour (beyond the octile distance) up to which an outbound leg goes
without a goal row (:attr:`~dtapp.search.landmarks.LandmarkTable.goal_detour`)."""

WINDOW_EXPANSIONS = 20_000
"""Expansion cap of a take-off window's try (``SearchOptions.window_expansions``; the batch
planner's is 50,000). A try that fails costs its cap and is followed by the full search; on
the 8-hub city day's first 1,500 requests, 20,000 decided every request as 50,000 did with
a fifth fewer expansions."""


def window_expansions(max_expansions: int) -> int:
    """The cap of each take-off window's try: :data:`WINDOW_EXPANSIONS`, and at most a third
    of the full search's cap, so that the three tries that may come before the full search
    cost no more than it can (the service's cap of 2,500 gives 833; the replay's 100,000
    keeps 20,000). Of 781 take-off window tries that found a path in two service runs, 5 took
    more than 10,000 expansions; 86 others stopped at 20,000, a sixth of the planning time."""
    return max(1, min(WINDOW_EXPANSIONS, max_expansions // 3))


class PlanningContext:
    """The static side of the controller's planning (see the module docstring)."""

    def __init__(
        self,
        map_scenario: Scenario,
        config: PlanConfig,
        max_expansions: int,
        parts: Parts | None = None,
        hubs: tuple[tuple[int, int, int], ...] = (),
    ) -> None:
        parts = parts or default_parts()
        self.map = map_scenario
        self.config = config
        self.zones: tuple[NoFlyZone, ...] = tuple(map_scenario.no_fly_zones)
        self.leg_planner: LegPlanner = parts["planner"].create(config.planner)
        self.neighbourhood = parts["neighbourhood"].create(config.neighbourhood)
        self._options = replace(
            search_options(config, parts),
            max_expansions=max_expansions,
            window_expansions=window_expansions(max_expansions),
        )
        self._mask = map_scenario.obstacle_mask
        self._space: SearchSpace | None = None
        self._known_hubs = frozenset(hubs)
        """Hubs known in advance: in every table from the first on."""
        self._hubs: set[tuple[int, int, int]] = set()
        self._landmarks: LandmarkTable | None = None

    def release(self) -> None:
        """Drop the landmark fields and the safe intervals (the next batch rebuilds them):
        a replay that has decided its stream frees them before it assembles the airspace."""
        self._landmarks = None
        self._hubs = set()
        self._space = None

    def add_zone(self, zone: NoFlyZone) -> None:
        self.zones = (*self.zones, zone)
        self._space = None

    def scenario(self, fleet: Fleet) -> Scenario:
        """The map with every zone announced so far and ``fleet``."""
        scenario = Scenario(
            grid=self.map.grid,
            fleet=fleet,
            name=self.map.name,
            safety_buffer=self.map.safety_buffer,
            obstacles=self.map.obstacles,
            no_fly_zones=self.zones,
            time_origin=self.map.time_origin,
            extensions=self.map.extensions,
        )
        scenario.__dict__["obstacle_mask"] = self._mask  # the cached_property, shared
        return scenario

    def space(self, scenario: Scenario) -> SearchSpace:
        """The search space of the current zones (``scenario`` must carry them)."""
        if self._space is None:
            self._space = search_space(scenario)
        return self._space

    def hub_cells(self) -> np.ndarray:
        """``(k, 3)`` every hub whose landmark field :meth:`options` has computed, sorted."""
        return np.array(sorted(self._hubs), np.int64).reshape(-1, 3)

    def options(self, hubs: np.ndarray) -> SearchOptions:
        """The search options, with the landmark fields of every hub seen so far (when
        ``landmarks`` is on and they are few enough)."""
        if self.config.landmarks != "auto":
            return self._options
        new = {(int(h[0]), int(h[1]), int(h[2])) for h in np.asarray(hubs).reshape(-1, 3)}
        new |= self._known_hubs
        if not new <= self._hubs:
            self._hubs |= new
            cells = np.array(sorted(self._hubs), np.int64)
            corner = self.map.grid.corner_cutting
            self._landmarks = hub_landmarks(
                ~self._mask,
                cells,
                corner,
                limit=MAX_LANDMARKS - 1,
                known=self._landmarks,
                exact_only=True,
                goal_detour=GOAL_DETOUR,
            )
        return replace(self._options, landmarks=self._landmarks)
