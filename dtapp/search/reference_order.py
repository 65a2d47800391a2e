"""The order of the reference leg search's OPEN list (:mod:`dtapp.search.sfipp_reference`
states it: fewest conflicts first, then ``behind``, the rounded ``f``, ``at_f``, the rank
and insertion order) and its small move helpers: which moves are passable, where they lead."""

from __future__ import annotations

import math

from dtapp.kernels.sfipp import ORDER_QUANTUM
from dtapp.search.legs import SearchSpace
from dtapp.search.pruning import OFFSETS

Cell = tuple[int, int, int]

_ORDER_SCALE = 1.0 / ORDER_QUANTUM


def order_key(f: float) -> float:
    """``f`` rounded down to a multiple of ``ORDER_QUANTUM`` (exact: a power of two)."""
    return math.floor(f * _ORDER_SCALE) / _ORDER_SCALE if math.isfinite(f) else f


def order_entry(
    c: int, deferred: bool, policy: str, f: float, rank: float, seq: int, n: int
) -> tuple[int, int, float, int, float, int, int]:
    """OPEN's entry for node ``n``, ordered ``(c, behind, f, at_f, rank, seq)``: a deferred
    expansion (``deferred``) is *behind* every node of as few conflicts under ``defer`` and
    at its own ``f`` (*at_f*: after the nodes of equal ``f``) under ``partial``."""
    behind = deferred and policy == "defer"
    return (c, int(behind), f, int(deferred and not behind), rank, seq, n)


def departure_at(x: float, d: float, s: float) -> float:
    """``x``, nudged up by ulps until the move's midpoint is not before ``s``."""
    while 0.5 * (x + (x + d)) < s:
        x = math.nextafter(x, math.inf)
    return x


def step(c: Cell, j: int) -> Cell:
    o = OFFSETS[j]
    return (c[0] + int(o[0]), c[1] + int(o[1]), c[2] + int(o[2]))


def moves_to(c: Cell, j: int, target: Cell) -> bool:
    return step(c, j) == target


def passable(space: SearchSpace, c: Cell, j: int) -> bool:
    """Whether move ``j`` from ``c`` stays on the grid, in free voxels and, without corner
    cutting, clear of every voxel its bounding box touches."""
    nx, ny, nz = space.shape
    x, y, z = c
    dx, dy, dz = (int(v) for v in OFFSETS[j])
    tx, ty, tz = x + dx, y + dy, z + dz
    if not (0 <= tx < nx and 0 <= ty < ny and 0 <= tz < nz) or not space.free[tx, ty, tz]:
        return False
    if space.corner_cutting:
        return True
    for a in (0, 1):
        for b in (0, 1):
            for cc in (0, 1):
                if not space.free[x + a * dx, y + b * dy, z + cc * dz]:
                    return False
    return True
