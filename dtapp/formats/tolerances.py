"""FORMATS.md's tolerance table, the one source every checker and test uses."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

DURATION_TOL = 1e-6
"""Move duration vs ``distance / speed``: ``1e-6 * max(1, duration)`` seconds."""

TIME_TOL = 1e-6
"""``t_0 >= t_init``, delivery wait, deadline, endurance: seconds."""

NFZ_OVERLAP_TOL = 1e-6
"""An NFZ occupancy overlapping an active interval by more than this (s) is a violation."""

SEPARATION_TOL = 1e-6
"""A separation violation needs ``dist < r_i + r_j + safety_buffer - 1e-6`` metres."""


def duration_tolerance(duration: NDArray[np.float64]) -> NDArray[np.float64]:
    """Allowed error of a move taking ``duration`` seconds."""
    return DURATION_TOL * np.maximum(1.0, duration)
