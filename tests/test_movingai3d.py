"""Optimality on the MovingAI 3D voxel benchmark (Warframe maps, 26-connected, no corner
cutting): the compiled search matches each query's published optimal cost without pruning,
and stays within 1% of it under the default pruning rule.

Reads ``../shared/data/movingai3d`` when it exists and skips otherwise.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest

from dtapp import PlanConfig, parse_scenario
from dtapp.plugin_manager import default_parts
from dtapp.plugins.pruning import no_pruning
from dtapp.search.legs import LegRequest, SearchOptions, SearchSpace
from dtapp.search.planner import search_space
from dtapp.search.sfipp import plan_leg_kernel

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "movingai3d"
QUERIES = 40
SAMPLE_STRIDE = 100
"""The default rule is checked on every 100th query of each scenario file (100 per map)."""

Query = tuple[tuple[int, int, int], tuple[int, int, int], float]


def load_map(path: Path) -> tuple[tuple[int, int, int], np.ndarray]:
    lines = path.read_text().split("\n")
    _, *dims = lines[0].split()
    voxels = np.array(
        [[int(v) for v in line.split()] for line in lines[1:] if line.strip()], np.int64
    )
    return (int(dims[0]), int(dims[1]), int(dims[2])), voxels


def load_queries(path: Path) -> list[Query]:
    out = []
    for line in path.read_text().split("\n")[2:]:
        v = line.split()
        if len(v) >= 7:
            a, b = (int(x) for x in v[0:3]), (int(x) for x in v[3:6])
            out.append((tuple(a), tuple(b), float(v[6])))  # type: ignore[arg-type]
    return out


@functools.cache
def space_of(name: str) -> SearchSpace:
    map_path = DATA / f"{name}.3dmap"
    if not map_path.exists():
        pytest.skip(f"{map_path} is not available")
    shape, voxels = load_map(map_path)
    data = {
        "format": "dtapp-scenario/1",
        "name": name,
        "grid": {"shape": list(shape), "corner_cutting": False},
        "obstacles": {"voxels": voxels.tolist()},
        "uavs": [],
    }
    return search_space(parse_scenario(data))


def plan(space: SearchSpace, query: Query, options: SearchOptions) -> float:
    """The leg's cost: its flight time at 1 voxel/s from departing at 1 s."""
    start, goal, _ = query
    request = LegRequest(start=start, goal=goal, depart=1.0, speed=1.0, exempt=(start, goal))
    result = plan_leg_kernel(space, request, options)
    assert result.found, query
    return result.arrival - 1.0


@pytest.mark.parametrize("name", ["Simple", "Complex"])
def test_matches_published_optimal_costs(name: str) -> None:
    space = space_of(name)
    options = SearchOptions(no_pruning())
    for query in load_queries(DATA / f"{name}.3dmap.3dscen")[:QUERIES]:
        assert plan(space, query, options) == pytest.approx(query[2], abs=1e-6), (name, query)


@pytest.mark.parametrize("name", ["Simple", "Complex"])
def test_default_pruning_stays_within_one_percent(name: str) -> None:
    space = space_of(name)
    options = SearchOptions(default_parts()["pruning"].create(PlanConfig().pruning))
    queries = load_queries(DATA / f"{name}.3dmap.3dscen")
    assert len(queries) == 10_000
    for query in queries[::SAMPLE_STRIDE]:
        cost = plan(space, query, options)
        assert query[2] - 1e-6 <= cost <= 1.01 * query[2], (name, query, cost)
