"""Paths as straight space-time segments, the input of the conflict kernels.

FORMATS.md rule 5: between two rows a UAV moves in a straight line at constant speed, and it
is in the airspace on ``[t_0, t_L)``. A segment of zero (or negative) duration contributes no
airborne time, so it is dropped; the kernels then only see segments with ``t1 > t0``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.conflicts import Segments
from dtapp.model import UavPath


def path_segments(path: UavPath, row: int, voxel_size: float) -> Segments:
    """Segments of one path, labelled with the UAV's fleet ``row``."""
    return fleet_segments([path], [row], voxel_size)


def fleet_segments(paths: Sequence[UavPath], rows: Sequence[int], voxel_size: float) -> Segments:
    """Segments of many paths; ``rows[k]`` is the fleet row of ``paths[k]``."""
    uav_parts, t0_parts, t1_parts, p0_parts, p1_parts = [], [], [], [], []
    for path, row in zip(paths, rows, strict=True):
        if len(path) < 2:
            continue
        pos = path.cells.astype(np.float64) * voxel_size
        keep = path.times[1:] > path.times[:-1]
        n = int(keep.sum())
        uav_parts.append(np.full(n, row, dtype=np.int32))
        t0_parts.append(path.times[:-1][keep])
        t1_parts.append(path.times[1:][keep])
        p0_parts.append(pos[:-1][keep])
        p1_parts.append(pos[1:][keep])
    if not uav_parts:
        return Segments.empty()
    return Segments(
        uav=np.concatenate(uav_parts),
        t0=np.ascontiguousarray(np.concatenate(t0_parts), dtype=np.float64),
        t1=np.ascontiguousarray(np.concatenate(t1_parts), dtype=np.float64),
        p0=np.ascontiguousarray(np.concatenate(p0_parts), dtype=np.float64),
        p1=np.ascontiguousarray(np.concatenate(p1_parts), dtype=np.float64),
    )


def segment_boxes(segments: Segments, reach: float = 0.0) -> NDArray[np.float64]:
    """``(n, 8)`` one space-time box per segment, grown by ``reach`` metres: ``x y z`` low,
    ``x y z`` high, first and last instant."""
    lo = np.minimum(segments.p0, segments.p1) - reach
    hi = np.maximum(segments.p0, segments.p1) + reach
    return np.column_stack([lo, hi, segments.t0, segments.t1])
