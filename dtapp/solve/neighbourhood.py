"""What an LNS neighbourhood heuristic sees: the current plan and its collision graph
(the paper's Sec. 4.5).

A heuristic is called once per repair iteration with a :class:`RepairState` and returns the
fleet rows to replan. It runs in Python (once per iteration, not in any search loop).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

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

    _moves: tuple[NDArray[Any], ...] | None = field(
        default=None, init=False, repr=False, compare=False
    )

    def closest_approach(
        self, point: NDArray[np.float64], t_lo: float, t_hi: float
    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Rows airborne at some instant of ``[t_lo, t_hi]`` and the least distance
        (metres) of each from ``point`` (metres) meanwhile, rows ascending."""
        if self._moves is None:
            self._moves = _moves(self.paths)
        rows, t0, t1, c0, c1 = self._moves
        live = np.flatnonzero((t0 <= t_hi) & (t1 >= t_lo))
        if not len(live):
            return np.zeros(0, np.int64), np.zeros(0)
        vs = self.scenario.grid.voxel_size
        dt = np.maximum(t1[live] - t0[live], 1e-12)
        s0 = np.clip((t_lo - t0[live]) / dt, 0.0, 1.0)
        s1 = np.clip((t_hi - t0[live]) / dt, 0.0, 1.0)
        a, step = c0[live] * vs, (c1[live] - c0[live]) * vs
        length2 = np.einsum("ij,ij->i", step, step)
        along = np.einsum("ij,ij->i", point - a, step) / np.maximum(length2, 1e-12)
        best = np.clip(along, s0, s1)
        gap = np.linalg.norm(a + best[:, None] * step - point, axis=1)
        found, inverse = np.unique(rows[live], return_inverse=True)
        least = np.full(len(found), np.inf)
        np.minimum.at(least, inverse, gap)
        return found, least

    def positions_at(self, t: float) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Rows airborne at ``t`` (in the order of ``paths``) and their positions (metres)."""
        if self._moves is None:
            self._moves = _moves(self.paths)
        rows, t0, t1, c0, c1 = self._moves
        live = np.flatnonzero((t0 <= t) & (t < t1))
        w = (t - t0[live]) / (t1[live] - t0[live])
        points = c0[live] + w[:, None] * (c1[live] - c0[live])
        return rows[live], points * self.scenario.grid.voxel_size


def _moves(paths: dict[int, UavPath]) -> tuple[NDArray[Any], ...]:
    """Every path's consecutive waypoint pairs as flat arrays, paths in order: row, start
    and end time, start and end voxel. At any time each path has at most one pair with
    ``t0 <= t < t1`` (its times never decrease)."""
    parts = [(row, path) for row, path in paths.items() if len(path) >= 2]
    if not parts:
        empty = np.zeros(0)
        cells = np.zeros((0, 3), np.int64)
        return np.zeros(0, np.int64), empty, empty, cells, cells
    rows = np.concatenate([np.full(len(p) - 1, r, np.int64) for r, p in parts])
    t0 = np.concatenate([p.times[:-1] for _, p in parts])
    t1 = np.concatenate([p.times[1:] for _, p in parts])
    c0 = np.concatenate([p.cells[:-1] for _, p in parts])
    c1 = np.concatenate([p.cells[1:] for _, p in parts])
    return rows, t0, t1, c0, c1


class Led(list[int]):
    """A heuristic's rows whose first ``lead`` are replanned first, in their order; the
    solver orders the rest (``PlanConfig.repair_order``)."""

    def __init__(self, rows: list[int], lead: int) -> None:
        super().__init__(rows)
        self.lead = lead


Neighbourhood = Callable[[RepairState, int, np.random.Generator], list[int]]
"""``(state, size N, rng) -> rows to replan`` (a non-empty subset of the planned rows; a
:class:`Led` list to have some replanned first)."""
