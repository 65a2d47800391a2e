"""Optimality on the MovingAI 3D voxel benchmark (Warframe maps, 26-connected, no corner
cutting): the compiled search matches each query's published optimal cost.

Reads ``../shared/data/movingai3d`` when it exists and skips otherwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dtapp import parse_scenario
from dtapp.plugins.pruning import no_pruning
from dtapp.search.legs import LegRequest, SearchOptions
from dtapp.search.planner import search_space
from dtapp.search.sfipp import plan_leg_kernel

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "movingai3d"
QUERIES = 40


def load_map(path: Path) -> tuple[tuple[int, int, int], np.ndarray]:
    lines = path.read_text().split("\n")
    _, *dims = lines[0].split()
    voxels = np.array(
        [[int(v) for v in line.split()] for line in lines[1:] if line.strip()], np.int64
    )
    return (int(dims[0]), int(dims[1]), int(dims[2])), voxels


def load_queries(path: Path, count: int) -> list[tuple[tuple[int, ...], tuple[int, ...], float]]:
    out = []
    for line in path.read_text().split("\n")[2 : 2 + count]:
        v = line.split()
        out.append((tuple(int(x) for x in v[0:3]), tuple(int(x) for x in v[3:6]), float(v[6])))
    return out


@pytest.mark.parametrize("name", ["Simple", "Complex"])
def test_matches_published_optimal_costs(name: str) -> None:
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
    space = search_space(parse_scenario(data))
    options = SearchOptions(no_pruning())
    for start, goal, cost in load_queries(DATA / f"{name}.3dmap.3dscen", QUERIES):
        request = LegRequest(start=start, goal=goal, depart=1.0, speed=1.0, exempt=(start, goal))  # type: ignore[arg-type]
        result = plan_leg_kernel(space, request, options)
        assert result.found, (name, start, goal)
        assert result.arrival - 1.0 == pytest.approx(cost, abs=1e-6), (name, start, goal)
