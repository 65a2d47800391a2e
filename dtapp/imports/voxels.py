"""What the map imports share: polygons to voxel columns, heights, sizes, merged boxes.

Boxes: occupancy becomes merged boxes with :func:`dtapp.boxes.mask_to_boxes`.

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

from dtapp.boxes import boxes_to_mask, mask_to_boxes
from dtapp.errors import DtappError
from dtapp.formats.scenario import MAX_VOXELS

__all__ = ["boxes_to_mask", "check_grid_size", "height_layers", "mask_to_boxes", "points_in_rings"]

IntArray = NDArray[np.int64]
FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

Ring = FloatArray
"""``(n, 2)`` vertices of a closed ring (the last may repeat the first)."""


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
