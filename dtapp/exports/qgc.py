"""QGroundControl missions (``dtapp export qgc``): one ``.plan`` file per UAV.

A mission is QGC's plan JSON (``fileType: "Plan"``, version 1) with ``SimpleItem`` MAVLink
commands in ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` (frame 3) for positions and
``MAV_FRAME_MISSION`` (frame 2) for the others:

1. ``NAV_DELAY`` (93) for the ground delay ``t_0 - t_init``, when there is one: the mission
   is meant to be started at the UAV's requested time ``t_init``;
2. ``NAV_TAKEOFF`` (22) at the first row's voxel centre, then ``DO_CHANGE_SPEED`` (178) to
   the UAV's cruise speed (ground speed);
3. ``NAV_WAYPOINT`` (16) only where the path turns or waits: straight runs are one leg
   (the speed is constant, so the timing is kept); a wait is the hold time ``param1`` of the
   waypoint of its voxel (hovering right after take-off is a waypoint over the take-off
   point);
4. a final ``NAV_WAYPOINT`` at the last row's voxel (with its hold) and ``NAV_LAND`` (21)
   there: at the hub for roundtrips, at the delivery for outbound missions.

Decisions where QGC and FORMATS.md are silent:

- Heights are relative to the home position, which is the take-off voxel's footprint on the
  floor of the grid: ``plannedHomePosition`` altitude is ``alt_m - voxel_size / 2`` (the
  bottom face of layer 0, taken as the ground) and a voxel at layer ``z`` is flown at
  ``(z + 1/2) * voxel_size`` metres relative. The home altitude is WGS84 ellipsoidal (QGC
  calls it AMSL; only relative heights are flown in frame 3).
- ``geoFence`` stays empty: a QGC fence is permanent, while dtapp's no-fly zones are active
  only on an interval and exempt the UAV's own hub and delivery, so fencing them would stop
  flights that the plan rightly routes through them.
- ``firmwareType`` 12 (PX4), ``vehicleType`` 2 (quadrotor).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dtapp.geodesy import LocalFrame
from dtapp.model import Scenario, UavPath

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_DELAY = 93
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
FIRMWARE_PX4 = 12
VEHICLE_QUADROTOR = 2


def qgc_mission(scenario: Scenario, frame: LocalFrame, path: UavPath) -> dict[str, Any]:
    """The QGC plan of one UAV's path (already checked as motion)."""
    fleet = scenario.fleet
    row = fleet.index[path.uav]
    vs = scenario.grid.voxel_size
    speed = float(fleet.speed[row])
    stops, holds = _stops(path)
    keep = _turns_and_waits(stops, holds)

    east, north = stops[:, 0] * vs, stops[:, 1] * vs
    lat, lng = frame.to_wgs84(east, north)
    height = (stops[:, 2] + 0.5) * vs
    home_alt = float(frame.altitude(-0.5 * vs))

    def at(k: int) -> tuple[float, float, float]:
        return float(lat[k]), float(lng[k]), float(height[k])

    items: list[dict[str, Any]] = []
    ground_delay = float(path.times[0] - fleet.t_init[row])
    if ground_delay > 0.0:
        items.append(_command(MAV_CMD_NAV_DELAY, [ground_delay, -1, -1, -1, 0, 0, 0]))
    items.append(_position(MAV_CMD_NAV_TAKEOFF, 0.0, *at(0)))
    items.append(_command(MAV_CMD_DO_CHANGE_SPEED, [1, speed, -1, 0, 0, 0, 0]))
    for k in np.flatnonzero(keep).tolist():
        items.append(_position(MAV_CMD_NAV_WAYPOINT, float(holds[k]), *at(k)))
    items.append(_position(MAV_CMD_NAV_LAND, 0.0, *at(len(stops) - 1)))
    for jump_id, item in enumerate(items, start=1):
        item["doJumpId"] = jump_id
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": speed,
            "firmwareType": FIRMWARE_PX4,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": speed,
            "items": items,
            "plannedHomePosition": [float(lat[0]), float(lng[0]), home_alt],
            "vehicleType": VEHICLE_QUADROTOR,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def _stops(path: UavPath) -> tuple[np.ndarray, np.ndarray]:
    """Runs of consecutive rows at one voxel: their cells ``(m, 3)`` and hold seconds."""
    cells, times = path.cells, path.times
    new = np.ones(len(cells), np.bool_)
    new[1:] = np.any(cells[1:] != cells[:-1], axis=1)
    first = np.flatnonzero(new)
    last = np.append(first[1:] - 1, len(cells) - 1)
    return cells[first], times[last] - times[first]


def _turns_and_waits(stops: np.ndarray, holds: np.ndarray) -> np.ndarray:
    """Which stops get a waypoint: a turn, a wait, or the last stop."""
    keep = holds > 0.0
    steps = np.diff(stops, axis=0)
    keep[1:-1] |= np.any(steps[1:] != steps[:-1], axis=1)
    keep[-1] = True
    return keep


def _command(command: int, params: list[float]) -> dict[str, Any]:
    return {
        "autoContinue": True,
        "command": command,
        "doJumpId": 0,
        "frame": MAV_FRAME_MISSION,
        "params": [float(p) for p in params],
        "type": "SimpleItem",
    }


def _position(command: int, param1: float, lat: float, lng: float, alt: float) -> dict[str, Any]:
    return {
        "AMSLAltAboveTerrain": None,
        "Altitude": alt,
        "AltitudeMode": 1,
        "autoContinue": True,
        "command": command,
        "doJumpId": 0,
        "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
        "params": [param1, 0.0, 0.0, None, lat, lng, alt],  # None: QGC's NaN (keep yaw)
        "type": "SimpleItem",
    }
