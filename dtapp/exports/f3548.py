"""ASTM F3548-21 operational intents (``dtapp export f3548``), built with ``uas_standards``.

Output: one JSON object ``{"format": "dtapp-f3548/1", "scenario", "time_origin",
"operational_intents": {uav id: OperationalIntentDetails}, "constraints": {nfz id:
ConstraintDetails}}``; each value parses with ``ImplicitDict.parse`` into the
``uas_standards.astm.f3548.v21.api`` type. It is compact JSON (one line): a fleet's volumes
are many.

Operational intent of UAV ``i`` (priority 0, no off-nominal volumes): ``Volume4D`` slices of
its airborne time ``[t_0, t_L]`` that together contain the sphere of radius
``R_i = r_i + safety_buffer / 2`` around its centre at every instant. Two such spheres are
disjoint exactly when the plan keeps FORMATS.md's separation rule at that instant.

- Slicing: a wait (consecutive rows at one voxel, merged) is one slice however long; moves
  in the same direction are merged into one slice while it lasts at most ``max_slice``
  seconds, and a longer move is cut into equal pieces of at most ``max_slice``.
- Outline: a slice's horizontal track is a point or a straight segment; the outline polygon
  is that segment swept by the regular ``OUTLINE_SIDES``-gon circumscribing the disk of
  radius ``R_i`` (convex, at most ``OUTLINE_SIDES + 2`` vertices), computed in the grid's
  local frame and projected with :class:`dtapp.geodesy.LocalFrame`. Altitudes (WGS84
  ellipsoidal metres, ``"W84"``) span the slice's height range plus ``R_i`` each side.
- Time window: the slice's own times minus/plus ``time_pad`` (default 0), rounded outwards
  to the microsecond, written as RFC 3339 UTC.

When are two UAVs' volumes disjoint? Prisms around spheres cannot be exactly as tight as the
rule, so a plan that passes two UAVs just ``r_i + r_j + safety_buffer`` apart makes their
volumes touch. :func:`disjoint_separation` gives the distance that guarantees disjoint
volumes: if two volumes meet at a time when both UAVs are airborne, the UAVs were closer than
``hypot(c(R_i + R_j) + D, R_i + R_j + D)`` at that time, where ``c = 1 / cos(pi / sides)``
and ``D = (v_i + v_j) * (max_slice + pad)`` bounds how far each moved within a slice. Planning
with the safety buffer of :func:`deconflicting_buffer` (and exporting against the scenario's
own buffer) therefore gives pairwise disjoint operational intents, except where one UAV takes
off within ``2 * pad`` of another's landing at the same place.

No-fly zones become constraints (``type`` ``"no-fly-zone"``): one volume per merged box of
the zone's voxels (:func:`dtapp.boxes.region_boxes`), the box's faces as a rectangle and its
floor and ceiling as altitudes, active ``[t_start, t_end]``. F3548 cannot say that a zone
exempts a UAV's own hub and delivery; that exemption of FORMATS.md is lost.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from datetime import datetime
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.boxes import region_boxes
from dtapp.exports.sampling import centres
from dtapp.geodesy import LocalFrame, parse_time_origin
from dtapp.model import NoFlyZone, Scenario, UavPath

FloatArray = NDArray[np.float64]

FORMAT = "dtapp-f3548/1"
OUTLINE_SIDES = 12
DEFAULT_MAX_SLICE = 1.0
"""Seconds: the longest volume of a UAV in motion."""

TIME_ROUNDING = 1e-6
"""Times are written to the microsecond, rounded outwards."""

_SIDE_TOL = 1e-9


def disjoint_separation(
    scenario: Scenario, max_slice: float = DEFAULT_MAX_SLICE, time_pad: float = 0.0
) -> FloatArray:
    """Per pair of UAVs ``(n, n)``: a centre distance kept at all times makes their volumes
    disjoint (see the module docstring)."""
    fleet = scenario.fleet
    reach = fleet.radius + scenario.safety_buffer / 2.0
    slack = 1.0 / math.cos(math.pi / OUTLINE_SIDES)
    drift = fleet.speed * (max_slice + time_pad + TIME_ROUNDING)
    both = reach[:, None] + reach[None, :]
    moved = drift[:, None] + drift[None, :]
    return np.hypot(slack * both + moved, both + moved)


def deconflicting_buffer(
    scenario: Scenario, max_slice: float = DEFAULT_MAX_SLICE, time_pad: float = 0.0
) -> float:
    """A ``safety_buffer`` to plan with so that the exported volumes are pairwise disjoint."""
    if len(scenario.fleet) < 2:
        return scenario.safety_buffer
    need = disjoint_separation(scenario, max_slice, time_pad)
    radius = scenario.fleet.radius
    extra = need - radius[:, None] - radius[None, :]
    np.fill_diagonal(extra, -np.inf)
    return float(max(extra.max(), scenario.safety_buffer)) + 1e-5


def f3548_document(
    scenario: Scenario,
    frame: LocalFrame,
    paths: Sequence[UavPath],
    max_slice: float = DEFAULT_MAX_SLICE,
    time_pad: float = 0.0,
) -> dict[str, Any]:
    """The export's JSON object for ``paths`` (already checked as motion)."""
    from uas_standards.astm.f3548.v21.api import ConstraintDetails, OperationalIntentDetails

    assert scenario.time_origin is not None
    clock = _Clock(parse_time_origin(scenario.time_origin))
    intents: dict[str, Any] = {}
    for path in sorted(paths, key=lambda p: p.uav):
        volumes = uav_volumes(scenario, frame, clock, path, max_slice, time_pad)
        intents[path.uav] = OperationalIntentDetails(
            volumes=volumes, off_nominal_volumes=[], priority=0
        )
    constraints = {
        zone.id: ConstraintDetails(
            volumes=_zone_volumes(scenario, frame, clock, zone), type="no-fly-zone"
        )
        for zone in scenario.no_fly_zones
    }
    return {
        "format": FORMAT,
        "scenario": scenario.name,
        "time_origin": scenario.time_origin,
        "operational_intents": intents,
        "constraints": constraints,
    }


def f3548_text(document: dict[str, Any]) -> str:
    return json.dumps(document, separators=(",", ":"), allow_nan=False) + "\n"


class _Clock:
    """Seconds after ``time_origin`` as RFC 3339 UTC text, rounded outwards to the µs."""

    def __init__(self, origin: datetime) -> None:
        self.origin = np.datetime64(origin.replace(tzinfo=None), "us")

    def windows(self, starts: FloatArray, ends: FloatArray) -> tuple[list[str], list[str]]:
        """Texts of ``[starts, ends]``, each window at least a microsecond long."""
        first = np.floor(np.asarray(starts) * 1e6).astype(np.int64)
        last = np.maximum(np.ceil(np.asarray(ends) * 1e6).astype(np.int64), first + 1)
        return self._texts(first), self._texts(last)

    def _texts(self, ticks: NDArray[np.int64]) -> list[str]:
        stamps = self.origin + ticks.astype("timedelta64[us]")
        return [t + "Z" for t in np.datetime_as_string(stamps, unit="us").tolist()]


def slices(path: UavPath, voxel_size: float, max_slice: float) -> FloatArray:
    """The path's time slices ``(S, 8)``: ``t_start, t_end, start xyz, end xyz`` (metres)."""
    points = centres(path, voxel_size)
    times = path.times
    out: list[list[float]] = []
    run_step: tuple[int, ...] | None = None  # direction of the open slice; () for a wait
    for k in np.flatnonzero(times[1:] > times[:-1]).tolist():
        t0, t1 = float(times[k]), float(times[k + 1])
        step = tuple((path.cells[k + 1] - path.cells[k]).tolist())
        is_wait = not any(step)
        key: tuple[int, ...] = () if is_wait else step
        last = out[-1] if out else None
        joins = (
            last is not None
            and run_step == key
            and last[1] == t0
            and last[5:8] == points[k].tolist()
            and (is_wait or t1 - last[0] <= max_slice * (1.0 + 1e-12))
        )
        if joins and last is not None:
            last[1] = t1
            last[5:8] = points[k + 1].tolist()
            continue
        pieces = 1 if is_wait else max(1, math.ceil((t1 - t0) / max_slice - 1e-9))
        for j in range(pieces):
            f0, f1 = j / pieces, (j + 1) / pieces
            a = points[k] + f0 * (points[k + 1] - points[k])
            b = points[k] + f1 * (points[k + 1] - points[k])
            out.append([t0 + f0 * (t1 - t0), t0 + f1 * (t1 - t0), *a.tolist(), *b.tolist()])
        run_step = key if pieces == 1 else None
    return np.asarray(out, dtype=np.float64).reshape(-1, 8)


def outlines(
    start: FloatArray, end: FloatArray, reach: float
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Counter-clockwise convex polygons containing each horizontal segment
    ``start[s] -> end[s]`` swept by the disk of radius ``reach``: all vertices ``(V, 2)``,
    polygon after polygon, and each polygon's vertex count ``(S,)``."""
    n = OUTLINE_SIDES
    angle = 2.0 * np.pi * (np.arange(n) + 0.5) / n
    corner = (reach / math.cos(math.pi / n)) * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    d = end - start
    length = np.hypot(d[:, 0], d[:, 1])
    unit = d / np.where(length > 0.0, length, 1.0)[:, None]
    # outward normals bounding each corner's normal cone, dotted with the direction of travel
    lo = unit @ np.stack([np.cos(angle - np.pi / n), np.sin(angle - np.pi / n)])
    hi = unit @ np.stack([np.cos(angle + np.pi / n), np.sin(angle + np.pi / n)])
    moving = (length > 0.0)[:, None]
    use_start = (lo < -_SIDE_TOL) | (hi < -_SIDE_TOL) | ~moving
    use_end = ((lo > _SIDE_TOL) | (hi > _SIDE_TOL)) & moving
    start_first = hi > lo  # along the outline the dot rises at this corner: start, then end
    at_start = start[:, None, :] + corner[None, :, :]
    at_end = end[:, None, :] + corner[None, :, :]
    first = np.where(start_first[..., None], at_start, at_end)
    second = np.where(start_first[..., None], at_end, at_start)
    keep_first = np.where(start_first, use_start, use_end)
    keep_second = np.where(start_first, use_end, use_start)
    points = np.stack([first, second], axis=2).reshape(len(start), 2 * n, 2)
    keep = np.stack([keep_first, keep_second], axis=2).reshape(len(start), 2 * n)
    return points[keep], keep.sum(axis=1)


def uav_volumes(
    scenario: Scenario,
    frame: LocalFrame,
    clock: _Clock,
    path: UavPath,
    max_slice: float = DEFAULT_MAX_SLICE,
    time_pad: float = 0.0,
) -> list[Any]:
    """The ``Volume4D`` list of one UAV's operational intent."""
    row = scenario.fleet.index[path.uav]
    reach = float(scenario.fleet.radius[row]) + scenario.safety_buffer / 2.0
    cut = slices(path, scenario.grid.voxel_size, max_slice)
    vertices, counts = outlines(cut[:, 2:4], cut[:, 5:7], reach)
    low = frame.altitude(np.minimum(cut[:, 4], cut[:, 7])) - reach
    high = frame.altitude(np.maximum(cut[:, 4], cut[:, 7])) + reach
    window = clock.windows(cut[:, 0] - time_pad, cut[:, 1] + time_pad)
    return _volumes(frame, vertices, counts, low, high, window)


def _volumes(
    frame: LocalFrame,
    vertices: FloatArray,
    counts: NDArray[np.int64],
    lower: FloatArray,
    upper: FloatArray,
    window: tuple[list[str], list[str]],
) -> list[Any]:
    """``Volume4D`` objects of outlines (local metres), altitude bands and time windows."""
    from uas_standards.astm.f3548.v21.api import Altitude, Polygon, Time, Volume3D, Volume4D

    lat, lng = frame.to_wgs84(vertices[:, 0], vertices[:, 1])
    # plain {"lat", "lng"} objects, the JSON of LatLngPoint: building and encoding hundreds of
    # thousands of ImplicitDict vertices would dominate the export of a large fleet
    points = [{"lat": a, "lng": b} for a, b in zip(lat.tolist(), lng.tolist(), strict=True)]
    ends = np.cumsum(counts).tolist()
    out = []
    for k, (lo, hi, start, end) in enumerate(
        zip(lower.tolist(), upper.tolist(), *window, strict=True)
    ):
        outline = points[ends[k] - int(counts[k]) : ends[k]]
        out.append(
            Volume4D(
                volume=Volume3D(
                    outline_polygon=Polygon(vertices=outline),
                    altitude_lower=Altitude(value=lo, reference="W84", units="M"),
                    altitude_upper=Altitude(value=hi, reference="W84", units="M"),
                ),
                time_start=Time(value=start, format="RFC3339"),
                time_end=Time(value=end, format="RFC3339"),
            )
        )
    return out


def _zone_volumes(
    scenario: Scenario, frame: LocalFrame, clock: _Clock, zone: NoFlyZone
) -> list[Any]:
    boxes = region_boxes(zone.region, scenario.grid.shape)
    x0, y0, z0, x1, y1, z1 = ((boxes.astype(np.float64) - 0.5) * scenario.grid.voxel_size).T
    corners = np.stack([np.stack(c, axis=1) for c in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))])
    vertices = corners.transpose(1, 0, 2).reshape(-1, 2)
    counts = np.full(len(boxes), 4, dtype=np.int64)
    times = np.full(len(boxes), zone.t_start), np.full(len(boxes), zone.t_end)
    window = clock.windows(*times)
    return _volumes(frame, vertices, counts, frame.altitude(z0), frame.altitude(z1), window)
