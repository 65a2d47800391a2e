"""New UAVs whose delivery the approved flights block (FORMATS.md, "Request streams", C2):
rejected before any search, as the paper's deadline bound prunes a leg search (Sec. 4.2)."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from dtapp.search.goal_windows import first_clear, goal_blocks
from dtapp.search.legs import LegRequest, heuristic_time
from dtapp.solve.run import Run

BLOCKED = (
    "its delivery is not clear of the approved flights for its handover at any time from its "
    "earliest arrival to its deadline"
)


def reject_blocked(run: Run, rows: Iterable[int]) -> None:
    """Reject each of ``rows`` (not rejected yet) whose delivery the approved flights block
    from its earliest possible arrival to its deadline. Called while no new UAV is in the
    traffic, so that only approved flights count. A conflict-free arrival must fall outside
    the goal's blocked times (:mod:`dtapp.search.goal_windows`: a necessary condition, a
    lower bound, never a guess), so none exists; the leg search would prove as much only
    after exhausting every conflict-free state up to the deadline."""
    fleet, vs = run.scenario.fleet, run.scenario.grid.voxel_size
    for row in rows:
        deadline = float(fleet.deadline[row])
        if row in run.rejected or math.isnan(deadline):
            continue
        hub, delivery = _cell(fleet.hub[row]), _cell(fleet.delivery[row])
        speed, t_init = float(fleet.speed[row]), float(fleet.t_init[row])
        request = LegRequest(
            start=hub,
            goal=delivery,
            depart=t_init,
            speed=speed,
            exempt=(hub, delivery),
            latest_arrival=deadline,
            on_ground=True,
            radius=float(fleet.radius[row]),
            goal_wait=0.0 if bool(fleet.outbound[row]) else float(fleet.wait[row]),
        )
        earliest = t_init + heuristic_time(np.array(hub), np.array(delivery), "octile", vs, speed)
        if first_clear(goal_blocks(run.soft, vs, request, row), earliest) > deadline:
            run.rejected[row] = BLOCKED


def _cell(c: np.ndarray) -> tuple[int, int, int]:
    return (int(c[0]), int(c[1]), int(c[2]))


__all__ = ["BLOCKED", "reject_blocked"]
