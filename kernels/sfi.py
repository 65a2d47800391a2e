"""Safe flight intervals (SFIs) of every voxel, from static obstacles and temporal NFZs.

Implements the paper's Section 4.2, Definition 4 ("Safe Flight Interval"): the table ``T``
that Algorithm 1 (SFIPP-ST) builds on its line 1 with ``BuildSFITable``, under the
closed-interval semantics of FORMATS.md rule 4 ("Temporal NFZs"). Rule 4 judges a UAV by
its centre point's voxel, so the table does not depend on the UAV (the paper passes
``BuildSFITable`` a radius and a speed) and is built once per scenario.

- An NFZ active on the closed interval ``[ts, te]`` makes each of its voxels unsafe exactly on
  ``[ts, te]``. A stay of a UAV in a voxel occupying ``[a, b]`` is allowed iff it lies inside
  one safe interval ``[s, e]`` of that voxel: ``s <= a`` and ``b <= e``. Touching an NFZ's
  ``ts`` or ``te`` is allowed (zero overlap; rule 4 only forbids overlaps longer than 1e-6 s,
  so this table is exact and never looser than the checker).
- The safe intervals of a free voxel are therefore the closures of the connected pieces of
  ``[0, +inf)`` minus the union of its NFZs' active intervals: closed intervals ``[s, e]``,
  sorted, pairwise disjoint, the last with ``e = inf``. Overlapping or touching NFZ intervals
  merge. A zero-length NFZ ``[t, t]`` splits nothing (the pieces on either side touch at
  ``t``), so it is ignored. No safe interval has zero length: an NFZ from ``t = 0`` leaves no
  ``[0, 0]`` (no UAV exists at ``t = 0``: ``t_init > 0``).
- An obstacle voxel has no interval; a free voxel with no NFZ has the single ``[0, inf)``.

The paper writes SFIs half-open, ``[t_start, t_end)``; the closed form here is what rule 4
needs (a stay may end exactly when an NFZ activates, and start exactly when it lifts).

Layout: compressed rows (CSR) over the row-major flat voxel index ``f = (x * ny + y) * nz + z``
(``dtapp.model.Grid.flat_index``); the intervals of voxel ``f`` are ``k`` in
``[offsets[f], offsets[f + 1])``.

Cost is O(n_voxels) with a small constant plus O(NFZ voxels x NFZs covering them). The NFZs
(zero-length ones dropped) are ranked by ``(t_start, t_end)``; their boxes and single voxels
(1 x 1 x 1 boxes) are walked in parallel, one z-row per thread iteration. Kernel 1 counts,
per free voxel, the NFZ items covering it (atomic adds) and lists the touched voxels; numpy
prefix-sums their counts; kernel 2 scatters the NFZ ranks into that scratch table (one int32
per item); kernel 3 sorts each touched voxel's ranks (insertion sort: counts are small) and
counts its safe intervals. Then a two-level parallel scan over blocks of voxels writes the
table: kernel 4 sums each block's interval counts, numpy prefix-sums the block totals, and
kernel 5 walks each block serially from its start, merging each voxel's sorted NFZ intervals
on the fly and writing the offsets and the complement intervals. A grid with no NFZ runs
kernels 4-5 only. Memory besides the result (8 bytes of offsets per voxel, 16 per interval):
the 1-byte mask and, with NFZs, one int32 per voxel and a few int32 per touched voxel/item.
:func:`build_safe_intervals_reference` is an independent, obviously correct Python sweep.
"""

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.runtime import (
    F64_1,
    F64_2,
    I32_1,
    I32_2,
    I64,
    I64_1,
    U8_1,
    Template,
    compile_kernel,
    taichi,
)

# Taichi indexes ndarrays with 32-bit integers: every array a kernel touches stays below this.
_INDEX_LIMIT = (1 << 31) - 1
# NFZ box rows (z-runs) handled per launch of the box-walking kernels (the loop index is i32).
_ITEM_CHUNK = 1 << 30
# Voxels per block of the two-level prefix scan that writes the table.
_BLOCK = 1 << 14

NfzSpec = tuple[NDArray[np.int64], NDArray[np.int64], float, float]
"""One temporal NFZ: ``(boxes, voxels, t_start, t_end)``.

``boxes`` ``(m, 6)`` int64 half-open voxel boxes ``[x0, y0, z0, x1, y1, z1]`` (numpy slice
semantics; an empty box covers nothing), ``voxels`` ``(n, 3)`` int64 single voxels; the region
is their union (a voxel listed twice counts once). Active on the closed ``[t_start, t_end]``,
finite, ``0 <= t_start <= t_end``. Everything lies inside the grid.
"""


@dataclass(frozen=True, eq=False)
class SafeIntervals:
    """The SFI table: closed safe intervals ``[starts[k], ends[k]]`` per voxel, in CSR form.

    Its arrays are read-only views (Taichi kernels accept them as ndarray arguments).

    ``offsets`` ``(n_voxels + 1,)`` int64: the intervals of flat voxel ``f`` are ``k`` in
    ``[offsets[f], offsets[f + 1])``, sorted by time, pairwise disjoint (``ends[k] <
    starts[k + 1]`` within a voxel), each of positive length, the last one of a voxel possibly
    open-ended (``ends[k] == inf``). ``starts``/``ends`` ``(K,)`` float64. ``shape`` is the
    grid's ``(nx, ny, nz)``; flat index ``f = (x * ny + y) * nz + z``. Interval indices ``k``
    are global (into ``starts``/``ends``); the paper's per-voxel identifier ``i`` of
    ``I in T(v)`` is ``k - offsets[f]``.
    """

    offsets: NDArray[np.int64]
    starts: NDArray[np.float64]
    ends: NDArray[np.float64]
    shape: tuple[int, int, int]

    def __post_init__(self) -> None:
        object.__setattr__(self, "shape", tuple(int(d) for d in self.shape))
        for name, dtype in (("offsets", np.int64), ("starts", np.float64), ("ends", np.float64)):
            # A read-only view: the table is shared (cached per scenario), never edited.
            view = np.ascontiguousarray(getattr(self, name), dtype).view()
            view.flags.writeable = False
            object.__setattr__(self, name, view)
        if len(self.shape) != 3:
            raise ValueError(f"shape must have three dimensions, got {self.shape}")
        n = self.n_voxels
        if self.offsets.shape != (n + 1,):
            raise ValueError(f"offsets must have shape ({n + 1},), got {self.offsets.shape}")
        k = int(self.offsets[-1])
        if self.starts.shape != (k,) or self.ends.shape != (k,):
            raise ValueError(f"starts and ends must have shape ({k},) (offsets[-1])")

    @property
    def n_voxels(self) -> int:
        return self.shape[0] * self.shape[1] * self.shape[2]

    def __len__(self) -> int:
        """Number of intervals in the whole table."""
        return int(self.starts.shape[0])

    @property
    def nbytes(self) -> int:
        return int(self.offsets.nbytes + self.starts.nbytes + self.ends.nbytes)

    def flat_index(self, cell: tuple[int, int, int]) -> int:
        x, y, z = (int(c) for c in cell)
        _, ny, nz = self.shape
        return (x * ny + y) * nz + z

    def counts(self) -> NDArray[np.int64]:
        """Number of safe intervals of every voxel, ``(n_voxels,)``."""
        return np.diff(self.offsets)

    def intervals(self, cell: tuple[int, int, int]) -> list[tuple[float, float]]:
        """The safe intervals of voxel ``cell = (x, y, z)`` as ``(start, end)`` floats."""
        f = self.flat_index(cell)
        lo, hi = int(self.offsets[f]), int(self.offsets[f + 1])
        return list(zip(self.starts[lo:hi].tolist(), self.ends[lo:hi].tolist(), strict=True))

    def find(self, flat: int, t: float) -> int:
        """Global index ``k`` of the interval of voxel ``flat`` containing ``t``
        (``starts[k] <= t <= ends[k]``), or ``-1`` if ``t`` is unsafe there."""
        lo, hi = int(self.offsets[flat]), int(self.offsets[flat + 1])
        k = lo + int(np.searchsorted(self.ends[lo:hi], t, side="left"))
        return k if k < hi and self.starts[k] <= t else -1

    def first_interval_at(
        self, flat: NDArray[np.int64], t: NDArray[np.float64]
    ) -> NDArray[np.int64]:
        """Vectorised: per query, the global index of the first interval of voxel ``flat[i]``
        that ends at or after ``t[i]`` (``ends[k] >= t``), or ``-1`` if there is none.

        That interval contains ``t`` iff ``starts[k] <= t``; otherwise it is the earliest safe
        interval after ``t`` (the paper's "earliest safe interval at or after t_init").
        """
        flat = np.asarray(flat, np.int64)
        t = np.asarray(t, np.float64)
        flat, t = np.broadcast_arrays(flat, t)
        if flat.size and (flat.min() < 0 or flat.max() >= self.n_voxels):
            raise IndexError(f"flat voxel index outside [0, {self.n_voxels})")
        lo = self.offsets[flat]
        hi = self.offsets[flat + 1]
        # Binary search for the first k in [lo, hi) with ends[k] >= t (ends sorted per voxel).
        a, b = lo.copy(), hi.copy()
        while True:
            active = a < b
            if not active.any():
                break
            mid = (a + b) // 2
            safe_mid = np.where(active, mid, 0)
            go_right = active & (self.ends[safe_mid] < t)
            a = np.where(go_right, mid + 1, a)
            b = np.where(active & ~go_right, mid, b)
        return np.where(a < hi, a, -1).astype(np.int64)

    def find_many(self, flat: NDArray[np.int64], t: NDArray[np.float64]) -> NDArray[np.int64]:
        """Vectorised :meth:`find`: per query, the interval containing ``t[i]``, or ``-1``."""
        k = self.first_interval_at(flat, t)
        t = np.broadcast_to(np.asarray(t, np.float64), k.shape)
        inside = (k >= 0) & (self.starts[np.maximum(k, 0)] <= t) if len(self) else k >= 0
        return np.where(inside, k, -1).astype(np.int64)


# --------------------------------------------------------------------------------------------
# Input checks
# --------------------------------------------------------------------------------------------


def _check_inputs(
    shape: Sequence[int], obstacle_mask: NDArray[np.bool_], nfz: Sequence[NfzSpec]
) -> tuple[
    tuple[int, int, int],
    NDArray[np.bool_],
    list[tuple[NDArray[np.int64], NDArray[np.int64], float, float]],
]:
    dims = tuple(int(d) for d in shape)
    if len(dims) != 3 or min(dims) < 1:
        raise ValueError(f"shape must be three integers >= 1, got {tuple(shape)}")
    grid = (dims[0], dims[1], dims[2])
    mask = np.asarray(obstacle_mask)
    if mask.shape != grid or mask.dtype != np.bool_:
        raise ValueError(f"obstacle_mask must be a bool array of shape {grid}")
    mask = np.ascontiguousarray(mask)
    zones = []
    hi = np.asarray(grid, np.int64)
    for i, (boxes, voxels, ts, te) in enumerate(nfz):
        b = np.asarray(boxes, np.int64).reshape(-1, 6)
        v = np.asarray(voxels, np.int64).reshape(-1, 3)
        ts, te = float(ts), float(te)
        if not (np.isfinite(ts) and np.isfinite(te) and 0.0 <= ts <= te):
            raise ValueError(f"nfz[{i}]: need finite 0 <= t_start <= t_end, got [{ts}, {te}]")
        if len(v) and (v.min() < 0 or (v >= hi).any()):
            raise ValueError(f"nfz[{i}]: a voxel lies outside the grid {grid}")
        nonempty = b[np.all(b[:, 3:] > b[:, :3], axis=1)]
        if len(nonempty) and (nonempty[:, :3].min() < 0 or (nonempty[:, 3:] > hi).any()):
            raise ValueError(f"nfz[{i}]: a box lies outside the grid {grid}")
        zones.append((nonempty, v, ts, te))
    return grid, mask, zones


def _empty_table(grid: tuple[int, int, int], mask: NDArray[np.bool_]) -> SafeIntervals:
    """No NFZ: ``[0, inf)`` at every free voxel, nothing at obstacles (numpy only)."""
    n = grid[0] * grid[1] * grid[2]
    offsets = np.empty(n + 1, np.int64)
    offsets[0] = 0
    np.cumsum(np.logical_not(mask.reshape(-1)), dtype=np.int64, out=offsets[1:])
    k = int(offsets[-1])
    return SafeIntervals(offsets, np.zeros(k), np.full(k, np.inf), grid)


# --------------------------------------------------------------------------------------------
# Reference: pure Python/numpy, one voxel at a time
# --------------------------------------------------------------------------------------------


def _safe_pieces(blocked: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Closures of the connected pieces of ``[0, inf)`` minus the union of ``blocked``.

    A sweep over the elementary gaps between consecutive endpoints: a gap is safe iff its
    midpoint is in no blocked interval; neighbouring safe gaps join (the endpoint between them
    is blocked by zero-length intervals at most, which remove a single point). Zero-length
    blocked intervals are dropped first (they remove no open gap).
    """
    closed = [(a, b) for a, b in blocked if a < b]
    points = sorted({0.0, *(a for a, _ in closed), *(b for _, b in closed)})
    pieces: list[tuple[float, float]] = []
    for p, q in zip(points, [*points[1:], np.inf], strict=True):
        mid = p + 1.0 if q == np.inf else (p + q) / 2.0
        if any(a <= mid <= b for a, b in closed):
            continue
        if pieces and pieces[-1][1] == p:
            pieces[-1] = (pieces[-1][0], q)
        else:
            pieces.append((p, q))
    return pieces


def build_safe_intervals_reference(
    shape: Sequence[int], obstacle_mask: NDArray[np.bool_], nfz: Sequence[NfzSpec]
) -> SafeIntervals:
    """The same table as :func:`build_safe_intervals`, by a Python loop over voxels (tests)."""
    grid, mask, zones = _check_inputs(shape, obstacle_mask, nfz)
    regions = []
    for boxes, voxels, ts, te in zones:
        region = np.zeros(grid, np.bool_)
        for x0, y0, z0, x1, y1, z1 in boxes.tolist():
            region[x0:x1, y0:y1, z0:z1] = True
        region[voxels[:, 0], voxels[:, 1], voxels[:, 2]] = True
        regions.append((region.reshape(-1), ts, te))
    flat_mask = mask.reshape(-1)
    offsets = [0]
    starts: list[float] = []
    ends: list[float] = []
    for f in range(flat_mask.shape[0]):
        if not flat_mask[f]:
            pieces = _safe_pieces([(ts, te) for region, ts, te in regions if region[f]])
            starts.extend(s for s, _ in pieces)
            ends.extend(e for _, e in pieces)
        offsets.append(len(starts))
    return SafeIntervals(
        np.asarray(offsets, np.int64),
        np.asarray(starts, np.float64),
        np.asarray(ends, np.float64),
        grid,
    )


# --------------------------------------------------------------------------------------------
# Taichi kernels
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Kernels:
    count: Any
    scatter: Any
    merge: Any
    blocks: Any


@functools.cache
def _kernels() -> _Kernels:
    ti = taichi()

    def row_of(box: I32_2, row_start: I64_1, nb: int, g: I64, ny: int, nz: int) -> Any:
        # Row g of the NFZ boxes (a box has sx * sy rows of sz voxels along z): its box b
        # (the largest b with row_start[b] <= g; empty boxes have no rows and are skipped,
        # since the next box starts at the same row), and the flat index of its first voxel.
        lo = 0
        hi = nb
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if row_start[mid] <= g:
                lo = mid
            else:
                hi = mid
        local = ti.cast(g - row_start[lo], ti.i32)
        sy = box[lo, 4] - box[lo, 1]
        x = box[lo, 0] + local // sy
        y = box[lo, 1] + local % sy
        f0 = (ti.cast(x, ti.i64) * ny + y) * nz + box[lo, 2]
        return ti.Vector([lo, ti.cast(f0, ti.i32)], dt=ti.i32)

    row_f = compile_kernel(row_of, "func")

    def next_merged(nfz_t: F64_2, ids: I32_1, i: Template, e: int) -> Any:
        # The next of a voxel's NFZ intervals ids[i:e] (sorted by start) merged with those
        # that overlap or touch it, as (start, end); i moves past them.
        a = nfz_t[ids[i], 0]
        b = nfz_t[ids[i], 1]
        i += 1
        while i < e:
            if nfz_t[ids[i], 0] > b:
                break
            b = ti.max(b, nfz_t[ids[i], 1])
            i += 1
        return ti.Vector([a, b])

    merged_f = compile_kernel(next_merged, "func")

    def count(
        box: I32_2, row_start: I64_1, nb: int, base: I64, n_rows: int, ny: int, nz: int,
        obstacle: U8_1, counts: I32_1, touched: I32_1, n_touched: I32_1,
    ) -> None:  # fmt: skip
        # counts[f] += 1 per NFZ item on free voxel f; each voxel's first item appends f to
        # touched (in any order).
        for j in range(n_rows):
            bf = row_f(box, row_start, nb, base + ti.cast(j, ti.i64), ny, nz)
            for dz in range(box[bf[0], 5] - box[bf[0], 2]):
                f = bf[1] + dz
                # Nested, not ``and``: Taichi does not short-circuit by default.
                if obstacle[f] == 0:  # noqa: SIM102
                    if ti.atomic_add(counts[f], 1) == 0:
                        touched[ti.atomic_add(n_touched[0], 1)] = f

    def scatter(
        box: I32_2, row_start: I64_1, box_rank: I32_1, nb: int, base: I64, n_rows: int, ny: int,
        nz: int, obstacle: U8_1, slot: I32_1, t_off: I32_1, cursor: I32_1, ids: I32_1,
    ) -> None:  # fmt: skip
        # The rank of the NFZ of each item, into its voxel's row of the scratch table.
        for j in range(n_rows):
            bf = row_f(box, row_start, nb, base + ti.cast(j, ti.i64), ny, nz)
            rank = box_rank[bf[0]]
            for dz in range(box[bf[0], 5] - box[bf[0], 2]):
                f = bf[1] + dz
                if obstacle[f] == 0:
                    t = slot[f] - 1
                    ids[t_off[t] + ti.atomic_add(cursor[t], 1)] = rank

    def merge(t_off: I32_1, ids: I32_1, nfz_t: F64_2, n_safe: I32_1, n_touched: int) -> None:
        # Per touched voxel: insertion sort of its NFZ ranks (= by start time), then the
        # number of safe pieces between the merged NFZ intervals (as blocks writes them).
        for t in range(n_touched):
            o = t_off[t]
            e = t_off[t + 1]
            for i in range(o + 1, e):
                key = ids[i]
                j = i
                while j > o:
                    if ids[j - 1] <= key:
                        break
                    ids[j] = ids[j - 1]
                    j -= 1
                ids[j] = key
            c = 1
            prev = 0.0
            i = o
            while i < e:
                ab = merged_f(nfz_t, ids, i, e)
                if ab[0] > prev:
                    c += 1
                prev = ab[1]
            n_safe[t] = c

    def blocks(
        obstacle: U8_1, slot: I32_1, t_off: I32_1, ids: I32_1, nfz_t: F64_2, n_safe: I32_1,
        has_nfz: int, totals: I64_1, offsets: I64_1, starts: F64_1, ends: F64_1, n: int,
        block: int, n_blocks: int, write: Template,
    ) -> None:  # fmt: skip
        # Per block of voxels [b * block, (b + 1) * block). Not write: totals[b + 1] = the
        # number of its safe intervals. Write: serially from its prefix-summed start
        # totals[b], the offsets and the complement within [0, inf) of each voxel's merged
        # NFZ intervals (every gap between merged ones has positive length, the first one
        # [0, a] is kept only if a > 0).
        for blk in range(n_blocks):
            c = ti.cast(0, ti.i64)
            k = 0
            if ti.static(write):
                k = ti.cast(totals[blk], ti.i32)
            for f in range(blk * block, ti.min(blk * block + block, n)):
                if obstacle[f] == 0:
                    t = -1
                    if has_nfz != 0:
                        t = slot[f] - 1
                    if ti.static(write):
                        prev = 0.0
                        if t >= 0:
                            e = t_off[t + 1]
                            i = t_off[t]
                            while i < e:
                                ab = merged_f(nfz_t, ids, i, e)
                                if ab[0] > prev:
                                    starts[k] = prev
                                    ends[k] = ab[0]
                                    k += 1
                                prev = ab[1]
                        starts[k] = prev
                        ends[k] = ti.math.inf
                        k += 1
                    else:
                        m = 1
                        if t >= 0:
                            m = n_safe[t]
                        c += m
                if ti.static(write):
                    offsets[f + 1] = ti.cast(k, ti.i64)
            if ti.static(not write):
                totals[blk + 1] = c

    return _Kernels(
        count=compile_kernel(count, "kernel"),
        scatter=compile_kernel(scatter, "kernel"),
        merge=compile_kernel(merge, "kernel"),
        blocks=compile_kernel(blocks, "kernel"),
    )


def _chunks(total: int) -> list[tuple[int, int]]:
    return [(b, min(_ITEM_CHUNK, total - b)) for b in range(0, total, _ITEM_CHUNK)]


def build_safe_intervals(
    shape: Sequence[int], obstacle_mask: NDArray[np.bool_], nfz: Sequence[NfzSpec]
) -> SafeIntervals:
    """The SFI table of a grid (module docstring), with Taichi kernels.

    :param shape: ``(nx, ny, nz)``.
    :param obstacle_mask: ``bool`` array of ``shape``, ``True`` at static obstacles.
    :param nfz: one :data:`NfzSpec` ``(boxes (m, 6) int64, voxels (n, 3) int64, t_start,
        t_end)`` per temporal NFZ, active on the closed ``[t_start, t_end]``.
    :raises ValueError: on malformed input, or if the grid (with NFZs), the NFZ voxel items
        on free voxels or the table exceed ``2**31 - 1`` entries (Taichi's 32-bit indices).
    """
    grid, mask, zones = _check_inputs(shape, obstacle_mask, nfz)
    n = grid[0] * grid[1] * grid[2]
    _, ny, nz = grid
    # Zero-length NFZs split nothing (module docstring): leave them out. The others are
    # ranked by (t_start, t_end), so that sorting ranks sorts intervals by start.
    kept = [z for z in zones if z[2] < z[3] and (len(z[0]) or len(z[1]))]
    kept.sort(key=lambda z: (z[2], z[3]))
    obstacle = mask.reshape(-1).view(np.uint8)
    if n + _BLOCK > _INDEX_LIMIT:
        if kept:
            raise ValueError(f"grid of {n} voxels: the NFZ kernels index at most {_INDEX_LIMIT}")
        return _empty_table(grid, mask)
    k = _kernels()
    if not kept:
        none_i = np.zeros(1, np.int32)
        return _write_table(
            k, grid, obstacle, none_i, none_i, none_i, none_i, np.zeros((1, 2)), has_nfz=False
        )
    # Every NFZ as boxes (a single voxel is a 1 x 1 x 1 box), walked row by row along z.
    box = np.concatenate([np.concatenate([b, np.hstack([v, v + 1])]) for b, v, _, _ in kept])
    box = np.ascontiguousarray(box, np.int32)
    box_rank = np.concatenate(
        [np.full(len(b) + len(v), r, np.int32) for r, (b, v, _, _) in enumerate(kept)]
    )
    nfz_t = np.array([[ts, te] for _, _, ts, te in kept], np.float64)
    rows = (box[:, 3] - box[:, 0]).astype(np.int64) * (box[:, 4] - box[:, 1])
    row_start = np.zeros(len(box) + 1, np.int64)
    np.cumsum(rows, out=row_start[1:])
    n_rows = int(row_start[-1])
    nb = len(box)
    if nb > _INDEX_LIMIT:
        raise ValueError(f"{nb} NFZ boxes and voxels: at most {_INDEX_LIMIT}")
    items = int((rows * (box[:, 5] - box[:, 2])).sum())

    # 1. NFZ intervals covering each free voxel, and the list of voxels with any.
    counts = np.zeros(n, np.int32)
    touched = np.empty(min(items, n), np.int32)
    found = np.zeros(1, np.int32)
    for base, size in _chunks(n_rows):
        k.count(box, row_start, nb, base, size, ny, nz, obstacle, counts, touched, found)
    n_touched = int(found[0])
    touched = touched[:n_touched]
    per_touched = counts[touched]
    scratch = int(per_touched.sum(dtype=np.int64))
    if scratch > _INDEX_LIMIT:
        raise ValueError(
            f"{scratch} NFZ voxel-intervals: the kernels handle at most {_INDEX_LIMIT}"
        )
    # 2. Scatter the NFZ ranks into a scratch CSR over the touched voxels (rows in the order
    #    found). counts becomes the slot map: voxel -> its touched row + 1, 0 if untouched.
    t_off = np.zeros(n_touched + 1, np.int32)
    np.cumsum(per_touched, out=t_off[1:])
    del per_touched
    slot = counts
    slot[touched] = np.arange(1, n_touched + 1, dtype=np.int32)
    del touched
    cursor = np.zeros(n_touched, np.int32)
    ids = np.empty(scratch, np.int32)
    for base, size in _chunks(n_rows):
        k.scatter(
            box, row_start, box_rank, nb, base, size, ny, nz, obstacle, slot, t_off, cursor, ids
        )
    # 3. Sort each touched voxel's ranks; count its safe intervals (cursor is reused).
    n_safe = cursor
    if n_touched:
        k.merge(t_off, ids, nfz_t, n_safe, n_touched)
    return _write_table(k, grid, obstacle, slot, t_off, ids, n_safe, nfz_t, has_nfz=True)


def _write_table(
    k: _Kernels,
    grid: tuple[int, int, int],
    obstacle: NDArray[np.uint8],
    slot: NDArray[np.int32],
    t_off: NDArray[np.int32],
    ids: NDArray[np.int32],
    n_safe: NDArray[np.int32],
    nfz_t: NDArray[np.float64],
    *,
    has_nfz: bool,
) -> SafeIntervals:
    """Steps 4-5: count each block's safe intervals, prefix-sum the block totals, then write
    the offsets and intervals block by block (a two-level parallel scan)."""
    n = grid[0] * grid[1] * grid[2]
    n_blocks = -(-n // _BLOCK)
    totals = np.zeros(n_blocks + 1, np.int64)
    flag = 1 if has_nfz else 0
    none_i, none_f = np.zeros(1, np.int64), np.zeros(1, np.float64)
    k.blocks(
        obstacle, slot, t_off, ids, nfz_t, n_safe, flag, totals, none_i, none_f, none_f, n,
        _BLOCK, n_blocks, False,
    )  # fmt: skip
    np.cumsum(totals, out=totals)
    total = int(totals[-1])
    if total > _INDEX_LIMIT:
        raise ValueError(f"{total} safe intervals: the kernels write at most {_INDEX_LIMIT}")
    offsets = np.empty(n + 1, np.int64)
    offsets[0] = 0
    starts = np.empty(total, np.float64)
    ends = np.empty(total, np.float64)
    k.blocks(
        obstacle, slot, t_off, ids, nfz_t, n_safe, flag, totals, offsets, starts, ends, n,
        _BLOCK, n_blocks, True,
    )  # fmt: skip
    return SafeIntervals(offsets, starts, ends, grid)
