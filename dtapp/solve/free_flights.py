"""Each UAV's roundtrip as if it flew alone, and the UAVs in its way: what the neighbourhood
heuristics (``blockers``) and the flowtime improvement (:mod:`dtapp.solve.improve`) start
from."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from dtapp.kernels.conflicts import ConflictIndex
from dtapp.model import UavPath
from dtapp.segments import path_segments
from dtapp.solve.roundtrip import plan_roundtrip
from dtapp.solve.run import FIRST_EXPANSION_CAP, Run


class FreeFlights:
    """Each UAV's roundtrip planned as if it flew alone, planned once when first asked for;
    the UAVs in its way are those whose current paths conflict with it."""

    def __init__(self, run: Run) -> None:
        self._run = run
        self._paths: dict[int, UavPath | None] = {}

    def known(self, row: int) -> UavPath | None:
        """The free flight of ``row`` if it was planned already."""
        return self._paths.get(row)

    def path(self, row: int) -> UavPath | None:
        if row not in self._paths:
            run = self._run
            options = replace(run.options, max_expansions=FIRST_EXPANSION_CAP)
            result = plan_roundtrip(run.scenario, run.space, row, options, run.leg_planner)
            run.expanded += result.expanded
            self._paths[row] = result.path
        return self._paths[row]

    def blockers(self, index: ConflictIndex, row: int) -> list[int]:
        path = self.path(row)
        if path is None:
            return []
        scenario = self._run.scenario
        hits = index.query(
            path_segments(path, row, scenario.grid.voxel_size),
            float(scenario.fleet.radius[row]),
            exclude=row,
        )
        by_time = np.lexsort((hits.b, hits.time))
        return list(dict.fromkeys(int(r) for r in hits.b[by_time]))
