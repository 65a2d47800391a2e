"""CityJSON 1.x / 2.x buildings to a voxel map (``dtapp import cityjson``).

What is drawn: every city object of type ``Building`` or ``BuildingPart``, and every object
below one of them through ``children`` (installations, constructive elements, ...). Each
object with geometry is drawn by itself as a prism, so a ``Building`` without geometry is
drawn from its parts. Of an object's geometries only those of its highest LOD are used
(``"2.2"`` over ``"1"``); template geometries (``GeometryInstance``) are not drawn.

The prism of an object: its footprint is the union of the XY projections of all its
surfaces' rings (a voxel column is blocked where its XY centre lies inside one; vertical
walls project to nothing), and it stands from the ground up to the object's highest vertex.

Frame: vertices get the file's ``transform`` (``scale``, ``translate``). The ground is the
lowest vertex z over all drawn objects (``GroundSurface`` semantics are not needed for
that). The grid's corner is the file's lowest x / y over all its vertices: voxel ``[i, j, 0]``
covers ``x in [min_x + i s, min_x + (i+1) s)``, and so on for y; layer ``z = 0`` is centred on
the ground. ``--voxel-size`` defaults to 2 m; ``--ceiling`` (metres above the ground, the top
layer's centre at or below it) defaults to the tallest drawn object plus 10 m, so the
generators find free air above every roof; a taller building is cut at the ceiling.

Geography: with a ``metadata.referenceSystem`` naming an EPSG code (``.../EPSG/0/7415``,
``urn:ogc:def:crs:EPSG::28992``), ``grid.geo`` is the WGS84 position of voxel ``[0, 0, 0]``'s
centre, from the horizontal part of that CRS through pyproj; ``alt_m`` is the ground z as it
stands in the file's vertical datum (e.g. NAP heights for EPSG:7415), not converted to
ellipsoidal heights. Without a reference system, ``grid.geo`` is left out.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from dtapp.errors import DtappError
from dtapp.imports import voxels as vx
from dtapp.model import Fleet, GeoOrigin, Grid, Scenario, VoxelSet

DEFAULT_VOXEL_SIZE_M = 2.0
DEFAULT_HEADROOM_M = 10.0
BUILDING_TYPES = ("Building", "BuildingPart")
_EPSG = re.compile(r"EPSG(?:/\d+/|:[\d.]*:)(\d+)\s*$", re.IGNORECASE)


def import_cityjson(
    path: str | os.PathLike[str],
    *,
    voxel_size: float = DEFAULT_VOXEL_SIZE_M,
    ceiling: float | None = None,
    name: str | None = None,
) -> Scenario:
    """The buildings of the CityJSON file ``path`` as a scenario with no UAVs."""
    where = os.fspath(path)
    data = _read_json(path)
    vertices = _vertices(data, where)
    objects = data.get("CityObjects")
    if not isinstance(objects, dict):
        raise DtappError(f"{where}: CityObjects: must be an object")
    solids = list(_building_solids(objects, vertices, where))
    if not solids:
        raise DtappError(f"{where}: CityObjects: no Building or BuildingPart with geometry")
    ground = min(float(points[:, 2].min()) for _, points in solids)
    tallest = max(float(points[:, 2].max()) for _, points in solids) - ground
    top = tallest + DEFAULT_HEADROOM_M if ceiling is None else ceiling
    min_x, min_y = float(vertices[:, 0].min()), float(vertices[:, 1].min())
    span_x = float(vertices[:, 0].max()) - min_x
    span_y = float(vertices[:, 1].max()) - min_y
    shape = (
        max(1, math.ceil(span_x / voxel_size)),
        max(1, math.ceil(span_y / voxel_size)),
        vx.height_layers(top, voxel_size),
    )
    vx.check_grid_size(shape, f"--voxel-size {voxel_size:g}")
    blocked = np.zeros(shape, dtype=np.bool_)
    for rings, points in solids:
        footprint = _footprint(rings, min_x, min_y, voxel_size, shape[:2])
        layers = min(shape[2], vx.height_layers(float(points[:, 2].max()) - ground, voxel_size))
        blocked[footprint[0], footprint[1], :layers] = True
    geo = _geo(data, where, min_x + voxel_size / 2, min_y + voxel_size / 2, ground)
    return Scenario(
        grid=Grid(shape=shape, voxel_size=voxel_size, corner_cutting=True, geo=geo),
        fleet=Fleet.empty(),
        name=Path(where).stem if name is None else name,
        obstacles=VoxelSet(boxes=vx.mask_to_boxes(blocked)),
    )


def _read_json(path: str | os.PathLike[str]) -> dict[str, Any]:
    where = os.fspath(path)
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise DtappError(f"{where}: cannot read: {err.strerror or err}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DtappError(f"{where}: not a JSON file: {err}") from None
    if not isinstance(data, dict) or data.get("type") != "CityJSON":
        raise DtappError(f"{where}: type: must be 'CityJSON'")
    return data


def _vertices(data: Mapping[str, Any], where: str) -> vx.FloatArray:
    try:
        vertices = np.asarray(data.get("vertices"), dtype=np.float64)
    except (TypeError, ValueError):
        raise DtappError(f"{where}: vertices: must be a list of [x, y, z] numbers") from None
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise DtappError(f"{where}: vertices: must be a non-empty list of [x, y, z] numbers")
    transform = data.get("transform")
    if transform is not None:
        try:
            scale = np.asarray(transform["scale"], dtype=np.float64).reshape(3)
            translate = np.asarray(transform["translate"], dtype=np.float64).reshape(3)
        except (KeyError, TypeError, ValueError):
            raise DtappError(
                f"{where}: transform: needs 'scale' and 'translate' of three numbers"
            ) from None
        vertices = vertices * scale + translate
    if not np.all(np.isfinite(vertices)):
        raise DtappError(f"{where}: vertices: must be finite numbers")
    return vertices


def _building_solids(
    objects: Mapping[str, Any], vertices: vx.FloatArray, where: str
) -> Iterator[tuple[list[vx.FloatArray], vx.FloatArray]]:
    """Per drawn object with geometry: its rings (XY) and all its vertices (XYZ)."""
    drawn: list[str] = [k for k, o in objects.items() if _type(o) in BUILDING_TYPES]
    seen = set(drawn)
    stack = list(drawn)
    while stack:
        for child in objects[stack.pop()].get("children", []) or []:
            if isinstance(child, str) and child in objects and child not in seen:
                seen.add(child)
                drawn.append(child)
                stack.append(child)
    for key in drawn:
        here = f"{where}: CityObjects.{key}.geometry"
        indices = [ring for g in _highest_lod(objects[key], here) for ring in _rings(g, here)]
        if not indices:
            continue
        try:
            rings = [vertices[np.asarray(ring, dtype=np.int64)] for ring in indices if ring]
        except (IndexError, TypeError, ValueError):
            raise DtappError(f"{here}: a vertex index is not in 'vertices'") from None
        points = np.concatenate(rings)
        yield [r[:, :2] for r in rings], points


def _type(obj: Any) -> str:
    return obj.get("type", "") if isinstance(obj, dict) else ""


def _highest_lod(obj: Mapping[str, Any], here: str) -> list[Mapping[str, Any]]:
    geometries = [
        g
        for g in obj.get("geometry", []) or []
        if isinstance(g, dict) and g.get("type") != "GeometryInstance"
    ]
    if not geometries:
        return []

    def lod(g: Mapping[str, Any]) -> float:
        try:
            return float(g.get("lod", 0))
        except (TypeError, ValueError):
            raise DtappError(f"{here}: lod must be a number, got {g.get('lod')!r}") from None

    best = max(lod(g) for g in geometries)
    return [g for g in geometries if lod(g) == best]


_DEPTH = {
    "MultiSurface": 3,
    "CompositeSurface": 3,
    "Solid": 4,
    "MultiSolid": 5,
    "CompositeSolid": 5,
}
"""Nesting of ``boundaries`` down to a ring (a list of vertex indices)."""


def _rings(geometry: Mapping[str, Any], here: str) -> Iterator[list[int]]:
    kind = geometry.get("type")
    if kind not in _DEPTH:
        return  # points and lines have no footprint
    stack: list[tuple[Any, int]] = [(geometry.get("boundaries", []), _DEPTH[str(kind)])]
    while stack:
        value, depth = stack.pop()
        if not isinstance(value, list):
            raise DtappError(f"{here}: boundaries of a {kind} must be nested lists")
        if depth == 1:
            if not all(isinstance(i, int) and not isinstance(i, bool) for i in value):
                raise DtappError(f"{here}: a ring of a {kind} must list vertex indices")
            yield value
        else:
            stack.extend((item, depth - 1) for item in value)


def _footprint(
    rings: list[vx.FloatArray],
    min_x: float,
    min_y: float,
    voxel_size: float,
    shape: tuple[int, int],
) -> tuple[vx.IntArray, vx.IntArray]:
    """Columns whose XY centre lies inside one of the surfaces' projections."""
    cols: list[vx.IntArray] = []
    rows: list[vx.IntArray] = []
    for ring in rings:
        lo = np.floor((ring.min(axis=0) - (min_x, min_y)) / voxel_size - 0.5).astype(int)
        hi = np.ceil((ring.max(axis=0) - (min_x, min_y)) / voxel_size - 0.5).astype(int)
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, np.asarray(shape) - 1)
        if np.any(hi < lo):
            continue
        ii, jj = np.meshgrid(
            np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1), indexing="ij"
        )
        px = min_x + (ii + 0.5) * voxel_size
        py = min_y + (jj + 0.5) * voxel_size
        inside = vx.points_in_rings(px, py, [ring])
        cols.append(ii[inside])
        rows.append(jj[inside])
    if not cols:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(cols).astype(np.int64), np.concatenate(rows).astype(np.int64)


def epsg_code(reference: str) -> int | None:
    """The EPSG code of a CityJSON ``referenceSystem`` (URL or URN), or ``None``."""
    match = _EPSG.search(reference.strip())
    return int(match.group(1)) if match else None


def _geo(
    data: Mapping[str, Any], where: str, x: float, y: float, ground: float
) -> GeoOrigin | None:
    metadata = data.get("metadata")
    reference = metadata.get("referenceSystem") if isinstance(metadata, dict) else None
    if reference is None:
        return None
    code = epsg_code(str(reference))
    if code is None:
        raise DtappError(
            f"{where}: metadata.referenceSystem: no EPSG code in {reference!r} "
            "(expected e.g. 'https://www.opengis.net/def/crs/EPSG/0/7415')"
        )
    from pyproj import CRS, Transformer
    from pyproj.exceptions import CRSError

    try:
        crs = CRS.from_epsg(code)
    except CRSError:
        raise DtappError(f"{where}: metadata.referenceSystem: unknown EPSG code {code}") from None
    horizontal = crs.sub_crs_list[0] if crs.is_compound else crs
    to_wgs84 = Transformer.from_crs(horizontal, "EPSG:4326", always_xy=True)
    lng, lat = to_wgs84.transform(x, y)
    if not (math.isfinite(lat) and math.isfinite(lng)):
        raise DtappError(f"{where}: metadata.referenceSystem: EPSG:{code} cannot place the map")
    return GeoOrigin(lat=float(lat), lng=float(lng), alt_m=float(ground))
