"""Soft obstacles on the compiled side: the other UAVs' segments in a space-time hash grid
that the search kernel queries directly (the paper's Sec. 4.1 soft constraints ``O_s``).

The store is a segment pool plus hash-grid entry lists (time bucket x horizontal cell), so
one UAV's path is inserted or removed in place: insertion appends its segments and links one
entry per covered cell at the head of that cell's list; removal marks its segments dead
(queries skip them) and the pool is compacted only when the dead outnumber the living. The
queries are :mod:`dtapp.kernels.traffic_queries`' (over the geometry of
:mod:`dtapp.kernels.traffic_geometry`), Taichi functions for use inside other kernels;
:class:`TrafficIndex` owns the arrays and passes them as kernel arguments.
"""

import functools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.conflicts import Segments
from dtapp.kernels.hashgrid import CELL_LIMIT, hash_funcs
from dtapp.kernels.runtime import F64_1, F64_2, I32_1, I32_2, compile_kernel, taichi
from dtapp.kernels.traffic_geometry import probe_geometry
from dtapp.kernels.traffic_queries import (
    ALIVE_HARD,
    EXITS,
    LATE_MARGIN,
    WINDOWS,
    Gathered,
    Query,
    probe_queries,
    query_funcs,
)

__all__ = [
    "ENT_I",
    "EXITS",
    "LATE_MARGIN",
    "SEG_F",
    "SEG_I",
    "WINDOWS",
    "TrafficGrid",
    "TrafficIndex",
    "late_entry_reach",
    "probe_geometry",
    "probe_queries",
]

# segment pool columns (f64): t0, t1, p0 x y z, u x y z (velocity)
SEG_F = 8
# segment pool columns (i32): uav, alive (0 dead, 1 soft, ALIVE_HARD hard), first cell listed
# (time bucket, cell x, cell y)
SEG_I = 5
# entry columns (i32): segment, next entry, time bucket, cell x, cell y
ENT_I = 5


def late_entry_reach(radius: float, largest_radius: float, safety_buffer: float) -> float:
    """Metres from the goal within which a move's late entry is tried: twice the largest
    separation from anyone. A neighbour handing over within its separation of the goal
    blocks the voxels within its separation of its own delivery, and no farther."""
    return 2.0 * (radius + largest_radius + safety_buffer)


@dataclass(frozen=True)
class TrafficGrid:
    """Hash grid parameters: cell edge (m), time bucket (s), slot mask."""

    cell: float
    bucket: float
    mask: int


class TrafficIndex:
    """Other UAVs' segments, for the compiled search; see the module docstring.

    The default grid (4 m cells, 2 s buckets, 2**18 slots) was the fastest of those tried on
    MCS-1000 traffic (a query box is about 2 x the reach wide, 4-5 m at MCS radii): 8 m /
    4 s cells cost 1.35x more per expansion, 16 m / 8 s 3x, 2 m / 0.5 s 4x.
    """

    def __init__(
        self,
        radius: NDArray[np.float64],
        safety_buffer: float,
        *,
        cell: float = 4.0,
        bucket: float = 2.0,
        slots: int = 1 << 18,
    ) -> None:
        if slots & (slots - 1):
            raise ValueError(f"slots must be a power of two, got {slots}")
        self.radius = np.ascontiguousarray(radius, np.float64)
        self.safety_buffer = float(safety_buffer)
        self.grid = TrafficGrid(float(cell), float(bucket), slots - 1)
        self.seg_f = np.zeros((256, SEG_F), np.float64)
        self.seg_i = np.zeros((256, SEG_I), np.int32)
        self.seg_p1 = np.zeros((256, 3), np.float64)
        """Each segment's end as inserted (``seg_f`` holds its velocity instead)."""
        self.ent = np.zeros((1024, ENT_I), np.int32)
        self.head = np.full(slots, -1, np.int32)
        self.mark = np.zeros(max(1, len(self.radius)), np.int32)
        self.n_seg = 0
        self.n_ent = 0
        self.n_dead = 0
        self._rows: dict[int, tuple[int, int]] = {}
        self._paths: dict[int, Segments] = {}
        """Each row's segments as inserted (compaction re-inserts them bit for bit)."""
        self._hard: set[int] = set()
        self._buckets = (0, -1)
        """First and last time bucket any segment inserted since the last compaction lists."""
        self._found = np.zeros(1024, np.int32)

    def resize_rows(self, radius: NDArray[np.float64]) -> None:
        """Take ``radius`` as the rows' radii from now on: at least as many rows as before,
        the first ones as they were (a fleet table that grew). The segments stay where they
        are; only the per-row arrays grow."""
        if len(radius) < len(self.radius):
            raise ValueError(f"resize_rows: {len(radius)} rows, fewer than {len(self.radius)}")
        self.radius = np.ascontiguousarray(radius, np.float64)
        mark = np.zeros(max(1, len(self.radius)), np.int32)
        mark[: len(self.mark)] = self.mark
        self.mark = mark

    @property
    def max_radius(self) -> float:
        return float(self.radius.max()) if len(self.radius) else 0.0

    def rows(self) -> set[int]:
        return set(self._rows)

    def hard_rows(self) -> set[int]:
        """The rows inserted hard (see :meth:`insert`)."""
        return set(self._hard)

    def insert(self, row: int, segments: Segments, hard: bool = False) -> None:
        """Add UAV ``row``'s path, replacing any path it had.

        A ``hard`` row is an obstacle, not a soft one: a search never takes a move or a
        handover that meets it (the approved flights of a controller); the other rows'
        meetings count as conflicts."""
        self.remove(row)
        n = len(segments)
        if n == 0:
            return
        lo, hi = self._cell_ranges(segments)
        counts = np.prod(hi - lo + 1, axis=1)
        self._reserve(self.n_seg + n, self.n_ent + int(counts.sum()))
        start = self.n_seg
        span = segments.t1 - segments.t0
        block = self.seg_f[start : start + n]
        block[:, 0], block[:, 1] = segments.t0, segments.t1
        block[:, 2:5] = segments.p0
        block[:, 5:8] = (segments.p1 - segments.p0) / span[:, None]
        self.seg_i[start : start + n, 0] = row
        self.seg_i[start : start + n, 1] = ALIVE_HARD if hard else 1
        if hard:
            self._hard.add(row)
        lo32, hi32 = lo.astype(np.int32), hi.astype(np.int32)
        self.seg_i[start : start + n, 2:5] = lo32
        self.seg_p1[start : start + n] = segments.p1
        self.n_seg += n
        self._rows[row] = (start, n)
        self._paths[row] = segments
        first, last = int(lo[:, 0].min()), int(hi[:, 0].max())
        if self._buckets[0] > self._buckets[1]:
            self._buckets = (first, last)
        else:
            self._buckets = (min(first, self._buckets[0]), max(last, self._buckets[1]))
        self.n_ent = int(
            _kernels().link(lo32, hi32, self.ent, self.head, start, n, self.n_ent, self.grid.mask)
        )

    def remove(self, row: int) -> None:
        """Drop UAV ``row``'s path, if any (its segments are marked dead)."""
        span = self._rows.pop(row, None)
        if span is None:
            return
        del self._paths[row]
        self._hard.discard(row)
        start, n = span
        self.seg_i[start : start + n, 1] = 0
        self.n_dead += n
        if self.n_dead > self.n_seg - self.n_dead:
            self._compact()

    def set_hard(self, row: int, hard: bool = True) -> None:
        """Make UAV ``row``'s path hard (or soft again) in place (see :meth:`insert`)."""
        span = self._rows.get(row)
        if span is None:
            raise KeyError(f"row {row} has no path in the index")
        start, n = span
        self.seg_i[start : start + n, 1] = ALIVE_HARD if hard else 1
        if hard:
            self._hard.add(row)
        else:
            self._hard.discard(row)

    def _cell_ranges(self, segments: Segments) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        g = self.grid
        lo = np.stack(
            [
                np.floor(segments.t0 / g.bucket),
                np.floor(np.minimum(segments.p0[:, 0], segments.p1[:, 0]) / g.cell),
                np.floor(np.minimum(segments.p0[:, 1], segments.p1[:, 1]) / g.cell),
            ],
            axis=1,
        )
        hi = np.stack(
            [
                np.floor(segments.t1 / g.bucket),
                np.floor(np.maximum(segments.p0[:, 0], segments.p1[:, 0]) / g.cell),
                np.floor(np.maximum(segments.p0[:, 1], segments.p1[:, 1]) / g.cell),
            ],
            axis=1,
        )
        lo = np.clip(lo, -CELL_LIMIT, CELL_LIMIT).astype(np.int64)
        hi = np.clip(hi, -CELL_LIMIT, CELL_LIMIT).astype(np.int64)
        return lo, hi

    def _reserve(self, n_seg: int, n_ent: int) -> None:
        if n_seg > len(self.seg_f):
            size = max(n_seg, 2 * len(self.seg_f))
            self.seg_f = _grown(self.seg_f, size)
            self.seg_i = _grown(self.seg_i, size)
            self.seg_p1 = _grown(self.seg_p1, size)
        if n_ent > len(self.ent):
            self.ent = _grown(self.ent, max(n_ent, 2 * len(self.ent)))

    def _compact(self) -> None:
        """Rebuild pool and lists from the living segments (amortised over removals)."""
        living = [(row, self._segments_of(row)) for row in sorted(self._rows)]
        hard = self._hard
        self.n_seg = self.n_ent = self.n_dead = 0
        self.head.fill(-1)
        self._rows, self._hard = {}, set()
        self._buckets = (0, -1)
        for row, segments in living:
            self.insert(row, segments, row in hard)

    def _segments_of(self, row: int) -> Segments:
        return self._paths[row]

    def segments(self) -> Segments:
        """Every living segment, rows ascending, each row's as inserted."""
        rows = sorted(self._paths)
        parts = [self._paths[r] for r in rows]
        if not parts:
            empty = np.zeros(0)
            return Segments(np.zeros(0, np.int32), empty, empty, np.zeros((0, 3)), np.zeros((0, 3)))
        return Segments(
            uav=np.concatenate(
                [np.full(len(p), r, np.int32) for r, p in zip(rows, parts, strict=True)]
            ),
            t0=np.concatenate([p.t0 for p in parts]),
            t1=np.concatenate([p.t1 for p in parts]),
            p0=np.concatenate([p.p0 for p in parts]),
            p1=np.concatenate([p.p1 for p in parts]),
        )

    def near(
        self,
        point: NDArray[np.float64],
        reach: float,
        after: float = -math.inf,
        before: float = math.inf,
    ) -> Segments:
        """The living segments whose horizontal box comes within ``reach`` of ``point``
        (metres) at any time, which end at or after ``after`` and begin at or before
        ``before`` (s), as inserted, in pool order: those listed in the grid cells that
        ``point``'s square of half-side ``reach`` covers, over every time bucket in use from
        ``after``'s to ``before``'s (so possibly a few more that end before ``after``: a
        segment is listed in every bucket its span covers, so none that ends later is
        missed), less those that begin after ``before``."""
        g = self.grid
        x, y = float(point[0]), float(point[1])
        cells = np.clip(
            np.floor(np.array([x - reach, y - reach, x + reach, y + reach]) / g.cell),
            -CELL_LIMIT,
            CELL_LIMIT,
        ).astype(np.int64)
        first, last = self._buckets
        if math.isfinite(after):
            first = max(first, int(np.clip(math.floor(after / g.bucket), -CELL_LIMIT, CELL_LIMIT)))
        if math.isfinite(before):
            last = min(last, int(np.clip(math.floor(before / g.bucket), -CELL_LIMIT, CELL_LIMIT)))
        x_lo, y_lo, x_hi, y_hi = (int(c) for c in cells)
        k = self._gather(np.array([[first, last, x_lo, x_hi, y_lo, y_hi]], np.int32))
        if math.isfinite(before):
            k = k[self.seg_f[k, 0] <= before]
        return Segments(
            uav=self.seg_i[k, 0].copy(),
            t0=self.seg_f[k, 0].copy(),
            t1=self.seg_f[k, 1].copy(),
            p0=self.seg_f[k, 2:5].copy(),
            p1=self.seg_p1[k].copy(),
        )

    def hard_near(self, boxes: NDArray[np.float64], after: float) -> Segments:
        """The hard rows' living segments listed in a grid cell and time bucket that one of
        ``boxes`` covers (``(m, 8)`` space-time boxes as :func:`~dtapp.segments.segment_boxes`
        gives, already grown by whatever reach the caller needs), less those that end at
        or before ``after``: each once, rows ascending and each row's in time order, as
        inserted. Every hard segment whose box meets one of ``boxes`` is among them (a
        segment is listed in every cell and bucket its box covers); a few more may be."""
        g = self.grid
        first, last = self._buckets
        if len(boxes) == 0 or first > last:
            return Segments.empty()
        ranges = np.column_stack(
            [
                np.floor(boxes[:, 6] / g.bucket),
                np.floor(boxes[:, 7] / g.bucket),
                np.floor(boxes[:, 0] / g.cell),
                np.floor(boxes[:, 3] / g.cell),
                np.floor(boxes[:, 1] / g.cell),
                np.floor(boxes[:, 4] / g.cell),
            ]
        )
        ranges = np.clip(ranges, -CELL_LIMIT, CELL_LIMIT).astype(np.int32)
        ranges[:, 0] = np.maximum(ranges[:, 0], first)
        ranges[:, 1] = np.minimum(ranges[:, 1], last)
        k = self._gather(np.ascontiguousarray(ranges[ranges[:, 0] <= ranges[:, 1]]))
        k = k[(self.seg_i[k, 1] == ALIVE_HARD) & (self.seg_f[k, 1] > after)]
        k = k[np.lexsort((self.seg_f[k, 0], self.seg_i[k, 0]))]
        return Segments(
            uav=self.seg_i[k, 0].copy(),
            t0=self.seg_f[k, 0].copy(),
            t1=self.seg_f[k, 1].copy(),
            p0=self.seg_f[k, 2:5].copy(),
            p1=self.seg_p1[k].copy(),
        )

    def _gather(self, ranges: NDArray[np.int32]) -> NDArray[np.int32]:
        """The pool indices of the living segments listed in any of ``ranges`` (rows of
        first and last time bucket, x cell and y cell), each once, ascending."""
        gather = _kernels().gather
        while True:
            found = int(
                gather(self.seg_f, self.seg_i, self.ent, self.head, self.radius, self._found,
                       len(self._found), self.grid.mask, ranges, len(ranges))
            )  # fmt: skip
            if found <= len(self._found):
                return np.unique(self._found[:found])
            self._found = np.zeros(2 * found, np.int32)

    def arrays(self) -> tuple[Any, ...]:
        """The arrays a search kernel takes, in the order of
        :class:`~dtapp.kernels.traffic_queries.Query`."""
        return (self.seg_f, self.seg_i, self.ent, self.head, self.radius, self.mark)

    def params(self) -> tuple[float, float, int, float]:
        """Cell, bucket, slot mask, and the reach of the other UAVs (largest radius + buffer)."""
        g = self.grid
        return (g.cell, g.bucket, g.mask, self.max_radius + self.safety_buffer)


def _grown(a: NDArray[Any], size: int) -> NDArray[Any]:
    out = np.zeros((size, *a.shape[1:]), a.dtype)
    out[: len(a)] = a
    return out


@dataclass(frozen=True)
class _Kernels:
    link: Any
    gather: Any


@functools.cache
def _kernels() -> _Kernels:
    ti = taichi()
    slot_f = hash_funcs().slot_of
    fn = query_funcs()

    def link(
        lo: I32_2, hi: I32_2, ent: I32_2, head: I32_1, start: int, n: int, n_ent: int, mask: int
    ) -> int:
        ti.loop_config(serialize=True)
        k = n_ent
        for i in range(n):
            for tb in range(lo[i, 0], hi[i, 0] + 1):
                for cx in range(lo[i, 1], hi[i, 1] + 1):
                    for cy in range(lo[i, 2], hi[i, 2] + 1):
                        slot = slot_f(tb, cx, cy, mask)
                        ent[k, 0] = start + i
                        ent[k, 1] = head[slot]
                        ent[k, 2] = tb
                        ent[k, 3] = cx
                        ent[k, 4] = cy
                        head[slot] = k
                        k += 1
        return k

    def gather(
        seg_f: F64_2, seg_i: I32_2, ent: I32_2, head: I32_1, radius: F64_1, out: I32_1, cap: int,
        mask: int, ranges: I32_2, m: int,
    ) -> int:  # fmt: skip
        # the living segments listed in each of the m ranges (first and last time bucket,
        # first and last x cell, first and last y cell) in turn, once per range they are
        # listed in; the first cap into out, the count returned
        n = 0
        ti.loop_config(serialize=True)
        for _ in range(1):
            pr = ti.Vector([0.0, 0.0, ti.cast(mask, ti.f64), 0.0, 0.0])
            q = ti.static(Query(seg_f, seg_i, ent, head, radius, out, out, out, pr, -1, 0.0))
            st = ti.static(Gathered(out, cap, n))
            for i in range(m):
                fn.walk(q, ranges[i, 0], ranges[i, 1], ranges[i, 2], ranges[i, 3], ranges[i, 4],
                        ranges[i, 5], fn.gather, st)  # fmt: skip
        return n

    return _Kernels(
        link=compile_kernel(link, "kernel"),
        gather=compile_kernel(gather, "kernel"),
    )
