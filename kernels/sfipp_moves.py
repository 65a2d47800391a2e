"""Where an SFIPP-ST node may move, and how far its goal is (the paper's Sec. 4.2-4.3).

Per expansion the 27-bit mask of free voxels in the 3x3x3 block round the node is read once
(:func:`dtapp.kernels.grid.free_block_func`); move ``j`` is passable when every voxel of
``need[j]`` is free (:func:`need_masks`: the target alone with corner cutting, the 8 corners
of the move's bounding box without, as the reference). Algorithm 2's directional pruning is
a table, one 26-bit mask of promising moves per goal-direction sector; the kernel applies
the state-dependent parts (the goal is always kept; ``fallback``, ``defer`` or ``partial``).
The heuristic is ``dtapp.search.legs.heuristic_time`` with
``dtapp.search.landmarks.LandmarkTable.bound``, operation for operation.
"""

import functools
import itertools
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.grid import free_block_func
from dtapp.kernels.runtime import Template, compile_kernel, taichi
from dtapp.kernels.sfipp_layout import (
    F_DUR,
    F_LAZY_K,
    F_LAZY_ROW,
    F_LM,
    F_LM_MARGIN,
    I_KEEP,
    I_NEED,
    LAZY,
    POLICY_PARTIAL,
)

# Kernels freeze globals as constants; these are read inside Taichi functions.
LAZY_K = LAZY
UNREACHABLE_K = -1.0

OFFSETS: NDArray[np.int64] = np.array(
    [d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)], dtype=np.int64
)
"""The 26 moves in expansion order (equal to ``dtapp.search.pruning.OFFSETS``; a test checks)."""


def need_masks(corner_cutting: bool) -> NDArray[np.int64]:
    """Per move ``j``: the bits (in the 3x3x3 block, bit ``9(dx+1) + 3(dy+1) + dz+1``) of the
    voxels that must be free. With corner cutting only the target; without, every voxel
    ``here + (a dx, b dy, c dz)`` for ``a, b, c`` in ``{0, 1}`` (the reference's rule)."""
    need = np.zeros(26, np.int64)
    for j, (dx, dy, dz) in enumerate(OFFSETS.tolist()):
        corners = itertools.product((0, 1), repeat=3) if not corner_cutting else [(1, 1, 1)]
        for a, b, c in corners:
            need[j] |= 1 << (9 * (a * dx + 1) + 3 * (b * dy + 1) + (c * dz + 1))
    return need


class Leg(NamedTuple):
    """The fixed values of one search, inside the kernel (Taichi variables and arrays)."""

    free: Any
    ints: Any
    floats: Any
    lm: Any
    """``(L, voxels)`` landmark fields; ``n_lm`` of them are used."""
    nx: Any
    ny: Any
    nz: Any
    gx: Any
    gy: Any
    gz: Any
    goal_f: Any
    policy: Any
    """0: ``fallback``, 1: ``defer``, 2: ``partial`` (``POLICY_*``)."""
    kind: Any
    """Heuristic: 0 octile, 1 euclidean."""
    ca: Any
    cb: Any
    vs: Any
    speed: Any
    n_lm: Any


@dataclass(frozen=True)
class MoveFuncs:
    moves: Any
    """``moves(leg, cf, cx, cy, cz, tier)``: ``(to relax, valid, promising)`` 26-bit masks."""
    heuristic: Any
    """``heuristic(leg, x, y, z)``: seconds to the goal, a lower bound."""
    next_up: Any
    """``next_up(x)``: ``math.nextafter(x, inf)`` for finite ``x``."""
    deferred: Any
    """``deferred(leg, order, mv, g, cx, cy, cz, weight)``: ``(f, tie)`` of a node's deferred
    entry: under ``defer`` its own ``order``; under ``partial`` the least ``(g + d) + w h``
    over its deferred moves (none departs before ``g``, so no node they push is ordered
    before it: partial-expansion A*) and tie ``g``."""


@functools.cache
def move_funcs() -> MoveFuncs:
    ti = taichi()
    block_f = free_block_func()

    def sign(v: int) -> Any:
        r = 0
        if v > 0:
            r = 1
        elif v < 0:
            r = -1
        return r

    sign_f = compile_kernel(sign, "func")

    def moves(leg: Template, cf: int, cx: int, cy: int, cz: int, tier: int) -> Any:
        # Algorithm 2 for this node.
        nyz = leg.ny * leg.nz
        block = block_f(leg.free, cx, cy, cz, leg.nx, leg.ny, leg.nz)
        sector = (
            (sign_f(leg.gx - cx) + 1) * 9 + (sign_f(leg.gy - cy) + 1) * 3 + sign_f(leg.gz - cz) + 1
        )
        valid = 0
        promising = 0
        keep = ti.cast(leg.ints[I_KEEP + sector], ti.i32)
        for j in range(26):
            need = ti.cast(leg.ints[I_NEED + j], ti.i32)
            if (block & need) == need:
                valid |= 1 << j
                q = j
                if j >= 13:
                    q = j + 1
                tf = cf + (q // 9 - 1) * nyz + ((q // 3) % 3 - 1) * leg.nz + (q % 3 - 1)
                if ((keep >> j) & 1) != 0 or tf == leg.goal_f:
                    promising |= 1 << j
        relax = promising
        if tier == 1:
            relax = valid & ~promising
        elif leg.policy == 0 and promising == 0:
            relax = valid
        return ti.Vector([relax, valid, promising], dt=ti.i32)

    def lazy_value(leg: Template, f: int) -> Any:
        # a goal row's derived value (kernels.distance_field.LAZY)
        g = ti.cast(leg.floats[F_LAZY_ROW], ti.i32)
        k = leg.floats[F_LAZY_K]
        value = UNREACHABLE_K
        if g >= 0:
            guide = leg.lm[g, f]
            if guide >= 0.0 and k < ti.math.inf:
                value = ti.max(k - guide, 0.0)
        return value

    lazy_value_f = compile_kernel(lazy_value, "func")

    def heuristic(leg: Template, x: int, y: int, z: int) -> Any:
        a = ti.abs(x - leg.gx)
        b = ti.abs(y - leg.gy)
        c = ti.abs(z - leg.gz)
        lo = ti.min(a, ti.min(b, c))
        hi = ti.max(a, ti.max(b, c))
        md = a + b + c - lo - hi
        dist = 0.0
        if leg.kind == 0:
            dist = leg.ca * ti.cast(lo, ti.f64) + leg.cb * ti.cast(md, ti.f64) + ti.cast(hi, ti.f64)
        else:
            dist = ti.sqrt(ti.cast(lo * lo + md * md + hi * hi, ti.f64))
        if leg.n_lm > 0:
            f = (x * leg.ny + y) * leg.nz + z
            best = 0.0
            for li in range(leg.n_lm):
                b_ = leg.floats[F_LM + li]
                if b_ >= 0.0:  # an unused row is not read (one cache miss less per row)
                    a_ = leg.lm[li, f]
                    if a_ == LAZY_K:
                        a_ = lazy_value_f(leg, f)
                    if a_ >= 0.0:
                        best = ti.max(best, ti.abs(a_ - b_))
            dist = ti.max(dist, best - leg.floats[F_LM_MARGIN])
        return dist * leg.vs / leg.speed

    def next_up(x: float) -> Any:
        r = x
        if x == 0.0:
            r = ti.bit_cast(ti.cast(1, ti.i64), ti.f64)
        elif x > 0.0:
            r = ti.bit_cast(ti.bit_cast(x, ti.i64) + 1, ti.f64)
        else:
            r = ti.bit_cast(ti.bit_cast(x, ti.i64) - 1, ti.f64)
        return r

    heuristic_f = compile_kernel(heuristic, "func")

    def deferred(
        leg: Template, order: Any, mv: Any, g: float, cx: int, cy: int, cz: int, weight: float
    ) -> Any:
        r = order
        if leg.policy == POLICY_PARTIAL:
            moves = mv[1] & ~mv[2]
            best = ti.math.inf
            for j in range(26):
                if ((moves >> j) & 1) != 0:
                    q = j
                    if j >= 13:
                        q = j + 1
                    h = heuristic_f(leg, cx + q // 9 - 1, cy + (q // 3) % 3 - 1, cz + q % 3 - 1)
                    best = ti.min(best, (g + leg.floats[F_DUR + j]) + weight * h)
            r = ti.Vector([best, g])
        return r

    return MoveFuncs(
        moves=compile_kernel(moves, "func"),
        heuristic=heuristic_f,
        next_up=compile_kernel(next_up, "func"),
        deferred=compile_kernel(deferred, "func"),
    )
