"""SFIPP-ST leg search as one Taichi kernel call per leg (the paper's Sec. 4.2, Algorithm 1).

The specification is the pure-Python :func:`dtapp.sfipp_reference.plan_leg_reference`; this
module is the same search, operation for operation, so that both return the same path with
the same times bit for bit, the same conflict count and the same expanded/generated counters
(the differential tests in ``tests/test_sfipp_kernel.py`` hold it to that), with and without
soft obstacles. Read the reference's docstring for the semantics: midpoint occupancy, waiting
by departing later (also to let traffic pass), soft conflicts ``c``, the ``(c, tier, f, -g,
seq)`` order, dominance with conflict buckets and ``free_until`` windows, ground delays, the
``fallback``/``defer`` policies of Algorithm 2 (the pruning rule is a 27 x 26 table), the
deadline/endurance limits and ``on_ground`` take-off.

Two kernels, one launch per leg either way; :meth:`CompiledSearch.plan` picks one per call:

- **No traffic** (no :class:`~dtapp.kernels.traffic.TrafficIndex`, or one without a living
  segment; the reference's ``_Traffic`` is then empty too): every ``c`` is 0, the order is
  ``(tier, f, -g, seq)``, the buckets collapse to one and every ``free_until`` is ``inf``.
  Dominance is then exactly: a new node of state ``k`` is dropped when a node of ``k`` was
  pushed or expanded no later (``best[k] <= g``), a popped node is skipped when a node of
  ``k`` was expanded no later; the expanded arrivals of a state only decrease, so the last
  one stands for the reference's four remembered ones. Per state: ``mark[k] = (pushed,
  expanded)`` generation stamps and ``label[k] = (best pushed arrival, last expanded
  arrival)``.
- **Traffic**: the queries are :func:`~dtapp.kernels.traffic_queries.query_funcs`' (bit-identical
  to the reference's ``_Traffic``), on the index's arrays passed to the kernel. Each try
  of a move (the earliest departure, then the ground take-off candidates from ``exits``)
  counts the UAVs its transition meets with a fresh ``mark`` stamp, and the handover wait at
  the goal counts with the *same* stamp, so that the union is counted; a try that conflicts
  is also pushed at its ``free_departure``. The stamps continue above the largest mark left
  in the index (``mark.max()``), and the kernel clears the marks and restarts at 1 near the
  i32 limit. A try is first tested against the deadline and for dominance at the node's own
  conflict count, as the reference's ``needless``: most tries end there, uncounted. With
  late entries on (``floats[_F_LATE]``, the reach), a try into a voxel that near the goal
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
  reference's, and about half the queries are saved. Heap keys pack ``tier << 30 | c`` into
  one i32 (``c`` saturates at ``2**30 - 1``).

Layout. A state is a (voxel, safe interval) pair, identified by the *global* interval index
``k`` of the :class:`~dtapp.kernels.sfi.SafeIntervals` CSR table (``k`` in
``[offsets[f], offsets[f + 1])`` for flat voxel ``f``). The request's exempt voxels (the
UAV's hub and delivery) have the single interval ``[0, inf)`` instead of their row of the
table; exempt voxel ``i`` of the request is state ``K + i`` (``K`` = number of intervals), and
a start voxel that is neither exempt nor has an interval gets the spare state ``K + E - 1``
(``E`` extra slots). The per-state arrays are allocated once per :class:`CompiledSearch` and
never cleared: an entry counts in this search only if its stamp equals the current
generation. The node pool (flat voxel, state, parent; arrival, departure from the parent,
end of the node's interval, take-off time) and the binary min-heap of entries ``([c, ]tier,
f, g, seq, node)`` have fixed capacities; a search that would exceed one stops, that
capacity doubles, and the search runs again (deterministic: same result).

The whole best-first loop runs inside one kernel launch: ``ti.loop_config(serialize=True)``
over a one-trip outer loop, heap push/pop as ``ti.func``. Per expansion the 27-bit mask of
free voxels in the 3x3x3 block is read once; move ``j`` is passable when every voxel of
``need[j]`` is free (the target alone with corner cutting, the 8 corners of the move's
bounding box without, as the reference). Scalars, tables and results travel in two small
vectors (``ints``, ``floats``): each ndarray argument costs about 16-20 us of launch time
(13 for the plain kernel, 21 with traffic). The kernel writes the goal-to-start chain of node
ids; numpy turns it into rows (hover rows where a departure is later than the previous row),
vectorised.

Exactness: durations come from the caller (the validator's formula), the heuristic uses
``heuristic_time``'s operation order, and the "depart one ulp later" rounding loop is
``math.nextafter(td, inf)`` done on the bits. Taichi runs with f64 and without fast-math
(:mod:`dtapp.kernels.runtime`); Taichi's ``and`` does not short-circuit, so bounds checks
are nested ``if``s. One known limit is the index's: a ``free_departure`` query that meets
more than ``WINDOWS`` (1024) move windows answers "no free departure" where the reference
would find one (:mod:`dtapp.kernels.traffic`).

Compile time: with every query inlined, Taichi's own IR optimisations make the traffic kernel
take about 90 s to compile; it is compiled without them (see :func:`_light_optimization`),
in about 4 s, and loads from the offline cache in about 1.5 s (the no-traffic kernel: 0.3 s).
"""

import contextlib
import functools
import itertools
import math
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.grid import free_block_func
from dtapp.kernels.runtime import Template, compile_kernel, taichi
from dtapp.kernels.traffic import EXITS, WINDOWS, TrafficIndex
from dtapp.kernels.traffic_queries import Query, query_funcs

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

SearchStatus = Literal["found", "unreachable", "deadline", "endurance", "budget"]
Policy = Literal["fallback", "defer"]
HeuristicKind = Literal["octile", "euclidean"]

_POLICY = {"fallback": 0, "defer": 1}
_HEURISTIC = {"octile": 0, "euclidean": 1}
_OCTILE_A = math.sqrt(3.0) - math.sqrt(2.0)
_OCTILE_B = math.sqrt(2.0) - 1.0
MAX_LANDMARKS = 8
"""Landmark distance fields a search can use (see :mod:`dtapp.landmarks`)."""
ORDER_QUANTUM = 2.0**-24
"""Seconds to which the search order rounds ``f`` down (see :mod:`dtapp.sfipp_reference`)."""
_ORDER_SCALE = 1.0 / ORDER_QUANTUM

# The kernel takes two small vectors per call (fewer arguments, less launch overhead):
# ``ints``: parameters, results (written by the kernel), the pruning table as one 26-bit move
# mask per sector, the passability masks, the exempt voxels; ``floats``: parameters and the
# move durations.
(
    _I_NX, _I_NY, _I_NZ, _I_NEX, _I_BASE, _I_START, _I_START_STATE, _I_GOAL, _I_POLICY,
    _I_HEUR, _I_GEN, _I_CAP, _I_HCAP, _I_MAXEXP, _I_ON_GROUND, _I_SELF, _I_STAMP, _I_NMARK,
    _I_SCAP, _I_NLM, _I_NBLK,
) = range(21)  # fmt: skip
_I_OUT = 21  # results: status, expanded, generated, path length, pruned by deadline/endurance,
# conflicts of the path, last stamp used
_O_STATUS, _O_EXPANDED, _O_GENERATED, _O_PATHLEN, _O_DEADLINE, _O_ENDURANCE = range(6)
_O_CONFLICTS, _O_STAMP = 6, 7
_I_KEEP = _I_OUT + 8  # 27 sectors
_I_NEED = _I_KEEP + 27  # 26 moves
_I_EXEMPT = _I_NEED + 26  # n_ex voxels
(
    _F_DEPART, _F_VS, _F_SPEED, _F_DMIN, _F_DEADLINE, _F_ENDURANCE, _F_BUDGET, _F_CA, _F_CB,
    _F_HORIZON, _F_GOAL_WAIT, _F_RADIUS,
) = range(12)  # fmt: skip
_F_PR = 12  # traffic grid: cell, bucket, slot mask, reach of the others, safety buffer
_F_WEIGHT = 17  # heuristic weight of the search order (the limits use the plain heuristic)
_F_LATE = 18  # late entries into voxels this near the goal (metres; 0: none)
_F_DUR = 24  # 26 move durations
_F_LM_MARGIN = _F_DUR + 26  # taken off the landmark bound
_F_LM = _F_LM_MARGIN + 1  # the goal's distance from each landmark (dtapp.landmarks)
_F_LEN = _F_LM + MAX_LANDMARKS

_EXHAUSTED, _FOUND, _FULL_NODES, _FULL_HEAP, _FULL_SLOTS, _BUDGET = 0, 1, 2, 3, 4, 5

_INDEX_LIMIT = (1 << 31) - 1
_C_SHIFT = 30
"""Heap keys are ``c << 1 | tier`` (one i32 orders by conflicts, then tier)."""
_C_MAX = (1 << _C_SHIFT) - 1
"""Conflict counts saturate here (never reached: it would take a billion meetings)."""
BUCKETS = 4
"""Conflict buckets of the dominance test (``dtapp.sfipp_reference.BUCKETS``)."""
CLOSED_LABELS = 4
"""Expanded arrivals remembered per (state, bucket) (``dtapp.sfipp_reference``)."""
_S_OPEN_G, _S_OPEN_U, _S_LAB_G = 0, 1, 2
_S_LAB_U = _S_LAB_G + CLOSED_LABELS
_S_COUNT = _S_LAB_U + CLOSED_LABELS
_S_BOUND = _S_COUNT
"""Offset from a label's until column to its flag: 1 when the value is only a lower bound."""
_SLOT_COLS = _S_BOUND + _S_LAB_U + CLOSED_LABELS
"""Per (state, bucket) label row: the best open node's ``(g, free_until)``, the closed
labels' ``g`` then ``free_until`` values, the number of closed labels (``free_until`` NaN
while not yet computed)."""
_STAMP_LIMIT = (1 << 31) - 2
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
    search_traffic: Any


@functools.cache
def _kernels() -> _Kernels:
    ti = taichi()
    fn = query_funcs()
    block_f = free_block_func()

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
        heap_i: I32_2, heap_f: F64_2, size: int, t: int, f_exact: float, g: float, s: int, nd: int
    ) -> Any:
        f = f_exact
        if ti.abs(f_exact) < ti.math.inf:
            f = ti.floor(f_exact * _ORDER_SCALE) / _ORDER_SCALE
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
        vs: float, speed: float, lm: F64_2, floats: F64_1, n_lm: int, ny: int, nz: int,
    ) -> Any:  # fmt: skip
        # dtapp.legs.heuristic_time with dtapp.landmarks.LandmarkTable.bound, same operations.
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
        if n_lm > 0:
            f = (x * ny + y) * nz + z
            best = 0.0
            for li in range(n_lm):
                a_ = lm[li, f]
                b_ = floats[_F_LM + li]
                if a_ >= 0.0 and b_ >= 0.0:
                    best = ti.max(best, ti.abs(a_ - b_))
            dist = ti.max(dist, best - floats[_F_LM_MARGIN])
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

    def moves_of(
        free: U8_1, ints: I64_1, cf: int, cx: int, cy: int, cz: int, nx: int, ny: int, nz: int,
        gx: int, gy: int, gz: int, goal_f: int, tier: int, policy: int,
    ) -> Any:  # fmt: skip
        # (moves to relax, valid, promising) as 26-bit masks: Algorithm 2 for this node.
        nyz = ny * nz
        block = block_f(free, cx, cy, cz, nx, ny, nz)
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
        return ti.Vector([moves, valid, promising], dt=ti.i32)

    moves_f = compile_kernel(moves_of, "func")

    def search(
        free: U8_1,
        offsets: I64_1,
        starts: F64_1,
        ends: F64_1,
        lm: F64_2,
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
            n_lm = ti.cast(ints[_I_NLM], ti.i32)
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
            weight = floats[_F_WEIGHT]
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
                vs, speed, lm, floats, n_lm, ny, nz,
            )  # fmt: skip
            size = push_f(heap_i, heap_f, 0, 0, depart + weight * h0, depart, 0, 0)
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
                            status = _BUDGET
                            break
                if go == 0:
                    continue
                cx = cf // nyz
                cy = (cf // nz) % ny
                cz = cf % nz
                mv = moves_f(
                    free, ints, cf, cx, cy, cz, nx, ny, nz, gx, gy, gz, goal_f, tier, policy
                )
                moves = mv[0]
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
                    hn = heur_f(
                        tx, ty, tz, gx, gy, gz, kind, ca, cb, vs, speed, lm, floats, n_lm, ny, nz
                    )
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
                        size = push_f(heap_i, heap_f, size, 0, g2 + weight * hn, g2, seq, n_nodes)
                        n_nodes += 1
                if tier == 0 and policy == 1 and mv[2] != mv[1]:
                    if size >= hcap:
                        status = _FULL_HEAP
                    elif status == _EXHAUSTED:
                        seq += 1
                        hc = heur_f(
                            cx, cy, cz, gx, gy, gz, kind, ca, cb, vs, speed, lm, floats, n_lm, ny,
                            nz,
                        )  # fmt: skip
                        size = push_f(heap_i, heap_f, size, 1, g + weight * hc, g, seq, n)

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

    def next_stamp(tmark: I32_1, stamp: int, n_mark: int) -> Any:
        # A fresh distinct-UAV stamp; near the i32 limit the marks are cleared and it restarts.
        r = stamp + 1
        if r >= _STAMP_LIMIT:
            for i in range(n_mark):
                tmark[i] = 0
            r = 1
        return r

    def dominated(
        mark: I32_2, tslot: F64_2, st: int, bucket: int, g: float, gen: int, with_open: int,
        q: Template, p: Any, horizon: float,
    ) -> Any:  # fmt: skip
        # dtapp.sfipp_reference's dominated(): over buckets 0..bucket of state st (voxel at
        # p), a closed label (g1, until) with g <= until, or (with_open) the best open node's
        # with g1 <= g <= until. Without a slot in this generation the state has no label.
        # A label's until = free_until(p, g1, horizon) is computed on the first test that
        # needs it and kept (NaN: not yet): it lies in [g1, g1 + horizon] (horizon >= 0), so
        # g <= g1 and g > g1 + horizon decide alone. Otherwise only "until >= g?" matters, so
        # the walk stops at g: it finds the exact until (< g) or proves until >= g, and the
        # label keeps that lower bound (flag 1), extended when a later g asks. Decisions are
        # the reference's, with far shorter walks. The on-ground root's until is inf.
        r = 0
        if mark[st, 0] == gen:
            base = (-1 - mark[st, 1]) * BUCKETS
            bounded = horizon >= 0.0
            b = 0
            while b <= bucket and r == 0:
                row = base + b
                count = ti.cast(tslot[row, _S_COUNT], ti.i32)
                lab = 0
                while lab <= CLOSED_LABELS and r == 0:  # CLOSED_LABELS: the open node
                    col = -1
                    g1 = 0.0
                    if lab < count:
                        col = _S_LAB_U + lab
                        g1 = tslot[row, _S_LAB_G + lab]
                    elif lab == CLOSED_LABELS and with_open != 0:  # noqa: SIM102
                        if tslot[row, _S_OPEN_G] <= g:
                            col = _S_OPEN_U
                            g1 = tslot[row, _S_OPEN_G]
                    if col >= 0:
                        until = tslot[row, col]
                        lower = tslot[row, col + _S_BOUND] != 0.0
                        if not ti.math.isnan(until) and (g <= until or not lower):
                            if g <= until:
                                r = 1
                        elif bounded and g <= g1:
                            r = 1
                        elif not bounded:
                            until = fn.free_until(q, p, g1, g1 + horizon)
                            tslot[row, col] = until
                            tslot[row, col + _S_BOUND] = 0.0
                            if g <= until:
                                r = 1
                        elif g <= g1 + horizon:
                            until = fn.free_until(q, p, g1, g)
                            tslot[row, col] = until
                            tslot[row, col + _S_BOUND] = ti.select(until >= g, 1.0, 0.0)
                            if g <= until:
                                r = 1
                    lab += 1
                b += 1
        return r

    def slot_row(mark: I32_2, tslot: F64_2, st: int, gen: int, n_slots: int) -> Any:
        # First label row of state st's slot; allocates slot n_slots (the caller checked the
        # capacity and counts it) when st has none in this generation.
        if mark[st, 0] != gen:
            mark[st, 0] = gen
            mark[st, 1] = -1 - n_slots  # negative: never equal to a generation stamp
            for b in range(BUCKETS):
                row = n_slots * BUCKETS + b
                tslot[row, _S_OPEN_G] = ti.math.inf  # no open node: g1 <= g never holds
                tslot[row, _S_COUNT] = 0.0
        return (-1 - mark[st, 1]) * BUCKETS

    def first_clear(blocks: F64_2, n_blk: int, t: float) -> Any:
        # dtapp.goal_windows.first_clear: the first instant >= t in no blocked interval.
        lo = 0
        hi = n_blk
        while lo < hi:  # first i with blocks[i, 1] > t
            mid = (lo + hi) // 2
            if blocks[mid, 1] > t:
                hi = mid
            else:
                lo = mid + 1
        r = t
        if lo < n_blk and blocks[lo, 0] < t:
            r = blocks[lo, 1]
        return r

    first_clear_f = compile_kernel(first_clear, "func")

    def order_f(
        c: int, g: float, h: float, weight: float, blocks: F64_2, n_blk: int, at_goal: int
    ) -> Any:
        # (f, the heap's tie value, larger first) as dtapp.sfipp_reference's key(): f is
        # g + w h, for conflict-free states no earlier than the first instant a
        # conflict-free arrival is possible (dtapp.goal_windows); ties: g (deepest first),
        # with blocked times the goal first, then raised states nearest the goal first and
        # a state's labels earliest first
        f = g + weight * h
        tie = g
        if n_blk > 0:
            if at_goal != 0:
                tie = ti.math.inf
            elif c == 0:
                clear = first_clear_f(blocks, n_blk, g + h)
                if clear > f:
                    f = clear
                    tie = RAISED - (h * RAISED_H + g)
        return ti.Vector([f, tie])

    key_f = compile_kernel(order_f, "func")

    stamp_f = compile_kernel(next_stamp, "func")
    dominated_f = compile_kernel(dominated, "func")
    slot_row_f = compile_kernel(slot_row, "func")

    def search_traffic(
        free: U8_1,
        offsets: I64_1,
        starts: F64_1,
        ends: F64_1,
        lm: F64_2,
        ints: I64_1,
        floats: F64_1,
        mark: I32_2,
        tslot: F64_2,
        node_i: I32_2,
        node_f: F64_2,
        heap_i: I32_2,
        heap_f: F64_2,
        path: I32_1,
        seg_f: F64_2,
        seg_i: I32_2,
        ent: I32_2,
        head: I32_1,
        radius: F64_1,
        tmark: I32_1,
        blocks: F64_2,
        win: F64_2,
        exo: F64_1,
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
            n_lm = ti.cast(ints[_I_NLM], ti.i32)
            n_blk = ti.cast(ints[_I_NBLK], ti.i32)
            gen = ti.cast(ints[_I_GEN], ti.i32)
            cap = ti.cast(ints[_I_CAP], ti.i32)
            hcap = ti.cast(ints[_I_HCAP], ti.i32)
            scap = ti.cast(ints[_I_SCAP], ti.i32)
            max_exp = ints[_I_MAXEXP]
            on_ground = ti.cast(ints[_I_ON_GROUND], ti.i32)
            me_row = ti.cast(ints[_I_SELF], ti.i32)
            stamp = ti.cast(ints[_I_STAMP], ti.i32)
            n_mark = ti.cast(ints[_I_NMARK], ti.i32)
            depart = floats[_F_DEPART]
            vs = floats[_F_VS]
            speed = floats[_F_SPEED]
            d_min = floats[_F_DMIN]
            deadline = floats[_F_DEADLINE]
            endurance = floats[_F_ENDURANCE]
            budget = floats[_F_BUDGET]
            ca = floats[_F_CA]
            cb = floats[_F_CB]
            weight = floats[_F_WEIGHT]
            horizon = floats[_F_HORIZON]
            goal_wait = floats[_F_GOAL_WAIT]
            late_reach = floats[_F_LATE]
            me_r = floats[_F_RADIUS]
            pr = ti.Vector([
                floats[_F_PR], floats[_F_PR + 1], floats[_F_PR + 2], floats[_F_PR + 3],
                floats[_F_PR + 4],
            ])  # fmt: skip
            tq = ti.static(
                Query(seg_f, seg_i, ent, head, radius, tmark, win, exo, pr, me_row, me_r)
            )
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
            sx = start_f // nyz
            sy = (start_f // nz) % ny
            sz = start_f % nz
            n_nodes = 1
            n_slots = 0
            seq = 0
            h0 = heur_f(sx, sy, sz, gx, gy, gz, kind, ca, cb, vs, speed, lm, floats, n_lm, ny, nz)
            k0 = key_f(0, depart, h0, weight, blocks, n_blk, ti.cast(start_f == goal_f, ti.i32))
            size = push_f(heap_i, heap_f, 0, 0, k0[0], k0[1], 0, 0)
            expanded = ti.cast(0, ti.i64)
            status = _EXHAUSTED
            goal_node = -1
            goal_c = 0
            pruned_deadline = 0
            pruned_endurance = 0

            while size > 0 and status == _EXHAUSTED:
                key = heap_i[0, 0]
                tier = key & 1
                cn = key >> 1
                n = heap_i[0, 2]
                size = pop_f(heap_i, heap_f, size)
                cf = node_i[n, 0]
                g = node_f[n, 0]
                i_end = node_f[n, 2]
                takeoff = node_f[n, 3]
                cx = cf // nyz
                cy = (cf // nz) % ny
                cz = cf % nz
                here = ti.Vector([ti.cast(cx, ti.f64) * vs, ti.cast(cy, ti.f64) * vs,
                                  ti.cast(cz, ti.f64) * vs])  # fmt: skip
                go = 1
                if tier == 0:
                    st = node_i[n, 1]
                    bucket = ti.min(cn, BUCKETS - 1)
                    if dominated_f(mark, tslot, st, bucket, g, gen, 0, tq, here, horizon) != 0:
                        go = 0
                    elif mark[st, 0] != gen and n_slots >= scap:
                        status = _FULL_SLOTS
                        go = 0
                    else:
                        if mark[st, 0] != gen:
                            n_slots += 1
                            slot_row_f(mark, tslot, st, gen, n_slots - 1)
                        row = slot_row_f(mark, tslot, st, gen, n_slots) + bucket
                        # the closed label (g, free_until): on the ground the wait meets
                        # nobody; the open node's value if it is this node; else computed
                        # when first needed
                        until = ti.math.nan
                        lower = 0.0
                        if takeoff == -ti.math.inf:
                            until = ti.math.inf
                        elif tslot[row, _S_OPEN_G] == g:
                            until = tslot[row, _S_OPEN_U]
                            lower = tslot[row, _S_OPEN_U + _S_BOUND]
                        # remember it, round robin over the last CLOSED_LABELS
                        count = ti.cast(tslot[row, _S_COUNT], ti.i32)
                        lab = ti.cast(expanded % CLOSED_LABELS, ti.i32)
                        if count < CLOSED_LABELS:
                            lab = count
                            tslot[row, _S_COUNT] = ti.cast(count + 1, ti.f64)
                        tslot[row, _S_LAB_G + lab] = g
                        tslot[row, _S_LAB_U + lab] = until
                        tslot[row, _S_LAB_U + lab + _S_BOUND] = lower
                        expanded += 1
                        if cf == goal_f:
                            status = _FOUND
                            goal_node = n
                            goal_c = cn
                            break
                        if expanded >= max_exp:
                            status = _BUDGET
                            break
                if go == 0:
                    continue
                mv = moves_f(
                    free, ints, cf, cx, cy, cz, nx, ny, nz, gx, gy, gz, goal_f, tier, policy
                )
                moves = mv[0]
                hover = 1  # airborne at the node (not waiting on the ground)
                n_ground = 0
                if takeoff == -ti.math.inf:
                    hover = 0
                    # from the ground, also try taking off as each nearby UAV clears the hub
                    n_ground = fn.exits(tq, here, g, g + horizon)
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
                    there = ti.Vector([ti.cast(tx, ti.f64) * vs, ti.cast(ty, ti.f64) * vs,
                                       ti.cast(tz, ti.f64) * vs])  # fmt: skip
                    d = floats[_F_DUR + j]
                    is_goal = tf == goal_f
                    late = 0
                    if late_reach > 0.0:
                        ldx = ti.cast(tx - gx, ti.f64) * vs
                        ldy = ti.cast(ty - gy, ti.f64) * vs
                        ldz = ti.cast(tz - gz, ti.f64) * vs
                        if ldx * ldx + ldy * ldy + ldz * ldz <= late_reach * late_reach:
                            late = 1
                    ex = -1
                    for e in range(n_ex):
                        if ex < 0 and ints[_I_EXEMPT + e] == tf:
                            ex = e
                    lo = 0
                    hi = 1
                    if ex < 0:
                        lo = ti.cast(offsets[tf], ti.i32)
                        hi = ti.cast(offsets[tf + 1], ti.i32)
                    hn = heur_f(
                        tx, ty, tz, gx, gy, gz, kind, ca, cb, vs, speed, lm, floats, n_lm, ny, nz
                    )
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
                        if not is_goal and e_end < td + d + 0.5 * d_min:
                            continue  # no time to leave v' again before it closes
                        x_max = ti.min(i_end - 0.5 * d, td + horizon)
                        if not is_goal:
                            x_max = ti.min(x_max, e_end - d - 0.5 * d_min)
                        # tries: the earliest departure, then the ground take-off candidates
                        # in (td, x_max]; each that conflicts also at its first free departure
                        for t in range(n_ground + 1):
                            xt = td
                            if t > 0:
                                xt = tq.exo[t - 1]
                            if t > 0 and not (td < xt and xt <= x_max):
                                continue
                            # an earliest arrival already dominated at this node's conflicts
                            # is dropped with its wait variant, before any count (a later
                            # arrival past the deadline likewise)
                            g_try = xt + d
                            if g_try + hn > deadline:
                                pruned_deadline = 1
                                continue
                            t_try = takeoff
                            if t_try == -ti.math.inf:
                                t_try = xt
                            in_limits = g_try + hn <= ti.min(endurance, t_try + budget)
                            skip = 0
                            if not is_goal and in_limits:  # noqa: SIM102
                                if dominated_f(mark, tslot, state, ti.min(cn, BUCKETS - 1), g_try,
                                               gen, 1, tq, there, horizon) != 0:  # fmt: skip
                                    skip = 1
                            if skip != 0 and late == 0:
                                continue
                            met = 0
                            # the earliest departure, its first free one if it meets someone,
                            # the late entry if it meets nobody or was dropped
                            for ph in range(3):
                                xp = xt
                                cnt = 0
                                if ph == 0:
                                    if skip != 0:
                                        continue
                                    stamp = stamp_f(tmark, stamp, n_mark)
                                    met = fn.transition_count(
                                        tq, here, there, g, hover, xt, d, stamp
                                    )
                                    cnt = met
                                else:
                                    idle = met == 0  # the wait variant: only after a meeting
                                    if ph == 2:  # the late entry: only after none
                                        idle = late == 0 or met != 0
                                    if idle:
                                        continue
                                    xp = fn.free_departure(
                                        tq, here, there, g, hover, xt, d, x_max,
                                        ti.select(is_goal and ph == 1, goal_wait, 0.0), ph - 1,
                                    )  # fmt: skip
                                    if not (xp <= x_max and 0.5 * (xp + (xp + d)) <= i_end):
                                        continue
                                    stamp = stamp_f(tmark, stamp, n_mark)
                                # push the node departing at xp with cnt newly met UAVs
                                g2 = xp + d
                                t0 = takeoff
                                if t0 == -ti.math.inf:
                                    t0 = xp
                                if is_goal:  # the handover wait; the union with the move's
                                    cnt += fn.hover_count(tq, there, g2, goal_wait, stamp)
                                c_new = ti.min(cn + cnt, _C_MAX)
                                f2 = g2 + hn
                                if f2 > deadline:
                                    pruned_deadline = 1
                                    continue
                                if f2 > ti.min(endurance, t0 + budget):
                                    pruned_endurance = 1
                                    continue
                                bucket = ti.min(c_new, BUCKETS - 1)
                                if dominated_f(mark, tslot, state, bucket, g2, gen, 1, tq, there,
                                               horizon) != 0:  # fmt: skip
                                    continue
                                if n_nodes >= cap:
                                    status = _FULL_NODES
                                    continue
                                if size >= hcap:
                                    status = _FULL_HEAP
                                    continue
                                if mark[state, 0] != gen:
                                    if n_slots >= scap:
                                        status = _FULL_SLOTS
                                        continue
                                    n_slots += 1
                                    slot_row_f(mark, tslot, state, gen, n_slots - 1)
                                row = slot_row_f(mark, tslot, state, gen, n_slots) + bucket
                                if g2 < tslot[row, _S_OPEN_G]:
                                    tslot[row, _S_OPEN_G] = g2
                                    tslot[row, _S_OPEN_U] = ti.math.nan  # free_until: when needed
                                node_i[n_nodes, 0] = tf
                                node_i[n_nodes, 1] = state
                                node_i[n_nodes, 2] = n
                                node_f[n_nodes, 0] = g2
                                node_f[n_nodes, 1] = xp
                                node_f[n_nodes, 2] = e_end
                                node_f[n_nodes, 3] = t0
                                seq += 1
                                fo = key_f(
                                    c_new, g2, hn, weight, blocks, n_blk, ti.cast(is_goal, ti.i32)
                                )
                                size = push_f(
                                    heap_i, heap_f, size, c_new * 2, fo[0], fo[1], seq, n_nodes
                                )
                                n_nodes += 1
                if tier == 0 and policy == 1 and mv[2] != mv[1]:
                    if size >= hcap:
                        status = _FULL_HEAP
                    elif status == _EXHAUSTED:
                        seq += 1
                        hc = heur_f(
                            cx, cy, cz, gx, gy, gz, kind, ca, cb, vs, speed, lm, floats, n_lm, ny,
                            nz,
                        )  # fmt: skip
                        tier1 = cn * 2 + 1
                        f1 = key_f(cn, g, hc, weight, blocks, n_blk, ti.cast(cf == goal_f, ti.i32))
                        size = push_f(heap_i, heap_f, size, tier1, f1[0], f1[1], seq, n)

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
            ints[_I_OUT + _O_CONFLICTS] = goal_c
            ints[_I_OUT + _O_STAMP] = stamp

    return _Kernels(
        search=compile_kernel(search, "kernel"),
        search_traffic=compile_kernel(search_traffic, "kernel"),
    )


_NO_LANDMARKS = np.zeros((1, 1), np.float64)
_NO_BLOCKS = np.zeros((1, 2), np.float64)
RAISED = 2.0**34
"""Tie values of raised states (:mod:`dtapp.sfipp_reference`) are ``RAISED - (h RAISED_H +
g)``: above every plain tie (``g``), larger for a smaller ``h``, then for an earlier ``g``
(resolved to about 4e-6 s)."""
RAISED_H = 2.0**18

_compiled_traffic = False
_compile_lock = threading.Lock()


@contextlib.contextmanager
def _light_optimization() -> Iterator[None]:
    """Compile the traffic kernel without Taichi's own "advanced" IR optimisations.

    Those passes (chiefly the control-flow store forwarding) grow superlinearly with the
    kernel: with every query inlined the traffic kernel takes about 90 s to compile with
    them, 4 s without; LLVM still optimises the result and the search is as fast (measured
    on the MCS traffic benchmark). The switch is Taichi's global compile config, so it is
    flipped only around the launches until the kernel exists (the offline cache keys on
    the config, so later processes load the same binary).
    """
    global _compiled_traffic
    if _compiled_traffic:
        yield
        return
    with _compile_lock:
        cfg = taichi().lang.impl.current_cfg()
        saved = cfg.advanced_optimization
        cfg.advanced_optimization = False
        try:
            yield
            _compiled_traffic = True
        finally:
            cfg.advanced_optimization = saved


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
        # traffic-only scratch, allocated by the first search with soft obstacles
        self._tslot = np.zeros((0, _SLOT_COLS), np.float64)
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

    @property
    def slot_capacity(self) -> int:
        """Current number of (state) label slots for searches with traffic (0 before one)."""
        return int(self._tslot.shape[0]) // BUCKETS

    def _alloc_slots(self, slots: int) -> None:
        if slots * BUCKETS > _INDEX_LIMIT:
            raise MemoryError(f"a search needs more than {_INDEX_LIMIT // BUCKETS} label slots")
        self._tslot = np.zeros((slots * BUCKETS, _SLOT_COLS), np.float64)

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
        goal_blocks: NDArray[np.float64] | None = None,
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
        :param goal_blocks: ``(m, 2)`` sorted disjoint open intervals of arrival times at
            which no conflict-free arrival is possible (:mod:`dtapp.goal_windows`); states
            without conflicts are ordered no earlier than the first instant outside them.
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
        floats[_F_WEIGHT] = heuristic_weight
        floats[_F_LATE] = late_reach
        floats[_F_VS] = self.voxel_size
        floats[_F_SPEED] = speed
        floats[_F_DMIN] = self.voxel_size / speed
        floats[_F_DEADLINE] = latest_arrival
        floats[_F_ENDURANCE] = latest_arrival_endurance
        floats[_F_BUDGET] = airborne_budget
        floats[_F_CA] = _OCTILE_A
        floats[_F_CB] = _OCTILE_B
        floats[_F_DUR : _F_DUR + 26] = durations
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
            ints[_I_NLM] = n_lm
            floats[_F_LM : _F_LM + n_lm] = goal_d
            floats[_F_LM_MARGIN] = landmark_margin
        busy = traffic is not None and traffic.n_seg > traffic.n_dead
        if busy:
            assert traffic is not None
            cell, bucket, mask, reach = traffic.params()
            ints[_I_SELF] = self_row
            ints[_I_NMARK] = len(traffic.mark)
            floats[_F_HORIZON] = max_traffic_wait
            floats[_F_GOAL_WAIT] = goal_wait
            floats[_F_RADIUS] = radius
            floats[_F_PR : _F_PR + 5] = (cell, bucket, float(mask), reach, traffic.safety_buffer)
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
            if busy:
                assert traffic is not None
                blocks = _NO_BLOCKS
                if goal_blocks is not None and len(goal_blocks):
                    blocks = np.ascontiguousarray(goal_blocks, np.float64).reshape(-1, 2)
                    ints[_I_NBLK] = len(blocks)
                return self._plan_traffic(ints, floats, lm, blocks, traffic, on_ground)
            search = _kernels().search
            while True:
                ints[_I_GEN] = self._next_generation()
                ints[_I_CAP] = self.capacity
                ints[_I_HCAP] = self.heap_capacity
                search(
                    self._free, self._offsets, self._starts, self._ends, lm, ints, floats,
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

    def _plan_traffic(
        self,
        ints: NDArray[np.int64],
        floats: NDArray[np.float64],
        lm: NDArray[np.float64],
        blocks: NDArray[np.float64],
        traffic: TrafficIndex,
        on_ground: bool,
    ) -> SearchOutcome:
        if self.slot_capacity == 0:
            self._alloc_slots(max(1, self.capacity // 16))
        search = _kernels().search_traffic
        seg_f, seg_i, ent, head, radius, mark = traffic.arrays()
        while True:
            ints[_I_GEN] = self._next_generation()
            ints[_I_CAP] = self.capacity
            ints[_I_HCAP] = self.heap_capacity
            ints[_I_SCAP] = self.slot_capacity
            # distinct-UAV stamps: above every mark left by earlier queries (the kernel
            # clears the marks and restarts when it reaches the i32 limit)
            ints[_I_STAMP] = int(mark.max())
            with _light_optimization():
                search(
                    self._free, self._offsets, self._starts, self._ends, lm, ints, floats,
                    self._mark, self._tslot, self._node_i, self._node_f,
                    self._heap_i, self._heap_f, self._path, seg_f, seg_i, ent, head, radius,
                    mark, blocks, self._win, self._exits,
                )  # fmt: skip
            status = int(ints[_I_OUT + _O_STATUS])
            if status == _FULL_NODES:
                self._alloc_nodes(2 * self.capacity)
            elif status == _FULL_HEAP:
                self._alloc_heap(2 * self.heap_capacity)
            elif status == _FULL_SLOTS:
                self._alloc_slots(2 * self.slot_capacity)
            else:
                return self._outcome(ints[_I_OUT : _I_OUT + 8], on_ground)

    def _outcome(self, out: NDArray[np.int64], on_ground: bool) -> SearchOutcome:
        expanded, generated = int(out[_O_EXPANDED]), int(out[_O_GENERATED])
        if int(out[_O_STATUS]) != _FOUND:
            status: SearchStatus = (
                "budget"
                if int(out[_O_STATUS]) == _BUDGET
                else "deadline"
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
        conflicts = int(out[_O_CONFLICTS])
        return SearchOutcome("found", cells, row_time, expanded, generated, conflicts)
