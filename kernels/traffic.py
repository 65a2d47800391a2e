"""Soft obstacles on the compiled side: the other UAVs' segments in a space-time hash grid
that the search kernel queries directly (the paper's Sec. 4.1 soft constraints ``O_s``).

The geometry is :mod:`dtapp.kernels.occupancy`'s, line for line (same scalar operations in
the same order), as Taichi functions; the store is a segment pool plus hash-grid entry lists
(time bucket x horizontal cell), so one UAV's path is inserted or removed in place: insertion
appends its segments and links one entry per covered cell at the head of that cell's list;
removal marks its segments dead (queries skip them) and the pool is compacted only when the
dead outnumber the living. Queries visit every entry of the cells their box and time span
cover (a superset of the reference's candidates), and the exact geometry decides, so they
answer what the NumPy reference answers.

The per-query functions are returned by :func:`traffic_funcs` for use inside other kernels;
:class:`TrafficIndex` owns the arrays and passes them as kernel arguments.
"""

import functools
import math
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.conflicts import Segments
from dtapp.kernels.occupancy import PLAN_MARGIN
from dtapp.kernels.runtime import compile_kernel, taichi

F64_1 = Annotated[NDArray[np.float64], "f64", 1]
F64_2 = Annotated[NDArray[np.float64], "f64", 2]
I32_1 = Annotated[NDArray[np.int32], "i32", 1]
I32_2 = Annotated[NDArray[np.int32], "i32", 2]

# segment pool columns (f64): t0, t1, p0 x y z, u x y z (velocity)
SEG_F = 8
# segment pool columns (i32): uav, alive, first cell listed (time bucket, cell x, cell y)
SEG_I = 5
# entry columns (i32): segment, next entry, time bucket, cell x, cell y
ENT_I = 5
WINDOWS = 1024
"""Most distinct move windows one free-departure query keeps (beyond: no free departure
found, where the reference would look further)."""
EXITS = 8
"""Most ground take-off candidates one query returns (the earliest)."""
_CELL_LIMIT = float(1 << 30)
PLAN_MARGIN_K = PLAN_MARGIN
LATE_MARGIN = 1e-3
"""Seconds a late entry (``SearchOptions.late_entries``) departs after the instant the
traffic it waits for is out of reach: the UAV it let pass then has every way of leaving
that opens the gap, and none that float noise closes."""
LATE_MARGIN_K = LATE_MARGIN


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
        self._buckets = (0, -1)
        """First and last time bucket any segment inserted since the last compaction lists."""
        self._found = np.zeros(1024, np.int32)

    @property
    def max_radius(self) -> float:
        return float(self.radius.max()) if len(self.radius) else 0.0

    def rows(self) -> set[int]:
        return set(self._rows)

    def insert(self, row: int, segments: Segments) -> None:
        """Add UAV ``row``'s path, replacing any path it had."""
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
        self.seg_i[start : start + n, 1] = 1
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
        start, n = span
        self.seg_i[start : start + n, 1] = 0
        self.n_dead += n
        if self.n_dead > self.n_seg - self.n_dead:
            self._compact()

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
        lo = np.clip(lo, -_CELL_LIMIT, _CELL_LIMIT).astype(np.int64)
        hi = np.clip(hi, -_CELL_LIMIT, _CELL_LIMIT).astype(np.int64)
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
        self.n_seg = self.n_ent = self.n_dead = 0
        self.head.fill(-1)
        self._rows = {}
        self._buckets = (0, -1)
        for row, segments in living:
            self.insert(row, segments)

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

    def near(self, point: NDArray[np.float64], reach: float) -> Segments:
        """The living segments whose horizontal box comes within ``reach`` of ``point``
        (metres) at any time, as inserted, in pool order: those listed in the grid cells
        that ``point``'s square of half-side ``reach`` covers, over every time bucket in use
        (so possibly a few more)."""
        g = self.grid
        x, y = float(point[0]), float(point[1])
        cells = np.clip(
            np.floor(np.array([x - reach, y - reach, x + reach, y + reach]) / g.cell),
            -_CELL_LIMIT,
            _CELL_LIMIT,
        ).astype(np.int64)
        first, last = self._buckets
        x_lo, y_lo, x_hi, y_hi = (int(c) for c in cells)
        gather = _kernels().gather
        while True:
            found = int(
                gather(self.seg_i, self.ent, self.head, self._found, len(self._found), g.mask,
                       first, last, x_lo, x_hi, y_lo, y_hi)
            )  # fmt: skip
            if found <= len(self._found):
                break
            self._found = np.zeros(2 * found, np.int32)
        k = np.sort(self._found[:found])
        return Segments(
            uav=self.seg_i[k, 0].copy(),
            t0=self.seg_f[k, 0].copy(),
            t1=self.seg_f[k, 1].copy(),
            p0=self.seg_f[k, 2:5].copy(),
            p1=self.seg_p1[k].copy(),
        )

    def arrays(self) -> tuple[Any, ...]:
        """The arrays a search kernel takes, in the order :func:`traffic_funcs` expects."""
        return (self.seg_f, self.seg_i, self.ent, self.head, self.radius, self.mark)

    def params(self) -> tuple[float, float, int, float]:
        """Cell, bucket, slot mask, and the reach of the other UAVs (largest radius + buffer)."""
        g = self.grid
        return (g.cell, g.bucket, g.mask, self.max_radius + self.safety_buffer)


def _grown(a: NDArray[Any], size: int) -> NDArray[Any]:
    out = np.zeros((size, *a.shape[1:]), a.dtype)
    out[: len(a)] = a
    return out


@functools.cache
def traffic_funcs() -> Any:
    """Taichi functions over a :class:`TrafficIndex`'s arrays (see :func:`_build_funcs`)."""
    return _build_funcs()


def _build_funcs() -> Any:
    ti = taichi()
    inf = math.inf

    def slot_of(tb: int, cx: int, cy: int, mask: int) -> Any:
        h = (
            (ti.cast(tb, ti.u32) * ti.u32(73856093))
            ^ (ti.cast(cx, ti.u32) * ti.u32(19349663))
            ^ (ti.cast(cy, ti.u32) * ti.u32(83492791))
        )
        h ^= h >> 13
        return ti.cast(h & ti.cast(mask, ti.u32), ti.i32)

    def cell_of(x: float, scale: float) -> Any:
        c = ti.floor(x / scale)
        return ti.cast(ti.min(ti.max(c, -_CELL_LIMIT), _CELL_LIMIT), ti.i32)

    def roots(qa: float, qb: float, qc: float) -> Any:
        # (count, r0, r1) of qa x^2 + qb x + qc = 0, as occupancy._quadratic_roots
        n = 0
        r0 = 0.0
        r1 = 0.0
        if qa == 0.0:
            if qb != 0.0:
                n = 1
                r0 = -qc / qb
        else:
            disc = qb * qb - 4.0 * qa * qc
            if disc >= 0.0:
                root = ti.sqrt(disc)
                n = 2
                r0 = (-qb - root) / (2.0 * qa)
                r1 = (-qb + root) / (2.0 * qa)
        return ti.Vector([ti.cast(n, ti.f64), r0, r1])

    roots_f = compile_kernel(roots, "func")

    def dot(a: Any, b: Any) -> Any:
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    dot_f = compile_kernel(dot, "func")

    def move_window(
        start: Any, vel: Any, d: float, q0: Any, u: Any, a: float, b: float, rho: float
    ) -> Any:
        # (found, lo, hi) exactly as occupancy.move_window
        base = ti.Vector(
            [start[0] - q0[0] + u[0] * a, start[1] - q0[1] + u[1] * a, start[2] - q0[2] + u[2] * a]
        )
        bx = ti.Vector([-u[0], -u[1], -u[2]])
        bs = ti.Vector([vel[0] - u[0], vel[1] - u[1], vel[2] - u[2]])
        r2 = rho * rho
        aa = dot_f(base, base)
        ab = dot_f(base, bx)
        as_ = dot_f(base, bs)
        xx = dot_f(bx, bx)
        xs_ = dot_f(bx, bs)
        ss = dot_f(bs, bs)
        lo = inf
        hi = -inf
        found = 0
        for corner in ti.static(range(4)):
            x = a
            s = 0.0
            if ti.static(corner == 1):
                x = b
            if ti.static(corner == 2):
                x = a - d
                s = d
            if ti.static(corner == 3):
                x = b - d
                s = d
            fv = aa + 2.0 * x * ab + 2.0 * s * as_ + x * x * xx + 2.0 * x * s * xs_ + s * s * ss
            if fv <= r2:
                lo = ti.min(lo, x)
                hi = ti.max(hi, x)
                found = 1
        for edge in ti.static(range(2)):
            s = 0.0
            if ti.static(edge == 1):
                s = d
            rr = roots_f(xx, 2.0 * (ab + xs_ * s), aa + 2.0 * as_ * s + ss * s * s - r2)
            for k in ti.static(range(2)):
                if rr[0] > k:
                    x = rr[1 + k]
                    eps = 1e-12 * ti.max(1.0, ti.abs(x) + ti.abs(s))
                    if -eps <= s and s <= d + eps and a - eps <= x + s and x + s <= b + eps:
                        lo = ti.min(lo, x)
                        hi = ti.max(hi, x)
                        found = 1
        dd = ti.Vector([bs[0] - bx[0], bs[1] - bx[1], bs[2] - bx[2]])
        for edge in ti.static(range(2)):
            c = a
            if ti.static(edge == 1):
                c = b
            e0 = ti.Vector([base[0] + c * bx[0], base[1] + c * bx[1], base[2] + c * bx[2]])
            rr = roots_f(dot_f(dd, dd), 2.0 * dot_f(e0, dd), dot_f(e0, e0) - r2)
            for k in ti.static(range(2)):
                if rr[0] > k:
                    s = rr[1 + k]
                    x = c - s
                    eps = 1e-12 * ti.max(1.0, ti.abs(x) + ti.abs(s))
                    if -eps <= s and s <= d + eps and a - eps <= x + s and x + s <= b + eps:
                        lo = ti.min(lo, x)
                        hi = ti.max(hi, x)
                        found = 1
        if ss > 0.0:
            k0 = -as_ / ss
            k1 = -xs_ / ss
            c0 = ti.Vector([base[0] + k0 * bs[0], base[1] + k0 * bs[1], base[2] + k0 * bs[2]])
            c1 = ti.Vector([bx[0] + k1 * bs[0], bx[1] + k1 * bs[1], bx[2] + k1 * bs[2]])
            rr = roots_f(dot_f(c1, c1), 2.0 * dot_f(c0, c1), dot_f(c0, c0) - r2)
            for k in ti.static(range(2)):
                if rr[0] > k:
                    x = rr[1 + k]
                    s = k0 + k1 * x
                    eps = 1e-12 * ti.max(1.0, ti.abs(x) + ti.abs(s))
                    if -eps <= s and s <= d + eps and a - eps <= x + s and x + s <= b + eps:
                        lo = ti.min(lo, x)
                        hi = ti.max(hi, x)
                        found = 1
        ok = 0.0
        if found == 1 and hi > lo:
            ok = 1.0
        return ti.Vector([ok, lo, hi])

    def hover_entry(
        point: Any, t_from: float, q0: Any, u: Any, a: float, b: float, rho: float
    ) -> Any:
        result = inf
        lo = ti.max(t_from, a)
        if lo < b:
            d0 = ti.Vector([
                q0[0] + u[0] * (lo - a) - point[0],
                q0[1] + u[1] * (lo - a) - point[1],
                q0[2] + u[2] * (lo - a) - point[2],
            ])  # fmt: skip
            c = dot_f(d0, d0) - rho * rho
            if c < 0.0:
                result = lo
            else:
                qa = dot_f(u, u)
                if qa != 0.0:
                    rr = roots_f(qa, 2.0 * dot_f(d0, u), c)
                    if rr[0] >= 2 and rr[1] >= 0.0 and rr[2] > rr[1]:
                        entry = lo + rr[1]
                        if entry < b:
                            result = entry
        return result

    def ball_exit(point: Any, q0: Any, u: Any, a: float, b: float, rho: float) -> Any:
        result = -inf
        d0 = ti.Vector([q0[0] - point[0], q0[1] - point[1], q0[2] - point[2]])
        c = dot_f(d0, d0) - rho * rho
        qa = dot_f(u, u)
        if qa == 0.0:
            if c < 0.0:
                result = b
        else:
            rr = roots_f(qa, 2.0 * dot_f(d0, u), c)
            if rr[0] >= 2 and rr[2] > rr[1]:
                lo = a + rr[1]
                hi = a + rr[2]
                if hi > a and lo < b:
                    result = ti.min(hi, b)
        return result

    def ball_window(point: Any, q0: Any, u: Any, a: float, b: float, rho: float) -> Any:
        # (t_in, t_out) exactly as occupancy.ball_window; (inf, -inf) if never inside
        lo = inf
        hi = -inf
        d0 = ti.Vector([q0[0] - point[0], q0[1] - point[1], q0[2] - point[2]])
        c = dot_f(d0, d0) - rho * rho
        qa = dot_f(u, u)
        if qa == 0.0:
            if c < 0.0:
                lo = a
                hi = b
        else:
            rr = roots_f(qa, 2.0 * dot_f(d0, u), c)
            if rr[0] >= 2 and rr[2] > rr[1]:
                lo2 = ti.max(a + rr[1], a)
                hi2 = ti.min(a + rr[2], b)
                if hi2 > lo2:
                    lo = lo2
                    hi = hi2
        return ti.Vector([lo, hi])

    ball_window_f = compile_kernel(ball_window, "func")
    slot_f = compile_kernel(slot_of, "func")
    cell_f = compile_kernel(cell_of, "func")
    window_f = compile_kernel(move_window, "func")
    entry_f = compile_kernel(hover_entry, "func")
    exit_f = compile_kernel(ball_exit, "func")

    # The queries. ``tr`` arguments are the TrafficIndex arrays (seg_f, seg_i, ent, head,
    # radius, mark) and ``pr`` a vector (cell, bucket, mask, reach of the others, buffer);
    # ``me`` is (own row, own radius). Each walks the entries of the cells that the box
    # [lo, hi] (widened by the reach) and the time span [t_lo, t_hi] cover.

    def seg_geometry(seg_f: F64_2, k: int) -> Any:
        return ti.Vector([seg_f[k, 0], seg_f[k, 1], seg_f[k, 2], seg_f[k, 3], seg_f[k, 4],
                          seg_f[k, 5], seg_f[k, 6], seg_f[k, 7]])  # fmt: skip

    seg_f_ = compile_kernel(seg_geometry, "func")

    def rho_of(radius: F64_1, uav: int, my_radius: float, buffer: float) -> Any:
        return my_radius + radius[uav] + buffer + PLAN_MARGIN_K

    rho_f = compile_kernel(rho_of, "func")

    def visit(
        ent: I32_2, seg_i: I32_2, e: int, tb: int, cx: int, cy: int, qt: int, qx: int, qy: int,
        me_row: int,
    ) -> Any:  # fmt: skip
        # the segment of entry e if this query should look at it here, else -1: the entry
        # is of cell (tb, cx, cy) (not a hash collision), its segment alive and another
        # UAV's, and this cell is the first that segment shares with the query's range
        # (qt, qx, qy its first cell), so that each segment is examined once per query
        k = ent[e, 0]
        out = -1
        if (
            ent[e, 2] == tb
            and ent[e, 3] == cx
            and ent[e, 4] == cy
            and seg_i[k, 1] != 0
            and seg_i[k, 0] != me_row
            and tb == ti.max(seg_i[k, 2], qt)
            and cx == ti.max(seg_i[k, 3], qx)
            and cy == ti.max(seg_i[k, 4], qy)
        ):
            out = k
        return out

    visit_f = compile_kernel(visit, "func")

    def later_than(tb: int, bucket: float) -> Any:
        # a lower bound on the start of every segment first listed after bucket tb
        t = ti.cast(tb + 1, ti.f64) * bucket
        return t - (1e-6 + 1e-9 * ti.abs(t))

    later_f = compile_kernel(later_than, "func")

    def transition_count(
        seg_f: F64_2, seg_i: I32_2, ent: I32_2, head: I32_1, radius: F64_1, mark: I32_1, pr: Any,
        me_row: int, me_r: float, h: Any, h2: Any, g: float, hover: int, x: float, d: float,
        stamp: int,
    ) -> Any:  # fmt: skip
        # distinct other UAVs met by hovering at h from g (if hover) then moving to h2 at x;
        # marks them with ``stamp`` (count only the newly marked)
        met = 0
        t_lo = ti.select(hover != 0, g, x)
        t_hi = x + d
        reach = me_r + pr[3] + PLAN_MARGIN_K
        vel = ti.Vector([(h2[0] - h[0]) / d, (h2[1] - h[1]) / d, (h2[2] - h[2]) / d])
        mask = ti.cast(pr[2], ti.i32)
        qt = cell_f(t_lo, pr[1])
        qx = cell_f(ti.min(h[0], h2[0]) - reach, pr[0])
        qy = cell_f(ti.min(h[1], h2[1]) - reach, pr[0])
        for tb in range(qt, cell_f(t_hi, pr[1]) + 1):
            for cx in range(qx, cell_f(ti.max(h[0], h2[0]) + reach, pr[0]) + 1):
                for cy in range(qy, cell_f(ti.max(h[1], h2[1]) + reach, pr[0]) + 1):
                    e = head[slot_f(tb, cx, cy, mask)]
                    while e >= 0:
                        k = visit_f(ent, seg_i, e, tb, cx, cy, qt, qx, qy, me_row)
                        if k >= 0 and mark[seg_i[k, 0]] != stamp:
                            uav = seg_i[k, 0]
                            sg = seg_f_(seg_f, k)
                            q0 = ti.Vector([sg[2], sg[3], sg[4]])
                            u = ti.Vector([sg[5], sg[6], sg[7]])
                            rho = rho_f(radius, uav, me_r, pr[4])
                            hit = 0
                            # nested, not joined with ``and``: Taichi evaluates both operands
                            if hover != 0 and x > g:  # noqa: SIM102
                                if x > entry_f(h, g, q0, u, sg[0], sg[1], rho):
                                    hit = 1
                            if hit == 0:
                                w = window_f(h, vel, d, q0, u, sg[0], sg[1], rho)
                                if w[0] != 0.0 and w[1] < x and x < w[2]:
                                    hit = 1
                            if hit != 0:
                                mark[uav] = stamp
                                met += 1
                        e = ent[e, 1]
        return met

    def hover_count(
        seg_f: F64_2, seg_i: I32_2, ent: I32_2, head: I32_1, radius: F64_1, mark: I32_1, pr: Any,
        me_row: int, me_r: float, p: Any, t: float, wait: float, stamp: int,
    ) -> Any:  # fmt: skip
        # distinct other UAVs met while hovering at p on [t, t + wait] (not yet marked)
        met = 0
        reach = me_r + pr[3] + PLAN_MARGIN_K
        mask = ti.cast(pr[2], ti.i32)
        if wait > 0.0:
            qt = cell_f(t, pr[1])
            qx = cell_f(p[0] - reach, pr[0])
            qy = cell_f(p[1] - reach, pr[0])
            for tb in range(qt, cell_f(t + wait, pr[1]) + 1):
                for cx in range(qx, cell_f(p[0] + reach, pr[0]) + 1):
                    for cy in range(qy, cell_f(p[1] + reach, pr[0]) + 1):
                        e = head[slot_f(tb, cx, cy, mask)]
                        while e >= 0:
                            k = visit_f(ent, seg_i, e, tb, cx, cy, qt, qx, qy, me_row)
                            if k >= 0 and mark[seg_i[k, 0]] != stamp:
                                uav = seg_i[k, 0]
                                sg = seg_f_(seg_f, k)
                                q0 = ti.Vector([sg[2], sg[3], sg[4]])
                                u = ti.Vector([sg[5], sg[6], sg[7]])
                                rho = rho_f(radius, uav, me_r, pr[4])
                                if entry_f(p, t, q0, u, sg[0], sg[1], rho) < t + wait:
                                    mark[uav] = stamp
                                    met += 1
                            e = ent[e, 1]
        return met

    def free_until(
        seg_f: F64_2, seg_i: I32_2, ent: I32_2, head: I32_1, radius: F64_1, pr: Any,
        me_row: int, me_r: float, p: Any, g: float, t_end: float,
    ) -> Any:  # fmt: skip
        # the first time >= g that another UAV comes within reach of p, or t_end if that is
        # earlier; the time buckets are walked in order and the walk stops once no later
        # segment can come earlier (each entry time is at or after its segment's start)
        until = t_end
        reach = me_r + pr[3] + PLAN_MARGIN_K
        mask = ti.cast(pr[2], ti.i32)
        qt = cell_f(g, pr[1])
        qx = cell_f(p[0] - reach, pr[0])
        qy = cell_f(p[1] - reach, pr[0])
        for tb in range(qt, cell_f(t_end, pr[1]) + 1):
            for cx in range(qx, cell_f(p[0] + reach, pr[0]) + 1):
                for cy in range(qy, cell_f(p[1] + reach, pr[0]) + 1):
                    e = head[slot_f(tb, cx, cy, mask)]
                    while e >= 0:
                        k = visit_f(ent, seg_i, e, tb, cx, cy, qt, qx, qy, me_row)
                        if k >= 0:
                            sg = seg_f_(seg_f, k)
                            q0 = ti.Vector([sg[2], sg[3], sg[4]])
                            u = ti.Vector([sg[5], sg[6], sg[7]])
                            rho = rho_f(radius, seg_i[k, 0], me_r, pr[4])
                            until = ti.min(until, entry_f(p, g, q0, u, sg[0], sg[1], rho))
                        e = ent[e, 1]
            if until < later_f(tb, pr[1]):
                break
        return until

    def first_window(win: F64_2, n: int) -> Any:
        # the window of least start among the first n, then of least end: (start, end)
        lo = inf
        hi = inf
        for i in range(n):
            if win[i, 0] < lo or (win[i, 0] == lo and win[i, 1] < hi):
                lo = win[i, 0]
                hi = win[i, 1]
        return ti.Vector([lo, hi])

    first_window_f = compile_kernel(first_window, "func")

    def free_departure(
        seg_f: F64_2, seg_i: I32_2, ent: I32_2, head: I32_1, radius: F64_1, pr: Any,
        me_row: int, me_r: float, h: Any, h2: Any, g: float, hover: int, x0: float, d: float,
        x_max: float, wait: float, win: F64_2, after: int,
    ) -> Any:  # fmt: skip
        # earliest departure in [x0, x_max] whose transition (and, with wait > 0, the hover
        # of wait seconds at h2 on arrival) meets nobody, else inf. Each segment blocks an
        # open window of departures; x is the least point at or after x0 in none of them.
        # The time buckets are walked in order: a segment starting at a or later blocks no
        # departure before a - d - wait, so the walk stops as soon as x lies before that
        # bound for the segments still to come (the answer is then final).
        # With after != 0 (a late entry): every window reaches LATE_MARGIN past its end, and
        # x starts at the end of the first one not wholly before x0 (least start, then least
        # end; inf without one); it is final once its start lies before the bound of the
        # segments to come.
        t_lo = ti.select(hover != 0, g, x0)
        t_hi = x_max + d + wait
        reach = me_r + pr[3] + PLAN_MARGIN_K
        vel = ti.Vector([(h2[0] - h[0]) / d, (h2[1] - h[1]) / d, (h2[2] - h[2]) / d])
        mask = ti.cast(pr[2], ti.i32)
        latest = x_max
        n = 0
        overflow = 0
        x = x0
        margin = ti.select(after != 0, LATE_MARGIN_K, 0.0)
        qt = cell_f(t_lo, pr[1])
        qx = cell_f(ti.min(h[0], h2[0]) - reach, pr[0])
        qy = cell_f(ti.min(h[1], h2[1]) - reach, pr[0])
        last = cell_f(t_hi, pr[1])
        for tb in range(qt, last + 1):
            for cx in range(qx, cell_f(ti.max(h[0], h2[0]) + reach, pr[0]) + 1):
                for cy in range(qy, cell_f(ti.max(h[1], h2[1]) + reach, pr[0]) + 1):
                    e = head[slot_f(tb, cx, cy, mask)]
                    while e >= 0:
                        k = visit_f(ent, seg_i, e, tb, cx, cy, qt, qx, qy, me_row)
                        if k >= 0:
                            sg = seg_f_(seg_f, k)
                            q0 = ti.Vector([sg[2], sg[3], sg[4]])
                            u = ti.Vector([sg[5], sg[6], sg[7]])
                            rho = rho_f(radius, seg_i[k, 0], me_r, pr[4])
                            if hover != 0:
                                latest = ti.min(latest, entry_f(h, g, q0, u, sg[0], sg[1], rho))
                            w = window_f(h, vel, d, q0, u, sg[0], sg[1], rho)
                            bw = ti.Vector([inf, -inf])
                            if wait > 0.0:
                                bw = ball_window_f(h2, q0, u, sg[0], sg[1], rho)
                            for pick in ti.static(range(2)):
                                ok = 0
                                lo_w = w[1]
                                hi_w = w[2] + margin
                                if ti.static(pick == 0):  # noqa: SIM102 (static branch)
                                    if w[0] != 0.0:
                                        ok = 1
                                if ti.static(pick == 1):
                                    # the handover hover at h2 on [x + d, x + d + wait]
                                    lo_w = bw[0] - d - wait
                                    hi_w = bw[1] - d
                                    if bw[0] < bw[1]:
                                        ok = 1
                                # a window wholly before x can never matter again
                                if ok != 0 and hi_w > x:
                                    if n < WINDOWS:
                                        win[n, 0] = lo_w
                                        win[n, 1] = hi_w
                                        n += 1
                                    else:
                                        overflow = 1
                        e = ent[e, 1]
            bound = later_f(tb, pr[1]) - d - wait
            if after != 0:
                first = first_window_f(win, n)
                if (first[0] < bound or tb == last) and first[0] < inf:
                    x = first[1]
                    after = 0
            if after == 0:
                moved = 1
                while moved != 0:
                    moved = 0
                    for i in range(n):
                        if win[i, 0] < x and x < win[i, 1]:
                            x = win[i, 1]
                            moved = 1
            if overflow != 0 or x > x_max or (after == 0 and x < bound):
                break
        result = inf
        if overflow == 0 and after == 0 and x <= x_max and x <= latest:
            result = x
        return result

    def exits(
        seg_f: F64_2, seg_i: I32_2, ent: I32_2, head: I32_1, radius: F64_1, pr: Any,
        me_row: int, me_r: float, p: Any, t_from: float, t_to: float, out: F64_1,
    ) -> Any:  # fmt: skip
        # the earliest EXITS distinct instants in (t_from, t_to] at which traffic leaves
        # p's reach, ascending in out[0:n]; returns n (the walk stops once EXITS are known
        # that no later segment can precede: each exit is at or after its segment's start)
        n = 0
        reach = me_r + pr[3] + PLAN_MARGIN_K
        mask = ti.cast(pr[2], ti.i32)
        qt = cell_f(t_from, pr[1])
        qx = cell_f(p[0] - reach, pr[0])
        qy = cell_f(p[1] - reach, pr[0])
        for tb in range(qt, cell_f(t_to, pr[1]) + 1):
            for cx in range(qx, cell_f(p[0] + reach, pr[0]) + 1):
                for cy in range(qy, cell_f(p[1] + reach, pr[0]) + 1):
                    e = head[slot_f(tb, cx, cy, mask)]
                    while e >= 0:
                        k = visit_f(ent, seg_i, e, tb, cx, cy, qt, qx, qy, me_row)
                        if k >= 0:
                            sg = seg_f_(seg_f, k)
                            q0 = ti.Vector([sg[2], sg[3], sg[4]])
                            u = ti.Vector([sg[5], sg[6], sg[7]])
                            rho = rho_f(radius, seg_i[k, 0], me_r, pr[4])
                            t = exit_f(p, q0, u, sg[0], sg[1], rho)
                            if t_from < t and t <= t_to:
                                # insert t into the sorted, duplicate-free out[0:n] (keep EXITS)
                                pos = 0
                                dup = 0
                                while pos < n and out[pos] <= t:
                                    if out[pos] == t:
                                        dup = 1
                                    pos += 1
                                if dup == 0 and pos < EXITS:
                                    last = ti.min(n, EXITS - 1)
                                    j = last
                                    while j > pos:
                                        out[j] = out[j - 1]
                                        j -= 1
                                    out[pos] = t
                                    n = ti.min(n + 1, EXITS)
                        e = ent[e, 1]
            if n == EXITS and out[EXITS - 1] < later_f(tb, pr[1]):
                break
        return n

    return _Funcs(
        transition_count=compile_kernel(transition_count, "func"),
        hover_count=compile_kernel(hover_count, "func"),
        free_until=compile_kernel(free_until, "func"),
        free_departure=compile_kernel(free_departure, "func"),
        exits=compile_kernel(exits, "func"),
        move_window=window_f,
        hover_entry=entry_f,
        ball_exit=exit_f,
        slot_of=slot_f,
        visit=visit_f,
    )


@dataclass(frozen=True)
class _Funcs:
    transition_count: Any
    hover_count: Any
    free_until: Any
    free_departure: Any
    exits: Any
    move_window: Any
    hover_entry: Any
    ball_exit: Any
    slot_of: Any
    visit: Any


@dataclass(frozen=True)
class _Kernels:
    link: Any
    gather: Any
    geometry_probe: Any
    query_probe: Any


@functools.cache
def _kernels() -> _Kernels:
    ti = taichi()
    fn = traffic_funcs()

    def link(
        lo: I32_2, hi: I32_2, ent: I32_2, head: I32_1, start: int, n: int, n_ent: int, mask: int
    ) -> int:
        ti.loop_config(serialize=True)
        k = n_ent
        for i in range(n):
            for tb in range(lo[i, 0], hi[i, 0] + 1):
                for cx in range(lo[i, 1], hi[i, 1] + 1):
                    for cy in range(lo[i, 2], hi[i, 2] + 1):
                        slot = fn.slot_of(tb, cx, cy, mask)
                        ent[k, 0] = start + i
                        ent[k, 1] = head[slot]
                        ent[k, 2] = tb
                        ent[k, 3] = cx
                        ent[k, 4] = cy
                        head[slot] = k
                        k += 1
        return k

    def gather(
        seg_i: I32_2, ent: I32_2, head: I32_1, out: I32_1, cap: int, mask: int, tb_lo: int,
        tb_hi: int, x_lo: int, x_hi: int, y_lo: int, y_hi: int,
    ) -> int:  # fmt: skip
        # the living segments listed in cells [x_lo, x_hi] x [y_lo, y_hi] of time buckets
        # [tb_lo, tb_hi], each once; the first cap into out, the count returned
        ti.loop_config(serialize=True)
        n = 0
        for tb in range(tb_lo, tb_hi + 1):
            for cx in range(x_lo, x_hi + 1):
                for cy in range(y_lo, y_hi + 1):
                    e = head[fn.slot_of(tb, cx, cy, mask)]
                    while e >= 0:
                        k = fn.visit(ent, seg_i, e, tb, cx, cy, tb_lo, x_lo, y_lo, -1)
                        if k >= 0:
                            if n < cap:
                                out[n] = k
                            n += 1
                        e = ent[e, 1]
        return n

    def geometry_probe(cases: F64_2, out: F64_2, n: int) -> None:
        # test hook: case rows = start(3) vel(3) d q0(3) u(3) a b rho point(3) t_from
        for i in range(n):
            start = ti.Vector([cases[i, 0], cases[i, 1], cases[i, 2]])
            vel = ti.Vector([cases[i, 3], cases[i, 4], cases[i, 5]])
            q0 = ti.Vector([cases[i, 7], cases[i, 8], cases[i, 9]])
            u = ti.Vector([cases[i, 10], cases[i, 11], cases[i, 12]])
            point = ti.Vector([cases[i, 16], cases[i, 17], cases[i, 18]])
            w = fn.move_window(
                start, vel, cases[i, 6], q0, u, cases[i, 13], cases[i, 14], cases[i, 15]
            )
            out[i, 0] = w[0]
            out[i, 1] = w[1]
            out[i, 2] = w[2]
            out[i, 3] = fn.hover_entry(
                point, cases[i, 19], q0, u, cases[i, 13], cases[i, 14], cases[i, 15]
            )
            out[i, 4] = fn.ball_exit(point, q0, u, cases[i, 13], cases[i, 14], cases[i, 15])

    def query_probe(
        seg_f: F64_2, seg_i: I32_2, ent: I32_2, head: I32_1, radius: F64_1, mark: I32_1,
        pr_in: F64_1, me_row: int, me_r: float, cases: F64_2, out: F64_2, win: F64_2,
        exo: F64_1, stamp0: int, n: int,
    ) -> None:  # fmt: skip
        # test hook: case rows = h(3) h2(3) g hover x d x_max horizon wait
        # out rows = transition count, free departure, free until, hover count, n exits, exits,
        # late entry
        ti.loop_config(serialize=True)
        for i in range(n):
            pr = ti.Vector([pr_in[0], pr_in[1], pr_in[2], pr_in[3], pr_in[4]])
            h = ti.Vector([cases[i, 0], cases[i, 1], cases[i, 2]])
            h2 = ti.Vector([cases[i, 3], cases[i, 4], cases[i, 5]])
            g = cases[i, 6]
            hover = ti.cast(cases[i, 7], ti.i32)
            x = cases[i, 8]
            d = cases[i, 9]
            out[i, 0] = fn.transition_count(seg_f, seg_i, ent, head, radius, mark, pr,
                                            me_row, me_r, h, h2, g, hover, x, d,
                                            stamp0 + 2 * i)  # fmt: skip
            out[i, 1] = fn.free_departure(seg_f, seg_i, ent, head, radius, pr, me_row, me_r, h,
                                          h2, g, hover, x, d, cases[i, 10], cases[i, 12],
                                          win, 0)  # fmt: skip
            out[i, 5 + EXITS] = fn.free_departure(seg_f, seg_i, ent, head, radius, pr, me_row,
                                                  me_r, h, h2, g, hover, x, d, cases[i, 10],
                                                  0.0, win, 1)  # fmt: skip
            out[i, 2] = fn.free_until(seg_f, seg_i, ent, head, radius, pr, me_row, me_r, h, g,
                                      g + cases[i, 11])  # fmt: skip
            out[i, 3] = fn.hover_count(seg_f, seg_i, ent, head, radius, mark, pr, me_row, me_r,
                                       h, g, cases[i, 12], stamp0 + 2 * i + 1)  # fmt: skip
            k = fn.exits(seg_f, seg_i, ent, head, radius, pr, me_row, me_r, h, g,
                         g + cases[i, 11], exo)  # fmt: skip
            out[i, 4] = k
            for j in range(k):
                out[i, 5 + j] = exo[j]

    return _Kernels(
        link=compile_kernel(link, "kernel"),
        gather=compile_kernel(gather, "kernel"),
        geometry_probe=compile_kernel(geometry_probe, "kernel"),
        query_probe=compile_kernel(query_probe, "kernel"),
    )


def probe_geometry(cases: NDArray[np.float64]) -> NDArray[np.float64]:
    """Run the Taichi geometry on rows of cases (for tests against the NumPy reference)."""
    cases = np.ascontiguousarray(cases, np.float64)
    out = np.zeros((len(cases), 5), np.float64)
    if len(cases):
        _kernels().geometry_probe(cases, out, len(cases))
    return out


def probe_queries(
    index: TrafficIndex, me_row: int, me_r: float, cases: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Run the Taichi queries on rows of cases (for tests against the NumPy reference)."""
    cases = np.ascontiguousarray(cases, np.float64)
    out = np.zeros((len(cases), 6 + EXITS), np.float64)
    if len(cases) == 0:
        return out
    cell, bucket, mask, reach = index.params()
    pr = np.array([cell, bucket, float(mask), reach, index.safety_buffer], np.float64)
    win = np.zeros((WINDOWS, 2), np.float64)
    seg_f, seg_i, ent, head, radius, mark = index.arrays()
    stamp0 = int(mark.max()) + 1
    _kernels().query_probe(
        seg_f,
        seg_i,
        ent,
        head,
        radius,
        mark,
        pr,
        me_row,
        me_r,
        cases,
        out,
        win,
        np.zeros(EXITS, np.float64),
        stamp0,
        len(cases),
    )
    return out
