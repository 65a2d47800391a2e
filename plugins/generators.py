"""The built-in scenario generators: ``mcs`` (the paper's Section 5) and ``city`` (Experiment 4).

``mcs`` (:mod:`~dtapp.plugins.generator_mcs`) and ``city`` (:mod:`~dtapp.plugins.generator_city`)
are described in their modules.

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

from __future__ import annotations

from dtapp.hookspecs import hookimpl
from dtapp.registry import Registry

from .generator_city import CityConfig, CityGenerator
from .generator_day import DayConfig, DayGenerator
from .generator_mcs import McsConfig, McsGenerator

__all__ = [
    "CityConfig",
    "CityGenerator",
    "DayConfig",
    "DayGenerator",
    "McsConfig",
    "McsGenerator",
    "dtapp_register_generators",
]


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
    registry.add(
        "day",
        DayGenerator,
        "a day of requests, NFZ announcements and cancels (dtapp-events/1) on the city map",
    )
