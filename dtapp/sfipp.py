"""The compiled SFIPP-ST leg search (the paper's Algorithm 1) behind dtapp's leg types.

:func:`plan_leg_kernel` has the signature and the results of
:func:`dtapp.sfipp_reference.plan_leg_reference`, the specification: same path, same times
bit for bit, same counters. The search itself is one Taichi kernel call per leg
(:mod:`dtapp.kernels.sfipp`); this adapter keeps one
:class:`~dtapp.kernels.sfipp.CompiledSearch` (static arrays and per-search scratch) per
:class:`~dtapp.legs.SearchSpace` object, for as long as that object lives.

Hard constraints only, for now: soft obstacles (other UAVs' paths) are not yet in the
kernel, and a call with a non-empty :class:`~dtapp.kernels.occupancy.SoftObstacles` raises.
"""

from __future__ import annotations

import threading
import weakref

import numpy as np

from dtapp.kernels.occupancy import SoftObstacles
from dtapp.kernels.sfipp import CompiledSearch
from dtapp.legs import LegRequest, LegResult, SearchOptions, SearchSpace, move_duration
from dtapp.pruning import OFFSETS

_cache: weakref.WeakKeyDictionary[SearchSpace, CompiledSearch] = weakref.WeakKeyDictionary()
_lock = threading.Lock()


def compiled_search(space: SearchSpace) -> CompiledSearch:
    """The compiled search of ``space``, built once per space object (cached by identity)."""
    with _lock:
        search = _cache.get(space)
        if search is None:
            sfi = space.intervals
            search = CompiledSearch(
                space.free,
                sfi.offsets,
                sfi.starts,
                sfi.ends,
                space.voxel_size,
                space.corner_cutting,
            )
            _cache[space] = search
    return search


def plan_leg_kernel(
    space: SearchSpace,
    request: LegRequest,
    options: SearchOptions,
    soft: SoftObstacles | None = None,
    self_row: int = -1,
) -> LegResult:
    """Plan one leg with the compiled search; semantics of :mod:`dtapp.sfipp_reference`.

    :raises NotImplementedError: if ``soft`` holds another UAV's segment (not in the kernel
        yet).
    """
    if soft is not None and bool(np.any(soft.uav != self_row)):
        raise NotImplementedError("the compiled search does not handle soft obstacles yet")
    outcome = compiled_search(space).plan(
        request.start,
        request.goal,
        request.depart,
        request.speed,
        request.exempt,
        move_duration(OFFSETS, space.voxel_size, request.speed),
        options.pruning.keep,
        options.pruning.policy,
        options.heuristic,
        latest_arrival=request.latest_arrival,
        latest_arrival_endurance=request.latest_arrival_endurance,
        on_ground=request.on_ground,
        airborne_budget=request.airborne_budget,
        max_expansions=options.max_expansions,
    )
    return LegResult(
        outcome.status, outcome.cells, outcome.times, outcome.expanded, outcome.generated
    )
