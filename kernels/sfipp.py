"""SFIPP-ST leg search as one Taichi kernel call per leg (the paper's Sec. 4.2, Algorithm 1).

The specification is the pure-Python :func:`dtapp.search.sfipp_reference.plan_leg_reference`;
this
module is the same search, operation for operation, so that both return the same path with
the same times bit for bit, the same conflict count and the same expanded/generated counters
(the differential tests in ``tests/test_sfipp_kernel.py`` hold it to that), with and without
soft obstacles. Read the reference's docstring for the semantics: midpoint occupancy, waiting
by departing later (also to let traffic pass), soft conflicts ``c``, the ``(c, behind, f,
at_f, -g, seq)`` order (:mod:`dtapp.kernels.sfipp_queue`), dominance with conflict buckets and
``free_until`` windows, ground delays, the ``fallback``/``defer``/``partial`` policies of
Algorithm 2 (the pruning rule is a 27 x 26 table), the deadline/endurance limits and
``on_ground`` take-off.

Two kernels compiled from one source (:mod:`dtapp.kernels.sfipp_kernel`), one launch per leg
either way; :meth:`CompiledSearch.plan` picks one per call:

- **No traffic** (no :class:`~dtapp.kernels.traffic.TrafficIndex`, or one without a living
  segment; the reference's ``ReferenceTraffic`` is then empty too): every ``c`` is 0, the order is
  ``(behind, f, at_f, -g, seq)``, the buckets collapse to one and every ``free_until`` is ``inf``.
  Dominance is then exactly: a new node of state ``k`` is dropped when a node of ``k`` was
  pushed or expanded no later (``best[k] <= g``), a popped node is skipped when a node of
  ``k`` was expanded no later; the expanded arrivals of a state only decrease, so the last
  one stands for the reference's four remembered ones. Per state: ``mark[k] = (pushed,
  expanded)`` generation stamps and ``label[k] = (best pushed arrival, last expanded
  arrival)``.
- **Traffic**: the queries are :mod:`dtapp.kernels.traffic_queries`' (bit-identical to the
  reference's ``ReferenceTraffic``), on the index's arrays passed to the kernel. Each try
  of a move (the earliest departure, then the ground take-off candidates from ``exits``)
  counts the UAVs its transition meets with a fresh ``mark`` stamp, and the handover wait at
  the goal counts with the *same* stamp, so that the union is counted; a try that conflicts
  is also pushed at its ``free_departure``; a try that meets a hard row (its count reaches
  :data:`~dtapp.kernels.traffic_queries.HARD`) is only pushed there. The stamps continue
  above the largest mark left in the index (``mark.max()``), and the kernel clears the marks
  and restarts at 1 near the i32 limit. A try is first tested against the deadline and for
  dominance at the node's own conflict count, as the reference's ``needless``: most tries
  end there, uncounted. With
  late entries on (``floats[F_LATE]``, the reach), a try into a voxel that near the goal
  that meets nobody or ended there is also pushed at ``free_departure(..., after=1)``, the
  reference's ``free_departure(..., late=True)``.
  Labels: a state touched in this search gets a *slot* (``mark[k] = (generation,
  -1 - slot)``, negative so that the no-traffic kernel never mistakes it for a stamp), and a
  slot holds per bucket ``0..3`` a row (``tslot``): the best open node's ``(g, free_until)``
  and up to four closed labels ``(g, free_until)``, replaced round robin by the global
  expansion count, exactly as the reference's ``open_best`` and ``closed``. Slots come from a
  pool sized to the search (it doubles on demand, like the node pool), so memory follows
  the states touched, not the grid. ``free_until`` is computed lazily, when a dominance test
  first needs it (it lies in ``[g, g + max_traffic_wait]``, so most tests are decided by
  ``g`` alone); it is a pure function of the voxel and ``g``, so the result is the
  reference's, and about half the queries are saved. Heap keys pack ``c << 2`` and the two
  deferral bits into one i32 (``c`` saturates at ``2**29 - 1``).

Layout. A state is a (voxel, safe interval) pair, identified by the *global* interval index
``k`` of the :class:`~dtapp.kernels.sfi.SafeIntervals` CSR table (``k`` in
``[offsets[f], offsets[f + 1])`` for flat voxel ``f``). The request's exempt voxels (the
UAV's hub and delivery) have the single interval ``[0, inf)`` instead of their row of the
table; exempt voxel ``i`` of the request is state ``K + i`` (``K`` = number of intervals), and
a start voxel that is neither exempt nor has an interval gets the spare state ``K + E - 1``
(``E`` extra slots). The per-state arrays are allocated once per :class:`CompiledSearch` and
never cleared: an entry counts in this search only if its stamp equals the current
generation. The node pool (flat voxel, state, parent; arrival, departure from the parent,
end of the node's interval, take-off time) and the binary min-heap of entries ``(key, f,
g, seq, node)`` have fixed capacities; a search that would exceed one stops, that
capacity doubles, and the search runs again (deterministic: same result).

The whole best-first loop runs inside one kernel launch (:mod:`dtapp.kernels.sfipp_kernel`;
the heap is :mod:`dtapp.kernels.sfipp_queue`'s, the moves, passability and heuristic
:mod:`dtapp.kernels.sfipp_moves`', the labels with traffic :mod:`dtapp.kernels.sfipp_labels`').
Scalars, tables and results travel in two small vectors (``ints``, ``floats``,
:mod:`dtapp.kernels.sfipp_layout`): each ndarray argument costs about 16-20 us of launch time
(13 for the plain kernel, 21 with traffic). The kernel writes the goal-to-start chain of node
ids; numpy turns it into rows (hover rows where a departure is later than the previous row),
vectorised.

Exactness: durations come from the caller (the validator's formula), the heuristic uses
``heuristic_time``'s operation order, and the "depart one ulp later" rounding loop is
``math.nextafter(td, inf)`` done on the bits. Taichi runs with f64 and without fast-math
(:mod:`dtapp.kernels.runtime`); Taichi's ``and`` does not short-circuit, so bounds checks
are nested ``if``s. One known limit is the index's: a ``free_departure`` query that meets
more than ``WINDOWS`` (1024) move windows answers "no free departure" where the reference
would find one (:mod:`dtapp.kernels.traffic_queries`).

Compile time: with every query inlined, Taichi's own IR optimisations make the traffic kernel
take about 90 s to compile; it is compiled without them
(:func:`~dtapp.kernels.sfipp_kernel.light_optimization`), in about 4 s, and loads from the
offline cache in about 1.5 s (the no-traffic kernel: 0.3 s).
"""

import math
import threading
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels import sfipp_layout as layout
from dtapp.kernels.sfipp_constraints import EMPTY_TABLE, ConstraintTable, build_table
from dtapp.kernels.sfipp_kernel import light_optimization, search_kernels
from dtapp.kernels.sfipp_labels import BUCKETS, CLOSED_LABELS, SLOT_COLS
from dtapp.kernels.sfipp_layout import MAX_LANDMARKS
from dtapp.kernels.sfipp_moves import OFFSETS, need_masks
from dtapp.kernels.sfipp_queue import ORDER_QUANTUM, RAISED, RAISED_H
from dtapp.kernels.traffic import EXITS, WINDOWS, TrafficIndex

__all__ = [
    "BUCKETS",
    "CLOSED_LABELS",
    "MAX_LANDMARKS",
    "OFFSETS",
    "ORDER_QUANTUM",
    "RAISED",
    "RAISED_H",
    "CompiledSearch",
    "HeuristicKind",
    "Policy",
    "SearchOutcome",
    "SearchStatus",
]

SearchStatus = Literal["found", "unreachable", "deadline", "endurance", "budget"]
Policy = Literal["fallback", "defer", "partial"]
HeuristicKind = Literal["octile", "euclidean"]

_POLICY = {
    "fallback": layout.POLICY_FALLBACK,
    "defer": layout.POLICY_DEFER,
    "partial": layout.POLICY_PARTIAL,
}
_HEURISTIC = {"octile": 0, "euclidean": 1}
_OCTILE_A = math.sqrt(3.0) - math.sqrt(2.0)
_OCTILE_B = math.sqrt(2.0) - 1.0
_MIN_CAPACITY = 1 << 14
_MAX_INITIAL_CAPACITY = 1 << 20
_NO_LANDMARKS = np.zeros((1, 1), np.float64)
_NO_BLOCKS = np.zeros((1, 2), np.float64)
_NO_CELLS = np.zeros((0, 3), np.int64)


@dataclass(frozen=True, eq=False)
class SearchOutcome:
    """One leg: its rows (``cells`` at ``times``, start to goal) or why there is none."""

    status: SearchStatus
    cells: NDArray[np.int64]
    """``(L, 3)`` int64 voxel coordinates; empty unless found."""
    times: NDArray[np.float64]
    """``(L,)`` float64 times at the voxel centres."""
    expanded: int
    generated: int
    conflicts: int = 0
    """Soft conflicts ``c`` of the path (0 without traffic or unless found)."""


class CompiledSearch:
    """The compiled search over one grid: its static arrays and reusable per-search scratch.

    Build one per grid (and corner rule) and keep it: the per-state arrays cover every safe
    interval of the grid and are reset by generation stamps, not cleared. One search runs
    at a time per instance (a lock serialises callers). Searches with traffic also use a
    pool of label slots (352 bytes per state touched; it starts at ``capacity / 16`` slots
    and doubles on demand).

    :param free: ``(nx, ny, nz)`` bool, not an obstacle.
    :param offsets: ``(nx ny nz + 1,)`` int64, the SFI table's CSR offsets (flat index
        ``(x ny + y) nz + z``).
    :param starts: ``(K,)`` float64 safe interval starts.
    :param ends: ``(K,)`` float64 safe interval ends (``inf`` for open-ended).
    :param voxel_size: metres per voxel.
    :param corner_cutting: whether diagonal moves may cut obstacle corners.
    :param capacity: initial size of the node pool and of the heap (each doubles on demand);
        by default ``K / 4`` clamped to ``[2**14, 2**20]``.
    """

    def __init__(
        self,
        free: NDArray[np.bool_],
        offsets: NDArray[np.int64],
        starts: NDArray[np.float64],
        ends: NDArray[np.float64],
        voxel_size: float,
        corner_cutting: bool,
        capacity: int | None = None,
    ) -> None:
        if free.ndim != 3:
            raise ValueError(f"free must be three-dimensional, got shape {free.shape}")
        self.shape = (int(free.shape[0]), int(free.shape[1]), int(free.shape[2]))
        n = self.shape[0] * self.shape[1] * self.shape[2]
        self._free = np.ascontiguousarray(free, np.uint8).reshape(-1)
        self._offsets = np.ascontiguousarray(offsets, np.int64)
        self._starts = np.ascontiguousarray(starts, np.float64)
        self._ends = np.ascontiguousarray(ends, np.float64)
        k = int(self._starts.shape[0])
        if self._offsets.shape != (n + 1,) or self._ends.shape != (k,):
            raise ValueError("offsets/starts/ends do not form an SFI table of this grid")
        if n + 1 > layout.INDEX_LIMIT or k + 64 > layout.INDEX_LIMIT:
            raise ValueError(f"grid of {n} voxels and {k} intervals: too large for i32 indices")
        self.voxel_size = float(voxel_size)
        self.corner_cutting = bool(corner_cutting)
        self._need = need_masks(self.corner_cutting)
        self._n_intervals = k
        self._extra = 0
        self._mark = np.zeros((0, 2), np.int32)
        self._label = np.zeros((0, 2), np.float64)
        self._ensure_extra(4)
        if capacity is None:
            capacity = max(_MIN_CAPACITY, min(k // 4, _MAX_INITIAL_CAPACITY))
        # traffic-only scratch, allocated by the first search with soft obstacles
        self._tslot = np.zeros((0, SLOT_COLS), np.float64)
        self._win = np.zeros((WINDOWS, 2), np.float64)
        self._exits = np.zeros(EXITS, np.float64)
        self._alloc_nodes(max(1, int(capacity)))
        self._alloc_heap(max(1, int(capacity)))
        self._lock = threading.Lock()

    @property
    def capacity(self) -> int:
        """Current size of the node pool (doubles when a search needs more)."""
        return int(self._node_i.shape[0])

    @property
    def heap_capacity(self) -> int:
        """Current size of the heap (doubles when a search needs more)."""
        return int(self._heap_i.shape[0])

    def _ensure_extra(self, exempt: int) -> None:
        # States K .. K + extra - 2 for exempt voxels, K + extra - 1 the spare start state.
        if exempt + 1 <= self._extra:
            return
        self._extra = max(2 * self._extra, exempt + 1)
        size = self._n_intervals + self._extra
        self._mark = np.zeros((size, 2), np.int32)
        self._label = np.zeros((size, 2), np.float64)
        self._gen = 0

    def _alloc_nodes(self, cap: int) -> None:
        if cap > layout.INDEX_LIMIT:
            raise MemoryError(f"a search needs more than {layout.INDEX_LIMIT} nodes")
        self._node_i = np.zeros((cap, 3), np.int32)
        self._node_f = np.zeros((cap, 4), np.float64)
        self._path = np.zeros(cap, np.int32)

    def _alloc_heap(self, cap: int) -> None:
        if cap > layout.INDEX_LIMIT:
            raise MemoryError(f"a search needs more than {layout.INDEX_LIMIT} heap entries")
        self._heap_i = np.zeros((cap, 3), np.int32)
        self._heap_f = np.zeros((cap, 2), np.float64)

    @property
    def slot_capacity(self) -> int:
        """Current number of (state) label slots for searches with traffic (0 before one)."""
        return int(self._tslot.shape[0]) // BUCKETS

    def _alloc_slots(self, slots: int) -> None:
        if slots * BUCKETS > layout.INDEX_LIMIT:
            raise MemoryError(
                f"a search needs more than {layout.INDEX_LIMIT // BUCKETS} label slots"
            )
        self._tslot = np.zeros((slots * BUCKETS, SLOT_COLS), np.float64)

    def _next_generation(self) -> int:
        self._gen += 1
        if self._gen >= layout.INDEX_LIMIT:
            self._mark.fill(0)
            self._gen = 1
        return self._gen

    def _flat(self, cell: tuple[int, int, int]) -> int:
        x, y, z = (int(c) for c in cell)
        nx, ny, nz = self.shape
        if not (0 <= x < nx and 0 <= y < ny and 0 <= z < nz):
            raise ValueError(f"cell {cell} lies outside the grid {self.shape}")
        return (x * ny + y) * nz + z

    def plan(
        self,
        start: tuple[int, int, int],
        goal: tuple[int, int, int],
        depart: float,
        speed: float,
        exempt: tuple[tuple[int, int, int], ...],
        durations: NDArray[np.float64],
        keep: NDArray[np.bool_],
        policy: Policy,
        heuristic: HeuristicKind,
        *,
        latest_arrival: float = math.inf,
        latest_arrival_endurance: float = math.inf,
        on_ground: bool = False,
        airborne_budget: float = math.inf,
        max_expansions: int = 50_000_000,
        traffic: TrafficIndex | None = None,
        self_row: int = -1,
        radius: float = 0.0,
        goal_wait: float = 0.0,
        max_traffic_wait: float = 120.0,
        heuristic_weight: float = 1.0,
        late_reach: float = 0.0,
        landmarks: NDArray[np.float64] | None = None,
        goal_landmarks: NDArray[np.float64] | None = None,
        landmark_margin: float = 0.0,
        landmark_lazy: tuple[int, float] = (-1, math.inf),
        goal_blocks: NDArray[np.float64] | None = None,
        presence: list[tuple[int, float, float]] | None = None,
        moves: list[tuple[int, int, float, float]] | None = None,
    ) -> SearchOutcome:
        """One leg, from ``start`` at ``depart`` to the first arrival at ``goal``.

        :param exempt: voxels with the single safe interval ``[0, inf)`` (hub, delivery).
        :param durations: ``(26,)`` duration of move ``OFFSETS[j]`` at this speed.
        :param keep: ``(27, 26)`` pruning table (sector x move, ``True`` = promising).
        :param policy: what happens to moves that are not promising (``dtapp.search.pruning``).
        :param latest_arrival: deadline on the arrival (FAILURE "deadline" if it prunes).
        :param latest_arrival_endurance: endurance limit on the arrival ("endurance").
        :param on_ground: the UAV waits on the ground at ``start`` until its first move; the
            endurance limit is then also ``take-off + airborne_budget`` and the rows begin at
            the take-off time.
        :param max_expansions: stop after this many (status ``budget``: nothing is proven).
        :param traffic: the other UAVs' paths (soft obstacles); ``None`` or an index without
            a living segment searches with hard constraints only (another kernel). Its
            ``mark`` array is used as scratch: one search at a time per index.
        :param self_row: this UAV's fleet row (its own segments in ``traffic`` are ignored).
        :param radius: this UAV's radius.
        :param goal_wait: seconds hovered at ``goal`` after the arrival (the handover);
            the UAVs met meanwhile count as conflicts.
        :param max_traffic_wait: longest wait considered to let traffic pass.
        :param landmarks: ``(L, nx ny nz)`` landmark distance fields in voxel edges (``-1``:
            unreachable), ``L <= MAX_LANDMARKS``; the heuristic becomes
            ``max(heuristic, max_l |D_l(v) - goal_landmarks[l]| - landmark_margin)`` over the
            ``l`` where both are ``>= 0``.
        :param goal_landmarks: ``(L,)`` the fields' values at ``goal`` (``-1``: unused).
        :param landmark_lazy: ``(row, k)``: a value ``LAZY`` in ``landmarks`` stands for
            ``max(0, k - landmarks[row])`` (``-1`` where that row is ``< 0``, ``k`` infinite
            or ``row`` is ``-1``): a goal row written only where it is exact
            (:meth:`dtapp.kernels.distance_field.FieldBuilder.settled_towards`).
        :param goal_blocks: ``(m, 2)`` sorted disjoint open intervals of arrival times at
            which no conflict-free arrival is possible (:mod:`dtapp.search.goal_windows`); states
            without conflicts are ordered no earlier than the first instant outside them.
        :param presence: hard constraints ``(flat voxel, t1, t2)``: not at the voxel's centre
            during ``(t1, t2)`` (:mod:`dtapp.kernels.sfipp_constraints`).
        :param moves: hard constraints ``(flat voxel, j, t1, t2)``: no departure from the
            voxel by move ``OFFSETS[j]`` during ``[t1, t2)``.
        """
        start_f, goal_f = self._flat(start), self._flat(goal)
        ex_flat = list(dict.fromkeys(self._flat(c) for c in exempt))
        table = np.asarray(keep, np.bool_)
        if table.shape != (27, 26) or np.shape(durations) != (26,):
            raise ValueError("keep must be (27, 26) and durations (26,)")
        ints = np.zeros(layout.I_EXEMPT + len(ex_flat), np.int64)
        ints[layout.I_NX], ints[layout.I_NY], ints[layout.I_NZ] = self.shape
        ints[layout.I_NEX] = len(ex_flat)
        ints[layout.I_START], ints[layout.I_GOAL] = start_f, goal_f
        ints[layout.I_POLICY] = _POLICY[policy]
        ints[layout.I_HEUR] = _HEURISTIC[heuristic]
        ints[layout.I_MAXEXP] = min(int(max_expansions), 1 << 62)
        ints[layout.I_ON_GROUND] = int(on_ground)
        ints[layout.I_KEEP : layout.I_KEEP + 27] = table.astype(np.int64) @ (
            1 << np.arange(26, dtype=np.int64)
        )
        ints[layout.I_NEED : layout.I_NEED + 26] = self._need
        ints[layout.I_EXEMPT :] = ex_flat
        floats = np.zeros(layout.F_LEN, np.float64)
        floats[layout.F_DEPART] = depart
        floats[layout.F_WEIGHT] = heuristic_weight
        floats[layout.F_LATE] = late_reach
        floats[layout.F_VS] = self.voxel_size
        floats[layout.F_SPEED] = speed
        floats[layout.F_DMIN] = self.voxel_size / speed
        floats[layout.F_DEADLINE] = latest_arrival
        floats[layout.F_ENDURANCE] = latest_arrival_endurance
        floats[layout.F_BUDGET] = airborne_budget
        floats[layout.F_CA] = _OCTILE_A
        floats[layout.F_CB] = _OCTILE_B
        floats[layout.F_DUR : layout.F_DUR + 26] = durations
        floats[layout.F_GOAL_WAIT] = goal_wait
        table = EMPTY_TABLE
        if presence or moves:
            table = self.constraint_table(presence or [], moves or [], ex_flat)
        ints[layout.I_NDIR] = table.n_dir
        ints[layout.I_MCLO] = table.mc_lo
        ints[layout.I_NMC] = table.n_mc
        ints[layout.I_NCROWS] = table.rows
        lm = _NO_LANDMARKS
        if landmarks is not None and len(landmarks):
            lm = np.ascontiguousarray(landmarks, np.float64)
            goal_d = np.asarray(goal_landmarks, np.float64)
            n_lm = int(lm.shape[0])
            if (
                n_lm > MAX_LANDMARKS
                or lm.shape[1:] != (self._free.shape[0],)
                or goal_d.shape != (n_lm,)
            ):
                raise ValueError(f"landmarks must be (L <= {MAX_LANDMARKS}, nx ny nz) with (L,)")
            ints[layout.I_NLM] = n_lm
            floats[layout.F_LM : layout.F_LM + n_lm] = goal_d
            floats[layout.F_LM_MARGIN] = landmark_margin
        floats[layout.F_LAZY_ROW], floats[layout.F_LAZY_K] = landmark_lazy
        busy = traffic is not None and traffic.n_seg > traffic.n_dead
        if busy:
            assert traffic is not None
            cell, bucket, mask, reach = traffic.params()
            ints[layout.I_SELF] = self_row
            ints[layout.I_NMARK] = len(traffic.mark)
            floats[layout.F_HORIZON] = max_traffic_wait
            floats[layout.F_RADIUS] = radius
            floats[layout.F_PR : layout.F_PR + 5] = (
                cell,
                bucket,
                float(mask),
                reach,
                traffic.safety_buffer,
            )
        with self._lock:
            self._ensure_extra(len(ex_flat) + table.rows)
            k = self._n_intervals
            ints[layout.I_BASE] = k
            ints[layout.I_BCONS] = k + len(ex_flat)
            rows = table.override(start_f)
            if rows is not None:
                state = _start_row(table, rows, depart, on_ground)
                if state is None:  # airborne inside a forbidden presence window
                    return SearchOutcome(
                        "unreachable", np.zeros((0, 3), np.int64), np.zeros(0), 0, 0
                    )
                ints[layout.I_START_STATE] = k + len(ex_flat) + state
            elif start_f in ex_flat:
                ints[layout.I_START_STATE] = k + ex_flat.index(start_f)
            elif self._offsets[start_f + 1] > self._offsets[start_f]:
                ints[layout.I_START_STATE] = self._offsets[start_f]  # interval 0, as the reference
            else:
                ints[layout.I_START_STATE] = k + self._extra - 1
            self._cons = table.table
            if not busy:
                return self._search(ints, floats, lm, on_ground)
            assert traffic is not None
            blocks = _NO_BLOCKS
            if goal_blocks is not None and len(goal_blocks):
                blocks = np.ascontiguousarray(goal_blocks, np.float64).reshape(-1, 2)
                ints[layout.I_NBLK] = len(blocks)
            return self._search(ints, floats, lm, on_ground, traffic, blocks)

    def constraint_table(
        self,
        presence: list[tuple[int, float, float]],
        moves: list[tuple[int, int, float, float]],
        exempt: list[int],
    ) -> ConstraintTable:
        """The constraint table of one search (its voxels' safe intervals as the search
        sees them: ``[0, inf)`` at the exempt voxels)."""

        def intervals(f: int) -> list[tuple[float, float]]:
            if f in exempt:
                return [(0.0, math.inf)]
            lo, hi = int(self._offsets[f]), int(self._offsets[f + 1])
            return list(zip(self._starts[lo:hi].tolist(), self._ends[lo:hi].tolist(), strict=True))

        return build_table(presence, moves, intervals)

    def _search(
        self,
        ints: NDArray[np.int64],
        floats: NDArray[np.float64],
        lm: NDArray[np.float64],
        on_ground: bool,
        traffic: TrafficIndex | None = None,
        blocks: NDArray[np.float64] = _NO_BLOCKS,
    ) -> SearchOutcome:
        """Launch the search (with soft obstacles when ``traffic`` is given) until it fits:
        a pool or the heap that runs out doubles, and the search runs again."""
        kernels = search_kernels()
        if traffic is not None and self.slot_capacity == 0:
            self._alloc_slots(max(1, self.capacity // 16))
        while True:
            ints[layout.I_GEN] = self._next_generation()
            ints[layout.I_CAP] = self.capacity
            ints[layout.I_HCAP] = self.heap_capacity
            if traffic is None:
                kernels.search(
                    self._free, self._offsets, self._starts, self._ends, lm, ints, floats,
                    self._mark, self._label, self._node_i, self._node_f, self._heap_i,
                    self._heap_f, self._path, self._cons,
                )  # fmt: skip
            else:
                seg_f, seg_i, ent, head, radius, mark = traffic.arrays()
                ints[layout.I_SCAP] = self.slot_capacity
                # distinct-UAV stamps: above every mark left by earlier queries (the kernel
                # clears the marks and restarts when it reaches the i32 limit)
                ints[layout.I_STAMP] = int(mark.max())
                with light_optimization():
                    kernels.search_traffic(
                        self._free, self._offsets, self._starts, self._ends, lm, ints, floats,
                        self._mark, self._tslot, self._node_i, self._node_f, self._heap_i,
                        self._heap_f, self._path, seg_f, seg_i, ent, head, radius, mark, blocks,
                        self._win, self._exits, self._cons,
                    )  # fmt: skip
            status = int(ints[layout.I_OUT + layout.O_STATUS])
            if status == layout.FULL_NODES:
                self._alloc_nodes(2 * self.capacity)
            elif status == layout.FULL_HEAP:
                self._alloc_heap(2 * self.heap_capacity)
            elif status == layout.FULL_SLOTS:
                self._alloc_slots(2 * self.slot_capacity)
            else:
                return self._outcome(ints[layout.I_OUT : layout.I_OUT + layout.O_LEN], on_ground)

    def _outcome(self, out: NDArray[np.int64], on_ground: bool) -> SearchOutcome:
        expanded, generated = int(out[layout.O_EXPANDED]), int(out[layout.O_GENERATED])
        if int(out[layout.O_STATUS]) != layout.FOUND:
            status: SearchStatus = (
                "budget"
                if int(out[layout.O_STATUS]) == layout.BUDGET
                else "deadline"
                if out[layout.O_DEADLINE]
                else "endurance"
                if out[layout.O_ENDURANCE]
                else "unreachable"
            )
            return SearchOutcome(
                status, np.zeros((0, 3), np.int64), np.zeros(0), expanded, generated
            )
        ids = self._path[: int(out[layout.O_PATHLEN])][::-1]
        flat = self._node_i[ids, 0].astype(np.int64)
        arrival = self._node_f[ids, 0]
        departed = self._node_f[ids, 1]
        # The rows begin at the arrival at the root, or on the ground at the take-off time;
        # a hover row (at the parent, until the departure) wherever a departure is later.
        before = np.empty(len(ids), np.float64)
        before[0] = -np.inf
        before[1:] = arrival[:-1]
        if on_ground and len(ids) > 1:
            arrival[0] = before[1] = departed[1]
        hover = departed > before
        hover[0] = False
        at = np.cumsum(1 + hover.astype(np.int64)) - 1  # row of each node's arrival
        rows = int(at[-1]) + 1
        row_flat = np.empty(rows, np.int64)
        row_time = np.empty(rows, np.float64)
        row_flat[at] = flat
        row_time[at] = arrival
        h = np.flatnonzero(hover)
        row_flat[at[h] - 1] = flat[h - 1]
        row_time[at[h] - 1] = departed[h]
        cells = np.stack(np.unravel_index(row_flat, self.shape), axis=1).astype(np.int64)
        conflicts = int(out[layout.O_CONFLICTS])
        return SearchOutcome("found", cells, row_time, expanded, generated, conflicts)


def _start_row(
    table: ConstraintTable, rows: tuple[int, int], depart: float, on_ground: bool
) -> int | None:
    """The start's state among its interval rows: the first on the ground (the take-off
    instant is checked per move), else the first whose presence holds ``depart``."""
    lo, hi = rows
    if on_ground:
        return lo
    for r in range(lo, hi):
        ps, pe = float(table.table[r, 2]), float(table.table[r, 3])
        if ps <= depart <= pe:
            return r
    return None
