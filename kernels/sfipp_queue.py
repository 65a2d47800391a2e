"""The open list of the SFIPP-ST kernels: a binary min-heap in the reference's order.

The order is :mod:`dtapp.search.sfipp_reference`'s ``(c, behind, f, at_f, -g, seq)``: soft
conflicts ``c`` first, then ``behind`` (1 for the deferred neighbours of Algorithm 2 under
``defer``), ``f`` rounded down to :data:`ORDER_QUANTUM`, then ``at_f`` (1 for them under
``partial``: after the nodes of equal ``f``), deeper first, first pushed first. An entry packs
``c << 2 | behind << 1 | at_f`` into one i32 key (``entry``; ``c`` saturates at
:data:`C_MAX`), keeps ``f`` and the tie value ``g`` as f64 and the node id;
:func:`queue_funcs`' ``order`` computes ``(f, tie)``, with the goal windows of
:mod:`dtapp.search.goal_windows` when the search has traffic.
"""

import functools
from dataclasses import dataclass
from typing import Any

from dtapp.kernels.runtime import F64_2, I32_2, Template, compile_kernel, taichi
from dtapp.kernels.sfipp_layout import POLICY_DEFER

ORDER_QUANTUM = 2.0**-24
"""Seconds to which the search order rounds ``f`` down (see :mod:`dtapp.search.sfipp_reference`)."""
_ORDER_SCALE = 1.0 / ORDER_QUANTUM
RAISED = 2.0**34
"""Tie values of raised states (:mod:`dtapp.search.sfipp_reference`) are ``RAISED - (h RAISED_H +
g)``: above every plain tie (``g``), larger for a smaller ``h``, then for an earlier ``g``
(resolved to about 4e-6 s)."""
RAISED_H = 2.0**18
C_SHIFT = 29
"""Heap keys are ``c << 2 | behind << 1 | at_f`` (one i32; see ``entry``)."""
C_MAX = (1 << C_SHIFT) - 1
"""Conflict counts saturate here (never reached: it would take a billion meetings)."""


@dataclass(frozen=True)
class QueueFuncs:
    push: Any
    """``push(heap_i, heap_f, size, key, f, tie, seq, node) -> size``."""
    pop: Any
    """``pop(heap_i, heap_f, size) -> size``: removes the root (the caller has read it)."""
    order: Any
    """``order(traffic, blocks, n_blk, c, g, h, weight, at_goal)``: ``(f, tie)``."""
    entry: Any
    """``entry(c, tier, policy)``: the heap key of a node (tier 0) or of a node's deferred
    neighbours (tier 1) under the pruning policy."""
    tier: Any
    """``tier(key)``: 1 for the deferred entry of a node, else 0."""


@functools.cache
def queue_funcs() -> QueueFuncs:
    ti = taichi()

    def less(t1: int, f1: float, g1: float, s1: int, t2: int, f2: float, g2: float, s2: int) -> Any:
        # (t1 >> 1, f1, t1 & 1, -g1, s1) < (t2 >> 1, f2, t2 & 1, -g2, s2), as Python
        # compares tuples: the reference's (c, behind, f, at_f, rank, seq) with t = entry.
        r = 0
        a1 = t1 >> 1
        a2 = t2 >> 1
        b1 = t1 & 1
        b2 = t2 & 1
        if a1 < a2 or (
            a1 == a2
            and (
                f1 < f2
                or (f1 == f2 and (b1 < b2 or (b1 == b2 and (g1 > g2 or (g1 == g2 and s1 < s2)))))
            )
        ):
            r = 1
        return r

    def entry(c: int, tier: int, policy: int) -> Any:
        # c << 2, and for a deferred entry (tier 1) bit 1 under "defer" (behind every node of
        # as few conflicts) or bit 0 under "partial" (at its own f, after the nodes of equal f)
        bits = 0
        if tier != 0:
            bits = 1
            if policy == POLICY_DEFER:
                bits = 2
        return c * 4 + bits

    def tier_of(key: int) -> Any:
        r = 0
        if (key & 3) != 0:
            r = 1
        return r

    less_f = compile_kernel(less, "func")

    def move(heap_i: I32_2, heap_f: F64_2, to: int, fr: int) -> None:
        heap_i[to, 0] = heap_i[fr, 0]
        heap_i[to, 1] = heap_i[fr, 1]
        heap_i[to, 2] = heap_i[fr, 2]
        heap_f[to, 0] = heap_f[fr, 0]
        heap_f[to, 1] = heap_f[fr, 1]

    def put(
        heap_i: I32_2, heap_f: F64_2, i: int, t: int, f: float, g: float, s: int, nd: int
    ) -> None:
        heap_i[i, 0] = t
        heap_i[i, 1] = s
        heap_i[i, 2] = nd
        heap_f[i, 0] = f
        heap_f[i, 1] = g

    move_f = compile_kernel(move, "func")
    put_f = compile_kernel(put, "func")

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
            move_f(heap_i, heap_f, i, p)
            i = p
        put_f(heap_i, heap_f, i, t, f, g, s, nd)
        return size + 1

    def pop(heap_i: I32_2, heap_f: F64_2, size: int) -> Any:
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
            move_f(heap_i, heap_f, i, c)
            i = c
        if last > 0:
            put_f(heap_i, heap_f, i, t, f, g, s, nd)
        return last

    def first_clear(blocks: F64_2, n_blk: int, t: float) -> Any:
        # dtapp.search.goal_windows.first_clear: the first instant >= t in no blocked interval.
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

    def order(
        traffic: Template, blocks: Template, n_blk: int, c: int, g: float, h: float,
        weight: float, at_goal: int,
    ) -> Any:  # fmt: skip
        # (f, the heap's tie value, larger first) as dtapp.search.sfipp_reference's key(): f is
        # g + w h, for conflict-free states (with traffic) no earlier than the first instant
        # a conflict-free arrival is possible plus (w - 1) h (dtapp.search.goal_windows);
        # ties: g (deepest first), with blocked times the goal first, then raised states
        # nearest the goal first and a state's labels earliest first
        f = g + weight * h
        tie = g
        if ti.static(traffic):  # noqa: SIM102 (static branch)
            if n_blk > 0:
                if at_goal != 0:
                    tie = ti.math.inf
                elif c == 0:
                    clear = first_clear_f(blocks, n_blk, g + h) + (weight - 1.0) * h
                    if clear > f:
                        f = clear
                        tie = RAISED - (h * RAISED_H + g)
        return ti.Vector([f, tie])

    return QueueFuncs(
        push=compile_kernel(push, "func"),
        pop=compile_kernel(pop, "func"),
        order=compile_kernel(order, "func"),
        entry=compile_kernel(entry, "func"),
        tier=compile_kernel(tier_of, "func"),
    )
