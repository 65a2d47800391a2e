"""What the map imports share: occupancy to merged boxes, polygons to voxel columns, sizes.

Boxes: an occupancy grid is written as disjoint half-open boxes whose union is exactly the
occupied voxels. Runs along z are found first, then runs with equal ``(x, z0, z1)`` are
merged along y, then boxes with equal ``(y0, y1, z0, z1)`` along x; all three steps are
vectorised (a 70-million-voxel MovingAI 3D map takes seconds). This is not the fewest
boxes, but on buildings (prisms) it gives about one box per straight wall segment.

Polygons: a voxel column belongs to a polygon when its centre lies inside by the even-odd
rule over all rings (holes are rings too); a centre exactly on an edge goes to the side
the half-open crossing test gives it, so two polygons sharing an edge never both claim it.

One rule for every solid: a voxel belongs to a solid when its centre does. Heights are
metres above the grid's ground, whose level is the centre of voxel layer ``z = 0``; a solid
from the ground up to ``h`` metres holds the layers ``0 <= z <= h / voxel_size``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from dtapp.errors import DtappError
from dtapp.io import MAX_VOXELS

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

Ring = FloatArray
"""``(n, 2)`` vertices of a closed ring (the last may repeat the first)."""


def mask_to_boxes(mask: BoolArray) -> IntArray:
    """Disjoint half-open boxes ``(m, 6)`` whose union is exactly the ``True`` voxels."""
    if mask.ndim != 3:
        raise ValueError(f"need a 3D occupancy grid, got {mask.ndim} dimensions")
    nx, ny, nz = mask.shape
    padded = np.zeros((nx, ny, nz + 1), dtype=np.int8)
    padded[:, :, 1:] = mask
    edges = np.diff(padded, axis=2, append=np.int8(0))
    sx, sy, sz = np.nonzero(edges == 1)
    _, _, ez = np.nonzero(edges == -1)
    if len(sx) == 0:
        return np.zeros((0, 6), dtype=np.int64)
    # Starts and ends come out in the same C order: one end per start, in the same column.
    runs = np.stack([sx, sy, sz, ez], axis=1).astype(np.int64)
    slabs = _merge_consecutive(runs, key=(0, 2, 3), along=1)  # x, z0, z1, y0, y1
    x, z0, z1, y0, y1 = slabs.T
    merged = _merge_consecutive(np.stack([y0, y1, z0, z1, x], axis=1), key=(0, 1, 2, 3), along=4)
    y0, y1, z0, z1, x0, x1 = merged.T
    return np.stack([x0, y0, z0, x1, y1, z1], axis=1).astype(np.int64)


def _merge_consecutive(rows: IntArray, key: tuple[int, ...], along: int) -> IntArray:
    """Merge rows with equal ``key`` columns whose ``along`` values are consecutive integers.

    Returns the key columns followed by the half-open range ``[first, last + 1)``.
    """
    order = np.lexsort((rows[:, along], *(rows[:, k] for k in reversed(key))))
    rows = rows[order]
    keys = rows[:, list(key)]
    pos = rows[:, along]
    new_key = np.any(keys[1:] != keys[:-1], axis=1)
    gap = pos[1:] != pos[:-1] + 1
    start = np.concatenate([[True], new_key | gap])
    first = np.flatnonzero(start)
    last = np.concatenate([first[1:], [len(rows)]]) - 1
    return np.column_stack([keys[first], pos[first], pos[last] + 1]).astype(np.int64)


def boxes_to_mask(boxes: IntArray, shape: tuple[int, int, int]) -> BoolArray:
    """Boolean occupancy of half-open boxes."""
    out = np.zeros(shape, dtype=np.bool_)
    for x0, y0, z0, x1, y1, z1 in np.asarray(boxes, dtype=np.int64).tolist():
        out[x0:x1, y0:y1, z0:z1] = True
    return out


def points_in_rings(px: FloatArray, py: FloatArray, rings: Sequence[Ring]) -> BoolArray:
    """Whether each point lies inside the rings by the even-odd rule (holes included)."""
    inside = np.zeros(np.shape(px), dtype=np.bool_)
    for ring in rings:
        xs, ys = ring[:, 0], ring[:, 1]
        xj, yj = np.roll(xs, 1), np.roll(ys, 1)
        for ax, ay, bx, by in zip(xs, ys, xj, yj, strict=True):
            if ay == by:
                continue  # a horizontal edge never crosses the ray
            crosses = (ay > py) != (by > py)
            x_at = ax + (py - ay) * (bx - ax) / (by - ay)
            inside ^= crosses & (px < x_at)
    return inside


def height_layers(height_m: float, voxel_size: float) -> int:
    """Layers ``z`` whose centre lies in ``[0, height_m]`` (0 for a negative height)."""
    if height_m < 0:
        return 0
    return math.floor(height_m / voxel_size + 1e-9) + 1


def check_grid_size(shape: tuple[int, int, int], what: str) -> None:
    """Refuse a grid beyond dtapp's limit before anything of that size is allocated."""
    n = shape[0] * shape[1] * shape[2]
    if n > MAX_VOXELS:
        raise DtappError(
            f"{what}: makes a {shape[0]}x{shape[1]}x{shape[2]} grid of {n} voxels, beyond "
            f"dtapp's limit of {MAX_VOXELS}; use a larger voxel size"
        )
