"""The soft-obstacle questions of one leg search (the paper's Sec. 4.2, soft conflicts),
answered exactly and slowly with NumPy: the reference that the compiled traffic queries of
:mod:`dtapp.kernels.traffic` are tested against, and that :mod:`~dtapp.search.sfipp_reference`
asks.

Each answer follows FORMATS.md rule 5 (continuous-time closest approach of two spheres) with
the occupancy windows of :mod:`dtapp.kernels.occupancy`."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.occupancy import (
    PLAN_MARGIN,
    SoftObstacles,
    Vec,
    ball_exit,
    ball_window,
    hover_entry,
    move_window,
)
from dtapp.kernels.traffic import LATE_MARGIN, TrafficIndex
from dtapp.search.goal_windows import goal_blocks
from dtapp.search.legs import LegRequest

Cell = tuple[int, int, int]


def soft_obstacles(index: TrafficIndex) -> SoftObstacles:
    """The NumPy store holding the living segments of ``index`` (as they were inserted)."""
    segments = index.segments()
    store = SoftObstacles(radius=index.radius, safety_buffer=index.safety_buffer)
    store.uav, store.t0, store.t1 = segments.uav, segments.t0, segments.t1
    store.p0, store.p1 = segments.p0, segments.p1
    store.hard = frozenset(index.hard_rows())
    return store


class ReferenceTraffic:
    """The soft-obstacle questions of one leg, answered exactly (slowly) with NumPy."""

    def __init__(
        self, soft: SoftObstacles | TrafficIndex | None, self_row: int, radius: float, vs: float
    ) -> None:
        if isinstance(soft, TrafficIndex):
            soft = soft_obstacles(soft)
        self.soft = soft if soft is not None and len(soft.uav) else None
        self.hard: frozenset[int] = frozenset() if self.soft is None else self.soft.hard
        """Rows no move may meet (see ``SoftObstacles.hard``)."""
        self.self_row = self_row
        self.radius = radius
        self.vs = vs
        if self.soft is not None:
            others = float(self.soft.radius.max())
            self.reach = others + radius + self.soft.safety_buffer + PLAN_MARGIN

    def _segments(self, t_lo: float, t_hi: float, a: Vec, b: Vec) -> list[int]:
        assert self.soft is not None
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        idx = self.soft.candidates(t_lo, t_hi, lo, hi, self.reach)
        return [int(k) for k in idx if int(self.soft.uav[k]) != self.self_row]

    def _rho(self, k: int) -> float:
        assert self.soft is not None
        other = float(self.soft.radius[int(self.soft.uav[k])])
        return self.radius + other + self.soft.safety_buffer + PLAN_MARGIN

    def _geometry(self, k: int) -> tuple[Vec, Vec, float, float]:
        assert self.soft is not None
        a, b = float(self.soft.t0[k]), float(self.soft.t1[k])
        x0, y0, z0 = self.soft.p0[k].tolist()
        x1, y1, z1 = self.soft.p1[k].tolist()
        dt = b - a
        return (x0, y0, z0), ((x1 - x0) / dt, (y1 - y0) / dt, (z1 - z0) / dt), a, b

    def _point(self, c: Cell) -> Vec:
        return (c[0] * self.vs, c[1] * self.vs, c[2] * self.vs)

    def transition(
        self, here: Cell, there: Cell, g: float, hover: bool, x: float, d: float
    ) -> set[int]:
        """UAVs met by hovering at ``here`` from ``g`` (if ``hover``) then moving at ``x``."""
        if self.soft is None:
            return set()
        h, h2 = self._point(here), self._point(there)
        v = ((h2[0] - h[0]) / d, (h2[1] - h[1]) / d, (h2[2] - h[2]) / d)
        met: set[int] = set()
        for k in self._segments(g if hover else x, x + d, h, h2):
            q0, u, a, b = self._geometry(k)
            rho = self._rho(k)
            if hover and x > g and x > hover_entry(h, g, q0, u, a, b, rho):
                met.add(int(self.soft.uav[k]))
                continue
            window = move_window(h, v, d, q0, u, a, b, rho)
            if window is not None and window[0] < x < window[1]:
                met.add(int(self.soft.uav[k]))
        return met

    def free_departure(
        self,
        here: Cell,
        there: Cell,
        g: float,
        hover: bool,
        x: float,
        d: float,
        x_max: float,
        wait: float = 0.0,
        late: bool = False,
    ) -> float:
        """Earliest departure in ``[x, x_max]`` whose transition meets nobody, or ``inf``;
        with ``wait > 0`` the hover of ``wait`` seconds at ``there`` on arrival (the
        handover at the goal) must meet nobody too.

        With ``late`` (the *late entry*, ``wait`` 0): each window of departures that meet
        someone reaches ``LATE_MARGIN`` past its end, and the answer is sought from the end
        of the first window ending after ``x`` (least start, then least end), ``inf``
        without one. From a try that meets nobody, it waits for the next traffic to pass
        instead of leaving first."""
        assert self.soft is not None
        h, h2 = self._point(here), self._point(there)
        v = ((h2[0] - h[0]) / d, (h2[1] - h[1]) / d, (h2[2] - h[2]) / d)
        margin = LATE_MARGIN if late else 0.0
        windows: list[tuple[float, float]] = []
        latest = x_max
        for k in self._segments(g if hover else x, x_max + d + wait, h, h2):
            q0, u, a, b = self._geometry(k)
            rho = self._rho(k)
            if hover:
                latest = min(latest, hover_entry(h, g, q0, u, a, b, rho))
            window = move_window(h, v, d, q0, u, a, b, rho)
            if window is not None:
                windows.append((window[0], window[1] + margin))
            if wait > 0.0:
                t_in, t_out = ball_window(h2, q0, u, a, b, rho)
                if t_in < t_out:
                    windows.append((t_in - d - wait, t_out - d))
        windows.sort()
        if late:
            after = [w for w in windows if w[1] > x]
            if not after:
                return math.inf
            x = after[0][1]
        moved = True
        while moved:
            moved = False
            for lo, hi in windows:
                if lo < x < hi:
                    x, moved = hi, True
        return x if x <= latest else math.inf

    def free_until(self, cell: Cell, g: float, horizon: float) -> float:
        """Until when a hover at ``cell`` from ``g`` meets nobody (``g + horizon`` at most,
        ``inf`` without traffic): the window in which an arrival at ``g`` dominates later ones."""
        if self.soft is None:
            return math.inf
        p = self._point(cell)
        until = g + horizon
        for k in self._segments(g, until, p, p):
            q0, u, a, b = self._geometry(k)
            until = min(until, hover_entry(p, g, q0, u, a, b, self._rho(k)))
        return until

    def exits(self, cell: Cell, t_from: float, t_to: float) -> list[float]:
        """Instants in ``(t_from, t_to]`` at which some traffic leaves ``cell``'s reach."""
        if self.soft is None:
            return []
        p = self._point(cell)
        out = set()
        for k in self._segments(t_from, t_to, p, p):
            q0, u, a, b = self._geometry(k)
            t = ball_exit(p, q0, u, a, b, self._rho(k))
            if t_from < t <= t_to:
                out.add(t)
        return sorted(out)

    def goal_blocks(self, request: LegRequest) -> NDArray[np.float64]:
        """Arrival times at the goal from which no conflict-free approach and hover of the
        handover is possible (:func:`dtapp.search.goal_windows.goal_blocks`)."""
        if self.soft is None:
            return np.zeros((0, 2), np.float64)
        return goal_blocks(self.soft, self.vs, request, self.self_row)

    def goal_wait(self, goal: Cell, t: float, wait: float) -> set[int]:
        """UAVs met while hovering at ``goal`` on ``[t, t + wait]``."""
        if self.soft is None or wait <= 0.0:
            return set()
        p = self._point(goal)
        met: set[int] = set()
        for k in self._segments(t, t + wait, p, p):
            q0, u, a, b = self._geometry(k)
            if hover_entry(p, t, q0, u, a, b, self._rho(k)) < t + wait:
                met.add(int(self.soft.uav[k]))
        return met
