"""SFIPP-ST leg search as one Taichi kernel call per leg (the paper's Sec. 4.2, Algorithm 1).

The specification is the pure-Python :func:`dtapp.sfipp_reference.plan_leg_reference`; this
module is the same search, operation for operation, so that both return the same path with
the same times bit for bit and the same expanded/generated counters (the differential tests
in ``tests/test_sfipp_kernel.py`` hold it to that). Read the reference's docstring for the
semantics: midpoint occupancy, waiting by departing later, the ``(tier, c, f, -g, seq)``
order, dominance, the ``fallback``/``defer`` policies of Algorithm 2 (the pruning rule is a
27 x 26 table), the deadline/endurance limits and ``on_ground`` take-off.

**Hard constraints only.** Soft obstacles (other UAVs' paths) are not in this kernel yet:
every conflict count ``c`` is 0, so the order is ``(tier, f, -g, seq)``, the reference's
conflict buckets collapse to one and its dominance labels ``(g, free_until)`` to
``free_until = inf``. Dominance is then exactly: a new node of state ``k`` is dropped when a
node of ``k`` was pushed or expanded no later (``best[k] <= g``), a popped node is skipped
when a node of ``k`` was expanded no later; the expanded arrivals of a state only decrease,
so the last one stands for the reference's four remembered ones.

Layout. A state is a (voxel, safe interval) pair, identified by the *global* interval index
``k`` of the :class:`~dtapp.kernels.sfi.SafeIntervals` CSR table (``k`` in
``[offsets[f], offsets[f + 1])`` for flat voxel ``f``). The request's exempt voxels (the
UAV's hub and delivery) have the single interval ``[0, inf)`` instead of their row of the
table; exempt voxel ``i`` of the request is state ``K + i`` (``K`` = number of intervals), and
a start voxel that is neither exempt nor has an interval gets the spare state ``K + E - 1``
(``E`` extra slots). Per-state arrays, ``mark[k] = (pushed, expanded)`` generation stamps and
``label[k] = (best pushed arrival, last expanded arrival)``, are allocated once per
:class:`CompiledSearch` and never cleared: a label counts in this search only if its stamp
equals the current generation. The node pool (flat voxel, state, parent; arrival, departure
from the parent, end of the node's interval, take-off time) and the binary min-heap of
entries ``(tier, f, g, seq, node)`` have fixed capacities; a search that would exceed one
stops, that capacity doubles, and the search runs again (deterministic: same result).

The whole best-first loop runs inside one kernel launch: ``ti.loop_config(serialize=True)``
over a one-trip outer loop, heap push/pop as ``ti.func``. Per expansion the 27-bit mask of
free voxels in the 3x3x3 block is read once; move ``j`` is passable when every voxel of
``need[j]`` is free (the target alone with corner cutting, the 8 corners of the move's
bounding box without, as the reference). Scalars, tables and results travel in two small
vectors (``ints``, ``floats``): each ndarray argument costs about 20 us of launch time. The
kernel writes the goal-to-start chain of node ids; numpy turns it into rows (hover rows where
a departure is later than the previous row), vectorised.

Exactness: durations come from the caller (the validator's formula), the heuristic uses
``heuristic_time``'s operation order, and the "depart one ulp later" rounding loop is
``math.nextafter(td, inf)`` done on the bits. Taichi runs with f64 and without fast-math
(:mod:`dtapp.kernels.runtime`); Taichi's ``and`` does not short-circuit, so bounds checks
are nested ``if``s.
"""

import functools
import itertools
import math
import threading
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.runtime import compile_kernel, taichi

# Kernel parameters are annotated with these for mypy; compile_kernel turns them into Taichi types.
F64_1 = Annotated[NDArray[np.float64], "f64", 1]
F64_2 = Annotated[NDArray[np.float64], "f64", 2]
I32_1 = Annotated[NDArray[np.int32], "i32", 1]
I32_2 = Annotated[NDArray[np.int32], "i32", 2]
I64_1 = Annotated[NDArray[np.int64], "i64", 1]
U8_1 = Annotated[NDArray[np.uint8], "u8", 1]

OFFSETS: NDArray[np.int64] = np.array(
    [d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)], dtype=np.int64
)
"""The 26 moves in expansion order (equal to ``dtapp.pruning.OFFSETS``; a test checks)."""

SearchStatus = Literal["found", "unreachable", "deadline", "endurance"]
Policy = Literal["fallback", "defer"]
HeuristicKind = Literal["octile", "euclidean"]

_POLICY = {"fallback": 0, "defer": 1}
_HEURISTIC = {"octile": 0, "euclidean": 1}
_OCTILE_A = math.sqrt(3.0) - math.sqrt(2.0)
_OCTILE_B = math.sqrt(2.0) - 1.0

# The kernel takes two small vectors per call (fewer arguments, less launch overhead):
# ``ints``: parameters, results (written by the kernel), the pruning table as one 26-bit move
# mask per sector, the passability masks, the exempt voxels; ``floats``: parameters and the
# move durations.
(
    _I_NX, _I_NY, _I_NZ, _I_NEX, _I_BASE, _I_START, _I_START_STATE, _I_GOAL, _I_POLICY,
    _I_HEUR, _I_GEN, _I_CAP, _I_HCAP, _I_MAXEXP, _I_ON_GROUND,
) = range(15)  # fmt: skip
_I_OUT = 16  # results: status, expanded, generated, path length, pruned by deadline/endurance
_O_STATUS, _O_EXPANDED, _O_GENERATED, _O_PATHLEN, _O_DEADLINE, _O_ENDURANCE = range(6)
_I_KEEP = 24  # 27 sectors
_I_NEED = _I_KEEP + 27  # 26 moves
_I_EXEMPT = _I_NEED + 26  # n_ex voxels
(
    _F_DEPART, _F_VS, _F_SPEED, _F_DMIN, _F_DEADLINE, _F_ENDURANCE, _F_BUDGET, _F_CA, _F_CB,
) = range(9)  # fmt: skip
_F_DUR = 16  # 26 move durations
_F_LEN = _F_DUR + 26

_EXHAUSTED, _FOUND, _FULL_NODES, _FULL_HEAP = 0, 1, 2, 3

_INDEX_LIMIT = (1 << 31) - 1
_MIN_CAPACITY = 1 << 14
_MAX_INITIAL_CAPACITY = 1 << 20


def _need_masks(corner_cutting: bool) -> NDArray[np.int64]:
    """Per move ``j``: the bits (in the 3x3x3 block, bit ``9(dx+1) + 3(dy+1) + dz+1``) of the
    voxels that must be free. With corner cutting only the target; without, every voxel
    ``here + (a dx, b dy, c dz)`` for ``a, b, c`` in ``{0, 1}`` (the reference's rule)."""
    need = np.zeros(26, np.int64)
    for j, (dx, dy, dz) in enumerate(OFFSETS.tolist()):
        corners = itertools.product((0, 1), repeat=3) if not corner_cutting else [(1, 1, 1)]
        for a, b, c in corners:
            need[j] |= 1 << (9 * (a * dx + 1) + 3 * (b * dy + 1) + (c * dz + 1))
    return need


@dataclass(frozen=True)
class _Kernels:
    search: Any


@functools.cache
def _kernels() -> _Kernels:
    ti = taichi()

    def less(t1: int, f1: float, g1: float, s1: int, t2: int, f2: float, g2: float, s2: int) -> Any:
        # (t1, f1, -g1, s1) < (t2, f2, -g2, s2), as Python compares tuples.
        r = 0
        if t1 < t2 or (
            t1 == t2 and (f1 < f2 or (f1 == f2 and (g1 > g2 or (g1 == g2 and s1 < s2))))
        ):
            r = 1
        return r

    less_f = compile_kernel(less, "func")

    def push(
        heap_i: I32_2, heap_f: F64_2, size: int, t: int, f: float, g: float, s: int, nd: int
    ) -> Any:
        i = size
        while i > 0:
            p = (i - 1) // 2
            if less_f(t, f, g, s, heap_i[p, 0], heap_f[p, 0], heap_f[p, 1], heap_i[p, 1]) == 0:
                break
            heap_i[i, 0] = heap_i[p, 0]
            heap_i[i, 1] = heap_i[p, 1]
            heap_i[i, 2] = heap_i[p, 2]
            heap_f[i, 0] = heap_f[p, 0]
            heap_f[i, 1] = heap_f[p, 1]
            i = p
        heap_i[i, 0] = t
        heap_i[i, 1] = s
        heap_i[i, 2] = nd
        heap_f[i, 0] = f
        heap_f[i, 1] = g
        return size + 1

    def pop(heap_i: I32_2, heap_f: F64_2, size: int) -> Any:
        # Removes the root (the caller has read it); returns the new size.
        last = size - 1
        t = heap_i[last, 0]
        s = heap_i[last, 1]
        nd = heap_i[last, 2]
        f = heap_f[last, 0]
        g = heap_f[last, 1]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= last:
                break
            r = c + 1
            if r < last and less_f(
                heap_i[r, 0], heap_f[r, 0], heap_f[r, 1], heap_i[r, 1],
                heap_i[c, 0], heap_f[c, 0], heap_f[c, 1], heap_i[c, 1],
            ) == 1:  # fmt: skip
                c = r
            if less_f(heap_i[c, 0], heap_f[c, 0], heap_f[c, 1], heap_i[c, 1], t, f, g, s) == 0:
                break
            heap_i[i, 0] = heap_i[c, 0]
            heap_i[i, 1] = heap_i[c, 1]
            heap_i[i, 2] = heap_i[c, 2]
            heap_f[i, 0] = heap_f[c, 0]
            heap_f[i, 1] = heap_f[c, 1]
            i = c
        if last > 0:
            heap_i[i, 0] = t
            heap_i[i, 1] = s
            heap_i[i, 2] = nd
            heap_f[i, 0] = f
            heap_f[i, 1] = g
        return last

    def heuristic(
        x: int, y: int, z: int, gx: int, gy: int, gz: int, kind: int, ca: float, cb: float,
        vs: float, speed: float,
    ) -> Any:  # fmt: skip
        # dtapp.legs.heuristic_time, same operation order.
        a = ti.abs(x - gx)
        b = ti.abs(y - gy)
        c = ti.abs(z - gz)
        lo = ti.min(a, ti.min(b, c))
        hi = ti.max(a, ti.max(b, c))
        md = a + b + c - lo - hi
        dist = 0.0
        if kind == 0:
            dist = ca * ti.cast(lo, ti.f64) + cb * ti.cast(md, ti.f64) + ti.cast(hi, ti.f64)
        else:
            dist = ti.sqrt(ti.cast(lo * lo + md * md + hi * hi, ti.f64))
        return dist * vs / speed

    def next_up(x: float) -> Any:
        # math.nextafter(x, inf) for finite x.
        r = x
        if x == 0.0:
            r = ti.bit_cast(ti.cast(1, ti.i64), ti.f64)
        elif x > 0.0:
            r = ti.bit_cast(ti.bit_cast(x, ti.i64) + 1, ti.f64)
        else:
            r = ti.bit_cast(ti.bit_cast(x, ti.i64) - 1, ti.f64)
        return r

    def sign(v: int) -> Any:
        r = 0
        if v > 0:
            r = 1
        elif v < 0:
            r = -1
        return r

    push_f = compile_kernel(push, "func")
    pop_f = compile_kernel(pop, "func")
    heur_f = compile_kernel(heuristic, "func")
    next_up_f = compile_kernel(next_up, "func")
    sign_f = compile_kernel(sign, "func")

    def search(
        free: U8_1,
        offsets: I64_1,
        starts: F64_1,
        ends: F64_1,
        ints: I64_1,
        floats: F64_1,
        mark: I32_2,
        label: F64_2,
        node_i: I32_2,
        node_f: F64_2,
        heap_i: I32_2,
        heap_f: F64_2,
        path: I32_1,
    ) -> None:
        ti.loop_config(serialize=True)
        for _ in range(1):
            nx = ti.cast(ints[_I_NX], ti.i32)
            ny = ti.cast(ints[_I_NY], ti.i32)
            nz = ti.cast(ints[_I_NZ], ti.i32)
            n_ex = ti.cast(ints[_I_NEX], ti.i32)
            base_ex = ti.cast(ints[_I_BASE], ti.i32)
            start_f = ti.cast(ints[_I_START], ti.i32)
            start_state = ti.cast(ints[_I_START_STATE], ti.i32)
            goal_f = ti.cast(ints[_I_GOAL], ti.i32)
            policy = ti.cast(ints[_I_POLICY], ti.i32)
            kind = ti.cast(ints[_I_HEUR], ti.i32)
            gen = ti.cast(ints[_I_GEN], ti.i32)
            cap = ti.cast(ints[_I_CAP], ti.i32)
            hcap = ti.cast(ints[_I_HCAP], ti.i32)
            max_exp = ints[_I_MAXEXP]
            depart = floats[_F_DEPART]
            vs = floats[_F_VS]
            speed = floats[_F_SPEED]
            d_min = floats[_F_DMIN]
            deadline = floats[_F_DEADLINE]
            endurance = floats[_F_ENDURANCE]
            budget = floats[_F_BUDGET]
            on_ground = ti.cast(ints[_I_ON_GROUND], ti.i32)
            ca = floats[_F_CA]
            cb = floats[_F_CB]
            nyz = ny * nz
            gx = goal_f // nyz
            gy = (goal_f // nz) % ny
            gz = goal_f % nz

            node_i[0, 0] = start_f
            node_i[0, 1] = start_state
            node_i[0, 2] = -1
            node_f[0, 0] = depart
            node_f[0, 1] = depart
            node_f[0, 2] = ti.math.inf
            node_f[0, 3] = depart  # take-off time; -inf: still on the ground
            if on_ground != 0:
                node_f[0, 3] = -ti.math.inf
            n_nodes = 1
            seq = 0
            h0 = heur_f(
                start_f // nyz, (start_f // nz) % ny, start_f % nz, gx, gy, gz, kind, ca, cb,
                vs, speed,
            )  # fmt: skip
            size = push_f(heap_i, heap_f, 0, 0, depart + h0, depart, 0, 0)
            expanded = ti.cast(0, ti.i64)
            status = _EXHAUSTED
            goal_node = -1
            pruned_deadline = 0
            pruned_endurance = 0

            while size > 0 and status == _EXHAUSTED:
                tier = heap_i[0, 0]
                n = heap_i[0, 2]
                size = pop_f(heap_i, heap_f, size)
                cf = node_i[n, 0]
                g = node_f[n, 0]
                i_end = node_f[n, 2]
                takeoff = node_f[n, 3]
                go = 1
                if tier == 0:
                    st = node_i[n, 1]
                    if mark[st, 1] == gen:
                        go = 0  # the state is closed (expanded once, as in the reference)
                    else:
                        mark[st, 1] = gen
                        label[st, 1] = g
                        expanded += 1
                        if cf == goal_f:
                            status = _FOUND
                            goal_node = n
                            break
                        if expanded >= max_exp:
                            break
                if go == 0:
                    continue
                cx = cf // nyz
                cy = (cf // nz) % ny
                cz = cf % nz
                # Free voxels of the 3x3x3 block around the node, bit 9(dx+1) + 3(dy+1) + dz+1.
                block = 0
                for q in range(27):
                    x = cx + q // 9 - 1
                    y = cy + (q // 3) % 3 - 1
                    z = cz + q % 3 - 1
                    # nested: Taichi's `and` does not short-circuit (no out-of-bounds read)
                    if x >= 0 and x < nx and y >= 0 and y < ny and z >= 0 and z < nz:  # noqa: SIM102
                        if free[(x * ny + y) * nz + z] != 0:
                            block |= 1 << q
                sector = (sign_f(gx - cx) + 1) * 9 + (sign_f(gy - cy) + 1) * 3 + sign_f(gz - cz) + 1
                valid = 0
                promising = 0
                keep = ti.cast(ints[_I_KEEP + sector], ti.i32)
                for j in range(26):
                    need = ti.cast(ints[_I_NEED + j], ti.i32)
                    if (block & need) == need:
                        valid |= 1 << j
                        q = j
                        if j >= 13:
                            q = j + 1
                        tf = cf + (q // 9 - 1) * nyz + ((q // 3) % 3 - 1) * nz + (q % 3 - 1)
                        if ((keep >> j) & 1) != 0 or tf == goal_f:
                            promising |= 1 << j
                moves = promising
                if tier == 1:
                    moves = valid & ~promising
                elif policy == 0 and promising == 0:
                    moves = valid
                for j in range(26):
                    if ((moves >> j) & 1) == 0:
                        continue
                    q = j
                    if j >= 13:
                        q = j + 1
                    tx = cx + q // 9 - 1
                    ty = cy + (q // 3) % 3 - 1
                    tz = cz + q % 3 - 1
                    tf = (tx * ny + ty) * nz + tz
                    d = floats[_F_DUR + j]
                    is_goal = tf == goal_f
                    ex = -1
                    for e in range(n_ex):
                        if ex < 0 and ints[_I_EXEMPT + e] == tf:
                            ex = e
                    lo = 0
                    hi = 1
                    if ex < 0:
                        lo = ti.cast(offsets[tf], ti.i32)
                        hi = ti.cast(offsets[tf + 1], ti.i32)
                    hn = heur_f(tx, ty, tz, gx, gy, gz, kind, ca, cb, vs, speed)
                    for k in range(lo, hi):
                        s = 0.0
                        e_end = ti.math.inf
                        state = base_ex + ex
                        if ex < 0:
                            s = starts[k]
                            e_end = ends[k]
                            state = k
                        td = ti.max(g, s - 0.5 * d)
                        mid = 0.5 * (td + (td + d))
                        while mid < s:  # rounding: depart one ulp later
                            td = next_up_f(td)
                            mid = 0.5 * (td + (td + d))
                        if mid > i_end:
                            continue  # cannot leave v before its interval closes
                        g2 = td + d
                        if not is_goal and e_end < g2 + 0.5 * d_min:
                            continue  # no time to leave v' again before it closes
                        f2 = g2 + hn
                        if f2 > deadline:
                            pruned_deadline = 1
                            continue
                        t0 = takeoff
                        if t0 == -ti.math.inf:
                            t0 = td
                        if f2 > ti.min(endurance, t0 + budget):
                            pruned_endurance = 1
                            continue
                        if mark[state, 1] == gen:
                            continue  # the state is closed
                        if mark[state, 0] == gen and label[state, 0] <= g2:
                            continue  # dominated by a node pushed earlier
                        if n_nodes >= cap:
                            status = _FULL_NODES
                            continue
                        if size >= hcap:
                            status = _FULL_HEAP
                            continue
                        mark[state, 0] = gen
                        label[state, 0] = g2
                        node_i[n_nodes, 0] = tf
                        node_i[n_nodes, 1] = state
                        node_i[n_nodes, 2] = n
                        node_f[n_nodes, 0] = g2
                        node_f[n_nodes, 1] = td
                        node_f[n_nodes, 2] = e_end
                        node_f[n_nodes, 3] = t0
                        seq += 1
                        size = push_f(heap_i, heap_f, size, 0, f2, g2, seq, n_nodes)
                        n_nodes += 1
                if tier == 0 and policy == 1 and promising != valid:
                    if size >= hcap:
                        status = _FULL_HEAP
                    elif status == _EXHAUSTED:
                        seq += 1
                        hc = heur_f(cx, cy, cz, gx, gy, gz, kind, ca, cb, vs, speed)
                        size = push_f(heap_i, heap_f, size, 1, g + hc, g, seq, n)

            length = 0
            if status == _FOUND:
                m = goal_node
                while m >= 0:
                    path[length] = m
                    length += 1
                    m = node_i[m, 2]
            ints[_I_OUT + _O_STATUS] = status
            ints[_I_OUT + _O_EXPANDED] = expanded
            ints[_I_OUT + _O_GENERATED] = seq + 1
            ints[_I_OUT + _O_PATHLEN] = length
            ints[_I_OUT + _O_DEADLINE] = pruned_deadline
            ints[_I_OUT + _O_ENDURANCE] = pruned_endurance

    return _Kernels(search=compile_kernel(search, "kernel"))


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


class CompiledSearch:
    """The compiled search over one grid: its static arrays and reusable per-search scratch.

    Build one per grid (and corner rule) and keep it: the per-state arrays cover every safe
    interval of the grid and are reset by generation stamps, not cleared. One search runs
    at a time per instance (a lock serialises callers).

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
        if n + 1 > _INDEX_LIMIT or k + 64 > _INDEX_LIMIT:
            raise ValueError(f"grid of {n} voxels and {k} intervals: too large for i32 indices")
        self.voxel_size = float(voxel_size)
        self.corner_cutting = bool(corner_cutting)
        self._need = _need_masks(self.corner_cutting)
        self._n_intervals = k
        self._extra = 0
        self._mark = np.zeros((0, 2), np.int32)
        self._label = np.zeros((0, 2), np.float64)
        self._ensure_extra(4)
        if capacity is None:
            capacity = max(_MIN_CAPACITY, min(k // 4, _MAX_INITIAL_CAPACITY))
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
        if cap > _INDEX_LIMIT:
            raise MemoryError(f"a search needs more than {_INDEX_LIMIT} nodes")
        self._node_i = np.zeros((cap, 3), np.int32)
        self._node_f = np.zeros((cap, 4), np.float64)
        self._path = np.zeros(cap, np.int32)

    def _alloc_heap(self, cap: int) -> None:
        if cap > _INDEX_LIMIT:
            raise MemoryError(f"a search needs more than {_INDEX_LIMIT} heap entries")
        self._heap_i = np.zeros((cap, 3), np.int32)
        self._heap_f = np.zeros((cap, 2), np.float64)

    def _next_generation(self) -> int:
        self._gen += 1
        if self._gen >= _INDEX_LIMIT:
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
    ) -> SearchOutcome:
        """One leg, from ``start`` at ``depart`` to the first arrival at ``goal``.

        :param exempt: voxels with the single safe interval ``[0, inf)`` (hub, delivery).
        :param durations: ``(26,)`` duration of move ``OFFSETS[j]`` at this speed.
        :param keep: ``(27, 26)`` pruning table (sector x move, ``True`` = promising).
        :param policy: what happens to moves that are not promising (``dtapp.pruning``).
        :param latest_arrival: deadline on the arrival (FAILURE "deadline" if it prunes).
        :param latest_arrival_endurance: endurance limit on the arrival ("endurance").
        :param on_ground: the UAV waits on the ground at ``start`` until its first move; the
            endurance limit is then also ``take-off + airborne_budget`` and the rows begin at
            the take-off time.
        :param max_expansions: stop (status from the limits met so far) after this many.
        """
        start_f, goal_f = self._flat(start), self._flat(goal)
        ex_flat = list(dict.fromkeys(self._flat(c) for c in exempt))
        table = np.asarray(keep, np.bool_)
        if table.shape != (27, 26) or np.shape(durations) != (26,):
            raise ValueError("keep must be (27, 26) and durations (26,)")
        ints = np.zeros(_I_EXEMPT + len(ex_flat), np.int64)
        ints[_I_NX], ints[_I_NY], ints[_I_NZ] = self.shape
        ints[_I_NEX] = len(ex_flat)
        ints[_I_START], ints[_I_GOAL] = start_f, goal_f
        ints[_I_POLICY] = _POLICY[policy]
        ints[_I_HEUR] = _HEURISTIC[heuristic]
        ints[_I_MAXEXP] = min(int(max_expansions), 1 << 62)
        ints[_I_ON_GROUND] = int(on_ground)
        ints[_I_KEEP : _I_KEEP + 27] = table.astype(np.int64) @ (1 << np.arange(26, dtype=np.int64))
        ints[_I_NEED : _I_NEED + 26] = self._need
        ints[_I_EXEMPT:] = ex_flat
        floats = np.zeros(_F_LEN, np.float64)
        floats[_F_DEPART] = depart
        floats[_F_VS] = self.voxel_size
        floats[_F_SPEED] = speed
        floats[_F_DMIN] = self.voxel_size / speed
        floats[_F_DEADLINE] = latest_arrival
        floats[_F_ENDURANCE] = latest_arrival_endurance
        floats[_F_BUDGET] = airborne_budget
        floats[_F_CA] = _OCTILE_A
        floats[_F_CB] = _OCTILE_B
        floats[_F_DUR:] = durations
        search = _kernels().search
        with self._lock:
            self._ensure_extra(len(ex_flat))
            k = self._n_intervals
            ints[_I_BASE] = k
            if start_f in ex_flat:
                ints[_I_START_STATE] = k + ex_flat.index(start_f)
            elif self._offsets[start_f + 1] > self._offsets[start_f]:
                ints[_I_START_STATE] = self._offsets[start_f]  # interval 0, as the reference
            else:
                ints[_I_START_STATE] = k + self._extra - 1
            while True:
                ints[_I_GEN] = self._next_generation()
                ints[_I_CAP] = self.capacity
                ints[_I_HCAP] = self.heap_capacity
                search(
                    self._free, self._offsets, self._starts, self._ends, ints, floats,
                    self._mark, self._label, self._node_i, self._node_f, self._heap_i,
                    self._heap_f, self._path,
                )  # fmt: skip
                status = int(ints[_I_OUT + _O_STATUS])
                if status == _FULL_NODES:
                    self._alloc_nodes(2 * self.capacity)
                elif status == _FULL_HEAP:
                    self._alloc_heap(2 * self.heap_capacity)
                else:
                    return self._outcome(ints[_I_OUT : _I_OUT + 8], on_ground)

    def _outcome(self, out: NDArray[np.int64], on_ground: bool) -> SearchOutcome:
        expanded, generated = int(out[_O_EXPANDED]), int(out[_O_GENERATED])
        if int(out[_O_STATUS]) != _FOUND:
            status: SearchStatus = (
                "deadline"
                if out[_O_DEADLINE]
                else "endurance"
                if out[_O_ENDURANCE]
                else "unreachable"
            )
            return SearchOutcome(
                status, np.zeros((0, 3), np.int64), np.zeros(0), expanded, generated
            )
        ids = self._path[: int(out[_O_PATHLEN])][::-1]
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
        return SearchOutcome("found", cells, row_time, expanded, generated)
