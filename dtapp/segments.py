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


def boxes(segments: Segments, reach: float = 0.0) -> NDArray[np.float64]:
    """``(m, 8)`` one space-time box per UAV of ``segments`` (by row), each grown by
    ``reach`` metres: ``x y z`` low, ``x y z`` high, first and last instant."""
    if len(segments) == 0:
        return np.zeros((0, 8))
    order = np.argsort(segments.uav, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(segments.uav[order]) != 0])
    lo = np.minimum(segments.p0, segments.p1)[order]
    hi = np.maximum(segments.p0, segments.p1)[order]
    return np.column_stack(
        [
            np.minimum.reduceat(lo, starts) - reach,
            np.maximum.reduceat(hi, starts) + reach,
            np.minimum.reduceat(segments.t0[order], starts),
            np.maximum.reduceat(segments.t1[order], starts),
        ]
    )


def meets_boxes(
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    t0: NDArray[np.float64],
    t1: NDArray[np.float64],
    others: NDArray[np.float64],
) -> NDArray[np.bool_]:
    """Which of ``n`` boxes (corners ``lo`` and ``hi``, ``(n, 3)``, on ``[t0, t1]``) overlap
    one of ``others`` (as :func:`boxes` gives) in space and time (closed intervals)."""
    hit = np.zeros(len(t0), np.bool_)
    for other in others:  # one pass per box of ``others`` (a batch's few new UAVs)
        meets = (t1 >= other[6]) & (t0 <= other[7])
        for k in range(3):
            meets &= (hi[:, k] >= other[k]) & (lo[:, k] <= other[3 + k])
        hit |= meets
    return hit
