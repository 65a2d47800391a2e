"""The built-in scenario generators: ``mcs`` (the paper's Section 5) and ``city`` (Experiment 4).

``mcs``: the Monte Carlo map of Section 5. A 100x100x10 grid of 1 m voxels, corner cutting
on. Static obstacles fill levels 0-3 only, as vertical columns (buildings, trees) of one
voxel footprint from ``z = 0`` up to a height in 1..4; ``density`` is the fraction of *all*
grid voxels inside obstacles (0.05 -> 5,000 of 100,000 voxels), hit exactly: heights are
drawn uniformly from 1..4 for ``round(N / 2.5)`` random columns, then single voxels are
added to or removed from random columns until the total is ``N`` (``density < 0.4``:
at 0.4 every column would be 4 high). UAVs: ``t_init`` uniform in
[1, 1000] s, radius uniform in [0.5, 2.0] m, speed uniform in [1, 5] m/s, wait 10 s (the
paper's ``w``); safety buffer (the paper's gamma) 0.5 m. Each NFZ is one box in the open
airspace: footprint 10-30 voxels per side (uniform), levels ``z0..z1-1`` with ``z0`` uniform in
4..6 and ``z1`` uniform in ``z0+2..10``, active on a sorted pair of uniform draws in
[100, 500] s. Hubs and deliveries stand on the ground or on a rooftop (see
:mod:`dtapp.plugins.generator_common`), each UAV has its own hub (until there are more UAVs
than sites), and its delivery is a uniform other site.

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

Both: NFZ boxes never contain a hub or delivery voxel or one of their 26-neighbours: the
fleet is drawn first and an NFZ box that would is drawn again (in ``mcs`` with many UAVs this
lifts most NFZs to start at level 6, above the rooftop sites' neighbours). Deadlines and
endurance follow :mod:`dtapp.plugins.generator_common`: ``deadline = t_init + k T_up + W``,
endurance ``k (T_up(out) + T_up(back)) + wait + W`` (outbound: ``k T_up + W``),
``k = deadline_slack`` (default 2, at least 1), ``T_up`` the straight-up / cruise-level
octile / straight-down flight time, ``W`` the ground wait until every NFZ has closed. The
random streams are ``default_rng(seed).spawn(3)``: map, fleet, NFZs, so the same seed keeps
the map and the fleet's endpoints and profiles when only ``nfz`` changes (the paper's
Experiment 3 protocol); only the NFZs and the limits change. The scenario name comes from the
config (``mcs-100-nfz2-seed7``; other non-default options are added before the seed, e.g.
``-density0.1-outbound-slack1.5``), and the config itself is kept under ``x-generator``.

On a given map (``generate_on``, the CLI's ``--map SCENARIO``): the map's grid, obstacles,
no-fly zones and time origin are kept, and only the fleet (and, with ``nfz``, more NFZs)
is drawn, from the same random streams. Sites are the free voxels standing on the ground
or on an obstacle in the largest connected free region (see
:mod:`dtapp.plugins.generator_common`). ``mcs``: each UAV gets its own hub site (until there
are more UAVs than sites) and a uniform other site; ``density`` is unused. ``city``: the
three hubs are the sites nearest (horizontally) to three points 120 degrees apart on a
circle of 0.275-0.375 times the map's smaller side around its centre, among the sites whose
8 horizontal neighbours are sites too (only ground ones when there are three such), at
least 3 voxels apart; rooftop deliveries are sites above the ground (ground ones if there
are none). The NFZ sizes scale with the map: ``mcs`` sides by the smaller side / 100 and
levels by the height / 10, ``city`` volumes by the voxel count / (400 x 400 x 25) and levels
by the height / 25 (each box at least one voxel). The new NFZs are numbered ``nfz-k`` past
the map's own ids; the name is the map's name, a dash, and the generator's name.
"""

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from dtapp.hookspecs import hookimpl
from dtapp.model import Grid, Scenario
from dtapp.registry import Registry

from . import generator_common as gc

WAIT_S = 10.0
SAFETY_BUFFER_M = 0.5


def _help(text: str, tag: str = "") -> dict[str, str]:
    """Field metadata: CLI help, and the tag naming a non-default value in the scenario name."""
    return {"help": text, "tag": tag} if tag else {"help": text}


def _streams(config: Any, config_type: type[Any], needs: str) -> list[np.random.Generator]:
    """The random streams of a generator's ``config``: map, fleet, NFZs (module docstring)."""
    if not isinstance(config, config_type):
        raise TypeError(f"{needs}, got {type(config).__name__}")
    streams: list[np.random.Generator] = np.random.default_rng(config.seed).spawn(3)
    return streams


def _check_common(config: Any) -> None:
    gc.check_int("agents", config.agents, ge=0)
    gc.check_int("nfz", config.nfz, ge=0)
    gc.check_mission(config.mission)
    gc.check_number("deadline_slack", config.deadline_slack, ge=1.0)
    gc.check_int("seed", config.seed, ge=0)


# ----------------------------------------------------------------------------- mcs


@dataclass(frozen=True)
class McsConfig:
    """Options of ``mcs``: the paper's Section 5 Monte Carlo map (see the module docstring)."""

    agents: int = field(default=100, metadata=_help("number of UAVs"))
    nfz: int = field(default=0, metadata=_help("number of temporal no-fly zones"))
    density: float = field(
        default=0.05, metadata=_help("fraction of all grid voxels inside obstacles, in [0, 0.4)")
    )
    mission: Literal["roundtrip", "outbound"] = field(
        default="roundtrip", metadata=_help("every UAV's mission")
    )
    deadline_slack: float = field(
        default=2.0,
        metadata=_help("deadline/endurance factor over the free-flight bound, >= 1", "slack"),
    )
    seed: int = field(default=0, metadata=_help("random seed (>= 0)"))

    def __post_init__(self) -> None:
        _check_common(self)
        gc.check_number("density", self.density, ge=0.0, lt=0.4)


MCS_SHAPE = (100, 100, 10)
MCS_OBSTACLE_LEVELS = 4
MCS_NFZ_SIDE = (10, 30)
MCS_NFZ_Z0 = (4, 6)
MCS_NFZ_WINDOW = (100.0, 500.0)


def _mcs_nfz_box(rng: np.random.Generator, shape: tuple[int, int, int] = MCS_SHAPE) -> list[int]:
    """One NFZ box; on another grid than ``MCS_SHAPE`` its sizes scale (module docstring)."""
    nx, ny, nz = shape
    side = min(nx, ny) / MCS_SHAPE[0]
    hi_side = max(1, min(round(MCS_NFZ_SIDE[1] * side), nx, ny))
    lo_side = max(1, min(round(MCS_NFZ_SIDE[0] * side), hi_side))
    sx, sy = (int(s) for s in rng.integers(lo_side, hi_side + 1, 2))
    x0, y0 = int(rng.integers(0, nx - sx + 1)), int(rng.integers(0, ny - sy + 1))
    level = nz / MCS_SHAPE[2]
    hi_z0 = min(round(MCS_NFZ_Z0[1] * level), nz - 1)
    lo_z0 = min(round(MCS_NFZ_Z0[0] * level), hi_z0)
    z0 = int(rng.integers(lo_z0, hi_z0 + 1))
    z1 = int(rng.integers(min(z0 + 2, nz), nz + 1))
    return [x0, y0, z0, x0 + sx, y0 + sy, z1]


def _assemble(
    kind: str,
    config: Any,
    drawn: gc.FleetDraw,
    nfz_rng: np.random.Generator,
    intervals: gc.FloatArray,
    nfz_box: Callable[..., list[int]],
    endpoints: gc.IntArray,
    on: gc.NewMap | Scenario,
) -> Scenario:
    """The scenario of a drawn fleet on its map: NFZ boxes drawn by ``nfz_box`` (scaled to
    the grid) clear of the ``endpoints``, active on ``intervals``."""
    shape = on.grid.shape
    boxes = gc.place_boxes(nfz_rng, config.nfz, lambda rng: nfz_box(rng, shape), endpoints)
    return gc.assemble(
        kind, config, drawn, boxes, intervals, on=on, wait=WAIT_S, safety_buffer=SAFETY_BUFFER_M
    )


def _map_sites(base: Scenario) -> gc.IntArray:
    """The sites of a given map (see :mod:`dtapp.plugins.generator_common`)."""
    mask = base.obstacle_mask
    return gc.standing_sites(mask, gc.free_region(mask, base.grid.corner_cutting))


class McsGenerator:
    """``mcs``: the paper's Section 5 Monte Carlo map and fleet."""

    config_type = McsConfig

    def generate(self, config: McsConfig) -> Scenario:
        map_rng, fleet_rng, nfz_rng = _streams(config, McsConfig, "mcs needs an McsConfig")
        height = gc.column_heights(map_rng, MCS_SHAPE, config.density, MCS_OBSTACLE_LEVELS)
        sites = gc.site_cells(np.arange(height.size, dtype=np.int64), height)
        grid = Grid(shape=MCS_SHAPE, voxel_size=1.0, corner_cutting=True)
        on = gc.NewMap(grid, gc.columns_to_boxes(height))
        return self._scenario(config, sites, fleet_rng, nfz_rng, on)

    def generate_on(self, config: McsConfig, base: Scenario) -> Scenario:
        """The fleet (and ``nfz`` more NFZs) on ``base``'s map (see the module docstring)."""
        _, fleet_rng, nfz_rng = _streams(config, McsConfig, "mcs needs an McsConfig")
        sites = _map_sites(base)
        if config.agents and len(sites) < 2:
            raise ValueError(f"--map: {base.name!r} has {len(sites)} site(s), need two")
        return self._scenario(config, sites, fleet_rng, nfz_rng, base)

    @staticmethod
    def _scenario(
        config: McsConfig,
        sites: gc.IntArray,
        fleet_rng: np.random.Generator,
        nfz_rng: np.random.Generator,
        on: gc.NewMap | Scenario,
    ) -> Scenario:
        """Each UAV its own hub among the sites (until there are more UAVs than sites) and a
        uniform other site to deliver to; then the NFZs."""
        n = config.agents
        at = np.arange(len(sites), dtype=np.int64)
        rounds = max(1, math.ceil(n / max(1, len(at))))
        hub_at = np.concatenate([fleet_rng.permutation(at) for _ in range(rounds)])[:n]
        delivery_at = gc.other_than(fleet_rng, at, hub_at)
        t_init = fleet_rng.uniform(1.0, 1000.0, n)
        speed = fleet_rng.uniform(1.0, 5.0, n)
        radius = fleet_rng.uniform(0.5, 2.0, n)
        drawn = gc.FleetDraw(sites[hub_at], sites[delivery_at], t_init, speed, radius)
        intervals = np.sort(nfz_rng.uniform(*MCS_NFZ_WINDOW, (config.nfz, 2)), axis=1)
        ends = np.concatenate([drawn.hub, drawn.delivery])
        return _assemble("mcs", config, drawn, nfz_rng, intervals, _mcs_nfz_box, ends, on)


# ----------------------------------------------------------------------------- city


@dataclass(frozen=True)
class CityConfig:
    """Options of ``city``: the paper's Experiment 4 city-scale map (see the module docstring)."""

    agents: int = field(default=100, metadata=_help("number of UAVs"))
    nfz: int = field(default=0, metadata=_help("number of temporal no-fly zones"))
    mission: Literal["roundtrip", "outbound"] = field(
        default="roundtrip", metadata=_help("every UAV's mission")
    )
    deadline_slack: float = field(
        default=2.0,
        metadata=_help("deadline/endurance factor over the free-flight bound, >= 1", "slack"),
    )
    inter_hub: float = field(
        default=0.1, metadata=_help("fraction of UAVs delivering next to another hub, in [0, 1]")
    )
    seed: int = field(default=0, metadata=_help("random seed (>= 0)"))

    def __post_init__(self) -> None:
        _check_common(self)
        gc.check_number("inter_hub", self.inter_hub, ge=0.0, le=1.0)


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
        map_rng, fleet_rng, nfz_rng = _streams(config, CityConfig, "city needs a CityConfig")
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
        map_rng, fleet_rng, nfz_rng = _streams(config, CityConfig, "city needs a CityConfig")
        cells = _map_sites(base)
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
        return _assemble("city", config, drawn, nfz_rng, intervals, _city_nfz_box, ends, on)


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


# ----------------------------------------------------------------------------- registration


@hookimpl
def dtapp_register_generators(registry: Registry) -> None:
    registry.add(
        "mcs",
        McsGenerator,
        "Monte Carlo map of the paper's Sec. 5: 100x100x10, obstacles in levels 0-3",
    )
    registry.add(
        "city",
        CityGenerator,
        "city-scale map of the paper's Experiment 4: 400x400x25, three hubs, buildings",
    )
