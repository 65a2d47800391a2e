"""What an LNS neighbourhood heuristic sees: the current plan and its collision graph
(the paper's Sec. 4.5).

A heuristic is called once per repair iteration with a :class:`RepairState` and returns the
fleet rows to replan. It runs in Python (once per iteration, not in any search loop).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dtapp.model import Scenario, UavPath


@dataclass
class RepairState:
    """The plan being repaired."""

    scenario: Scenario
    paths: dict[int, UavPath]
    """Current path per fleet row (rejected UAVs have none)."""
    graph: dict[int, set[int]]
    """Geometric collision graph: row -> rows it conflicts with (rule 5)."""
    first_conflict: dict[tuple[int, int], tuple[float, NDArray[np.float64]]] = field(
        default_factory=dict
    )
    """Per conflicting pair ``(a, b)``, ``a < b``: first conflict time and position of ``a``."""
    blockers: Callable[[int], list[int]] = field(default=lambda row: [])
    """``row ->`` the rows whose current paths conflict with ``row``'s free flight (its
    roundtrip planned as if it flew alone), earliest conflict first: the UAVs in the way of
    its best path. Computed on demand by the solver (a search per UAV, cached)."""

    def conflicting(self) -> list[int]:
        """Rows with at least one conflict, ascending."""
        return sorted(r for r, others in self.graph.items() if others)

    def component(self, row: int) -> list[int]:
        """The connected component of ``row`` in the collision graph, ascending."""
        seen, todo = {row}, [row]
        while todo:
            for nxt in self.graph.get(todo.pop(), ()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return sorted(seen)

    def positions_at(self, t: float) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Rows airborne at ``t`` and their positions (metres)."""
        rows, points = [], []
        vs = self.scenario.grid.voxel_size
        for row, path in self.paths.items():
            times = path.times
            if len(times) < 2 or not times[0] <= t < times[-1]:
                continue
            k = int(np.searchsorted(times, t, side="right")) - 1
            t0, t1 = times[k], times[k + 1]
            w = 0.0 if t1 <= t0 else (t - t0) / (t1 - t0)
            p = path.cells[k] + w * (path.cells[k + 1] - path.cells[k])
            rows.append(row)
            points.append(p * vs)
        return np.array(rows, np.int64), np.array(points, np.float64).reshape(-1, 3)


Neighbourhood = Callable[[RepairState, int, np.random.Generator], list[int]]
"""``(state, size N, rng) -> rows to replan`` (a non-empty subset of the planned rows)."""
