"""Benchmark of the fleet-wide conflict kernel (kernels/conflicts.py) on an unplanned fleet.

A 100 x 100 x 10 grid with about 5% of its voxels in random obstacle columns (levels 0-3);
UAVs with random hubs and deliveries on the ground or on rooftops fly their unplanned
obstacle-aware shortest roundtrip (26-connected static grid, exact Dijkstra): out, wait, the
same path back. Nothing is deconflicted, so hubs, deliveries and corridors produce plenty of
conflicts. Times ``find_conflicts`` warm, and the NumPy reference once for comparison.

    python benchmarks/bench_conflicts.py [--agents 1000] [--repeat 7] [--json PATH]
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import os
import statistics
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import dijkstra

from dtapp.benchmarks.harness import cpu_model
from dtapp.kernels.conflicts import (
    ConflictIndex,
    Segments,
    find_conflicts,
    find_conflicts_reference,
)

SHAPE = (100, 100, 10)


def make_grid(rng: np.random.Generator, fraction: float) -> NDArray[np.bool_]:
    """Obstacle grid: random columns of height 1-4 (levels 0-3) until ``fraction`` is filled."""
    nx, ny, nz = SHAPE
    heights = np.zeros((nx, ny), np.int64)
    target = fraction * nx * ny * nz
    while heights.sum() < target:
        x, y = rng.integers(0, nx), rng.integers(0, ny)
        heights[x, y] = max(heights[x, y], int(rng.integers(1, 5)))
    blocked = np.arange(nz)[None, None, :] < heights[:, :, None]
    return blocked


def grid_graph(blocked: NDArray[np.bool_]) -> sp.csr_matrix:
    """26-connected graph over free voxels, edge weight = centre distance (voxel units)."""
    nx, ny, nz = blocked.shape
    idx = np.arange(blocked.size).reshape(blocked.shape)
    rows, cols, weights = [], [], []
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            for dz in (-1, 0, 1):
                if (dx, dy, dz) <= (0, 0, 0):
                    continue  # each undirected edge once
                src = (
                    slice(max(0, -dx), nx - max(0, dx)),
                    slice(max(0, -dy), ny - max(0, dy)),
                    slice(max(0, -dz), nz - max(0, dz)),
                )
                dst = (
                    slice(max(0, dx), nx - max(0, -dx)),
                    slice(max(0, dy), ny - max(0, -dy)),
                    slice(max(0, dz), nz - max(0, -dz)),
                )
                ok = ~blocked[src] & ~blocked[dst]
                rows.append(idx[src][ok])
                cols.append(idx[dst][ok])
                weights.append(np.full(int(ok.sum()), math.sqrt(dx * dx + dy * dy + dz * dz)))
    r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
    return sp.csr_matrix((w, (r, c)), shape=(blocked.size, blocked.size))


def make_fleet(agents: int, seed: int) -> tuple[Segments, NDArray[np.float64], dict[str, float]]:
    rng = np.random.default_rng(seed)
    blocked = make_grid(rng, 0.05)
    nx, ny, _ = SHAPE
    surface = blocked.sum(axis=2)  # ground (0) or the rooftop voxel above a column
    graph = grid_graph(blocked)

    def random_surface(k: int) -> NDArray[np.int64]:
        x = rng.integers(0, nx, k)
        y = rng.integers(0, ny, k)
        return np.ravel_multi_index((x, y, surface[x, y]), SHAPE)

    hubs = random_surface(agents)
    deliveries = random_surface(agents)
    same = hubs == deliveries
    while same.any():
        deliveries[same] = random_surface(int(same.sum()))
        same = hubs == deliveries
    t_init = rng.uniform(1.0, 1000.0, agents)
    speed = rng.uniform(1.0, 5.0, agents)
    radius = rng.uniform(0.5, 2.0, agents)
    wait = 10.0

    t = time.perf_counter()
    sources, inverse = np.unique(hubs, return_inverse=True)
    _, pred = dijkstra(graph, directed=False, indices=sources, return_predecessors=True)
    t_dijkstra = time.perf_counter() - t

    coords = np.column_stack(np.unravel_index(np.arange(blocked.size), SHAPE)).astype(float)
    uav_p, t0_p, t1_p, p0_p, p1_p = [], [], [], [], []
    for i in range(agents):
        row = pred[inverse[i]]
        node, cells = int(deliveries[i]), []
        while node >= 0:
            cells.append(node)
            node = int(row[node])
        if cells[-1] != hubs[i]:
            continue  # delivery unreachable from the hub
        out = coords[np.array(cells[::-1])]
        pos = np.concatenate([out, out[-1:], out[-2::-1]])
        step = np.linalg.norm(np.diff(pos, axis=0), axis=1) / speed[i]
        step[len(out) - 1] = wait
        times = t_init[i] + np.concatenate([[0.0], np.cumsum(step)])
        uav_p.append(np.full(len(step), i, np.int32))
        t0_p.append(times[:-1])
        t1_p.append(times[1:])
        p0_p.append(pos[:-1])
        p1_p.append(pos[1:])
    segments = Segments(
        uav=np.concatenate(uav_p),
        t0=np.concatenate(t0_p),
        t1=np.concatenate(t1_p),
        p0=np.concatenate(p0_p),
        p1=np.concatenate(p1_p),
    )
    info = {
        "obstacle_fraction": float(blocked.mean()),
        "hubs": int(sources.size),
        "dijkstra_s": t_dijkstra,
        "uavs_flying": len(uav_p),
    }
    return segments, radius, info


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=1000)
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--buffer", type=float, default=0.5)
    parser.add_argument(
        "--reference-max-segments",
        type=int,
        default=250_000,
        help="run the NumPy reference only up to this many segments (0: never)",
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args()

    t = time.perf_counter()
    segments, radius, info = make_fleet(args.agents, args.seed)
    t_setup = time.perf_counter() - t

    t = time.perf_counter()
    first = find_conflicts(segments, radius, args.buffer)  # compiles (or loads) the kernels
    t_cold = time.perf_counter() - t
    runs = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        result = find_conflicts(segments, radius, args.buffer)
        runs.append(time.perf_counter() - t)
    assert np.array_equal(result.a, first.a) and np.array_equal(result.b, first.b)

    t = time.perf_counter()
    index = ConflictIndex(segments, radius, args.buffer)
    t_build = time.perf_counter() - t
    t = time.perf_counter()
    index.pairs()
    t_pairs = time.perf_counter() - t
    own = segments.uav == 0
    path = Segments(
        segments.uav[own], segments.t0[own], segments.t1[own], segments.p0[own], segments.p1[own]
    )
    index.query(path, float(radius[0]), exclude=0)
    query_runs = []
    for _ in range(args.repeat):
        t = time.perf_counter()
        index.query(path, float(radius[0]), exclude=0)
        query_runs.append(time.perf_counter() - t)

    ref_s: float | None = None
    ref_equal: bool | None = None
    if 0 < len(segments) <= args.reference_max_segments:
        t = time.perf_counter()
        ref = find_conflicts_reference(segments, radius, args.buffer)
        ref_s = time.perf_counter() - t
        ref_equal = bool(
            np.array_equal(ref.a, result.a)
            and np.array_equal(ref.b, result.b)
            and np.allclose(ref.time, result.time, rtol=0, atol=1e-9)
        )

    report = {
        "date": dt.date.today().isoformat(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "agents": args.agents,
        "seed": args.seed,
        "segments": len(segments),
        "entries": int(index.entries),
        "cell_size_m": index.cell_size,
        "time_bucket_s": index.time_bucket,
        "conflicting_pairs": len(result),
        "setup_s": t_setup,
        **info,
        "cold_s": t_cold,
        "warm_median_s": statistics.median(runs),
        "warm_min_s": min(runs),
        "warm_max_s": max(runs),
        "warm_runs_s": runs,
        "build_s": t_build,
        "pairs_s": t_pairs,
        "query_median_s": statistics.median(query_runs),
        "reference_s": ref_s,
        "reference_equal": ref_equal,
    }
    print(
        f"{report['agents']} UAVs, {report['segments']} segments, {report['entries']} grid entries"
        f" (cell {index.cell_size:.2f} m, bucket {index.time_bucket:.2f} s)\n"
        f"find_conflicts warm: median {report['warm_median_s'] * 1e3:.1f} ms"
        f" [min {report['warm_min_s'] * 1e3:.1f}, max {report['warm_max_s'] * 1e3:.1f}]"
        f" over {args.repeat} runs (build {t_build * 1e3:.1f} + pairs {t_pairs * 1e3:.1f} ms);"
        f" cold {t_cold:.2f} s\n"
        f"conflicting pairs: {len(result)}; query of one path:"
        f" {report['query_median_s'] * 1e3:.2f} ms median"
    )
    if ref_s is None:
        print("reference: skipped (fleet larger than --reference-max-segments)")
    else:
        print(f"reference: {ref_s:.2f} s, identical pairs and times: {ref_equal}")
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
