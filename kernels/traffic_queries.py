"""What the search asks about soft obstacles, as Taichi functions (the paper's Sec. 4.1).

The specification is the NumPy reference's
(:class:`dtapp.search.reference_traffic.ReferenceTraffic`, over :mod:`dtapp.kernels.occupancy`):
each query here answers bit for bit what it answers. The
index (:class:`dtapp.kernels.traffic.TrafficIndex`) lists every segment in the hash-grid
cells (time bucket x horizontal cell) its box covers; a query visits every entry of the
cells its own box and time span cover (a superset of the reference's candidates), each
segment once (in the first cell it shares with the query), and the exact geometry
(:mod:`dtapp.kernels.traffic_geometry`) decides.

One walk serves every query: :func:`query_funcs`' ``walk`` takes a :class:`Visitor`, the
query's per-segment test and its per-time-bucket stop rule, as compile-time arguments, and
the query's state (a tuple of Taichi variables, updated in place). The arrays of the index
and the asking UAV travel as one :class:`Query` bundle.
"""

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.hashgrid import hash_funcs
from dtapp.kernels.occupancy import PLAN_MARGIN
from dtapp.kernels.runtime import (
    F64_1,
    F64_2,
    I32_1,
    I32_2,
    Template,
    compile_kernel,
    taichi,
)
from dtapp.kernels.traffic_geometry import geometry_funcs

if TYPE_CHECKING:
    from dtapp.kernels.traffic import TrafficIndex

WINDOWS = 1024
"""Most distinct move windows one free-departure query keeps (beyond: no free departure
found, where the reference would look further)."""
EXITS = 8
"""Most ground take-off candidates one query returns (the earliest)."""
HARD = 1 << 27
"""Added once to a count that meets a *hard* row (``TrafficIndex.insert``'s ``hard``): a
count at or above it means the move meets an obstacle the search may not touch. Counts of
distinct UAVs stay far below it, and two such counts plus a node's own stay below
:data:`~dtapp.kernels.sfipp_queue.C_MAX`."""
ALIVE_HARD = 2
"""The pool's ``alive`` column of a hard row's segments (1: soft, 0: dead)."""
LATE_MARGIN = 1e-3
"""Seconds a late entry (``SearchOptions.late_entries``) departs after the instant the
traffic it waits for is out of reach: the UAV it let pass then has every way of leaving
that opens the gap, and none that float noise closes."""
# Kernels freeze globals as constants; these are read inside Taichi functions.
PLAN_MARGIN_K = PLAN_MARGIN
HARD_K = HARD
ALIVE_HARD_K = ALIVE_HARD
LATE_MARGIN_K = LATE_MARGIN


class Query(NamedTuple):
    """A query's view of a :class:`~dtapp.kernels.traffic.TrafficIndex`, inside a kernel."""

    seg_f: Any
    seg_i: Any
    ent: Any
    head: Any
    radius: Any
    mark: Any
    """Per UAV, the stamp of the last count that met it."""
    win: Any
    """``(WINDOWS, 2)`` scratch of the free-departure query."""
    exo: Any
    """``(EXITS,)`` the take-off candidates of the last ``exits`` query."""
    pr: Any
    """Vector (cell, bucket, slot mask, reach of the others, safety buffer)."""
    me_row: Any
    """The asking UAV's fleet row (its own segments are skipped; -1: none)."""
    me_r: Any
    """The asking UAV's radius."""


class Visitor(NamedTuple):
    """What one query does on the walk (each a Taichi function)."""

    wants: Any
    """``(q, k, st) -> i32``: whether segment ``k`` is examined (before its geometry is read)."""
    segment: Any
    """``(q, k, q0, u, a, b, rho, st)``: examine segment ``k`` (from ``q0`` at ``a`` with
    velocity ``u`` until ``b``; ``rho`` the planning separation)."""
    bucket: Any
    """``(q, tb, last, st) -> i32``: after time bucket ``tb`` (of ``..last``), whether the
    answer is final."""


class _Count(NamedTuple):
    here: Any
    vel: Any
    g: Any
    hover: Any
    x: Any
    d: Any
    stamp: Any
    met: Any


class _Hover(NamedTuple):
    here: Any
    g: Any
    wait: Any
    stamp: Any
    met: Any


class _Until(NamedTuple):
    p: Any
    g: Any
    until: Any


class _Departure(NamedTuple):
    here: Any
    there: Any
    vel: Any
    g: Any
    hover: Any
    d: Any
    x_max: Any
    wait: Any
    margin: Any
    x: Any
    after: Any
    n: Any
    overflow: Any
    latest: Any


class _Exits(NamedTuple):
    p: Any
    t_from: Any
    t_to: Any
    n: Any


class Gathered(NamedTuple):
    """The state of the ``gather`` visitor: segment indices into ``out`` (the first ``cap``),
    ``n`` (a variable) counts them."""

    out: Any
    cap: Any
    n: Any


@dataclass(frozen=True)
class QueryFuncs:
    walk: Any
    """``walk(q, qt, last, qx, x_end, qy, y_end, on, st)``: the visitor ``on`` over the
    segments listed in cells ``[qt, last] x [qx, x_end] x [qy, y_end]``, each once."""
    transition_count: Any
    """``(q, h, h2, g, hover, x, d, stamp)``: the other UAVs met hovering at ``h`` from
    ``g`` (if ``hover``) then moving to ``h2`` departing at ``x``, not yet marked with
    ``stamp``; marks them. Plus :data:`HARD` if one of them is a hard row."""
    hover_count: Any
    """``(q, p, t, wait, stamp)``: likewise, hovering at ``p`` on ``[t, t + wait]``."""
    free_until: Any
    """``(q, p, g, t_end)``: the first time ``>= g`` another UAV comes within reach of
    ``p``, or ``t_end`` if that is earlier."""
    free_departure: Any
    """``(q, h, h2, g, hover, x0, d, x_max, wait, after)``: the earliest departure in
    ``[x0, x_max]`` whose transition (and hover of ``wait`` at ``h2``) meets nobody, else
    ``inf``; ``after != 0``: the late entry."""
    departure_search: Any
    """``free_departure``'s answer and whether it is final: ``(x, exact)``, ``exact`` 0
    when the query ran out of window scratch (its ``inf`` then proves nothing). An exact
    ``x`` (``after == 0``) is the least instant at or after ``x0`` that no window covers
    when that is within ``x_max`` (and the hover's own limit), ``inf`` otherwise; so every
    start in ``[x0, x]`` has the same answer, which the search reuses
    (:mod:`dtapp.kernels.sfipp_kernel`)."""
    exits: Any
    """``(q, p, t_from, t_to) -> n``: the earliest ``EXITS`` instants in ``(t_from, t_to]``
    at which traffic leaves ``p``'s reach, ascending in ``q.exo[0:n]``."""
    gather: Any
    """The visitor that lists every segment walked over (state: :class:`Gathered`)."""


@functools.cache
def query_funcs() -> QueryFuncs:
    ti = taichi()
    inf = math.inf
    hf = hash_funcs()
    gf = geometry_funcs()
    slot_f = hf.slot_of
    cell_of = hf.cell_of
    window_f = gf.move_window
    entry_f = gf.hover_entry
    exit_f = gf.ball_exit
    ball_window_f = gf.ball_window

    def traffic_cell(x: float, scale: float) -> Any:
        return cell_of(x, 0.0, scale)

    cell_f = compile_kernel(traffic_cell, "func")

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

    def walk(
        q: Template, qt: int, last: int, qx: int, x_end: int, qy: int, y_end: int,
        on: Template, st: Template,
    ) -> None:  # fmt: skip
        mask = ti.cast(q.pr[2], ti.i32)
        for tb in range(qt, last + 1):
            for cx in range(qx, x_end + 1):
                for cy in range(qy, y_end + 1):
                    e = q.head[slot_f(tb, cx, cy, mask)]
                    while e >= 0:
                        k = visit_f(q.ent, q.seg_i, e, tb, cx, cy, qt, qx, qy, q.me_row)
                        if k >= 0:  # noqa: SIM102 (Taichi's `and` does not short-circuit)
                            if on.wants(q, k, st) != 0:
                                q0 = ti.Vector([q.seg_f[k, 2], q.seg_f[k, 3], q.seg_f[k, 4]])
                                u = ti.Vector([q.seg_f[k, 5], q.seg_f[k, 6], q.seg_f[k, 7]])
                                rho = q.me_r + q.radius[q.seg_i[k, 0]] + q.pr[4] + PLAN_MARGIN_K
                                on.segment(q, k, q0, u, q.seg_f[k, 0], q.seg_f[k, 1], rho, st)
                        e = q.ent[e, 1]
            if on.bucket(q, tb, last, st) != 0:
                break

    walk_f = compile_kernel(walk, "func")

    def box_walk(
        q: Template, t_lo: float, t_hi: float, lo: Any, hi: Any, on: Template, st: Template
    ) -> None:
        # the walk over time [t_lo, t_hi] and the horizontal box [lo, hi] widened by the
        # reach of anyone
        reach = q.me_r + q.pr[3] + PLAN_MARGIN_K
        walk_f(
            q, cell_f(t_lo, q.pr[1]), cell_f(t_hi, q.pr[1]), cell_f(lo[0] - reach, q.pr[0]),
            cell_f(hi[0] + reach, q.pr[0]), cell_f(lo[1] - reach, q.pr[0]),
            cell_f(hi[1] + reach, q.pr[0]), on, st,
        )  # fmt: skip

    box_walk_f = compile_kernel(box_walk, "func")

    def later_than(tb: int, bucket: float) -> Any:
        # a lower bound on the start of every segment first listed after bucket tb
        t = ti.cast(tb + 1, ti.f64) * bucket
        return t - (1e-6 + 1e-9 * ti.abs(t))

    later_f = compile_kernel(later_than, "func")

    def always(q: Template, k: int, st: Template) -> Any:
        return 1

    def unmarked(q: Template, k: int, st: Template) -> Any:
        return q.mark[q.seg_i[k, 0]] != st.stamp

    def never(q: Template, tb: int, last: int, st: Template) -> Any:
        return 0

    def move_meets(
        q: Template, k: int, q0: Any, u: Any, a: float, b: float, rho: float, st: Template
    ) -> None:
        hit = 0
        # nested, not joined with ``and``: Taichi evaluates both operands
        if st.hover != 0 and st.x > st.g:  # noqa: SIM102
            if st.x > entry_f(st.here, st.g, q0, u, a, b, rho):
                hit = 1
        if hit == 0:
            w = window_f(st.here, st.vel, st.d, q0, u, a, b, rho)
            if w[0] != 0.0 and w[1] < st.x and st.x < w[2]:
                hit = 1
        if hit != 0:
            q.mark[q.seg_i[k, 0]] = st.stamp
            st.met += 1
            if q.seg_i[k, 1] == ALIVE_HARD_K and st.met < HARD_K:
                st.met += HARD_K

    def hover_meets(
        q: Template, k: int, q0: Any, u: Any, a: float, b: float, rho: float, st: Template
    ) -> None:
        if entry_f(st.here, st.g, q0, u, a, b, rho) < st.g + st.wait:
            q.mark[q.seg_i[k, 0]] = st.stamp
            st.met += 1
            if q.seg_i[k, 1] == ALIVE_HARD_K and st.met < HARD_K:
                st.met += HARD_K

    def enters(
        q: Template, k: int, q0: Any, u: Any, a: float, b: float, rho: float, st: Template
    ) -> None:
        st.until = ti.min(st.until, entry_f(st.p, st.g, q0, u, a, b, rho))

    def until_final(q: Template, tb: int, last: int, st: Template) -> Any:
        # each entry time is at or after its segment's start
        return st.until < later_f(tb, q.pr[1])

    def blocks(
        q: Template, k: int, q0: Any, u: Any, a: float, b: float, rho: float, st: Template
    ) -> None:
        # each segment blocks an open window of departures (and, with a wait, another for
        # the hover at the target); a window wholly before x can never matter again
        if st.hover != 0:
            st.latest = ti.min(st.latest, entry_f(st.here, st.g, q0, u, a, b, rho))
        w = window_f(st.here, st.vel, st.d, q0, u, a, b, rho)
        bw = ti.Vector([inf, -inf])
        if st.wait > 0.0:
            bw = ball_window_f(st.there, q0, u, a, b, rho)
        for pick in ti.static(range(2)):
            ok = 0
            lo_w = w[1]
            hi_w = w[2] + st.margin
            if ti.static(pick == 0):  # noqa: SIM102 (static branch)
                if w[0] != 0.0:
                    ok = 1
            if ti.static(pick == 1):
                # the handover hover at h2 on [x + d, x + d + wait]
                lo_w = bw[0] - st.d - st.wait
                hi_w = bw[1] - st.d
                if bw[0] < bw[1]:
                    ok = 1
            if ok != 0 and hi_w > st.x:
                if st.n < WINDOWS:
                    q.win[st.n, 0] = lo_w
                    q.win[st.n, 1] = hi_w
                    st.n += 1
                else:
                    st.overflow = 1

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

    def departure_final(q: Template, tb: int, last: int, st: Template) -> Any:
        # x: the least point at or after x0 in no window so far; a segment starting at a or
        # later blocks no departure before a - d - wait, so x is final once it lies before
        # that bound for the segments still to come. A late entry starts x at the end of
        # the first window not wholly before x0 (least start, then least end), once its
        # start lies before the bound.
        bound = later_f(tb, q.pr[1]) - st.d - st.wait
        if st.after != 0:
            first = first_window_f(q.win, st.n)
            if (first[0] < bound or tb == last) and first[0] < inf:
                st.x = first[1]
                st.after = 0
        if st.after == 0:
            moved = 1
            while moved != 0:
                moved = 0
                for i in range(st.n):
                    if q.win[i, 0] < st.x and st.x < q.win[i, 1]:
                        st.x = q.win[i, 1]
                        moved = 1
        return st.overflow != 0 or st.x > st.x_max or (st.after == 0 and st.x < bound)

    def exit_time(
        q: Template, k: int, q0: Any, u: Any, a: float, b: float, rho: float, st: Template
    ) -> None:
        t = exit_f(st.p, q0, u, a, b, rho)
        if st.t_from < t and t <= st.t_to:
            # insert t into the sorted, duplicate-free exo[0:n] (keep EXITS)
            pos = 0
            dup = 0
            while pos < st.n and q.exo[pos] <= t:
                if q.exo[pos] == t:
                    dup = 1
                pos += 1
            if dup == 0 and pos < EXITS:
                j = ti.min(st.n, EXITS - 1)
                while j > pos:
                    q.exo[j] = q.exo[j - 1]
                    j -= 1
                q.exo[pos] = t
                st.n = ti.min(st.n + 1, EXITS)

    def exits_final(q: Template, tb: int, last: int, st: Template) -> Any:
        # EXITS known that no later segment can precede (each exit is at or after its
        # segment's start)
        return st.n == EXITS and q.exo[EXITS - 1] < later_f(tb, q.pr[1])

    def listed(
        q: Template, k: int, q0: Any, u: Any, a: float, b: float, rho: float, st: Template
    ) -> None:
        if st.n < st.cap:
            st.out[st.n] = k
        st.n += 1

    def func(fn: Any) -> Any:
        return compile_kernel(fn, "func")

    always_f, unmarked_f, never_f = func(always), func(unmarked), func(never)
    moving = Visitor(unmarked_f, func(move_meets), never_f)
    hovering = Visitor(unmarked_f, func(hover_meets), never_f)
    entering = Visitor(always_f, func(enters), func(until_final))
    blocking = Visitor(always_f, func(blocks), func(departure_final))
    leaving = Visitor(always_f, func(exit_time), func(exits_final))
    listing = Visitor(always_f, func(listed), never_f)

    def transition_count(
        q: Template, h: Any, h2: Any, g: float, hover: int, x: float, d: float, stamp: int
    ) -> Any:
        met = 0
        vel = ti.Vector([(h2[0] - h[0]) / d, (h2[1] - h[1]) / d, (h2[2] - h[2]) / d])
        st = ti.static(_Count(h, vel, g, hover, x, d, stamp, met))
        box_walk_f(q, ti.select(hover != 0, g, x), x + d, ti.min(h, h2), ti.max(h, h2), moving, st)
        return met

    def hover_count(q: Template, p: Any, t: float, wait: float, stamp: int) -> Any:
        met = 0
        if wait > 0.0:
            st = ti.static(_Hover(p, t, wait, stamp, met))
            box_walk_f(q, t, t + wait, p, p, hovering, st)
        return met

    def free_until(q: Template, p: Any, g: float, t_end: float) -> Any:
        until = t_end
        box_walk_f(q, g, t_end, p, p, entering, ti.static(_Until(p, g, until)))
        return until

    def departure_search(
        q: Template, h: Any, h2: Any, g: float, hover: int, x0: float, d: float, x_max: float,
        wait: float, after: int,
    ) -> Any:  # fmt: skip
        vel = ti.Vector([(h2[0] - h[0]) / d, (h2[1] - h[1]) / d, (h2[2] - h[2]) / d])
        margin = ti.select(after != 0, LATE_MARGIN_K, 0.0)
        x = x0
        n = 0
        overflow = 0
        latest = x_max
        st = ti.static(
            _Departure(h, h2, vel, g, hover, d, x_max, wait, margin, x, after, n, overflow, latest)
        )
        t_lo = ti.select(hover != 0, g, x0)
        box_walk_f(q, t_lo, x_max + d + wait, ti.min(h, h2), ti.max(h, h2), blocking, st)
        result = inf
        if overflow == 0 and after == 0 and x <= x_max and x <= latest:
            result = x
        return ti.Vector([result, ti.select(overflow == 0, 1.0, 0.0)])

    departure_search_f = compile_kernel(departure_search, "func")

    def free_departure(
        q: Template, h: Any, h2: Any, g: float, hover: int, x0: float, d: float, x_max: float,
        wait: float, after: int,
    ) -> Any:  # fmt: skip
        return departure_search_f(q, h, h2, g, hover, x0, d, x_max, wait, after)[0]

    def exits(q: Template, p: Any, t_from: float, t_to: float) -> Any:
        n = 0
        box_walk_f(q, t_from, t_to, p, p, leaving, ti.static(_Exits(p, t_from, t_to, n)))
        return n

    return QueryFuncs(
        walk=walk_f,
        transition_count=compile_kernel(transition_count, "func"),
        hover_count=compile_kernel(hover_count, "func"),
        free_until=compile_kernel(free_until, "func"),
        free_departure=compile_kernel(free_departure, "func"),
        departure_search=departure_search_f,
        exits=compile_kernel(exits, "func"),
        gather=listing,
    )


@functools.cache
def _probe() -> Any:
    ti = taichi()
    fn = query_funcs()

    def query_probe(
        seg_f: F64_2, seg_i: I32_2, ent: I32_2, head: I32_1, radius: F64_1, mark: I32_1,
        pr_in: F64_1, me_row: int, me_r: float, cases: F64_2, out: F64_2, win: F64_2,
        exo: F64_1, stamp0: int, n: int,
    ) -> None:  # fmt: skip
        # case rows = h(3) h2(3) g hover x d x_max horizon wait
        # out rows = transition count, free departure, free until, hover count, n exits, exits,
        # late entry
        ti.loop_config(serialize=True)
        for i in range(n):
            pr = ti.Vector([pr_in[0], pr_in[1], pr_in[2], pr_in[3], pr_in[4]])
            q = ti.static(Query(seg_f, seg_i, ent, head, radius, mark, win, exo, pr, me_row, me_r))
            h = ti.Vector([cases[i, 0], cases[i, 1], cases[i, 2]])
            h2 = ti.Vector([cases[i, 3], cases[i, 4], cases[i, 5]])
            g = cases[i, 6]
            hover = ti.cast(cases[i, 7], ti.i32)
            x = cases[i, 8]
            d = cases[i, 9]
            out[i, 0] = fn.transition_count(q, h, h2, g, hover, x, d, stamp0 + 2 * i)
            out[i, 1] = fn.free_departure(q, h, h2, g, hover, x, d, cases[i, 10], cases[i, 12], 0)
            out[i, 5 + EXITS] = fn.free_departure(q, h, h2, g, hover, x, d, cases[i, 10], 0.0, 1)
            out[i, 2] = fn.free_until(q, h, g, g + cases[i, 11])
            out[i, 3] = fn.hover_count(q, h, g, cases[i, 12], stamp0 + 2 * i + 1)
            k = fn.exits(q, h, g, g + cases[i, 11])
            out[i, 4] = k
            for j in range(k):
                out[i, 5 + j] = exo[j]

    return compile_kernel(query_probe, "kernel")


def probe_queries(
    index: "TrafficIndex", me_row: int, me_r: float, cases: NDArray[np.float64]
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
    exo = np.zeros(EXITS, np.float64)
    _probe()(
        seg_f, seg_i, ent, head, radius, mark, pr, me_row, me_r, cases, out, win, exo, stamp0,
        len(cases),
    )  # fmt: skip
    return out
