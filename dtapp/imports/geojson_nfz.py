"""GeoJSON no-fly zones merged into a scenario (``dtapp import geojson-nfz``).

Input: a GeoJSON ``FeatureCollection`` of ``Polygon`` / ``MultiPolygon`` features (RFC 7946:
``[lng, lat]`` positions in WGS84; holes are further rings). Each feature's ``properties``
use the field names of EUROCAE ED-269 (``uas_standards.eurocae_ed269``'s
``UASZoneAirspaceVolume`` and ``ApplicableTimePeriod``), flattened into the feature:

- ``identifier``: the zone's id (else the feature's ``id``, else ``geojson-K``);
- ``lowerLimit`` / ``upperLimit`` (default: the grid's bottom / top) in ``uomDimensions``
  ``"M"`` (default) or ``"FT"``; ``lowerVerticalReference`` / ``upperVerticalReference``
  ``"AGL"`` (default: metres above ``grid.geo.alt_m``, the grid's ground, centre of layer
  ``z = 0``) or ``"AMSL"`` (the same vertical datum as ``grid.geo.alt_m``; the value minus
  ``alt_m`` is the height above the grid's ground);
- the active window: ``startDateTime`` / ``endDateTime`` (RFC 3339 timestamps with a time
  zone; the scenario must have a ``time_origin``) or ``t_start`` / ``t_end`` (seconds after
  ``t = 0``). A zone has one window; one that closes before ``t = 0`` is skipped and one that
  opens before it is clipped to start at 0.

Rasterisation: a voxel is in the zone when its column's centre, mapped to WGS84 by the
grid's :class:`~dtapp.geodesy.LocalFrame`, lies inside the polygon (even-odd rule with
straight edges in longitude / latitude, as RFC 7946 reads them), and its centre height
``z * voxel_size`` lies in ``[lower, upper]``. A feature that covers no voxel of the grid is
skipped (and reported); the zones are written as merged boxes.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from dtapp.errors import DtappError
from dtapp.geodesy import LocalFrame, local_frame, parse_time_origin, relative_time
from dtapp.imports import voxels as vx
from dtapp.model import NoFlyZone, Scenario, VoxelSet

FEET_M = 0.3048
UNITS = {"M": 1.0, "FT": FEET_M}
REFERENCES = ("AGL", "AMSL")


@dataclass(frozen=True)
class MergeResult:
    """The scenario with the new zones, and one line per feature that was skipped."""

    scenario: Scenario
    added: tuple[str, ...]
    skipped: tuple[str, ...]


def merge_geojson_nfz(path: str | os.PathLike[str], base: Scenario) -> MergeResult:
    """Add the zones of the GeoJSON file ``path`` to ``base``'s no-fly zones."""
    where = os.fspath(path)
    features = _features(_read_json(path), where)
    frame = local_frame(base.grid, "geojson-nfz")
    lng, lat = _column_centres(frame, base)
    taken = {z.id: "the scenario" for z in base.no_fly_zones}
    zones: list[NoFlyZone] = []
    skipped: list[str] = []
    for k, feature in enumerate(features):
        here = f"features[{k}]"
        try:
            zone, why = _zone(feature, k, base, lng, lat)
        except DtappError as err:
            raise DtappError(f"{where}: {err}") from None
        if zone is None:
            skipped.append(f"{here}: {why}")
            continue
        if zone.id in taken:
            raise DtappError(
                f"{where}: {here}: zone id {zone.id!r} is already used by {taken[zone.id]}"
            )
        taken[zone.id] = here
        zones.append(zone)
    merged = replace(base, no_fly_zones=(*base.no_fly_zones, *zones))
    return MergeResult(merged, tuple(z.id for z in zones), tuple(skipped))


def _read_json(path: str | os.PathLike[str]) -> Any:
    where = os.fspath(path)
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise DtappError(f"{where}: cannot read: {err.strerror or err}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DtappError(f"{where}: not a JSON file: {err}") from None


def _features(data: Any, where: str) -> list[Any]:
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection":
        raise DtappError(f"{where}: type: must be 'FeatureCollection'")
    features = data.get("features")
    if not isinstance(features, list):
        raise DtappError(f"{where}: features: must be a list")
    return features


def _column_centres(frame: LocalFrame, base: Scenario) -> tuple[vx.FloatArray, vx.FloatArray]:
    """``(nx, ny)`` longitude and latitude of every column's centre."""
    nx, ny, _ = base.grid.shape
    s = base.grid.voxel_size
    east, north = np.meshgrid(np.arange(nx) * s, np.arange(ny) * s, indexing="ij")
    lat, lng = frame.to_wgs84(east, north)
    return lng, lat


def _zone(
    feature: Any, k: int, base: Scenario, lng: vx.FloatArray, lat: vx.FloatArray
) -> tuple[NoFlyZone | None, str]:
    here = f"features[{k}]"
    if not isinstance(feature, dict) or feature.get("type") != "Feature":
        raise DtappError(f"{here}: must be a GeoJSON Feature")
    props = feature.get("properties") or {}
    if not isinstance(props, dict):
        raise DtappError(f"{here}.properties: must be an object")
    pre = f"{here}.properties"
    zone_id = _zone_id(feature, props, k)
    polygons = _polygons(feature.get("geometry"), f"{here}.geometry")
    t_start, t_end = _window(props, pre, base.time_origin)
    if t_end < 0:
        return None, f"its window closes {-t_end:g} s before t = 0"
    columns = np.zeros(lng.shape, dtype=np.bool_)
    for rings in polygons:
        columns |= _inside(lng, lat, rings)
    layers = _layers(props, pre, base)
    if not columns.any() or layers[1] <= layers[0]:
        return None, "covers no voxel of the grid"
    column_boxes = vx.mask_to_boxes(columns[:, :, None])
    column_boxes[:, 2], column_boxes[:, 5] = layers
    region = VoxelSet(boxes=column_boxes)
    return NoFlyZone(zone_id, region, max(0.0, t_start), t_end), ""


def _zone_id(feature: dict[str, Any], props: dict[str, Any], k: int) -> str:
    here = f"features[{k}]"
    if "identifier" in props:
        value, path = props["identifier"], f"{here}.properties.identifier"
    elif "id" in feature:
        value, path = feature["id"], f"{here}.id"
    else:
        return f"geojson-{k}"
    if isinstance(value, bool) or not isinstance(value, str | int) or value == "":
        raise DtappError(f"{path}: must be a non-empty string, got {value!r}")
    return str(value)


def _polygons(geometry: Any, here: str) -> list[list[vx.FloatArray]]:
    """The geometry's polygons, each a list of ``(n, 2)`` ``[lng, lat]`` rings."""
    if not isinstance(geometry, dict) or geometry.get("type") not in ("Polygon", "MultiPolygon"):
        kind = geometry.get("type") if isinstance(geometry, dict) else geometry
        raise DtappError(f"{here}.type: must be 'Polygon' or 'MultiPolygon', got {kind!r}")
    coords = geometry.get("coordinates")
    polygons = [coords] if geometry["type"] == "Polygon" else coords
    if not isinstance(polygons, list) or not polygons:
        raise DtappError(f"{here}.coordinates: must be a non-empty list")
    out = []
    for p, polygon in enumerate(polygons):
        if not isinstance(polygon, list) or not polygon:
            raise DtappError(f"{here}.coordinates: polygon {p} must be a non-empty list of rings")
        rings = []
        for r, ring in enumerate(polygon):
            at = f"{here}.coordinates" + (f"[{p}]" if geometry["type"] == "MultiPolygon" else "")
            try:
                points = np.asarray([pos[:2] for pos in ring], dtype=np.float64)
            except (TypeError, ValueError, IndexError):
                raise DtappError(f"{at}[{r}]: must be a list of [lng, lat] positions") from None
            if points.ndim != 2 or points.shape != (len(ring), 2) or len(points) < 4:
                raise DtappError(f"{at}[{r}]: must be a ring of at least 4 [lng, lat] positions")
            lng_ok = np.all((points[:, 0] >= -180) & (points[:, 0] <= 180))
            if not (lng_ok and np.all((points[:, 1] >= -90) & (points[:, 1] <= 90))):
                raise DtappError(f"{at}[{r}]: longitude / latitude out of range")
            rings.append(points)
        out.append(rings)
    return out


def _inside(lng: vx.FloatArray, lat: vx.FloatArray, rings: list[vx.FloatArray]) -> vx.BoolArray:
    lo, hi = rings[0].min(axis=0), rings[0].max(axis=0)
    near = (lng >= lo[0]) & (lng <= hi[0]) & (lat >= lo[1]) & (lat <= hi[1])
    out = np.zeros(lng.shape, dtype=np.bool_)
    if near.any():
        out[near] = vx.points_in_rings(lng[near], lat[near], rings)
    return out


def _number(props: dict[str, Any], key: str, pre: str) -> float | None:
    if key not in props or props[key] is None:
        return None
    value = props[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DtappError(f"{pre}.{key}: must be a number, got {value!r}")
    return float(value)


def _layers(props: dict[str, Any], pre: str, base: Scenario) -> tuple[int, int]:
    """Half-open layer range ``[z0, z1)`` of the zone's altitudes."""
    unit = props.get("uomDimensions", "M")
    if unit not in UNITS:
        raise DtappError(f"{pre}.uomDimensions: must be one of {list(UNITS)}, got {unit!r}")
    assert base.grid.geo is not None
    nz, size = base.grid.shape[2], base.grid.voxel_size
    bounds = []
    for key, default in (("lower", -math.inf), ("upper", math.inf)):
        value = _number(props, f"{key}Limit", pre)
        reference = props.get(f"{key}VerticalReference", "AGL")
        if reference not in REFERENCES:
            raise DtappError(
                f"{pre}.{key}VerticalReference: must be one of {list(REFERENCES)}, "
                f"got {reference!r}"
            )
        if value is None:
            bounds.append(default)
            continue
        metres = value * UNITS[unit]
        bounds.append(metres - base.grid.geo.alt_m if reference == "AMSL" else metres)
    lower, upper = bounds
    if upper < lower:
        raise DtappError(f"{pre}.upperLimit: must be >= lowerLimit")
    z0 = 0 if lower == -math.inf else max(0, math.ceil(lower / size - 1e-9))
    z1 = nz if upper == math.inf else min(nz, math.floor(upper / size + 1e-9) + 1)
    return z0, max(z0, z1)


def _window(props: dict[str, Any], pre: str, time_origin: str | None) -> tuple[float, float]:
    if "startDateTime" in props or "endDateTime" in props:
        start = _instant(props, "startDateTime", pre, time_origin)
        end = _instant(props, "endDateTime", pre, time_origin)
        t_start, t_end, key = start, end, "endDateTime"
    elif "t_start" in props or "t_end" in props:
        values = [_number(props, key, pre) for key in ("t_start", "t_end")]
        for key, value in zip(("t_start", "t_end"), values, strict=True):
            if value is None:
                raise DtappError(f"{pre}.{key}: required with the other one")
        t_start, t_end, key = float(values[0] or 0.0), float(values[1] or 0.0), "t_end"
    else:
        raise DtappError(
            f"{pre}: needs an active window: startDateTime and endDateTime, or t_start and t_end"
        )
    if t_end < t_start:
        raise DtappError(f"{pre}.{key}: the window ends before it starts")
    return t_start, t_end


def _instant(props: dict[str, Any], key: str, pre: str, time_origin: str | None) -> float:
    if key not in props:
        raise DtappError(f"{pre}.{key}: required with the other end of the window")
    text = props[key]
    if not isinstance(text, str):
        raise DtappError(f"{pre}.{key}: must be an RFC 3339 timestamp, got {text!r}")
    try:
        moment = datetime.fromisoformat(text.strip().replace("Z", "+00:00").replace("z", "+00:00"))
    except ValueError:
        raise DtappError(f"{pre}.{key}: must be an RFC 3339 timestamp, got {text!r}") from None
    if moment.tzinfo is None:
        raise DtappError(f"{pre}.{key}: needs a time zone (e.g. 'Z'), got {text!r}")
    if time_origin is None:
        raise DtappError(
            f"{pre}.{key}: an absolute time needs the scenario's time_origin, and it has none"
        )
    return relative_time(parse_time_origin(time_origin), moment)
