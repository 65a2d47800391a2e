"""Dominance labels of the SFIPP-ST search with traffic (the paper's Sec. 4.2, Algorithm 1).

The reference (:mod:`dtapp.search.sfipp_reference`) keeps, per state and conflict bucket
``0..BUCKETS-1``, the best open node's ``(g, free_until)`` and the last ``CLOSED_LABELS``
expanded ones; a new node is dominated when one of those, in a bucket of no more conflicts,
arrived no later and stays free until the new one arrives. Here a state touched in a search
gets a *slot* (``mark[k] = (generation, -1 - slot)``, negative so that the search without
traffic never mistakes it for a stamp), and a slot holds one row per bucket (columns
``S_*``); closed labels are replaced round robin by the global expansion count, as the
reference does. ``free_until`` is computed lazily, when a test first needs it: it lies in
``[g, g + max_traffic_wait]``, so most tests are decided by ``g`` alone.
"""

import functools
from dataclasses import dataclass
from typing import Any

from dtapp.kernels.runtime import F64_2, I32_1, I32_2, Template, compile_kernel, taichi
from dtapp.kernels.traffic_queries import query_funcs

BUCKETS = 4
"""Conflict buckets of the dominance test (``dtapp.search.sfipp_reference.BUCKETS``)."""
CLOSED_LABELS = 4
"""Expanded arrivals remembered per (state, bucket) (``dtapp.search.sfipp_reference``)."""
S_OPEN_G, S_OPEN_U, S_LAB_G = 0, 1, 2
S_LAB_U = S_LAB_G + CLOSED_LABELS
S_COUNT = S_LAB_U + CLOSED_LABELS
S_BOUND = S_COUNT
"""Offset from a label's until column to its flag: 1 when the value is only a lower bound."""
SLOT_COLS = S_BOUND + S_LAB_U + CLOSED_LABELS
"""Per (state, bucket) label row: the best open node's ``(g, free_until)``, the closed
labels' ``g`` then ``free_until`` values, the number of closed labels (``free_until`` NaN
while not yet computed)."""
STAMP_LIMIT = (1 << 31) - 2


@dataclass(frozen=True)
class LabelFuncs:
    dominated: Any
    """``dominated(q, mark, tslot, st, bucket, g, gen, with_open, p, horizon) -> i32``."""
    slot_row: Any
    """``slot_row(mark, tslot, st, gen, n_slots)``: the first row of ``st``'s slot, taking
    slot ``n_slots`` (a variable, then counted) when ``st`` has none in this search."""
    close: Any
    """``close(tslot, row, g, takeoff, expanded)``: remember the expanded node's label."""
    next_stamp: Any
    """``next_stamp(tmark, stamp, n_mark)``: a fresh distinct-UAV stamp (near the i32 limit
    the marks are cleared and it restarts at 1)."""


@functools.cache
def label_funcs() -> LabelFuncs:
    ti = taichi()
    fn = query_funcs()

    def dominated(
        q: Template, mark: I32_2, tslot: F64_2, st: int, bucket: int, g: float, gen: int,
        with_open: int, p: Any, horizon: float,
    ) -> Any:  # fmt: skip
        # dtapp.search.sfipp_reference's dominated(): over buckets 0..bucket of state st (voxel at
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
                count = ti.cast(tslot[row, S_COUNT], ti.i32)
                lab = 0
                while lab <= CLOSED_LABELS and r == 0:  # CLOSED_LABELS: the open node
                    col = -1
                    g1 = 0.0
                    if lab < count:
                        col = S_LAB_U + lab
                        g1 = tslot[row, S_LAB_G + lab]
                    elif lab == CLOSED_LABELS and with_open != 0:  # noqa: SIM102
                        if tslot[row, S_OPEN_G] <= g:
                            col = S_OPEN_U
                            g1 = tslot[row, S_OPEN_G]
                    if col >= 0:
                        until = tslot[row, col]
                        lower = tslot[row, col + S_BOUND] != 0.0
                        if not ti.math.isnan(until) and (g <= until or not lower):
                            if g <= until:
                                r = 1
                        elif bounded and g <= g1:
                            r = 1
                        elif not bounded:
                            until = fn.free_until(q, p, g1, g1 + horizon)
                            tslot[row, col] = until
                            tslot[row, col + S_BOUND] = 0.0
                            if g <= until:
                                r = 1
                        elif g <= g1 + horizon:
                            until = fn.free_until(q, p, g1, g)
                            tslot[row, col] = until
                            tslot[row, col + S_BOUND] = ti.select(until >= g, 1.0, 0.0)
                            if g <= until:
                                r = 1
                    lab += 1
                b += 1
        return r

    def slot_row(mark: I32_2, tslot: F64_2, st: int, gen: int, n_slots: Template) -> Any:
        if mark[st, 0] != gen:
            mark[st, 0] = gen
            mark[st, 1] = -1 - n_slots  # negative: never equal to a generation stamp
            for b in range(BUCKETS):
                row = n_slots * BUCKETS + b
                tslot[row, S_OPEN_G] = ti.math.inf  # no open node: g1 <= g never holds
                tslot[row, S_COUNT] = 0.0
            n_slots += 1
        return (-1 - mark[st, 1]) * BUCKETS

    def close(tslot: F64_2, row: int, g: float, takeoff: float, expanded: Any) -> None:
        # the closed label (g, free_until): on the ground the wait meets nobody; the open
        # node's value if it is this node; else computed when first needed
        until = ti.math.nan
        lower = 0.0
        if takeoff == -ti.math.inf:
            until = ti.math.inf
        elif tslot[row, S_OPEN_G] == g:
            until = tslot[row, S_OPEN_U]
            lower = tslot[row, S_OPEN_U + S_BOUND]
        # remembered round robin over the last CLOSED_LABELS
        count = ti.cast(tslot[row, S_COUNT], ti.i32)
        lab = ti.cast(expanded % CLOSED_LABELS, ti.i32)
        if count < CLOSED_LABELS:
            lab = count
            tslot[row, S_COUNT] = ti.cast(count + 1, ti.f64)
        tslot[row, S_LAB_G + lab] = g
        tslot[row, S_LAB_U + lab] = until
        tslot[row, S_LAB_U + lab + S_BOUND] = lower

    def next_stamp(tmark: I32_1, stamp: int, n_mark: int) -> Any:
        r = stamp + 1
        if r >= STAMP_LIMIT:
            for i in range(n_mark):
                tmark[i] = 0
            r = 1
        return r

    return LabelFuncs(
        dominated=compile_kernel(dominated, "func"),
        slot_row=compile_kernel(slot_row, "func"),
        close=compile_kernel(close, "func"),
        next_stamp=compile_kernel(next_stamp, "func"),
    )
