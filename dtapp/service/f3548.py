"""``GET /v1/operations/{id}/f3548``: one operation as its ASTM F3548-21 operational intent,
by the same export as ``dtapp export f3548`` (:mod:`dtapp.exports.f3548`): the map's WGS84
origin and ``time_origin`` place it, and every constraint announced so far comes with it.
A map without them gets 409, as ``dtapp export`` refuses it.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any

import numpy as np

from dtapp.errors import DtappError
from dtapp.formats.scenario import parse_no_fly_zone, parse_uav
from dtapp.model import Scenario, UavPath

from .answers import Refusal
from .store import OperationRow


def operation_f3548(
    map_scenario: Scenario,
    constraints: list[tuple[str, dict[str, Any]]],
    row: OperationRow,
    t: float,
) -> dict[str, Any]:
    """The export's document for ``row``, with its F3548 state at the clock ``t``:
    ``Accepted`` before take-off, ``Activated`` from take-off to landing, ``Ended`` after,
    ``Contingent`` when a constraint it cannot avoid breaks it."""
    from dtapp.exports.f3548 import f3548_document
    from dtapp.geodesy import local_frame

    if row.path is None:
        raise Refusal(409, f"operation {row.id!r} is {row.state}: it has no operational intent")
    if map_scenario.time_origin is None:
        raise Refusal(409, "time_origin: the map has none, and an F3548 intent needs it")
    try:
        frame = local_frame(map_scenario.grid, "an F3548 intent")
    except DtappError as err:
        raise Refusal(409, str(err)) from None
    body = json.loads(row.body)
    fleet = parse_uav(body["uav"], "uav", map_scenario.grid, None)
    zones = [
        parse_no_fly_zone({"id": cid, **nfz}, "nfz", map_scenario.grid.shape)
        for cid, nfz in constraints
    ]
    scenario = dataclasses.replace(
        map_scenario, fleet=fleet, no_fly_zones=(*map_scenario.no_fly_zones, *zones)
    )
    rows = np.asarray(row.path, np.float64)
    path = UavPath(row.id, rows[:, :3].astype(np.int64), rows[:, 3].copy())
    document = f3548_document(scenario, frame, [path])
    if row.state == "contingent":
        state = "Contingent"
    elif t < path.times[0]:
        state = "Accepted"
    else:
        state = "Activated" if t < path.times[-1] else "Ended"
    document["state"] = state
    document["version"] = row.version
    document["ovn"] = row.ovn
    return document
