"""Static shortest flight distances from one voxel to every other: one Taichi kernel (Dijkstra).

The leg search's landmark heuristic (:mod:`dtapp.search.landmarks`) reads these fields. The graph
is the search's own: 26-connected moves between free voxels, of length ``|offset|`` voxel
edges, with the scenario's corner rule (the passability masks of :mod:`dtapp.kernels.sfipp`).
No-fly zones and other UAVs are left out: they only ever lengthen a flight, so the field is a
lower bound of every flight the search can make.

Bit-exactness with the pure-Python references (:mod:`dtapp.search.landmarks`): both settle voxels in
the same total order, the smallest ``(distance + guide, voxel index)`` first, relax the same
moves in the same order with lengths from the same array, and so compute the same float64
values. Unreachable voxels and obstacles get ``-1``.
"""

import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.grid import free_block_func
from dtapp.kernels.runtime import F64_1, I32_1, I64_1, U8_1, compile_kernel, taichi
from dtapp.kernels.sfipp_moves import OFFSETS, need_masks

UNREACHABLE = -1.0
_SETTLED = -2

MOVE_LENGTHS: NDArray[np.float64] = np.linalg.norm(OFFSETS.astype(np.float64), axis=1)
"""Length of move ``OFFSETS[j]`` in voxel edges (1, sqrt 2 or sqrt 3, correctly rounded)."""


@functools.cache
def _kernel() -> Any:
    ti = taichi()
    block_f = free_block_func()

    def less(k1: float, v1: int, k2: float, v2: int) -> Any:
        return k1 < k2 or (k1 == k2 and v1 < v2)

    less_f = compile_kernel(less, "func")

    def put(heap_k: F64_1, heap_v: I32_1, pos: I32_1, i: int, key: float, v: int) -> None:
        # heap entry i becomes (key, v)
        heap_k[i] = key
        heap_v[i] = v
        pos[v] = i

    put_f = compile_kernel(put, "func")

    def astar(
        free: U8_1,
        need: I64_1,
        dims: I64_1,
        lengths: F64_1,
        guide: F64_1,
        limits: F64_1,
        dist: F64_1,
        heap_k: F64_1,
        heap_v: I32_1,
        pos: I32_1,
        seen: I32_1,
        order: I32_1,
    ) -> None:
        # dims: nx, ny, nz, source, stamp in, [settled count] out. A voxel's dist/pos are
        # this run's only where seen == stamp (no clearing between runs). Order: key =
        # dist + guide, then voxel. limits: [bound] in, [smallest key left open] out.
        # order: the settled voxels, in the order they were settled.
        ti.loop_config(serialize=True)
        for _ in range(1):
            nx = ti.cast(dims[0], ti.i32)
            ny = ti.cast(dims[1], ti.i32)
            nz = ti.cast(dims[2], ti.i32)
            src = ti.cast(dims[3], ti.i32)
            stamp = ti.cast(dims[4], ti.i32)
            bound = limits[0]
            nyz = ny * nz
            seen[src] = stamp
            dist[src] = 0.0
            heap_k[0] = guide[src]
            heap_v[0] = src
            pos[src] = 0
            size = 1
            n_settled = 0
            while size > 0 and heap_k[0] <= bound:
                v = heap_v[0]
                d = dist[v]
                pos[v] = _SETTLED
                order[n_settled] = v
                n_settled += 1
                size -= 1
                if size > 0:  # sift the last entry down from the root
                    lk = heap_k[size]
                    lv = heap_v[size]
                    i = 0
                    while True:
                        c = 2 * i + 1
                        if c >= size:
                            break
                        if c + 1 < size and less_f(
                            heap_k[c + 1], heap_v[c + 1], heap_k[c], heap_v[c]
                        ):
                            c += 1
                        if not less_f(heap_k[c], heap_v[c], lk, lv):
                            break
                        put_f(heap_k, heap_v, pos, i, heap_k[c], heap_v[c])
                        i = c
                    put_f(heap_k, heap_v, pos, i, lk, lv)
                block = block_f(free, v // nyz, (v // nz) % ny, v % nz, nx, ny, nz)
                for j in range(26):
                    mask = ti.cast(need[j], ti.i32)
                    q = j
                    if j >= 13:
                        q = j + 1
                    u = v + (q // 9 - 1) * nyz + ((q // 3) % 3 - 1) * nz + (q % 3 - 1)
                    if (block & mask) == mask and guide[u] >= 0.0:
                        if seen[u] != stamp:
                            seen[u] = stamp
                            dist[u] = ti.math.inf
                            pos[u] = -1
                        nd = d + lengths[j]
                        if pos[u] != _SETTLED and nd < dist[u]:
                            dist[u] = nd
                            key = nd + guide[u]
                            i = pos[u]
                            if i == -1:
                                i = size
                                size += 1
                            while i > 0:  # sift up
                                p = (i - 1) // 2
                                if not less_f(key, u, heap_k[p], heap_v[p]):
                                    break
                                put_f(heap_k, heap_v, pos, i, heap_k[p], heap_v[p])
                                i = p
                            put_f(heap_k, heap_v, pos, i, key, u)
            limits[1] = ti.math.inf
            if size > 0:
                limits[1] = heap_k[0]
            dims[5] = n_settled

    def fill(
        guide: F64_1, dist: F64_1, pos: I32_1, seen: I32_1, dims: I64_1, limits: F64_1, out: F64_1
    ) -> None:
        # out = the run's distance where settled, else max(k - guide, 0); -1 where the guide's
        # landmark does not reach or nothing was left open (the run reached all it could)
        stamp = ti.cast(dims[4], ti.i32)
        k = limits[1]
        for v in range(out.shape[0]):
            if seen[v] == stamp and pos[v] == _SETTLED:
                out[v] = dist[v]
            elif guide[v] >= 0.0 and k < ti.math.inf:
                out[v] = ti.max(k - guide[v], 0.0)
            else:
                out[v] = UNREACHABLE

    return compile_kernel(astar, "kernel"), compile_kernel(fill, "kernel")


class FieldBuilder:
    """Distance fields over one grid: reusable scratch (32 bytes per voxel), no clearing.

    :meth:`full` is Dijkstra from a source to every voxel. :meth:`towards` is the exact
    field of a goal only near the optimal flights to it from a landmark whose full field is
    known (A* guided by that field, which is exact for this direction, stopped at a bound),
    and a proven lower bound elsewhere.
    """

    def __init__(self, free: NDArray[np.bool_], corner_cutting: bool) -> None:
        if free.ndim != 3:
            raise ValueError(f"free must be three-dimensional, got shape {free.shape}")
        self.shape = (int(free.shape[0]), int(free.shape[1]), int(free.shape[2]))
        self._free3 = np.asarray(free, np.bool_)
        n = self._free3.size
        self._free = np.ascontiguousarray(free, np.uint8).reshape(-1)
        self._need = need_masks(corner_cutting)
        self._zero = np.zeros(n, np.float64)
        self._dist = np.zeros(n, np.float64)
        self._heap_k = np.zeros(n, np.float64)
        self._heap_v = np.zeros(n, np.int32)
        self._pos = np.zeros(n, np.int32)
        self._seen = np.zeros(n, np.int32)
        self._order = np.zeros(n, np.int32)
        self._stamp = 0

    def _flat(self, source: tuple[int, int, int]) -> int:
        x, y, z = (int(c) for c in source)
        nx, ny, nz = self.shape
        if not (0 <= x < nx and 0 <= y < ny and 0 <= z < nz) or not self._free3[x, y, z]:
            raise ValueError(f"source {source} is not a free voxel of the grid {self.shape}")
        return (x * ny + y) * nz + z

    def _settle(
        self, source: int, guide: NDArray[np.float64], bound: float
    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Run the search; its dims (settled count last) and limits (open key last)."""
        self._stamp += 1
        if self._stamp >= 2**31 - 1:
            self._seen.fill(0)
            self._stamp = 1
        nx, ny, nz = self.shape
        dims = np.array([nx, ny, nz, source, self._stamp, 0], np.int64)
        limits = np.array([bound, 0.0], np.float64)
        astar, _ = _kernel()
        astar(
            self._free, self._need, dims, MOVE_LENGTHS, guide, limits, self._dist,
            self._heap_k, self._heap_v, self._pos, self._seen, self._order,
        )  # fmt: skip
        return dims, limits

    def _run(
        self, source: int, guide: NDArray[np.float64], bound: float, out: NDArray[np.float64]
    ) -> None:
        dims, limits = self._settle(source, guide, bound)
        _, fill = _kernel()
        fill(guide, self._dist, self._pos, self._seen, dims, limits, out)

    def full(self, source: tuple[int, int, int]) -> NDArray[np.float64]:
        """``(nx ny nz,)`` shortest distance in voxel edges from ``source`` (flat, C order)
        to every voxel; ``-1`` where no flight reaches (obstacles included)."""
        out = np.empty(self._free.size, np.float64)
        self._run(self._flat(source), self._zero, np.inf, out)
        return out

    def towards(
        self,
        goal: tuple[int, int, int],
        guide: NDArray[np.float64],
        slack: float,
        out: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64]:
        """A lower bound of the distance to ``goal`` from every voxel, exact where the
        distance plus ``guide`` (the full field of a landmark ``L``) is at most
        ``guide[goal] + slack``: the voxels within ``slack`` of a shortest flight between
        ``goal`` and ``L``. Elsewhere ``max(0, k - guide)`` with ``k`` the smallest key left
        open (every unsettled voxel's distance plus guide is at least ``k``); ``-1`` where
        ``L`` cannot reach. Written into ``out`` (C-contiguous) when given."""
        source = self._flat(goal)
        if guide[source] < 0:
            raise ValueError(f"goal {goal} is not reachable from the guiding landmark")
        if out is None:
            out = np.empty(self._free.size, np.float64)
        if out.shape != (self._free.size,) or not out.flags.c_contiguous:
            raise ValueError("out must be a C-contiguous row of one value per voxel")
        self._run(source, np.ascontiguousarray(guide), float(guide[source]) + slack, out)
        return out

    def settled_towards(
        self, goal: tuple[int, int, int], guide: NDArray[np.float64], slack: float
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], float]:
        """:meth:`towards` without writing a row: the voxels it makes exact (flat), their
        distances, and ``k``. Every other voxel's value in :meth:`towards` is
        ``max(0, k - guide)`` where ``guide >= 0`` and ``k`` is finite, else ``-1``: a caller
        can derive it where it is needed instead of writing every voxel."""
        source = self._flat(goal)
        if guide[source] < 0:
            raise ValueError(f"goal {goal} is not reachable from the guiding landmark")
        guide = np.ascontiguousarray(guide)
        dims, limits = self._settle(source, guide, float(guide[source]) + slack)
        cells = self._order[: int(dims[5])].astype(np.int64)
        return cells, self._dist[cells], float(limits[1])


def distance_field(
    free: NDArray[np.bool_], source: tuple[int, int, int], corner_cutting: bool
) -> NDArray[np.float64]:
    """``(nx ny nz,)`` shortest distance in voxel edges from ``source`` (flat, C order) to
    every voxel; ``-1`` where no flight reaches (obstacles included)."""
    return FieldBuilder(free, corner_cutting).full(source)
