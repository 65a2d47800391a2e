"""Where a UAV is at any time, from its path (FORMATS.md, "What a valid plan is").

Between two rows the UAV flies a straight line at constant velocity from one voxel centre to
the next; consecutive rows at the same voxel are a wait there. Rows of zero duration
contribute nothing. The UAV is in the airspace on ``[t_0, t_L)``; before ``t_0`` and after
``t_L`` these functions hold it at its first and last row (callers sample airborne times).

The exports only need the path to be readable as motion: at least one row and times that
never decrease. Whether its moves are 26-adjacent and take the right time is the validator's
business; an export of such a path simply follows its straight lines.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dtapp.errors import DtappError
from dtapp.model import UavPath

FloatArray = NDArray[np.float64]

SAME_TIME = 1e-9
"""Seconds within which a fixed-rate sample and a row time count as the same instant."""


def check_motion(path: UavPath, where: str) -> None:
    """Raise a one-line error (naming ``where``, e.g. ``paths[3]``) unless the path is motion."""
    if len(path) == 0:
        raise DtappError(f"{where}.waypoints: the path has no rows, so it cannot be exported")
    back = np.flatnonzero(np.diff(path.times) < 0.0)
    if len(back):
        k = int(back[0])
        raise DtappError(
            f"{where}.waypoints[{k + 1}]: time goes backwards ({float(path.times[k + 1])!r} after"
            f" {float(path.times[k])!r}), so the path cannot be exported"
        )


def centres(path: UavPath, voxel_size: float) -> FloatArray:
    """Grid-frame metres ``(L, 3)`` of the path's voxel centres."""
    return path.cells.astype(np.float64) * voxel_size


def positions_at(path: UavPath, voxel_size: float, times: FloatArray) -> FloatArray:
    """Grid-frame metres ``(n, 3)`` of the UAV's centre at each of ``times``.

    At a row's own time the result is exactly that row's voxel centre.
    """
    points = centres(path, voxel_size)
    times = np.asarray(times, dtype=np.float64)
    if len(path) == 1:
        return np.repeat(points, len(times), axis=0)
    rows = path.times
    k = np.clip(np.searchsorted(rows, times, side="right") - 1, 0, len(rows) - 2)
    t0, t1 = rows[k], rows[k + 1]
    span = t1 - t0
    frac = np.where(span > 0.0, (times - t0) / np.where(span > 0.0, span, 1.0), 1.0)
    frac = np.clip(frac, 0.0, 1.0)[:, None]
    return points[k] + frac * (points[k + 1] - points[k])


def sample_times(path: UavPath, rate_hz: float) -> FloatArray:
    """Times of ``t_0 + k / rate_hz`` over ``[t_0, t_L]``, merged with every row's own time.

    Where a fixed-rate sample falls within :data:`SAME_TIME` of a row time, the row time
    is kept: linear interpolation between the returned samples reproduces the motion exactly.
    """
    t_first, t_last = float(path.times[0]), float(path.times[-1])
    count = int(np.floor((t_last - t_first) * rate_hz + SAME_TIME)) + 1
    fixed = t_first + np.arange(count, dtype=np.float64) / rate_hz
    rows = np.unique(path.times)
    nearest = np.clip(np.searchsorted(rows, fixed), 1, len(rows) - 1) if len(rows) > 1 else None
    if nearest is None:
        duplicate = np.abs(fixed - rows[0]) <= SAME_TIME
    else:
        duplicate = (
            np.minimum(np.abs(fixed - rows[nearest - 1]), np.abs(fixed - rows[nearest]))
            <= SAME_TIME
        )
    return np.union1d(fixed[~duplicate], rows)


def wait_time(path: UavPath) -> float:
    """Seconds the path spends waiting (consecutive rows at one voxel) after take-off."""
    same = np.all(path.cells[1:] == path.cells[:-1], axis=1)
    return float(np.diff(path.times)[same].sum())
