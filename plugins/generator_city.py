"""The ``city`` scenario generator (the paper's Experiment 4; see
:mod:`dtapp.plugins.generators`).

``city``: the city-scale map of Experiment 4. 400x400x25 voxels; the paper gives no voxel
size, we take 1 m (a 400 m x 400 m district, 25 m ceiling); corner cutting on; safety
buffer 0.5 m. A street grid of pitch 50 voxels with streets 8-10 voxels wide (one width per
street line); each block splits into 1-3 by 1-3 lots (cuts jittered by up to 3 voxels); 6%
of lots stay open (plazas, yards); the others carry one building set back 1-2 voxels from
each lot edge: 40% low-rise (5-11 voxels high), 45% mid-rise (12-18), 15% towers (19-24, on
a 4-8 voxel podium covering the footprint, the tower on the footprint inset by a sixth of
each side). Every height is < 25, so the air above every roof is free; 21-23% of all voxels
lie inside buildings (20 seeds; the tests accept 18-27%). Exactly three hubs (depots shared
by the fleet) stand at street intersections on the ground, about 120 degrees apart around
the map centre. Each UAV leaves from a uniform hub; ``inter_hub`` of them (default 10%) are
inter-hub missions delivering to a ground voxel next to (one of the 8 horizontal neighbours
of) one of the other two hubs; of the rest, 60% deliver to a rooftop and 40% to a free
ground voxel (never a hub), uniformly. UAVs:
``t_init`` uniform in (0, 900] s, speed uniform in [1.5, 3.0] m/s, radius uniform in
[1.0, 2.0] m, wait 10 s. Each NFZ is one box of 500-2000 voxels (volume uniform, 3-8
levels thick, footprint aspect ratio between 1:2 and 2:1) at ``z >= 12``, active for a
uniform 200-600 s starting uniformly so that it ends by 1800 s.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from dtapp.model import Grid, Scenario

from . import generator_common as gc
from . import generator_draw as gd


@dataclass(frozen=True)
class CityConfig:
    """Options of ``city``: the paper's Experiment 4 city-scale map (see the module docstring)."""

    agents: int = field(default=100, metadata=gd.field_help("number of UAVs"))
    nfz: int = field(default=0, metadata=gd.field_help("number of temporal no-fly zones"))
    mission: Literal["roundtrip", "outbound"] = field(
        default="roundtrip", metadata=gd.field_help("every UAV's mission")
    )
    deadline_slack: float = field(
        default=2.0,
        metadata=gd.field_help(
            "deadline/endurance factor over the free-flight bound, >= 1", "slack"
        ),
    )
    inter_hub: float = field(
        default=0.1,
        metadata=gd.field_help("fraction of UAVs delivering next to another hub, in [0, 1]"),
    )
    seed: int = field(default=0, metadata=gd.field_help("random seed (>= 0)"))

    def __post_init__(self) -> None:
        gd.check_common(self)
        gd.check_number("inter_hub", self.inter_hub, ge=0.0, le=1.0)


CITY_SHAPE = (400, 400, 25)
CITY_PITCH = 50
CITY_STREET = (8, 10)
CITY_LOTS = ((1, 2, 3), (0.2, 0.5, 0.3))
CITY_OPEN_LOT = 0.06
CITY_SETBACK = (1, 2)
CITY_HEIGHTS = ((0.40, 5, 11), (0.45, 12, 18), (0.15, 19, 24))
CITY_PODIUM = (4, 8)
CITY_ROOFTOP_SHARE = 0.6
CITY_NFZ_VOLUME = (500, 2000)
CITY_NFZ_LEVELS = (3, 8)
CITY_NFZ_Z0 = 12
CITY_NFZ_DURATION = (200.0, 600.0)
CITY_NFZ_HORIZON = 1800.0
CITY_T_MAX = 900.0
RING = np.array([(dx, dy, 0) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy], np.int64)


def _blocks(rng: np.random.Generator, size: int) -> list[tuple[int, int]]:
    """Half-open blocks between street lines centred every pitch (edges included)."""
    centres = list(range(0, size + 1, CITY_PITCH))
    widths = rng.integers(CITY_STREET[0], CITY_STREET[1] + 1, len(centres))
    edges = [
        (c - int(w) // 2, c - int(w) // 2 + int(w)) for c, w in zip(centres, widths, strict=True)
    ]
    return [(a[1], b[0]) for a, b in itertools.pairwise(edges) if b[0] > a[1]]


def _lots(rng: np.random.Generator, a: int, b: int) -> list[tuple[int, int]]:
    n = int(rng.choice(CITY_LOTS[0], p=CITY_LOTS[1]))
    cuts = [a + round((b - a) * k / n) + int(rng.integers(-3, 4)) for k in range(1, n)]
    bounds = [a, *cuts, b]
    return list(itertools.pairwise(bounds))


def _building(rng: np.random.Generator, x: tuple[int, int], y: tuple[int, int]) -> list[list[int]]:
    """The boxes of one lot's building (none for an open lot)."""
    if rng.random() < CITY_OPEN_LOT:
        return []
    s = rng.integers(CITY_SETBACK[0], CITY_SETBACK[1] + 1, 4)
    x0, x1, y0, y1 = x[0] + int(s[0]), x[1] - int(s[1]), y[0] + int(s[2]), y[1] - int(s[3])
    if x1 - x0 < 3 or y1 - y0 < 3:
        return []
    shares = [c[0] for c in CITY_HEIGHTS]
    _, lo, hi = CITY_HEIGHTS[int(rng.choice(len(CITY_HEIGHTS), p=shares))]
    h = int(rng.integers(lo, hi + 1))
    if lo < CITY_HEIGHTS[-1][1]:
        return [[x0, y0, 0, x1, y1, h]]
    podium = int(rng.integers(CITY_PODIUM[0], CITY_PODIUM[1] + 1))
    ix, iy = (x1 - x0) // 6, (y1 - y0) // 6
    return [[x0, y0, 0, x1, y1, podium], [x0 + ix, y0 + iy, 0, x1 - ix, y1 - iy, h]]


def city_buildings(rng: np.random.Generator) -> gc.IntArray:
    """Every building box of the street grid, block by block."""
    nx, ny, _ = CITY_SHAPE
    boxes: list[list[int]] = []
    for bx in _blocks(rng, nx):
        for by in _blocks(rng, ny):
            for lx in _lots(rng, *bx):
                for ly in _lots(rng, *by):
                    boxes.extend(_building(rng, lx, ly))
    return np.asarray(boxes, dtype=np.int64).reshape(-1, 6)


def city_hubs(rng: np.random.Generator) -> gc.IntArray:
    """Three interior street intersections about 120 degrees apart around the centre."""
    nx, ny, _ = CITY_SHAPE
    radius = rng.uniform(110.0, 150.0)
    angles = rng.uniform(0.0, 2 * math.pi) + np.arange(3) * (2 * math.pi / 3)
    hubs = []
    for size, trig in ((nx, np.cos), (ny, np.sin)):
        k = np.rint((size / 2 + radius * trig(angles)) / CITY_PITCH).astype(np.int64)
        hubs.append(np.clip(k, 1, size // CITY_PITCH - 1) * CITY_PITCH)
    out = np.stack([*hubs, np.zeros(3, np.int64)], axis=1)
    if len(np.unique(out, axis=0)) != 3:
        raise AssertionError(f"hubs coincide: {out.tolist()}")
    return out


def _city_nfz_box(
    rng: np.random.Generator, shape: tuple[int, int, int] = CITY_SHAPE, *, tries: int = 100_000
) -> list[int]:
    """One NFZ box; on another grid than ``CITY_SHAPE`` its sizes scale (module docstring)."""
    nx, ny, nz = shape
    scale = (nx * ny * nz) / (CITY_SHAPE[0] * CITY_SHAPE[1] * CITY_SHAPE[2])
    lowest = min(round(CITY_NFZ_Z0 * nz / CITY_SHAPE[2]), nz - 1)
    hi_levels = max(1, min(CITY_NFZ_LEVELS[1], nz - lowest))
    lo_levels = min(CITY_NFZ_LEVELS[0], hi_levels)
    lo_volume = max(lo_levels, CITY_NFZ_VOLUME[0] * scale)
    hi_volume = max(lo_volume, CITY_NFZ_VOLUME[1] * scale)
    for _ in range(tries):
        volume = rng.uniform(lo_volume, hi_volume)
        levels = int(rng.integers(lo_levels, hi_levels + 1))
        aspect = math.exp(rng.uniform(-math.log(2.0), math.log(2.0)))
        sx = max(1, round(math.sqrt(volume / levels * aspect)))
        sy = max(1, round(volume / levels / sx))
        if lo_volume <= sx * sy * levels <= hi_volume and sx <= nx and sy <= ny:
            break
    else:
        raise ValueError(f"--nfz: no no-fly zone box fits the grid {list(shape)}")
    x0, y0 = int(rng.integers(0, nx - sx + 1)), int(rng.integers(0, ny - sy + 1))
    z0 = int(rng.integers(lowest, nz - levels + 1))
    return [x0, y0, z0, x0 + sx, y0 + sy, z0 + levels]


def _city_intervals(rng: np.random.Generator, count: int) -> gc.FloatArray:
    duration = rng.uniform(*CITY_NFZ_DURATION, count)
    start = rng.uniform(0.0, 1.0, count) * (CITY_NFZ_HORIZON - duration)
    return np.stack([start, np.minimum(start + duration, CITY_NFZ_HORIZON)], axis=1)


class CityGenerator:
    """``city``: the paper's Experiment 4 city-scale map, three hubs and the fleet."""

    config_type = CityConfig

    def generate(self, config: CityConfig) -> Scenario:
        map_rng, fleet_rng, nfz_rng = gd.random_streams(
            config, CityConfig, "city needs a CityConfig"
        )
        buildings = city_buildings(map_rng)
        hubs = city_hubs(map_rng)
        height = gc.boxes_height(CITY_SHAPE, buildings)
        square = (hubs[:, None] + np.vstack([np.zeros(3, np.int64), RING])).reshape(-1, 3)
        if np.any(height[square[:, 0], square[:, 1]]):
            raise AssertionError("a hub or one of its neighbours is not in a street")
        ground = height == 0
        ground[hubs[:, 0], hubs[:, 1]] = False
        roofs = gc.site_cells(np.flatnonzero(height > 0), height)
        streets = gc.site_cells(np.flatnonzero(ground), height)
        grid = Grid(shape=CITY_SHAPE, voxel_size=1.0, corner_cutting=True)
        on = gc.NewMap(grid, buildings)
        return self._scenario(config, hubs, roofs, streets, fleet_rng, nfz_rng, on)

    def generate_on(self, config: CityConfig, base: Scenario) -> Scenario:
        """Three hubs and the fleet (and ``nfz`` more NFZs) on ``base``'s map."""
        map_rng, fleet_rng, nfz_rng = gd.random_streams(
            config, CityConfig, "city needs a CityConfig"
        )
        cells = gd.map_sites(base)
        hubs = _map_hubs(map_rng, cells, base.grid.shape)
        is_hub = (cells[:, None, :] == hubs[None, :, :]).all(axis=2).any(axis=1)
        roofs = cells[(cells[:, 2] > 0) & ~is_hub]
        streets = cells[(cells[:, 2] == 0) & ~is_hub]
        roofs = roofs if len(roofs) else streets
        streets = streets if len(streets) else roofs
        if config.agents and not len(streets):
            raise ValueError(f"--map: {base.name!r} has no delivery site besides the hubs")
        return self._scenario(config, hubs, roofs, streets, fleet_rng, nfz_rng, base)

    @staticmethod
    def _scenario(
        config: CityConfig,
        hubs: gc.IntArray,
        roofs: gc.IntArray,
        streets: gc.IntArray,
        fleet_rng: np.random.Generator,
        nfz_rng: np.random.Generator,
        on: gc.NewMap | Scenario,
    ) -> Scenario:
        """Each UAV a uniform hub; ``inter_hub`` of them deliver next to another hub, of the
        rest 60% to a rooftop and 40% to the street (module docstring); then the NFZs."""
        n = config.agents
        own = fleet_rng.integers(0, 3, n)
        draw = fleet_rng.random(n)
        roof = roofs[fleet_rng.integers(0, len(roofs), n)]
        street = streets[fleet_rng.integers(0, len(streets), n)]
        other = (own + fleet_rng.integers(1, 3, n)) % 3
        next_to = hubs[other] + RING[fleet_rng.integers(0, len(RING), n)]
        inter = draw < config.inter_hub
        on_roof = draw < config.inter_hub + (1.0 - config.inter_hub) * CITY_ROOFTOP_SHARE
        delivery = np.where(inter[:, None], next_to, np.where(on_roof[:, None], roof, street))
        t_init = CITY_T_MAX - fleet_rng.uniform(0.0, CITY_T_MAX, n)
        speed = fleet_rng.uniform(1.5, 3.0, n)
        radius = fleet_rng.uniform(1.0, 2.0, n)
        drawn = gc.FleetDraw(hubs[own], delivery.reshape(-1, 3), t_init, speed, radius)
        intervals = _city_intervals(nfz_rng, config.nfz)
        ends = np.concatenate([hubs, drawn.delivery])
        return gd.assemble_scenario(
            "city", config, drawn, nfz_rng, intervals, _city_nfz_box, ends, on
        )


HUB_SPACING = 3
"""Least Chebyshev distance between two hubs on a given map (their rings never touch)."""


def _map_hubs(
    rng: np.random.Generator, cells: gc.IntArray, shape: tuple[int, int, int]
) -> gc.IntArray:
    """Three hub sites with a free 3x3 square of sites around each (module docstring)."""
    nx, ny, _ = shape
    occupied = np.zeros(shape, dtype=np.bool_)
    occupied[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    square = np.ones(len(cells), dtype=np.bool_)
    for dx, dy, _ in RING.tolist():
        x, y = cells[:, 0] + dx, cells[:, 1] + dy
        inside = (x >= 0) & (x < nx) & (y >= 0) & (y < ny)
        square &= inside
        square[inside] &= occupied[x[inside], y[inside], cells[inside, 2]]
    candidates = cells[square]
    if np.count_nonzero(candidates[:, 2] == 0) >= 3:
        candidates = candidates[candidates[:, 2] == 0]
    side = min(nx, ny)
    radius = rng.uniform(0.275, 0.375) * side
    angles = rng.uniform(0.0, 2 * math.pi) + np.arange(3) * (2 * math.pi / 3)
    hubs: list[gc.IntArray] = []
    for angle in angles:
        target = np.array([nx / 2 + radius * math.cos(angle), ny / 2 + radius * math.sin(angle)])
        free = candidates
        for hub in hubs:
            free = free[np.abs(free - hub).max(axis=1) >= HUB_SPACING]
        if not len(free):
            raise ValueError(
                "--map: fewer than three hub sites with a free 3x3 square around them, "
                f"{HUB_SPACING} voxels apart"
            )
        d = np.hypot(free[:, 0] - target[0], free[:, 1] - target[1])
        hubs.append(free[int(np.lexsort((free[:, 2], d))[0])])
    return np.stack(hubs).astype(np.int64)
