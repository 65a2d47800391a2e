"""Shared helpers for the search tests: exact static shortest paths, one-UAV validation."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra

from dtapp import parse_scenario, scenario_to_json, validate
from dtapp.model import Scenario, Solution, UavPath


def static_distances(
    free: NDArray[np.bool_], corner_cutting: bool, source: tuple[int, int, int]
) -> NDArray[np.float64]:
    """Dijkstra (scipy) from ``source`` over the 26-connected free voxels, in voxel units."""
    _, ny, nz = free.shape
    idx = np.arange(free.size).reshape(free.shape)
    rows, cols, weights = [], [], []
    for d in itertools.product((-1, 0, 1), repeat=3):
        if d == (0, 0, 0):
            continue
        src = [slice(max(0, -k), n - max(0, k)) for k, n in zip(d, free.shape, strict=True)]
        dst = [slice(max(0, k), n - max(0, -k)) for k, n in zip(d, free.shape, strict=True)]
        ok = free[tuple(src)] & free[tuple(dst)]
        if not corner_cutting:
            for a, b, c in itertools.product((0, 1), repeat=3):
                step = (a * d[0], b * d[1], c * d[2])
                mid = [
                    slice(max(0, -k) + s, n - max(0, k) + s)
                    for k, n, s in zip(d, free.shape, step, strict=True)
                ]
                ok &= free[tuple(mid)]
        rows.append(idx[tuple(src)][ok])
        cols.append(idx[tuple(dst)][ok])
        weights.append(np.full(int(ok.sum()), math.sqrt(sum(k * k for k in d))))
    graph = sp.csr_matrix(
        (np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
        shape=(free.size, free.size),
    )
    s = (source[0] * ny + source[1]) * nz + source[2]
    return np.asarray(dijkstra(graph, indices=s)).reshape(free.shape)


def validate_alone(scenario: Scenario, path: UavPath) -> Any:
    """Validate one UAV's path against the scenario reduced to that UAV."""
    data = scenario_to_json(scenario)
    data["uavs"] = [u for u in data["uavs"] if u["id"] == path.uav]
    alone = parse_scenario(data)
    return validate(alone, Solution(scenario=alone.name, status="solved", paths=(path,)))
