"""The compiled SFIPP-ST leg search (the paper's Algorithm 1) behind dtapp's leg types.

:func:`plan_leg_kernel` has the signature and the results of
:func:`dtapp.search.sfipp_reference.plan_leg_reference`, the specification: same path, same times
bit for bit, same conflict count and counters, with or without soft obstacles. The search
itself is one Taichi kernel call per leg (:mod:`dtapp.kernels.sfipp`); this adapter keeps one
:class:`~dtapp.kernels.sfipp.CompiledSearch` (static arrays and per-search scratch) per
:class:`~dtapp.search.legs.SearchSpace` object, for as long as that object lives.

Soft obstacles (the other UAVs' paths) come as either store:

- a :class:`~dtapp.kernels.traffic.TrafficIndex` (the fast path): the kernel queries it
  directly; callers that replan UAVs one at a time insert and remove paths in place;
- the reference's :class:`~dtapp.kernels.occupancy.SoftObstacles`: converted by
  :func:`traffic_index`, which keeps one ``TrafficIndex`` mirror per ``SoftObstacles`` object
  (by identity, for as long as it lives) and brings it up to date by re-inserting only the
  UAV rows whose segments changed since the last call (O(1) when nothing changed, a few ms
  for 100,000 segments when something did).
"""

from __future__ import annotations

import math
import threading
import weakref
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.conflicts import Segments
from dtapp.kernels.occupancy import SoftObstacles
from dtapp.kernels.sfipp import CompiledSearch
from dtapp.kernels.traffic import TrafficIndex, late_entry_reach
from dtapp.search.goal_windows import goal_blocks
from dtapp.search.legs import LegRequest, LegResult, SearchOptions, SearchSpace, move_duration
from dtapp.search.pruning import OFFSETS

_cache: weakref.WeakKeyDictionary[SearchSpace, CompiledSearch] = weakref.WeakKeyDictionary()
_lock = threading.Lock()
_NO_BLOCKS = np.zeros((0, 2), np.float64)
"""The goal blocks of a search without blocked arrivals (``SearchOptions.blocked_arrivals``)."""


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


_Store = tuple[NDArray[np.generic], ...]


@dataclass(eq=False)
class _Mirror:
    """A ``TrafficIndex`` kept equal to one ``SoftObstacles`` object."""

    owner: weakref.ref[SoftObstacles]
    index: TrafficIndex
    radius: NDArray[np.float64]
    safety_buffer: float
    seen: _Store = field(default_factory=tuple)
    """The store's arrays (uav, t0, t1, p0, p1) at the last sync; its ``insert``/``remove``
    replace them, so the same objects mean the same contents."""
    seen_hard: frozenset[int] | None = None
    """The store's hard rows at the last sync (replaced likewise)."""


_mirrors: dict[int, _Mirror] = {}
_mirror_lock = threading.Lock()


def traffic_index(soft: SoftObstacles) -> TrafficIndex:
    """The :class:`TrafficIndex` mirror of ``soft``, brought up to date.

    Built on the first call for a ``SoftObstacles`` object (and kept while it lives); later
    calls compare the store's arrays by identity (``SoftObstacles.insert``/``remove`` replace
    them; writes into the arrays in place are not seen) and, if they changed, find the UAV
    rows whose segments differ bit for bit from the last sync (vectorised: linear in the
    segments, as ``SoftObstacles`` keeps each row's segments together; a sort otherwise) and
    re-insert or remove only those. A new radius table or safety buffer rebuilds the mirror.
    """
    key = id(soft)
    with _mirror_lock:
        mirror = _mirrors.get(key)
        if (
            mirror is None
            or mirror.owner() is None  # alive, under the same id: it is ``soft``
            or mirror.safety_buffer != soft.safety_buffer
            or not np.array_equal(mirror.radius, soft.radius)
        ):
            mirror = _Mirror(
                owner=weakref.ref(soft, lambda _, k=key: _mirrors.pop(k, None)),  # type: ignore[misc]
                index=TrafficIndex(soft.radius, soft.safety_buffer),
                radius=np.array(soft.radius, np.float64),
                safety_buffer=float(soft.safety_buffer),
            )
            _mirrors[key] = mirror
        store: _Store = (soft.uav, soft.t0, soft.t1, soft.p0, soft.p1)
        if len(store) != len(mirror.seen) or any(
            a is not b for a, b in zip(store, mirror.seen, strict=True)
        ):
            _sync(mirror.index, mirror.seen, store)
            mirror.seen = store
            mirror.seen_hard = None
        if mirror.seen_hard is not soft.hard:
            _sync_hard(mirror.index, soft.hard)
            mirror.seen_hard = soft.hard
        return mirror.index


def _sync_hard(index: TrafficIndex, hard: frozenset[int]) -> None:
    """Make exactly the rows of ``hard`` that ``index`` holds hard."""
    want, have = hard & index.rows(), index.hard_rows()
    for row in sorted(want - have):
        index.set_hard(row, True)
    for row in sorted(have - want):
        index.set_hard(row, False)


def _sync(index: TrafficIndex, old: _Store, new: _Store) -> None:
    """Re-insert into ``index`` the rows of ``new`` whose segments differ from ``old``'s
    (count, order or any bit), and remove the rows ``new`` no longer has (soft: the caller
    syncs the hard rows after)."""
    if not old:
        old = (np.zeros(0, np.int32), *(np.zeros((0, *np.shape(a)[1:])) for a in new[1:]))
    (uo, *fo), (un, *fn) = _grouped(old), _grouped(new)
    size = int(max(uo.max(initial=-1), un.max(initial=-1))) + 1
    co, cn = np.bincount(uo, minlength=size), np.bincount(un, minlength=size)
    so, sn = _block_starts(uo, size), _block_starts(un, size)
    diff = co[un] != cn[un]
    if len(uo):  # same count: compare bit for bit, element i against its place in old
        at = np.where(diff, 0, np.arange(len(un)) - sn[un] + so[un])
        for a_old, a_new in zip(fo, fn, strict=True):
            width = int(np.prod(a_new.shape[1:]))
            bits_new = a_new.view(np.int64).reshape(len(un), width)
            bits_old = np.take(a_old.view(np.int64).reshape(len(uo), width), at, axis=0)
            for k in range(width):
                diff |= bits_new[:, k] != bits_old[:, k]
    changed = co != cn
    changed[un[diff]] = True
    for row in np.flatnonzero(changed).tolist():
        if cn[row] == 0:
            index.remove(row)
            continue
        t0, t1, p0, p1 = (a[sn[row] : sn[row] + cn[row]] for a in fn)
        index.insert(row, Segments(np.full(len(t0), row, np.int32), t0, t1, p0, p1))


def _block_starts(uav: NDArray[np.int64], size: int) -> NDArray[np.int64]:
    """Where each row's block starts (rows in blocks, in any order)."""
    starts = np.zeros(size, np.int64)
    starts[uav[::-1]] = np.arange(len(uav) - 1, -1, -1)  # the first occurrence wins
    return starts


def _grouped(store: _Store) -> list[NDArray[Any]]:
    """The store's columns (uav as int64), each row's segments one block in their order:
    as they are when the rows already are blocks, in any order (``SoftObstacles`` keeps
    them so), else stably sorted by row."""
    uav = np.asarray(store[0], np.int64)
    columns = [np.ascontiguousarray(a, np.float64) for a in store[1:]]
    blocks = np.count_nonzero(uav[1:] != uav[:-1]) + int(len(uav) > 0)
    if blocks != np.count_nonzero(np.bincount(uav)):
        order = np.argsort(uav, kind="stable")
        uav, columns = uav[order], [a[order] for a in columns]
    return [uav, *columns]


def plan_leg_kernel(
    space: SearchSpace,
    request: LegRequest,
    options: SearchOptions,
    soft: SoftObstacles | TrafficIndex | None = None,
    self_row: int = -1,
) -> LegResult:
    """Plan one leg with the compiled search; semantics of :mod:`dtapp.search.sfipp_reference`.

    :param soft: the other UAVs' paths, as a :class:`TrafficIndex` (fast path) or as the
        reference's :class:`SoftObstacles` (mirrored, see :func:`traffic_index`); segments of
        ``self_row`` are ignored. An index is used as scratch during the call (its ``mark``
        stamps): one search at a time per index.
    """
    index = traffic_index(soft) if isinstance(soft, SoftObstacles) else soft
    table = options.landmarks
    cons = request.constraints
    blocks = request.goal_blocks if options.blocked_arrivals else _NO_BLOCKS
    if blocks is None and index is not None and index.n_seg > index.n_dead:
        blocks = goal_blocks(index, space.voxel_size, request, self_row)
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
        traffic=index,
        self_row=self_row,
        radius=request.radius,
        goal_wait=request.goal_wait,
        max_traffic_wait=options.max_traffic_wait,
        heuristic_weight=options.heuristic_weight,
        late_reach=_late_reach(options, request, index),
        landmarks=None if table is None else table.distance,
        goal_landmarks=None if table is None else table.goal_distances(request.start, request.goal),
        landmark_margin=0.0 if table is None else table.margin,
        landmark_lazy=(-1, math.inf) if table is None else table.lazy,
        goal_blocks=blocks,
        presence=None if cons is None else cons.presence_rows(space.shape),
        moves=None if cons is None else cons.move_rows(space.shape),
    )
    return LegResult(
        outcome.status,
        outcome.cells,
        outcome.times,
        outcome.expanded,
        outcome.generated,
        outcome.conflicts,
    )


def _late_reach(options: SearchOptions, request: LegRequest, index: TrafficIndex | None) -> float:
    """The kernel's late-entry reach: 0 (none) unless ``options.late_entries`` and traffic."""
    if not options.late_entries or index is None or index.n_seg <= index.n_dead:
        return 0.0
    return late_entry_reach(request.radius, index.max_radius, index.safety_buffer)
