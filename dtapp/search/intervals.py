"""The safe flight interval table of a scenario (the paper's Definition 4; FORMATS.md rule 4).

A thin adapter: it feeds :func:`dtapp.kernels.sfi.build_safe_intervals` from a
:class:`~dtapp.model.Scenario` (its obstacle mask and each NFZ's boxes, voxels and closed
active interval) and keeps the table for as long as the scenario object lives. The semantics
(closed intervals, touching an NFZ's ends allowed, zero-length NFZs split nothing) are those
of :mod:`dtapp.kernels.sfi`.

Rule 4 exempts a UAV's own hub and delivery voxels from NFZs; the table does not know about
UAVs, so the planner applies that exemption itself.
"""

from __future__ import annotations

import threading
import weakref

from dtapp.kernels.sfi import SafeIntervals, build_safe_intervals
from dtapp.model import Scenario

_cache: weakref.WeakKeyDictionary[Scenario, SafeIntervals] = weakref.WeakKeyDictionary()
_lock = threading.Lock()


def safe_intervals(scenario: Scenario) -> SafeIntervals:
    """The SFI table of ``scenario``, built once per scenario object (cached by identity).

    The table's arrays are shared between callers: treat them as read-only.
    """
    with _lock:
        table = _cache.get(scenario)
        if table is None:
            nfz = [
                (zone.region.boxes, zone.region.voxels, zone.t_start, zone.t_end)
                for zone in scenario.no_fly_zones
            ]
            table = build_safe_intervals(scenario.grid.shape, scenario.obstacle_mask, nfz)
            _cache[scenario] = table
    return table
