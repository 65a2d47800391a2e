"""Tiny hand-written scenarios and plans for the tests, as plain JSON-shaped data."""

from __future__ import annotations

import copy
import math
from typing import Any

SQ2 = math.sqrt(2.0)
SQ3 = math.sqrt(3.0)


def scenario(
    uavs: list[dict[str, Any]] | None = None,
    *,
    shape: tuple[int, int, int] = (10, 10, 4),
    **top: Any,
) -> dict[str, Any]:
    """A small open-air scenario; ``uavs`` defaults to one UAV from [1,1,0] to [5,1,0]."""
    data: dict[str, Any] = {
        "format": "dtapp-scenario/1",
        "name": "tiny",
        "grid": {"shape": list(shape), "voxel_size": 1.0, "corner_cutting": True},
        "safety_buffer": 0.0,
        "uavs": uavs if uavs is not None else [uav()],
    }
    data.update(top)
    return data


def uav(
    uav_id: str = "u0",
    hub: tuple[int, int, int] = (1, 1, 0),
    delivery: tuple[int, int, int] = (5, 1, 0),
    **fields: Any,
) -> dict[str, Any]:
    item: dict[str, Any] = {
        "id": uav_id,
        "hub": list(hub),
        "delivery": list(delivery),
        "t_init": 1.0,
        "speed": 1.0,
        "radius": 0.5,
        "wait": 2.0,
    }
    item.update(fields)
    return item


def straight_rows(
    start: tuple[int, int, int],
    end: tuple[int, int, int],
    t0: float,
    speed: float = 1.0,
    voxel_size: float = 1.0,
) -> list[list[float]]:
    """Rows of the 26-connected walk from ``start`` to ``end`` (diagonal first), from ``t0``."""
    rows: list[list[float]] = [[*start, t0]]
    cur = list(start)
    t = t0
    while cur != list(end):
        step = [(e > c) - (e < c) for c, e in zip(cur, end, strict=True)]
        cur = [c + s for c, s in zip(cur, step, strict=True)]
        t += math.sqrt(sum(s * s for s in step)) * voxel_size / speed
        rows.append([*cur, t])
    return rows


def roundtrip_rows(
    hub: tuple[int, int, int],
    delivery: tuple[int, int, int],
    t0: float,
    wait: float,
    speed: float = 1.0,
) -> list[list[float]]:
    """Out along the straight walk, wait, and back the same way."""
    out = straight_rows(hub, delivery, t0, speed)
    t_leave = out[-1][3] + wait
    back = straight_rows(delivery, hub, t_leave, speed)
    return [*out, *back]


def solution(paths: list[dict[str, Any]], status: str = "solved", **top: Any) -> dict[str, Any]:
    data: dict[str, Any] = {
        "format": "dtapp-solution/1",
        "scenario": "tiny",
        "status": status,
        "paths": paths,
    }
    data.update(top)
    return data


def path(uav_id: str, rows: list[list[float]]) -> dict[str, Any]:
    return {"uav": uav_id, "waypoints": rows}


def clone(data: Any) -> Any:
    return copy.deepcopy(data)
