"""Fleet-wide separation check: a space-time hash grid broad phase and an exact CPA narrow phase.

Implements FORMATS.md rule 5 (Separation) with its tolerance: UAVs ``i != j`` conflict when,
at some time at which both are airborne (each on its half-open ``[t_0, t_L)``), their centres
are closer than ``r_i + r_j + safety_buffer - tol``. Motion is piecewise linear, so every pair
of time-overlapping segments is decided exactly by its closest point of approach (CPA). The
conflicting pairs are the edges of the paper's geometric collision graph (Section 4.5), from
which the LNS neighbourhoods pick agents to replan.

Broad phase: each segment's axis-aligned box, inflated by ``r + safety_buffer / 2``, covers
cells of a (time bucket, x, y) grid, hashed into a power-of-two table (counting sort by slot,
in kernels). Two segments that conflict share a cell, and are tested only in the first cell
they share (the elementwise max of their lowest cells), so each segment pair is tested once.
Narrow phase: one parallel kernel over entries appends violating segment pairs through an
atomic counter; numpy then keeps the earliest per UAV pair, sorted, so the output does not
depend on thread order. :func:`find_conflicts_reference` is the same arithmetic in numpy over
all time-overlapping segment pairs, for tests.
"""

import functools
import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.hashgrid import hash_funcs
from dtapp.kernels.runtime import (
    F64_1,
    F64_2,
    I32_1,
    I32_2,
    I64_1,
    Template,
    compile_kernel,
    taichi,
)

# Extra inflation of the broad-phase boxes, so rounding in the cell arithmetic cannot drop a
# pair whose distance is just under the threshold.
_PAD = 1e-6
_PAIR_CHUNK = 1 << 18  # candidate segment pairs per numpy batch in the reference


@dataclass(frozen=True, eq=False)
class Segments:
    """Straight constant-velocity space-time segments of many UAVs (structure of arrays).

    Segment ``k`` belongs to the UAV at fleet row ``uav[k]`` and moves from ``p0[k]`` at
    ``t0[k]`` to ``p1[k]`` at ``t1[k]``; callers guarantee ``t1 > t0``. The order of the
    segments is free.
    """

    uav: NDArray[np.int32]
    t0: NDArray[np.float64]
    t1: NDArray[np.float64]
    p0: NDArray[np.float64]
    p1: NDArray[np.float64]

    def __post_init__(self) -> None:
        for name, dtype in (
            ("uav", np.int32),
            ("t0", np.float64),
            ("t1", np.float64),
            ("p0", np.float64),
            ("p1", np.float64),
        ):
            object.__setattr__(self, name, np.ascontiguousarray(getattr(self, name), dtype))
        n = self.uav.shape[0]
        if self.t0.shape != (n,) or self.t1.shape != (n,):
            raise ValueError(f"segments: t0 and t1 must have shape ({n},)")
        if self.p0.shape != (n, 3) or self.p1.shape != (n, 3):
            raise ValueError(f"segments: p0 and p1 must have shape ({n}, 3)")

    @staticmethod
    def empty() -> "Segments":
        return Segments(
            uav=np.zeros(0, np.int32),
            t0=np.zeros(0),
            t1=np.zeros(0),
            p0=np.zeros((0, 3)),
            p1=np.zeros((0, 3)),
        )

    def __len__(self) -> int:
        return int(self.uav.shape[0])

    def velocity(self, idx: NDArray[np.int64] | None = None) -> NDArray[np.float64]:
        """Velocities (m/s) of all segments or of segments ``idx``, ``(k, 3)``.

        The kernels compute the same ``(p1 - p0) / (t1 - t0)`` per component, bit for bit.
        """
        if idx is None:
            return (self.p1 - self.p0) / (self.t1 - self.t0)[:, None]
        return (self.p1[idx] - self.p0[idx]) / (self.t1[idx] - self.t0[idx])[:, None]


@dataclass(frozen=True, eq=False)
class ConflictPairs:
    """UAV pairs that violate separation, each with its first violation time and positions.

    From :meth:`ConflictIndex.pairs`: ``a < b``, unique, sorted by ``(a, b)``. From
    :meth:`ConflictIndex.query`: ``a`` is the query's ``exclude`` row for every pair (the
    query path's own UAV, ``-1`` if none was given), ``b`` the indexed UAV, sorted by ``b``.
    """

    a: NDArray[np.int32]
    b: NDArray[np.int32]
    time: NDArray[np.float64]
    pos_a: NDArray[np.float64]
    pos_b: NDArray[np.float64]

    @staticmethod
    def empty() -> "ConflictPairs":
        return ConflictPairs(
            a=np.zeros(0, np.int32),
            b=np.zeros(0, np.int32),
            time=np.zeros(0),
            pos_a=np.zeros((0, 3)),
            pos_b=np.zeros((0, 3)),
        )

    def __len__(self) -> int:
        return int(self.a.shape[0])


# --------------------------------------------------------------------------------------------
# NumPy: the exact CPA test, the reduction to UAV pairs, the reference
# --------------------------------------------------------------------------------------------


def _cpa(
    t0s: NDArray[np.float64],
    t1s: NDArray[np.float64],
    p0s: NDArray[np.float64],
    vs: NDArray[np.float64],
    t0u: NDArray[np.float64],
    t1u: NDArray[np.float64],
    p0u: NDArray[np.float64],
    vu: NDArray[np.float64],
    rt: NDArray[np.float64],
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Whether each segment pair violates the threshold ``rt``, and its entry time.

    Operation for operation the same as the kernels' ``cpa`` (grazing contacts must agree).
    """
    lo = np.maximum(t0s, t0u)
    hi = np.minimum(t1s, t1u)
    d0 = (p0s + vs * (lo - t0s)[:, None]) - (p0u + vu * (lo - t0u)[:, None])
    dv = vs - vu
    a = dv[:, 0] * dv[:, 0] + dv[:, 1] * dv[:, 1] + dv[:, 2] * dv[:, 2]
    bh = d0[:, 0] * dv[:, 0] + d0[:, 1] * dv[:, 1] + d0[:, 2] * dv[:, 2]
    c0 = d0[:, 0] * d0[:, 0] + d0[:, 1] * d0[:, 1] + d0[:, 2] * d0[:, 2]
    rt2 = rt * rt
    w = hi - lo
    with np.errstate(divide="ignore", invalid="ignore"):
        ss = np.where(a != 0.0, np.minimum(np.maximum(-bh / a, 0.0), w), 0.0)
        e = d0 + dv * ss[:, None]
        dmin2 = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2]
        hit = (hi > lo) & (rt > 0.0) & (dmin2 < rt2)
        b = 2.0 * bh
        c = c0 - rt2
        disc = np.maximum(b * b - 4.0 * a * c, 0.0)
        root = (-b - np.sqrt(disc)) / (2.0 * a)
    se = np.where(c0 < rt2, 0.0, np.minimum(np.maximum(root, 0.0), ss))
    return hit, lo + se


def _positions(
    seg: Segments, idx: NDArray[np.int64], t: NDArray[np.float64]
) -> NDArray[np.float64]:
    return seg.p0[idx] + seg.velocity(idx) * (t - seg.t0[idx])[:, None]


def _reduce_pairs(
    seg: Segments,
    s: NDArray[np.int64],
    u: NDArray[np.int64],
    t: NDArray[np.float64],
) -> ConflictPairs:
    """Earliest violation per UAV pair from violating segment pairs ``(s[k], u[k])`` at ``t[k]``.

    Ties in time are broken by segment index, so the result is a function of the set of pairs.
    """
    if s.shape[0] == 0:
        return ConflictPairs.empty()
    us, uu = seg.uav[s], seg.uav[u]
    swap = us > uu
    sa, sb = np.where(swap, u, s), np.where(swap, s, u)
    a, b = np.minimum(us, uu), np.maximum(us, uu)
    order = np.lexsort((sb, sa, t, b, a))
    a, b, sa, sb, t = a[order], b[order], sa[order], sb[order], t[order]
    first = np.ones(a.shape[0], bool)
    first[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1])
    time = t[first]
    return ConflictPairs(
        a=a[first].astype(np.int32),
        b=b[first].astype(np.int32),
        time=time,
        pos_a=_positions(seg, sa[first], time),
        pos_b=_positions(seg, sb[first], time),
    )


def _check_radius(segments: Segments, radius: NDArray[np.float64]) -> NDArray[np.float64]:
    r = np.ascontiguousarray(radius, np.float64)
    if r.ndim != 1:
        raise ValueError("radius must be one-dimensional (one radius per fleet row)")
    if len(segments) and (int(segments.uav.min()) < 0 or int(segments.uav.max()) >= r.shape[0]):
        raise ValueError(f"segments.uav must lie in [0, {r.shape[0]}) (the rows of radius)")
    return r


def find_conflicts_reference(
    segments: Segments, radius: NDArray[np.float64], safety_buffer: float, tol: float = 1e-6
) -> ConflictPairs:
    """Every conflicting UAV pair, by brute force over all time-overlapping segment pairs."""
    r = _check_radius(segments, radius)
    n = len(segments)
    if n < 2:
        return ConflictPairs.empty()
    v = segments.velocity()
    order = np.argsort(segments.t0, kind="stable")
    t0_sorted = segments.t0[order]
    # In t0 order, segment j > i overlaps segment i in time iff t0_j < t1_i.
    ends = np.searchsorted(t0_sorted, segments.t1[order], side="left")
    counts = ends - np.arange(n) - 1
    csum = np.cumsum(counts)
    cuts = np.unique(np.searchsorted(csum, np.arange(0, int(csum[-1]), _PAIR_CHUNK), "right"))
    bounds = [*cuts.tolist(), n]
    found_s, found_u, found_t = [], [], []
    for i0, i1 in itertools.pairwise(bounds):
        cnt = counts[i0:i1]
        total = int(cnt.sum())
        if total == 0:
            continue
        ii = np.repeat(np.arange(i0, i1), cnt)
        starts = np.cumsum(cnt) - cnt
        jj = ii + 1 + (np.arange(total) - np.repeat(starts, cnt))
        s, u = order[ii], order[jj]
        keep = segments.uav[s] != segments.uav[u]
        s, u = s[keep], u[keep]
        rt = (r[segments.uav[s]] + r[segments.uav[u]] + safety_buffer) - tol
        hit, when = _cpa(
            segments.t0[s],
            segments.t1[s],
            segments.p0[s],
            v[s],
            segments.t0[u],
            segments.t1[u],
            segments.p0[u],
            v[u],
            rt,
        )
        found_s.append(s[hit])
        found_u.append(u[hit])
        found_t.append(when[hit])
    if not found_s:
        return ConflictPairs.empty()
    return _reduce_pairs(
        segments, np.concatenate(found_s), np.concatenate(found_u), np.concatenate(found_t)
    )


# --------------------------------------------------------------------------------------------
# Taichi kernels
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Kernels:
    cells: Any
    count_slots: Any
    scatter: Any
    narrow: Any


@functools.cache
def _kernels() -> _Kernels:
    ti = taichi()
    hf = hash_funcs()
    slot_f = hf.slot_of
    cell_f = hf.cell_of

    def cpa(
        t0s: float, t1s: float, p0s: Any, p1s: Any, t0u: float, t1u: float, p0u: Any, p1u: Any,
        rt: float,
    ) -> Any:  # fmt: skip
        # Returns (hit, entry time). Operation order mirrors the numpy _cpa exactly.
        hit = 0.0
        when = 0.0
        lo = ti.max(t0s, t0u)
        hi = ti.min(t1s, t1u)
        if hi > lo and rt > 0.0:
            vs = (p1s - p0s) / (t1s - t0s)
            vu = (p1u - p0u) / (t1u - t0u)
            d0 = (p0s + vs * (lo - t0s)) - (p0u + vu * (lo - t0u))
            dv = vs - vu
            a = dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]
            bh = d0[0] * dv[0] + d0[1] * dv[1] + d0[2] * dv[2]
            c0 = d0[0] * d0[0] + d0[1] * d0[1] + d0[2] * d0[2]
            rt2 = rt * rt
            ss = 0.0
            if a != 0.0:
                ss = ti.min(ti.max(-bh / a, 0.0), hi - lo)
            e = d0 + dv * ss
            dmin2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2]
            if dmin2 < rt2:
                hit = 1.0
                se = 0.0
                if not (c0 < rt2):
                    b = 2.0 * bh
                    c = c0 - rt2
                    disc = ti.max(b * b - 4.0 * a * c, 0.0)
                    se = ti.min(ti.max((-b - ti.sqrt(disc)) / (2.0 * a), 0.0), ss)
                when = lo + se
        return ti.Vector([hit, when])

    cpa_f = compile_kernel(cpa, "func")

    def cells(
        uav: I32_1,
        t0: F64_1,
        t1: F64_1,
        p0: F64_2,
        p1: F64_2,
        radius: F64_1,
        half_buffer: float,
        origin: F64_1,
        scale: F64_1,
        lo: I32_2,
        hi: I32_2,
        total: I64_1,
        n: int,
    ) -> None:
        # Lowest and highest (time bucket, cx, cy) cell of each inflated box, and their count.
        for s in range(n):
            e = radius[uav[s]] + half_buffer
            lo[s, 0] = cell_f(t0[s], origin[0], scale[0])
            hi[s, 0] = cell_f(t1[s], origin[0], scale[0])
            for d in ti.static(range(2)):
                lo[s, d + 1] = cell_f(ti.min(p0[s, d], p1[s, d]) - e, origin[d + 1], scale[d + 1])
                hi[s, d + 1] = cell_f(ti.max(p0[s, d], p1[s, d]) + e, origin[d + 1], scale[d + 1])
            count = ti.cast(1, ti.i64)
            for d in ti.static(range(3)):
                count *= ti.cast(hi[s, d], ti.i64) - ti.cast(lo[s, d], ti.i64) + 1
            total[0] += count

    def count_slots(lo: I32_2, hi: I32_2, slots: I32_1, mask: int, n: int) -> None:
        for s in range(n):
            for tb in range(lo[s, 0], hi[s, 0] + 1):
                for cx in range(lo[s, 1], hi[s, 1] + 1):
                    for cy in range(lo[s, 2], hi[s, 2] + 1):
                        ti.atomic_add(slots[slot_f(tb, cx, cy, mask)], 1)

    def scatter(lo: I32_2, hi: I32_2, slots: I32_1, entries: I32_2, mask: int, n: int) -> None:
        # slots holds each slot's end on entry and its start on exit.
        for s in range(n):
            for tb in range(lo[s, 0], hi[s, 0] + 1):
                for cx in range(lo[s, 1], hi[s, 1] + 1):
                    for cy in range(lo[s, 2], hi[s, 2] + 1):
                        k = ti.atomic_sub(slots[slot_f(tb, cx, cy, mask)], 1) - 1
                        entries[k, 0] = s
                        entries[k, 1] = tb
                        entries[k, 2] = cx
                        entries[k, 3] = cy

    def narrow(
        q_lo: I32_2, q_hi: I32_2, q_t0: F64_1, q_t1: F64_1, q_p0: F64_2, q_p1: F64_2,
        q_radius: float, exclude: int, n: int, entries: I32_2, slots: I32_1, lo: I32_2,
        uav: I32_1, t0: F64_1, t1: F64_1, p0: F64_2, p1: F64_2, radius: F64_1, active: I32_1,
        buffer: float, tol: float, mask: int, out_seg: I32_2, out_t: F64_1, counter: I32_1,
        cap: int, pairs: Template,
    ) -> None:  # fmt: skip
        # pairs: each of the n entries' segment against the later entries of its slot, each
        # segment pair once, in the first cell the two share (q_* are the indexed segments
        # themselves, q_hi and q_radius unused). Else the n query segments q_* (cells
        # q_lo..q_hi, radius q_radius) against the entries of the cells they cover,
        # skipping UAV exclude.
        for i in range(n):
            me = i  # the tested segment's row in q_*: entry i's (pairs) or query segment i
            skip_uav = exclude
            live = 1
            if ti.static(pairs):
                me = entries[i, 0]
                skip_uav = uav[me]
                live = active[skip_uav]
            if live != 0:
                lo0, lo1, lo2, hi0, hi1, hi2 = 0, 0, 0, 0, 0, 0  # the cells it is tested in
                if ti.static(pairs):
                    lo0, lo1, lo2 = entries[i, 1], entries[i, 2], entries[i, 3]
                    hi0, hi1, hi2 = lo0, lo1, lo2
                else:
                    lo0, lo1, lo2 = q_lo[i, 0], q_lo[i, 1], q_lo[i, 2]
                    hi0, hi1, hi2 = q_hi[i, 0], q_hi[i, 1], q_hi[i, 2]
                p0s = ti.Vector([q_p0[me, 0], q_p0[me, 1], q_p0[me, 2]])
                p1s = ti.Vector([q_p1[me, 0], q_p1[me, 1], q_p1[me, 2]])
                for tb in range(lo0, hi0 + 1):
                    for cx in range(lo1, hi1 + 1):
                        for cy in range(lo2, hi2 + 1):
                            h = slot_f(tb, cx, cy, mask)
                            j0 = slots[h]
                            if ti.static(pairs):
                                j0 = i + 1  # each pair once: only the later entries
                            for j in range(j0, slots[h + 1]):
                                u = entries[j, 0]
                                uu = uav[u]
                                # the same cell (not a hash collision), another active UAV,
                                # and the first cell the two share
                                if (
                                    entries[j, 1] == tb
                                    and entries[j, 2] == cx
                                    and entries[j, 3] == cy
                                    and uu != skip_uav
                                    and active[uu] != 0
                                    and ti.max(q_lo[me, 0], lo[u, 0]) == tb
                                    and ti.max(q_lo[me, 1], lo[u, 1]) == cx
                                    and ti.max(q_lo[me, 2], lo[u, 2]) == cy
                                ):
                                    r_me = q_radius
                                    if ti.static(pairs):
                                        r_me = radius[skip_uav]
                                    rt = r_me + radius[uu] + buffer - tol
                                    p0u = ti.Vector([p0[u, 0], p0[u, 1], p0[u, 2]])
                                    p1u = ti.Vector([p1[u, 0], p1[u, 1], p1[u, 2]])
                                    res = cpa_f(q_t0[me], q_t1[me], p0s, p1s, t0[u], t1[u], p0u,
                                                p1u, rt)  # fmt: skip
                                    if res[0] != 0.0:
                                        k = ti.atomic_add(counter[0], 1)
                                        if k < cap:
                                            out_seg[k, 0] = me
                                            out_seg[k, 1] = u
                                            out_t[k] = res[1]

    return _Kernels(
        cells=compile_kernel(cells, "kernel"),
        count_slots=compile_kernel(count_slots, "kernel"),
        scatter=compile_kernel(scatter, "kernel"),
        narrow=compile_kernel(narrow, "kernel"),
    )


# --------------------------------------------------------------------------------------------
# The index
# --------------------------------------------------------------------------------------------


class ConflictIndex:
    """Space-time hash grid over a fleet's segments, for fleet-wide and one-path checks.

    ``radius[row]`` is the radius of the UAV at fleet row ``row``. ``cell_size`` (metres, the
    x/y cell edge) and ``time_bucket`` (seconds) default to values derived from the data: the
    widest inflated box of a move (largest radius, longest horizontal step) and twice the
    median segment duration. If the boxes would cover more than ``max_entries`` cells in all,
    the grid is coarsened. None of these change results, only speed and memory.
    """

    def __init__(
        self,
        segments: Segments,
        radius: NDArray[np.float64],
        safety_buffer: float,
        tol: float = 1e-6,
        *,
        cell_size: float | None = None,
        time_bucket: float | None = None,
        max_entries: int | None = None,
    ) -> None:
        self.segments = segments
        self.radius = _check_radius(segments, radius)
        self.safety_buffer = float(safety_buffer)
        self.tol = float(tol)
        self._half_buffer = self.safety_buffer / 2.0 + _PAD
        self._active = np.ones(self.radius.shape[0], np.int32)
        self._pairs: ConflictPairs | None = None
        n = len(segments)
        self._cap = max(1024, n // 4)
        self._out_seg = np.zeros((0, 2), np.int32)
        self._out_t = np.zeros(0)
        self._counter = np.zeros(1, np.int32)
        self._origin = np.zeros(3)
        self._scale = np.ones(3)
        self._lo = np.zeros((0, 3), np.int32)
        self._entries = np.zeros((0, 4), np.int32)
        self._slots = np.zeros(2, np.int32)
        self._mask = 0
        if n == 0:
            return
        if not all(
            np.isfinite(a).all() for a in (segments.t0, segments.t1, segments.p0, segments.p1)
        ):
            raise ValueError("segments: times and positions must be finite")

        if cell_size is None:
            extent = float(np.abs(segments.p1[:, :2] - segments.p0[:, :2]).max())
            cell_size = 2.0 * (float(self.radius[segments.uav].max()) + self._half_buffer) + extent
        if time_bucket is None:
            time_bucket = 2.0 * float(np.median(segments.t1 - segments.t0))
        if not (cell_size > 0 and time_bucket > 0):
            raise ValueError("cell_size and time_bucket must be > 0")
        # Any origin works (cells may be negative); this one keeps the cell numbers small.
        self._origin = np.array(
            [segments.t0.min(), segments.p0[:, 0].min(), segments.p0[:, 1].min()]
        )
        self._scale = np.array([time_bucket, cell_size, cell_size])
        limit = max(1 << 22, 32 * n) if max_entries is None else max_entries
        while True:
            lo, hi, total = self._cells(segments, self.radius)
            if total <= limit or total == n:  # n: one cell per segment, as coarse as it gets
                break
            # Coarsen whichever dimension contributes more cells per segment.
            span = (hi - lo + 1).astype(np.float64).mean(axis=0)
            if span[0] >= span[1] * span[2]:
                self._scale[0] *= 2.0
            else:
                self._scale[1:] *= 2.0
        if total >= 1 << 31:
            raise ValueError(f"conflict grid: {total} cell entries exceed the int32 index range")
        table = 1 << max(10, (total - 1).bit_length())
        self._mask = table - 1
        k = _kernels()
        # Counting sort of the entries by hash slot: count, prefix-sum, scatter.
        slots = np.zeros(table + 1, np.int32)
        k.count_slots(lo, hi, slots, self._mask, n)
        np.cumsum(slots, out=slots)
        entries = np.empty((total, 4), np.int32)
        k.scatter(lo, hi, slots, entries, self._mask, n)
        self._lo = lo
        self._entries = entries
        self._slots = slots

    @property
    def cell_size(self) -> float:
        """Edge of the x/y cells of the hash grid, metres."""
        return float(self._scale[1])

    @property
    def time_bucket(self) -> float:
        """Width of the time buckets of the hash grid, seconds."""
        return float(self._scale[0])

    @property
    def entries(self) -> int:
        """Number of (segment, cell) entries in the hash grid."""
        return int(self._entries.shape[0])

    def _cells(
        self, seg: Segments, radius: NDArray[np.float64]
    ) -> tuple[NDArray[np.int32], NDArray[np.int32], int]:
        n = len(seg)
        lo = np.empty((n, 3), np.int32)
        hi = np.empty((n, 3), np.int32)
        total = np.zeros(1, np.int64)
        _kernels().cells(
            seg.uav,
            seg.t0,
            seg.t1,
            seg.p0,
            seg.p1,
            radius,
            self._half_buffer,
            self._origin,
            self._scale,
            lo,
            hi,
            total,
            n,
        )
        return lo, hi, int(total[0])

    def _run(
        self, query: Segments | None = None, radius: float = 0.0, exclude: int = -1
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], Any]:
        """The narrow phase, over the indexed fleet's own pairs (no ``query``) or the
        ``query`` path's segments against it, the output grown until every violation fits:
        the violating (own or query, indexed) segment pairs and their entry times."""
        seg = self.segments
        pairs = query is None
        if query is None:
            q, q_lo, q_hi, n = seg, self._lo, self._lo, self.entries
        else:
            q, n = query, len(query)
            q_lo, q_hi, _ = self._cells(query, np.array([float(radius)]))
        narrow = _kernels().narrow
        while True:
            if self._out_t.shape[0] < self._cap:
                self._out_seg = np.zeros((self._cap, 2), np.int32)
                self._out_t = np.zeros(self._cap)
            self._counter[0] = 0
            narrow(
                q_lo, q_hi, q.t0, q.t1, q.p0, q.p1, float(radius), int(exclude), n,
                self._entries, self._slots, self._lo, seg.uav, seg.t0, seg.t1, seg.p0, seg.p1,
                self.radius, self._active, self.safety_buffer, self.tol, self._mask,
                self._out_seg, self._out_t, self._counter, self._cap, pairs,
            )  # fmt: skip
            found = int(self._counter[0])
            if found <= self._cap:
                break
            self._cap = found + found // 4
        out = self._out_seg[:found].astype(np.int64)
        return out[:, 0], out[:, 1], self._out_t[:found].copy()

    def pairs(self) -> ConflictPairs:
        """Every conflicting pair of active UAVs in the indexed fleet."""
        if self._pairs is not None:
            return self._pairs
        if self.entries == 0:
            self._pairs = ConflictPairs.empty()
            return self._pairs
        s, u, t = self._run()
        self._pairs = _reduce_pairs(self.segments, s, u, t)
        return self._pairs

    def query(self, path: Segments, radius: float, exclude: int = -1) -> ConflictPairs:
        """Indexed UAVs that the one path ``path`` (of radius ``radius``) conflicts with.

        ``path.uav`` is ignored. Segments of UAV ``exclude`` (usually the path's own UAV,
        whose indexed path it replaces) and of inactive UAVs are ignored. The result has
        ``a == exclude`` for every pair and ``b`` the other UAV, sorted by ``b``; ``pos_a`` is
        the path's position at ``time``, ``pos_b`` the other UAV's.
        """
        if len(path) == 0 or self.entries == 0:
            return ConflictPairs.empty()
        own = Segments(np.zeros(len(path), np.int32), path.t0, path.t1, path.p0, path.p1)
        seg = self.segments
        q, u, t = self._run(own, radius, exclude)
        if q.shape[0] == 0:
            return ConflictPairs.empty()
        other = seg.uav[u]
        order = np.lexsort((u, q, t, other))
        q, u, t, other = q[order], u[order], t[order], other[order]
        first = np.ones(other.shape[0], bool)
        first[1:] = other[1:] != other[:-1]
        time = t[first]
        return ConflictPairs(
            a=np.full(time.shape[0], exclude, np.int32),
            b=other[first].astype(np.int32),
            time=time,
            pos_a=_positions(own, q[first], time),
            pos_b=_positions(seg, u[first], time),
        )

    def set_active(self, uav: int, active: bool) -> None:
        """Drop (``False``) or restore a UAV from :meth:`pairs` and :meth:`query` results."""
        if not 0 <= uav < self._active.shape[0]:
            raise IndexError(f"uav row {uav} outside [0, {self._active.shape[0]})")
        flag = 1 if active else 0
        if self._active[uav] != flag:
            self._active[uav] = flag
            self._pairs = None


def find_conflicts(
    segments: Segments, radius: NDArray[np.float64], safety_buffer: float, tol: float = 1e-6
) -> ConflictPairs:
    """Every conflicting UAV pair of a fleet (FORMATS.md rule 5), with its first violation."""
    return ConflictIndex(segments, radius, safety_buffer, tol).pairs()
