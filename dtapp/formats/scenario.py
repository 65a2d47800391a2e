"""Reading and writing ``dtapp-scenario/1`` (FORMATS.md).

Every rule of the scenario format is checked before anything is planned; the first broken
one raises :class:`ScenarioError` naming its JSON path. Files are written atomically.
"""

from __future__ import annotations

import os
import re
from datetime import datetime
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.errors import ScenarioError
from dtapp.formats import jsontext
from dtapp.formats.atomic import write_text_atomic
from dtapp.formats.checks import ROOT, Reader, describe, join, number_text
from dtapp.formats.reading import check_format, loads, read_text
from dtapp.model import MISSIONS, Fleet, GeoOrigin, Grid, NoFlyZone, Scenario, VoxelSet

SCENARIO_FORMAT = "dtapp-scenario/1"

FORMAT_LIMIT_VOXELS = 2**31
"""FORMATS.md: a grid of more than 2^31 voxels is an error."""

MAX_VOXELS = 2**28
"""dtapp's own limit (268,435,456 voxels, four times the largest MovingAI 3D map)."""

_SCENARIO_KEYS = ("name", "grid", "time_origin", "safety_buffer", "obstacles", "no_fly_zones")
_GRID_KEYS = ("voxel_size", "corner_cutting", "geo")
_UAV_KEYS = ("wait", "mission", "deadline", "endurance")


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and check a scenario file; errors start with the file name, then the JSON path."""
    text = read_text(path, ScenarioError)
    try:
        return parse_scenario(loads(text, ScenarioError))
    except ScenarioError as err:
        raise ScenarioError(f"{os.fspath(path)}: {err}") from None


def parse_scenario(data: Any, *, max_voxels: int = MAX_VOXELS) -> Scenario:
    """Check parsed JSON against ``dtapp-scenario/1`` and build the :class:`Scenario`."""
    r = Reader(ScenarioError)
    check_format(r, data, SCENARIO_FORMAT)
    top = r.obj(data, ROOT, required=("format", "grid", "uavs"), optional=_SCENARIO_KEYS)
    name = r.string(top.get("name", ""), "name")
    grid = _grid(r, top["grid"], max_voxels)
    time_origin = _time_origin(r, top["time_origin"]) if "time_origin" in top else None
    buffer = r.number(top.get("safety_buffer", 0.0), "safety_buffer", ge=0.0)
    obstacles = (
        _voxel_set(r, top["obstacles"], "obstacles", grid.shape, ())
        if "obstacles" in top
        else VoxelSet()
    )
    zones = _no_fly_zones(r, top.get("no_fly_zones", []), grid.shape)
    mask = None if obstacles.is_empty() else obstacles.mask(grid.shape)
    fleet = _fleet(r, top["uavs"], grid, mask)
    scenario = Scenario(
        grid=grid,
        fleet=fleet,
        name=name,
        safety_buffer=buffer,
        obstacles=obstacles,
        no_fly_zones=zones,
        time_origin=time_origin,
        extensions=r.extensions(top),
    )
    if mask is not None:
        scenario.__dict__["obstacle_mask"] = mask  # the cached_property, computed once
    return scenario


def _grid(r: Reader, value: Any, max_voxels: int) -> Grid:
    g = r.obj(value, "grid", required=("shape",), optional=_GRID_KEYS)
    dims = r.integers(g["shape"], "grid.shape", 3)
    for k, d in enumerate(dims):
        if d < 1:
            raise r.fail(f"grid.shape[{k}]", f"must be >= 1, got {d}")
    n = dims[0] * dims[1] * dims[2]
    size = f"{dims[0]}x{dims[1]}x{dims[2]} = {n} voxels"
    if n > FORMAT_LIMIT_VOXELS:
        raise r.fail("grid.shape", f"{size} is more than the format's 2^31")
    if n > max_voxels:
        raise r.fail("grid.shape", f"{size} is beyond dtapp's limit of {max_voxels} voxels")
    voxel_size = r.number(g.get("voxel_size", 1.0), "grid.voxel_size", gt=0.0)
    corner_cutting = r.boolean(g.get("corner_cutting", True), "grid.corner_cutting")
    geo = None
    if "geo" in g:
        o = r.obj(g["geo"], "grid.geo", required=("lat", "lng", "alt_m"))
        geo = GeoOrigin(
            lat=r.number(o["lat"], "grid.geo.lat", ge=-90.0, le=90.0),
            lng=r.number(o["lng"], "grid.geo.lng", ge=-180.0, le=180.0),
            alt_m=r.number(o["alt_m"], "grid.geo.alt_m"),
            extensions=r.extensions(o),
        )
    return Grid(
        shape=(dims[0], dims[1], dims[2]),
        voxel_size=voxel_size,
        corner_cutting=corner_cutting,
        geo=geo,
        extensions=r.extensions(g),
    )


_RFC3339 = re.compile(
    r"(\d{4})-(\d{2})-(\d{2})[Tt](\d{2}):(\d{2}):(\d{2})(\.\d+)?([Zz]|[+-]\d{2}:\d{2})"
)


def _time_origin(r: Reader, value: Any) -> str:
    """An RFC 3339 timestamp in UTC (``Z`` or ``+00:00``; a leap second ``:60`` is allowed)."""
    text = r.string(value, "time_origin")
    match = _RFC3339.fullmatch(text)
    valid = match is not None
    if match is not None:
        year, month, day, hour, minute, second = (int(g) for g in match.groups()[:6])
        try:
            datetime(year, month, day, hour, minute, min(second, 59))
        except ValueError:
            valid = False
        valid = valid and second <= 60
    if not valid:
        raise r.fail("time_origin", f"must be an RFC 3339 timestamp, got {text!r}")
    assert match is not None
    if match.group(8) not in ("Z", "z", "+00:00"):
        raise r.fail("time_origin", f"must be an RFC 3339 UTC timestamp (Z), got {text!r}")
    return text


def _cell(r: Reader, value: Any, path: str, shape: tuple[int, int, int]) -> list[int]:
    cell = r.integers(value, path, 3)
    for k in range(3):
        if not 0 <= cell[k] < shape[k]:
            raise r.fail(path, f"{cell} is outside the grid {list(shape)}")
    return cell


def _voxel_set(
    r: Reader, value: Any, path: str, shape: tuple[int, int, int], required: tuple[str, ...]
) -> VoxelSet:
    o = r.obj(value, path, optional=("voxels", "boxes", *required))
    if "voxels" not in o and "boxes" not in o:
        raise r.fail(path, "needs 'voxels' and/or 'boxes'")
    vpath, bpath = join(path, "voxels"), join(path, "boxes")
    voxels = [
        _cell(r, v, join(vpath, k), shape) for k, v in enumerate(r.lst(o.get("voxels", []), vpath))
    ]
    boxes = []
    for k, b in enumerate(r.lst(o.get("boxes", []), bpath)):
        here = join(bpath, k)
        box = r.integers(b, here, 6)
        for axis in range(3):
            lo, hi = box[axis], box[axis + 3]
            if lo < 0 or hi > shape[axis]:
                raise r.fail(here, f"{box} is outside the grid {list(shape)}")
            if hi <= lo:
                raise r.fail(here, f"{box} is empty along axis {'xyz'[axis]}")
        boxes.append(box)
    return VoxelSet(
        voxels=np.asarray(voxels, dtype=np.int64).reshape(-1, 3),
        boxes=np.asarray(boxes, dtype=np.int64).reshape(-1, 6),
        extensions={k: v for k, v in o.items() if k.startswith("x-")},
    )


def _no_fly_zones(r: Reader, value: Any, shape: tuple[int, int, int]) -> tuple[NoFlyZone, ...]:
    zones: list[NoFlyZone] = []
    seen: dict[str, int] = {}
    for k, item in enumerate(r.lst(value, "no_fly_zones")):
        path = join("no_fly_zones", k)
        zone = _no_fly_zone(r, item, path, shape)
        if zone.id in seen:
            raise r.fail(
                join(path, "id"), f"duplicate id {zone.id!r} (also no_fly_zones[{seen[zone.id]}])"
            )
        seen[zone.id] = k
        zones.append(zone)
    return tuple(zones)


def _no_fly_zone(r: Reader, item: Any, path: str, shape: tuple[int, int, int]) -> NoFlyZone:
    o = r.obj(item, path, required=("id", "t_start", "t_end"), optional=("voxels", "boxes"))
    zone_id = r.string(o["id"], join(path, "id"), nonempty=True)
    t_start = r.number(o["t_start"], join(path, "t_start"), ge=0.0)
    t_end = r.number(o["t_end"], join(path, "t_end"), ge=t_start)
    region = _voxel_set(r, o, path, shape, ("id", "t_start", "t_end"))
    return NoFlyZone(zone_id, region, t_start, t_end, extensions=region.extensions)


def parse_no_fly_zone(
    item: Any, path: str, shape: tuple[int, int, int], error: type[Exception] = ScenarioError
) -> NoFlyZone:
    """One no-fly-zone object of ``dtapp-scenario/1`` at JSON path ``path`` (a request
    stream's ``constraint``), checked as in a scenario; errors name ``path``."""
    return _no_fly_zone(Reader(error), item, path, shape)


def parse_uav(
    item: Any,
    path: str,
    grid: Grid,
    mask: NDArray[np.bool_] | None,
    error: type[Exception] = ScenarioError,
) -> Fleet:
    """One UAV object of ``dtapp-scenario/1`` at JSON path ``path`` (a request stream's
    ``request``), checked as in a scenario against ``grid`` and the obstacle ``mask``, as a
    one-row :class:`Fleet`; errors name ``path``."""
    return _uavs(Reader(error), [item], [path], grid, mask)


def _fleet(r: Reader, value: Any, grid: Grid, mask: NDArray[np.bool_] | None) -> Fleet:
    items = r.lst(value, "uavs")
    return _uavs(r, items, [join("uavs", k) for k in range(len(items))], grid, mask)


def _uavs(
    r: Reader, items: list[Any], paths: list[str], grid: Grid, mask: NDArray[np.bool_] | None
) -> Fleet:
    n = len(items)
    ids: list[str] = []
    seen: dict[str, int] = {}
    hub = np.zeros((n, 3), np.int64)
    delivery = np.zeros((n, 3), np.int64)
    cols = {key: np.zeros(n, np.float64) for key in ("t_init", "speed", "radius", "wait")}
    deadline = np.full(n, np.nan)
    endurance = np.full(n, np.nan)
    outbound = np.zeros(n, np.bool_)
    extensions = []
    for k, item in enumerate(items):
        path = paths[k]
        o = r.obj(
            item,
            path,
            required=("id", "hub", "delivery", "t_init", "speed", "radius"),
            optional=_UAV_KEYS,
        )
        uav = r.string(o["id"], join(path, "id"), nonempty=True)
        if uav in seen:
            raise r.fail(join(path, "id"), f"duplicate id {uav!r} (also {paths[seen[uav]]})")
        seen[uav] = k
        ids.append(uav)
        for key, cells in (("hub", hub), ("delivery", delivery)):
            here = join(path, key)
            cell = _cell(r, o[key], here, grid.shape)
            if mask is not None and mask[cell[0], cell[1], cell[2]]:
                raise r.fail(here, f"{cell} is inside an obstacle")
            cells[k] = cell
        if np.array_equal(hub[k], delivery[k]):
            raise r.fail(join(path, "delivery"), "must differ from the hub")
        cols["t_init"][k] = r.number(o["t_init"], join(path, "t_init"), gt=0.0)
        cols["speed"][k] = r.number(o["speed"], join(path, "speed"), gt=0.0)
        cols["radius"][k] = r.number(o["radius"], join(path, "radius"), gt=0.0)
        cols["wait"][k] = r.number(o.get("wait", 0.0), join(path, "wait"), ge=0.0)
        if "deadline" in o:
            limit = cols["t_init"][k]
            here = join(path, "deadline")
            deadline[k] = r.number(o["deadline"], here)
            if not deadline[k] > limit:
                raise r.fail(
                    here, f"must be > t_init ({number_text(limit)}), got {number_text(deadline[k])}"
                )
        if "endurance" in o:
            endurance[k] = r.number(o["endurance"], join(path, "endurance"), gt=0.0)
        mission = o.get("mission", "roundtrip")
        if mission not in MISSIONS:
            raise r.fail(
                join(path, "mission"), f"must be one of {list(MISSIONS)}, got {describe(mission)}"
            )
        outbound[k] = mission == "outbound"
        extensions.append(r.extensions(o))
    return Fleet(
        ids=tuple(ids),
        hub=hub,
        delivery=delivery,
        t_init=cols["t_init"],
        speed=cols["speed"],
        radius=cols["radius"],
        wait=cols["wait"],
        deadline=deadline,
        endurance=endurance,
        outbound=outbound,
        extensions=tuple(extensions),
    )


def scenario_to_json(scenario: Scenario) -> dict[str, Any]:
    """The scenario as ``dtapp-scenario/1`` JSON data (defaults written out, keys in order)."""
    grid: dict[str, Any] = {
        "shape": list(scenario.grid.shape),
        "voxel_size": scenario.grid.voxel_size,
        "corner_cutting": scenario.grid.corner_cutting,
    }
    if scenario.grid.geo is not None:
        geo = scenario.grid.geo
        grid["geo"] = {"lat": geo.lat, "lng": geo.lng, "alt_m": geo.alt_m, **geo.extensions}
    grid.update(scenario.grid.extensions)
    out: dict[str, Any] = {"format": SCENARIO_FORMAT, "name": scenario.name, "grid": grid}
    if scenario.time_origin is not None:
        out["time_origin"] = scenario.time_origin
    out["safety_buffer"] = scenario.safety_buffer
    if not scenario.obstacles.is_empty():
        out["obstacles"] = _voxel_set_json(scenario.obstacles)
    out["no_fly_zones"] = [zone_json(z) for z in scenario.no_fly_zones]
    fleet = scenario.fleet
    uavs = [scenario_uav_json(fleet, i) for i in range(len(fleet))]
    out["uavs"] = uavs
    out.update(scenario.extensions)
    return out


def zone_json(zone: NoFlyZone) -> dict[str, Any]:
    """One no-fly zone as its ``dtapp-scenario/1`` object."""
    return {
        "id": zone.id,
        **_voxel_set_json(zone.region),
        "t_start": zone.t_start,
        "t_end": zone.t_end,
    }


def scenario_uav_json(fleet: Fleet, i: int) -> dict[str, Any]:
    """UAV ``i`` of ``fleet`` as its ``dtapp-scenario/1`` object (defaults written out)."""
    item: dict[str, Any] = {
        "id": fleet.ids[i],
        "hub": fleet.hub[i].tolist(),
        "delivery": fleet.delivery[i].tolist(),
        "t_init": float(fleet.t_init[i]),
        "speed": float(fleet.speed[i]),
        "radius": float(fleet.radius[i]),
        "wait": float(fleet.wait[i]),
        "mission": fleet.mission(i),
    }
    if not np.isnan(fleet.deadline[i]):
        item["deadline"] = float(fleet.deadline[i])
    if not np.isnan(fleet.endurance[i]):
        item["endurance"] = float(fleet.endurance[i])
    if fleet.extensions:
        item.update(fleet.extensions[i])
    return item


def _voxel_set_json(region: VoxelSet) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if len(region.voxels) or not len(region.boxes):
        out["voxels"] = region.voxels.tolist()
    if len(region.boxes):
        out["boxes"] = region.boxes.tolist()
    out.update(region.extensions)
    return out


def save_scenario(scenario: Scenario, path: str | os.PathLike[str]) -> None:
    """Write the scenario atomically."""
    write_text_atomic(path, jsontext.dumps(scenario_to_json(scenario)))
