"""The ``mcs`` scenario generator (the paper's Section 5; see :mod:`dtapp.plugins.generators`).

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
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from dtapp.model import Grid, Scenario

from . import generator_common as gc
from . import generator_draw as gd


@dataclass(frozen=True)
class McsConfig:
    """Options of ``mcs``: the paper's Section 5 Monte Carlo map (see the module docstring)."""

    agents: int = field(default=100, metadata=gd.field_help("number of UAVs"))
    nfz: int = field(default=0, metadata=gd.field_help("number of temporal no-fly zones"))
    density: float = field(
        default=0.05,
        metadata=gd.field_help("fraction of all grid voxels inside obstacles, in [0, 0.4)"),
    )
    mission: Literal["roundtrip", "outbound"] = field(
        default="roundtrip", metadata=gd.field_help("every UAV's mission")
    )
    deadline_slack: float = field(
        default=2.0,
        metadata=gd.field_help(
            "deadline/endurance factor over the free-flight bound, >= 1", "slack"
        ),
    )
    seed: int = field(default=0, metadata=gd.field_help("random seed (>= 0)"))

    def __post_init__(self) -> None:
        gd.check_common(self)
        gd.check_number("density", self.density, ge=0.0, lt=0.4)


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


class McsGenerator:
    """``mcs``: the paper's Section 5 Monte Carlo map and fleet."""

    config_type = McsConfig

    def generate(self, config: McsConfig) -> Scenario:
        map_rng, fleet_rng, nfz_rng = gd.random_streams(config, McsConfig, "mcs needs an McsConfig")
        height = gc.column_heights(map_rng, MCS_SHAPE, config.density, MCS_OBSTACLE_LEVELS)
        sites = gc.site_cells(np.arange(height.size, dtype=np.int64), height)
        grid = Grid(shape=MCS_SHAPE, voxel_size=1.0, corner_cutting=True)
        on = gc.NewMap(grid, gc.columns_to_boxes(height))
        return self._scenario(config, sites, fleet_rng, nfz_rng, on)

    def generate_on(self, config: McsConfig, base: Scenario) -> Scenario:
        """The fleet (and ``nfz`` more NFZs) on ``base``'s map (see the module docstring)."""
        _, fleet_rng, nfz_rng = gd.random_streams(config, McsConfig, "mcs needs an McsConfig")
        sites = gd.map_sites(base)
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
        return gd.assemble_scenario(
            "mcs", config, drawn, nfz_rng, intervals, _mcs_nfz_box, ends, on
        )
