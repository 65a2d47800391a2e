"""What the scenario generators share (the paper's Section 5): checks, sites, limits, the fleet.

Both generators (:mod:`dtapp.plugins.generators`) build their map as a *height map*: every
obstacle is a vertical column from ``z = 0`` up to (not including) the column's height, so
the air above every roof is free. That gives each footprint cell exactly one *site*, the
voxel a hub or a delivery may stand on: the ground (``z = 0``) where the column is empty,
else the rooftop voxel directly above the column's top. Sites are never mid-air.

Deadlines and endurance are feasible in principle for a UAV flying alone. The constructive
free-flight upper bound ``T_up`` of a leg is the time of the path: straight up from its
start to the *cruise level* ``c`` (the lowest level above every obstacle), a 26-connected
octile flight inside that obstacle-free plane, straight down to its end, at the UAV's
speed::

    T_up = (|c - z_a| + octile2d(a, b) + |c - z_b|) * voxel_size / speed

With ``W = max(0, max over NFZs of t_end - t_init)`` (waiting on the ground at the hub until
every NFZ that might still be active has closed is always allowed: a UAV is not airborne
before take-off) and ``k = deadline_slack >= 1``::

    deadline  = t_init + k * T_up(out) + W
    endurance = k * (T_up(out) + T_up(back)) + wait + W     (roundtrip)
    endurance = k * T_up(out) + W                           (outbound)

``T_up(back) = T_up(out)`` (the same path reversed). Taking off at ``t_init + W`` and flying
the constructive path meets both limits, since no NFZ is active after ``t_init + W``.

On a given map (``dtapp generate ... --map``, :func:`assemble` on a scenario) the obstacles need not
be a height map. Sites are then the free voxels standing on the ground (``z = 0``) or on an
obstacle, inside the largest connected free region (26-connected with corner cutting,
6-connected without: a conservative reading of the no-corner-cutting rule), so every hub
and delivery can reach every other. Where the constructive path above does not exist (an
obstacle reaches the top layer, or something overhangs an endpoint), no feasible bound is
known and the UAVs get no deadline and no endurance (both are optional in FORMATS.md).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.model import SQRT2, Fleet, Grid, NoFlyZone, Scenario, VoxelSet

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]

# ----------------------------------------------------------------------------- names


def scenario_name(kind: str, config: Any) -> str:
    """``kind-AGENTS-nfzK-seedS``, with ``-<tag><value>`` before the seed for every other field
    that differs from its default (``tag`` from the field's metadata, else its name; the
    mission is written as its value alone), e.g. ``mcs-100-nfz2-density0.1-outbound-seed7``.
    """
    values = {f.name: getattr(config, f.name) for f in fields(config)}
    extras = []
    for f in fields(config):
        if f.name in ("agents", "nfz", "seed") or values[f.name] == f.default:
            continue
        value = values[f.name]
        text = f"{value:g}" if isinstance(value, float) else str(value)
        tag = f.metadata.get("tag", f.name.replace("_", ""))
        extras.append(text if f.name == "mission" else f"{tag}{text}")
    parts = [kind, str(values["agents"]), f"nfz{values['nfz']}", *extras, f"seed{values['seed']}"]
    return "-".join(parts)


def config_extension(kind: str, config: Any) -> dict[str, Any]:
    """The ``x-generator`` record (generator name and options) kept in the scenario."""
    options = {f.name: getattr(config, f.name) for f in fields(config)}
    return {"x-generator": {"name": kind, "config": options}}


# ----------------------------------------------------------------------------- height maps


def columns_to_boxes(height: IntArray) -> IntArray:
    """One half-open box ``[x, y, 0, x+1, y+1, h]`` per non-empty column, in C order."""
    xs, ys = np.nonzero(height > 0)
    h = height[xs, ys]
    return np.stack([xs, ys, np.zeros_like(xs), xs + 1, ys + 1, h], axis=1).astype(np.int64)


def column_heights(
    rng: np.random.Generator, shape: tuple[int, int, int], density: float, levels: int
) -> IntArray:
    """Height map of random columns 1..``levels`` high holding ``round(density * voxels)``.

    ``round(N / mean)`` distinct random cells get a height drawn uniformly from 1..levels,
    then single voxels are added to (or removed from) random columns until the total is
    exactly ``N``, so the density is exact and every height stays in 1..levels.
    """
    nx, ny, nz = shape
    cells = nx * ny
    target = round(density * cells * nz)
    if target > cells * levels:
        raise ValueError(
            f"--density: at most {cells * levels / (cells * nz):g} fits, got {density!r}"
        )
    height = np.zeros(cells, dtype=np.int64)
    if target == 0:
        return height.reshape(nx, ny)
    k = round(target / ((1 + levels) / 2))
    k = int(np.clip(k, math.ceil(target / levels), min(cells, target)))
    h = rng.integers(1, levels + 1, k)
    diff = target - int(h.sum())
    if diff:
        room = levels - h if diff > 0 else h - 1
        units = np.repeat(np.arange(k), room)
        pick = rng.choice(len(units), abs(diff), replace=False)
        h += int(np.sign(diff)) * np.bincount(units[pick], minlength=k)
    height[rng.choice(cells, k, replace=False)] = h
    return height.reshape(nx, ny)


def column_tops(mask: NDArray[np.bool_]) -> IntArray:
    """Per footprint cell, the highest obstacle voxel's ``z + 1`` (0 for an empty column)."""
    nz = mask.shape[2]
    any_ = mask.any(axis=2)
    top = nz - np.argmax(mask[:, :, ::-1], axis=2)
    return np.where(any_, top, 0).astype(np.int64)


def boxes_height(shape: tuple[int, int, int], boxes: IntArray) -> IntArray:
    """Height map of boxes that all stand on the ground (``z0 == 0``)."""
    height = np.zeros(shape[:2], dtype=np.int64)
    for x0, y0, z0, x1, y1, z1 in boxes.tolist():
        if z0 != 0:
            raise AssertionError(f"box {[x0, y0, z0, x1, y1, z1]} does not stand on the ground")
        np.maximum(height[x0:x1, y0:y1], z1, out=height[x0:x1, y0:y1])
    return height


def site_cells(flat: IntArray, height: IntArray) -> IntArray:
    """``(n, 3)`` site voxels of the footprint cells with C-order indices ``flat``."""
    xs, ys = np.unravel_index(flat, height.shape)
    return np.stack([xs, ys, height[xs, ys]], axis=1).astype(np.int64)


def touches(box: Sequence[int], cells: IntArray) -> bool:
    """Whether the half-open ``box`` holds one of ``cells`` or one of their 26-neighbours."""
    lo = np.asarray(box[:3]) - 1
    hi = np.asarray(box[3:])
    return bool(np.any(np.all((cells >= lo) & (cells <= hi), axis=1)))


def place_boxes(
    rng: np.random.Generator,
    count: int,
    draw: Callable[[np.random.Generator], list[int]],
    endpoints: IntArray,
    *,
    tries: int = 10_000,
) -> list[list[int]]:
    """``count`` NFZ boxes from ``draw``, each drawn again while it touches an endpoint."""
    boxes: list[list[int]] = []
    for k in range(count):
        for _ in range(tries):
            box = draw(rng)
            if not touches(box, endpoints):
                boxes.append(box)
                break
        else:
            raise ValueError(
                f"--nfz: no room for no-fly zone {k} clear of every hub and delivery "
                f"after {tries} draws; use fewer agents or no-fly zones"
            )
    return boxes


def no_fly_zones(boxes: Sequence[Sequence[int]], intervals: FloatArray) -> tuple[NoFlyZone, ...]:
    """One single-box NFZ ``nfz-k`` per box, active on ``intervals[k]``."""
    return tuple(
        NoFlyZone(
            id=f"nfz-{k}",
            region=VoxelSet(boxes=np.asarray([box], dtype=np.int64)),
            t_start=float(intervals[k, 0]),
            t_end=float(intervals[k, 1]),
        )
        for k, box in enumerate(boxes)
    )


# ----------------------------------------------------------------------------- limits


def free_flight_times(
    mask: NDArray[np.bool_],
    start: IntArray,
    end: IntArray,
    speed: FloatArray,
    voxel_size: float,
) -> FloatArray:
    """Per UAV, ``T_up`` of the module docstring from ``start`` to ``end`` (seconds).

    Checks that the constructive path exists: the air above every endpoint is free and the
    cruise level lies inside the grid.
    """
    tops = column_tops(mask)
    cruise = int(tops.max()) if tops.size else 0
    if cruise >= mask.shape[2]:
        raise AssertionError(f"no obstacle-free level: a column reaches the top (z = {cruise})")
    for what, cells in (("start", start), ("end", end)):
        below = cells[:, 2] < tops[cells[:, 0], cells[:, 1]]
        if below.any():
            k = int(np.flatnonzero(below)[0])
            raise AssertionError(
                f"UAV {k}: the air above its {what} {cells[k].tolist()} is not free"
            )
    d = np.abs(start[:, :2] - end[:, :2])
    plane = (SQRT2 - 1.0) * d.min(axis=1) + d.max(axis=1)
    climb = np.abs(cruise - start[:, 2]) + np.abs(cruise - end[:, 2])
    out: FloatArray = (climb + plane) * voxel_size / speed
    return out


@dataclass(frozen=True, eq=False)
class FleetDraw:
    """A drawn fleet, one row per UAV: its endpoints (voxels) and profiles."""

    hub: IntArray
    delivery: IntArray
    t_init: FloatArray
    speed: FloatArray
    radius: FloatArray


def build_fleet(
    drawn: FleetDraw,
    *,
    wait: float,
    outbound: bool,
    deadline_slack: float,
    mask: NDArray[np.bool_],
    voxel_size: float,
    zones: tuple[NoFlyZone, ...],
    limits: bool = True,
) -> Fleet:
    """The fleet with the deadline and endurance of the module docstring (none without
    ``limits``)."""
    hub, delivery, t_init = drawn.hub, drawn.delivery, drawn.t_init
    n = len(t_init)
    if np.any(np.all(hub == delivery, axis=1)):
        raise AssertionError("a UAV's delivery equals its hub")
    t_up = (
        free_flight_times(mask, hub, delivery, drawn.speed, voxel_size)
        if limits
        else np.full(n, np.nan)
    )
    last_close = max((z.t_end for z in zones), default=-math.inf)
    ground_wait = np.maximum(0.0, last_close - t_init)
    waits = np.full(n, float(wait))
    legs = 1.0 if outbound else 2.0
    endurance = deadline_slack * legs * t_up + ground_wait + (0.0 if outbound else waits)
    width = max(4, len(str(n)))
    return Fleet(
        ids=tuple(f"u{i + 1:0{width}d}" for i in range(n)),
        hub=hub.astype(np.int64),
        delivery=delivery.astype(np.int64),
        t_init=t_init.astype(np.float64),
        speed=drawn.speed.astype(np.float64),
        radius=drawn.radius.astype(np.float64),
        wait=waits,
        deadline=(t_init + deadline_slack * t_up + ground_wait).astype(np.float64),
        endurance=endurance.astype(np.float64),
        outbound=np.full(n, outbound, dtype=np.bool_),
    )


def other_than(rng: np.random.Generator, pool: IntArray, avoid: IntArray) -> IntArray:
    """Per row of ``avoid``, a uniform draw from ``pool`` (flat site indices) != that row.

    ``pool`` holds distinct values, at least two of them when anything is drawn.
    """
    if len(avoid) and len(pool) < 2:
        raise ValueError(f"need at least two sites to choose from, got {len(pool)}")
    out = pool[rng.integers(0, len(pool), len(avoid))]
    clash = out == avoid
    while clash.any():
        out[clash] = pool[rng.integers(0, len(pool), int(clash.sum()))]
        clash = out == avoid
    return out


# ----------------------------------------------------------------------------- given maps


def free_region(mask: NDArray[np.bool_], corner_cutting: bool) -> NDArray[np.bool_]:
    """The largest connected region of free voxels (see the module docstring)."""
    from scipy import ndimage

    connectivity = 3 if corner_cutting else 1
    structure = ndimage.generate_binary_structure(3, connectivity)
    labels, count = ndimage.label(~mask, structure)
    if count == 0:
        raise ValueError("--map: the map has no free voxel")
    sizes = np.bincount(labels.ravel())[1:]
    region: NDArray[np.bool_] = labels == int(np.argmax(sizes)) + 1
    return region


def standing_sites(mask: NDArray[np.bool_], region: NDArray[np.bool_]) -> IntArray:
    """``(n, 3)`` voxels of ``region`` on the ground or on top of an obstacle, in C order."""
    support = np.zeros_like(mask)
    support[:, :, 0] = True
    support[:, :, 1:] = mask[:, :, :-1]
    return np.argwhere(region & support).astype(np.int64)


def has_constructive_bound(mask: NDArray[np.bool_], cells: IntArray) -> bool:
    """Whether :func:`free_flight_times` can bound every leg between ``cells``."""
    tops = column_tops(mask)
    cruise = int(tops.max()) if tops.size else 0
    if cruise >= mask.shape[2]:
        return False
    return bool(np.all(cells[:, 2] >= tops[cells[:, 0], cells[:, 1]]))


def fresh_zone_ids(taken: Sequence[str], count: int) -> list[str]:
    """``count`` ids ``nfz-k`` (lowest ``k`` first) that are not in ``taken``."""
    used = set(taken)
    out: list[str] = []
    k = 0
    while len(out) < count:
        if f"nfz-{k}" not in used:
            out.append(f"nfz-{k}")
        k += 1
    return out


@dataclass(frozen=True, eq=False)
class NewMap:
    """A map a generator draws: its grid and its obstacles as half-open boxes."""

    grid: Grid
    obstacle_boxes: IntArray


def assemble(
    kind: str,
    config: Any,
    drawn: FleetDraw,
    nfz_boxes: Sequence[Sequence[int]],
    intervals: FloatArray,
    *,
    on: NewMap | Scenario,
    wait: float,
    safety_buffer: float,
) -> Scenario:
    """The scenario of a drawn fleet and its NFZs (box ``k`` active on ``intervals[k]``).

    On a :class:`NewMap`, the limits are computed against the obstacles exactly as they are
    written. On a given map (a scenario), its grid, obstacles, zones and time origin are
    kept, the new zones are numbered past its own, the limits are left out where no
    constructive bound exists, and the name and the ``x-generator`` record name the map.
    """
    zones = no_fly_zones(nfz_boxes, intervals)
    name = scenario_name(kind, config)
    extensions = config_extension(kind, config)
    time_origin = None
    if isinstance(on, NewMap):
        grid = on.grid
        obstacles = VoxelSet(boxes=np.asarray(on.obstacle_boxes, dtype=np.int64).reshape(-1, 6))
        mask = obstacles.mask(grid.shape)
        limits = True
    else:
        grid, obstacles, mask = on.grid, on.obstacles, on.obstacle_mask
        ids = fresh_zone_ids([z.id for z in on.no_fly_zones], len(zones))
        added = (NoFlyZone(ids[k], z.region, z.t_start, z.t_end) for k, z in enumerate(zones))
        zones = (*on.no_fly_zones, *added)
        limits = has_constructive_bound(mask, np.concatenate([drawn.hub, drawn.delivery]))
        extensions["x-generator"]["map"] = on.name
        extensions = {**on.extensions, **extensions}
        name = (f"{on.name}-" if on.name else "") + name
        time_origin = on.time_origin
    fleet = build_fleet(
        drawn,
        wait=wait,
        outbound=config.mission == "outbound",
        deadline_slack=float(config.deadline_slack),
        mask=mask,
        voxel_size=grid.voxel_size,
        zones=zones,
        limits=limits,
    )
    return Scenario(
        grid=grid,
        fleet=fleet,
        name=name,
        safety_buffer=safety_buffer,
        obstacles=obstacles,
        no_fly_zones=zones,
        time_origin=time_origin,
        extensions=extensions,
    )
