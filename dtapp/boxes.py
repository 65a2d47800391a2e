"""Voxel sets as merged boxes: the compact form scenarios, the viewer and the exports use.

An occupancy grid is written as disjoint half-open boxes ``[x0, y0, z0, x1, y1, z1]``
(FORMATS.md) whose union is exactly the occupied voxels. Runs along z are found first, then
runs with equal ``(x, z0, z1)`` are merged along y, then boxes with equal
``(y0, y1, z0, z1)`` along x; all three steps are vectorised (a 70-million-voxel MovingAI 3D
map takes seconds). This is not the fewest boxes, but on buildings (prisms) it gives about
one box per straight wall segment.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dtapp.model import VoxelSet

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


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


def region_boxes(region: VoxelSet, shape: tuple[int, int, int]) -> IntArray:
    """Merged boxes of a voxel set (its own voxels and boxes, overlapping or not), computed
    inside its bounding box only."""
    parts = []
    if len(region.boxes):
        parts.append(region.boxes[:, :3])
        parts.append(region.boxes[:, 3:] - 1)
    if len(region.voxels):
        parts.append(region.voxels)
    if not parts:
        return np.zeros((0, 6), np.int64)
    corners = np.concatenate(parts)
    lo = np.maximum(corners.min(axis=0), 0)
    hi = np.minimum(corners.max(axis=0) + 1, shape)
    local = VoxelSet(voxels=region.voxels - lo, boxes=region.boxes - np.concatenate([lo, lo]))
    size = (int(hi[0] - lo[0]), int(hi[1] - lo[1]), int(hi[2] - lo[2]))
    return mask_to_boxes(local.mask(size)) + np.concatenate([lo, lo])
