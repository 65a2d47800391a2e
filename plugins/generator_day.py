"""The ``day`` generator: a day of operation requests as a ``dtapp-events/1`` stream, on the
city map of the paper's Experiment 4 or on a given map (``dtapp generate day``).

- **Map**: the ``city`` generator's map (:mod:`dtapp.plugins.generator_city`: 400 x 400 x 25,
  1 m voxels, buildings on a street grid, safety buffer 0.5 m), or ``--map``'s.
- **Hubs**: ``hubs`` depots. Three on the city map are the ``city`` generator's (street
  intersections about 120 degrees apart); another number are street intersections chosen
  by farthest-point sampling from a seeded first one. On a given map, the sites with a free
  3 x 3 square around them (as ``city`` chooses its hubs there), by the same sampling.
- **Requests**: ``requests`` earliest take-offs ``t_init`` drawn uniformly over the day
  (``hours``), i.e. Poisson arrivals of that rate conditioned on their number; each filed
  ``lead`` seconds (uniform in ``[MIN, MAX]``) before its ``t_init`` (at 0 at the
  earliest). Hub uniform; 10% deliver next to another hub, of the rest 60% to a rooftop and
  40% to the street; speed uniform in [1.5, 3] m/s, radius in [1, 2] m, a 10 s handover:
  the ``city`` generator's draws. Deadline ``t_init + k T_up`` and endurance
  ``k (T_up(out) + T_up(back)) + wait`` with ``k = deadline_slack`` (the generators' rule,
  :mod:`dtapp.plugins.generator_common`, without a ground wait for NFZs: none is known
  when a request is filed).
- **Constraints**: ``constraints`` temporary NFZs, each one box of the ``city`` generator's
  sizes at ``z >= 12`` (scaled with the map), clear of the hubs, active 200-600 s, starting
  uniformly over the day after its first 10 minutes, announced 2-10 minutes before they start.
- **Cancels**: ``cancel_share`` of the requests, each withdrawn at a uniform instant between
  its filing and two minutes after its ``t_init`` (so some come too late and are refused).

The random streams are ``default_rng(seed).spawn(4)``: map, requests, constraints, cancels.
Events are sorted by ``t`` (a request before a constraint before a cancel at one instant).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from dtapp.formats.events import CancelEvent, ConstraintEvent, Event, RequestEvent
from dtapp.model import Fleet, Grid, NoFlyZone, Scenario, VoxelSet

from . import generator_city as city
from . import generator_common as gc
from . import generator_draw as gd

LEAD = (60.0, 900.0)
ANNOUNCE = (120.0, 600.0)
FIRST_CONSTRAINT = 600.0
CANCEL_LATE = 120.0


@dataclass(frozen=True)
class DayConfig:
    """Options of ``day`` (see the module docstring)."""

    requests: int = field(default=1000, metadata=gd.field_help("operation requests in the day"))
    hours: float = field(default=1.0, metadata=gd.field_help("length of the day, hours"))
    hubs: int = field(default=3, metadata=gd.field_help("number of hubs (depots)"))
    constraints: int = field(
        default=0, metadata=gd.field_help("temporary no-fly zones announced during the day")
    )
    cancel_share: float = field(
        default=0.02, metadata=gd.field_help("share of requests later cancelled, in [0, 1]")
    )
    lead: tuple[float, float] = field(
        default=LEAD,
        metadata={"help": "seconds between filing and t_init", "metavar": "MIN MAX"},
    )
    deadline_slack: float = field(
        default=2.0,
        metadata=gd.field_help("deadline/endurance factor over the free-flight bound, >= 1"),
    )
    seed: int = field(default=0, metadata=gd.field_help("random seed (>= 0)"))

    def __post_init__(self) -> None:
        gd.check_int("requests", self.requests, ge=0)
        gd.check_number("hours", self.hours, ge=0.0)
        if not self.hours > 0:
            raise ValueError(f"--hours: must be > 0, got {self.hours!r}")
        gd.check_int("hubs", self.hubs, ge=1)
        gd.check_int("constraints", self.constraints, ge=0)
        gd.check_number("cancel_share", self.cancel_share, ge=0.0, le=1.0)
        if len(self.lead) != 2 or not 0.0 <= self.lead[0] <= self.lead[1]:
            raise ValueError(f"--lead: must be MIN MAX with 0 <= MIN <= MAX, got {list(self.lead)}")
        gd.check_number("deadline_slack", self.deadline_slack, ge=1.0)
        gd.check_int("seed", self.seed, ge=0)


class DayGenerator:
    """``day``: a day of requests, constraints and cancels (see the module docstring)."""

    config_type = DayConfig

    def generate(self, config: DayConfig) -> Scenario:
        """The day's map (no UAVs)."""
        return self.generate_day(config)[0]

    def generate_day(
        self, config: DayConfig, base: Scenario | None = None
    ) -> tuple[Scenario, list[Event]]:
        """The map (``base`` without its UAVs, or the city map) and the day's events."""
        map_rng, fleet_rng, zone_rng, cancel_rng = np.random.default_rng(config.seed).spawn(4)
        if base is None:
            buildings = city.city_buildings(map_rng)
            grid = Grid(shape=city.CITY_SHAPE, voxel_size=1.0, corner_cutting=True)
            the_map = Scenario(
                grid=grid,
                fleet=Fleet.empty(),
                name=f"city-day-map-seed{config.seed}",
                safety_buffer=gd.SAFETY_BUFFER_M,
                obstacles=VoxelSet(boxes=buildings),
            )
            height = gc.boxes_height(city.CITY_SHAPE, buildings)
            hubs = (
                city.city_hubs(map_rng)
                if config.hubs == 3
                else _intersections(map_rng, config.hubs)
            )
            ground = height == 0
            ground[hubs[:, 0], hubs[:, 1]] = False
            roofs = gc.site_cells(np.flatnonzero(height > 0), height)
            streets = gc.site_cells(np.flatnonzero(ground), height)
        else:
            the_map = Scenario(
                grid=base.grid,
                fleet=Fleet.empty(),
                name=base.name,
                safety_buffer=base.safety_buffer,
                obstacles=base.obstacles,
                no_fly_zones=base.no_fly_zones,
                time_origin=base.time_origin,
                extensions=base.extensions,
            )
            cells = gd.map_sites(base)
            hubs = _given_hubs(map_rng, cells, base.grid.shape, config.hubs)
            is_hub = (cells[:, None, :] == hubs[None, :, :]).all(axis=2).any(axis=1)
            roofs, streets = cells[(cells[:, 2] > 0) & ~is_hub], cells[(cells[:, 2] == 0) & ~is_hub]
            roofs = roofs if len(roofs) else streets
            streets = streets if len(streets) else roofs
        requests = _requests(config, fleet_rng, the_map, hubs, roofs, streets)
        zones = _constraints(config, zone_rng, the_map, hubs)
        cancels = _cancels(config, cancel_rng, requests)
        events: list[tuple[float, int, int, Event]] = []
        events += [(e.t, 0, k, e) for k, e in enumerate(requests)]
        events += [(e.t, 1, k, e) for k, e in enumerate(zones)]
        events += [(e.t, 2, k, e) for k, e in enumerate(cancels)]
        events.sort(key=lambda item: item[:3])
        return the_map, [e for *_, e in events]


def _requests(
    config: DayConfig,
    rng: np.random.Generator,
    the_map: Scenario,
    hubs: gc.IntArray,
    roofs: gc.IntArray,
    streets: gc.IntArray,
) -> list[RequestEvent]:
    n, k_hubs = config.requests, len(hubs)
    day = config.hours * 3600.0
    t_init = np.sort(day - rng.uniform(0.0, day, n))  # in (0, day]
    lead = rng.uniform(config.lead[0], config.lead[1], n)
    filed = np.maximum(0.0, t_init - lead)
    own = rng.integers(0, k_hubs, n)
    draw = rng.random(n)
    roof = roofs[rng.integers(0, len(roofs), n)]
    street = streets[rng.integers(0, len(streets), n)]
    other = (own + rng.integers(1, max(2, k_hubs), n)) % k_hubs
    next_to = hubs[other] + city.RING[rng.integers(0, len(city.RING), n)]
    inter = (draw < 0.1) & (k_hubs > 1)
    on_roof = draw < 0.1 + 0.9 * city.CITY_ROOFTOP_SHARE
    delivery = np.where(inter[:, None], next_to, np.where(on_roof[:, None], roof, street))
    speed = rng.uniform(1.5, 3.0, n)
    radius = rng.uniform(1.0, 2.0, n)
    drawn = gc.FleetDraw(hubs[own], delivery.reshape(-1, 3), t_init, speed, radius)
    limits = gc.has_constructive_bound(
        the_map.obstacle_mask, np.concatenate([hubs, drawn.delivery])
    )
    fleet = gc.build_fleet(
        drawn,
        wait=gd.WAIT_S,
        outbound=False,
        deadline_slack=config.deadline_slack,
        mask=the_map.obstacle_mask,
        voxel_size=the_map.grid.voxel_size,
        zones=(),
        limits=limits,
    )
    width = max(5, len(str(max(n - 1, 0))))
    ids = tuple(f"op{k:0{width}d}" for k in range(n))
    fleet = dataclasses.replace(fleet, ids=ids)
    return [RequestEvent(float(filed[k]), fleet.take([k])) for k in range(n)]


def _constraints(
    config: DayConfig, rng: np.random.Generator, the_map: Scenario, hubs: gc.IntArray
) -> list[ConstraintEvent]:
    shape = the_map.grid.shape
    day = config.hours * 3600.0
    boxes = gc.place_boxes(rng, config.constraints, lambda r: city._city_nfz_box(r, shape), hubs)
    taken = [z.id for z in the_map.no_fly_zones]
    out = []
    for k, box in enumerate(boxes):
        duration = rng.uniform(*city.CITY_NFZ_DURATION)
        first = min(FIRST_CONSTRAINT, max(0.0, day - duration))
        start = rng.uniform(first, max(first, day - duration))
        announce = max(0.0, start - rng.uniform(*ANNOUNCE))
        zone_id = f"tfr-{k}"
        while zone_id in taken:
            zone_id += "x"
        region = VoxelSet(boxes=np.asarray([box], dtype=np.int64))
        out.append(ConstraintEvent(announce, NoFlyZone(zone_id, region, start, start + duration)))
    return out


def _cancels(
    config: DayConfig, rng: np.random.Generator, requests: list[RequestEvent]
) -> list[CancelEvent]:
    n = len(requests)
    count = round(config.cancel_share * n)
    chosen = np.sort(rng.choice(n, size=count, replace=False)) if count else np.zeros(0, int)
    out = []
    for k in chosen.tolist():
        request = requests[k]
        late = float(request.uav.t_init[0]) + CANCEL_LATE
        out.append(CancelEvent(float(rng.uniform(request.t, late)), request.id))
    return out


def _intersections(rng: np.random.Generator, count: int) -> gc.IntArray:
    """``count`` interior street intersections of the city map, farthest-point sampled."""
    nx, ny, _ = city.CITY_SHAPE
    xs = np.arange(city.CITY_PITCH, nx, city.CITY_PITCH)
    ys = np.arange(city.CITY_PITCH, ny, city.CITY_PITCH)
    grid = np.array([(x, y, 0) for x in xs for y in ys], np.int64)
    return _farthest(rng, grid, count, "--hubs")


def _given_hubs(
    rng: np.random.Generator, cells: gc.IntArray, shape: tuple[int, int, int], count: int
) -> gc.IntArray:
    if count == 3:
        return city._map_hubs(rng, cells, shape)
    nx, ny, _ = shape
    occupied = np.zeros(shape, dtype=np.bool_)
    occupied[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    square = np.ones(len(cells), dtype=np.bool_)
    for dx, dy, _ in city.RING.tolist():
        x, y = cells[:, 0] + dx, cells[:, 1] + dy
        inside = (x >= 0) & (x < nx) & (y >= 0) & (y < ny)
        square &= inside
        square[inside] &= occupied[x[inside], y[inside], cells[inside, 2]]
    return _farthest(rng, cells[square], count, "--hubs")


def _farthest(rng: np.random.Generator, pool: gc.IntArray, count: int, flag: str) -> gc.IntArray:
    if len(pool) < count:
        raise ValueError(f"{flag}: the map has only {len(pool)} hub sites, {count} asked for")
    chosen = [int(rng.integers(0, len(pool)))]
    gap = np.full(len(pool), math.inf)
    for _ in range(count - 1):
        gap = np.minimum(gap, np.abs(pool - pool[chosen[-1]])[:, :2].max(axis=1))
        chosen.append(int(np.argmax(gap)))
    return pool[chosen]
