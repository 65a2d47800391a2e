"""The SFIPP-ST leg search loop (the paper's Sec. 4.2, Algorithm 1): one source, two kernels.

:func:`search_kernels` compiles :func:`_search_body` twice, ``ti.static`` branches resolved
at compile time (:mod:`dtapp.kernels.sfipp` says when each runs and what it computes):

- ``search``, without traffic: every ``c`` is 0, dominance is one stamp per state ``mark[k] =
  (pushed, expanded)`` with ``label[k] = (best pushed arrival, last expanded arrival)``;
- ``search_traffic``, with the soft obstacles of a
  :class:`~dtapp.kernels.traffic.TrafficIndex` (:mod:`dtapp.kernels.traffic_queries`):
  conflict counts, the tries of a move (the earliest departure, the ground take-off
  candidates; each that conflicts also at its free departure, and the late entry), and the
  labels of :mod:`dtapp.kernels.sfipp_labels`.

A free departure ``x`` found from a start ``x0`` is the answer from every start in ``[x0,
x]`` (``QueryFuncs.departure_search``: every instant in ``[x0, x)`` lies in a blocked window
of the move), so a move's later tries whose starts it covers reuse it instead of walking the
traffic again (``memo_departure``, one memo per move and safe interval, keyed by the hover
wait; answers that ran out of window scratch are never kept). The results are bit for bit
those of the reference, which walks every time: a ground start at a busy hub tries a
take-off as each UAV there clears it, often a second apart, and each of those walks visits
every segment near the hub over the traffic-wait horizon. On a service day's 1,376 requests
the reuse left every decision the same and took the batches' median time to 0.79 of what
it was.

The whole best-first loop runs inside one kernel launch: ``ti.loop_config(serialize=True)``
over a one-trip outer loop, the heap of :mod:`dtapp.kernels.sfipp_queue` as ``ti.func``.
Taichi's ``and`` does not short-circuit, so bounds checks are nested ``if``s.
"""

import contextlib
import functools
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, NamedTuple

from dtapp.kernels.runtime import (
    F64_1,
    F64_2,
    I32_1,
    I32_2,
    I64_1,
    U8_1,
    Template,
    compile_kernel,
    taichi,
)
from dtapp.kernels.sfipp_constraints import constraint_funcs
from dtapp.kernels.sfipp_labels import BUCKETS, S_OPEN_G, S_OPEN_U, label_funcs
from dtapp.kernels.sfipp_layout import (
    BUDGET,
    EXHAUSTED,
    F_BUDGET,
    F_CA,
    F_CB,
    F_DEADLINE,
    F_DEPART,
    F_DMIN,
    F_DUR,
    F_ENDURANCE,
    F_GOAL_WAIT,
    F_HORIZON,
    F_LATE,
    F_PR,
    F_RADIUS,
    F_SPEED,
    F_VS,
    F_WEIGHT,
    FOUND,
    FULL_HEAP,
    FULL_NODES,
    FULL_SLOTS,
    I_BASE,
    I_BCONS,
    I_CAP,
    I_EXEMPT,
    I_GEN,
    I_GOAL,
    I_HCAP,
    I_HEUR,
    I_MAXEXP,
    I_MCLO,
    I_NBLK,
    I_NCROWS,
    I_NDIR,
    I_NEX,
    I_NLM,
    I_NMARK,
    I_NMC,
    I_NX,
    I_NY,
    I_NZ,
    I_ON_GROUND,
    I_OUT,
    I_POLICY,
    I_SCAP,
    I_SELF,
    I_STAMP,
    I_START,
    I_START_STATE,
    O_CONFLICTS,
    O_DEADLINE,
    O_ENDURANCE,
    O_EXPANDED,
    O_GENERATED,
    O_PATHLEN,
    O_STAMP,
    O_STATUS,
    POLICY_FALLBACK,
)
from dtapp.kernels.sfipp_moves import Leg, move_funcs
from dtapp.kernels.sfipp_queue import C_MAX, queue_funcs
from dtapp.kernels.traffic_queries import HARD, Query, query_funcs

CONSTRAINT_ROUNDS = 64
"""Passes of the move and take-off constraints over a departure (each moves it on)."""


class Traffic(NamedTuple):
    """The soft obstacles of one search, inside the kernel."""

    q: Any
    """The index's :class:`~dtapp.kernels.traffic_queries.Query`."""
    blocks: Any
    """``(m, 2)`` goal blocks (:mod:`dtapp.search.goal_windows`)."""


@dataclass(frozen=True)
class SearchKernels:
    search: Any
    """``search(free, offsets, starts, ends, lm, ints, floats, mark, label, node_i, node_f,
    heap_i, heap_f, path, cons)``."""
    search_traffic: Any
    """``search_traffic(...the same, with the label slots for label..., seg_f, seg_i, ent,
    head, radius, tmark, blocks, win, exo)``."""


@functools.cache
def search_kernels() -> SearchKernels:
    ti = taichi()
    fn = query_funcs()
    mf = move_funcs()
    qf = queue_funcs()
    lf = label_funcs()
    cf_ = constraint_funcs()
    heur_f = mf.heuristic
    push_f = qf.push
    key_f = qf.order

    def constrained_departure(
        cons: F64_2, mc_lo: int, n_mc: int, cf: int, j: int, x: float, ground_rows: Any
    ) -> Any:
        # the first departure at or after x that no move constraint of (cf, j) forbids and,
        # from the ground at a constrained voxel, inside an allowed presence interval
        y = x
        moved = 1
        rounds = 0
        while moved != 0 and rounds < CONSTRAINT_ROUNDS:
            moved = 0
            y2 = cf_.move_free(cons, mc_lo, n_mc, cf, j, y)
            if ground_rows[0] >= 0:
                y2 = cf_.ground_free(cons, ground_rows[0], ground_rows[1], y2)
            if y2 != y:
                moved = 1
                y = y2
            rounds += 1
        if moved != 0:  # not settled: no such departure is tried
            y = ti.math.inf
        return y

    constrained = compile_kernel(constrained_departure, "func")

    def memo_departure(
        q: Template, h: Any, h2: Any, g: float, hover: int, x0: float, d: float, x_max: float,
        wait: float, memo: Template,
    ) -> Any:  # fmt: skip
        # free_departure(..., after=0), answered from memo = (from, answer, wait) when x0
        # lies in [from, answer]; an exact answer from elsewhere replaces the memo
        x = ti.math.inf
        if memo[2] == wait and memo[0] <= x0 and x0 <= memo[1]:
            x = memo[1]
        else:
            found = fn.departure_search(q, h, h2, g, hover, x0, d, x_max, wait, 0)
            x = found[0]
            if found[1] != 0.0:
                memo[0] = x0
                memo[1] = x
                memo[2] = wait
        return x

    departure = compile_kernel(memo_departure, "func")

    def search_body(
        free: U8_1, offsets: I64_1, starts: F64_1, ends: F64_1, lm: F64_2, ints: I64_1,
        floats: F64_1, mark: I32_2, label: F64_2, node_i: I32_2, node_f: F64_2, heap_i: I32_2,
        heap_f: F64_2, path: I32_1, cons: F64_2, traffic: Template, tr: Template,
    ) -> None:  # fmt: skip
        # label: per state (no traffic), else the rows of the label slots
        nx = ti.cast(ints[I_NX], ti.i32)
        ny = ti.cast(ints[I_NY], ti.i32)
        nz = ti.cast(ints[I_NZ], ti.i32)
        n_ex = ti.cast(ints[I_NEX], ti.i32)
        base_ex = ti.cast(ints[I_BASE], ti.i32)
        start_f = ti.cast(ints[I_START], ti.i32)
        start_state = ti.cast(ints[I_START_STATE], ti.i32)
        goal_f = ti.cast(ints[I_GOAL], ti.i32)
        policy = ti.cast(ints[I_POLICY], ti.i32)
        kind = ti.cast(ints[I_HEUR], ti.i32)
        n_lm = ti.cast(ints[I_NLM], ti.i32)
        gen = ti.cast(ints[I_GEN], ti.i32)
        cap = ti.cast(ints[I_CAP], ti.i32)
        hcap = ti.cast(ints[I_HCAP], ti.i32)
        max_exp = ints[I_MAXEXP]
        on_ground = ti.cast(ints[I_ON_GROUND], ti.i32)
        depart = floats[F_DEPART]
        vs = floats[F_VS]
        speed = floats[F_SPEED]
        d_min = floats[F_DMIN]
        deadline = floats[F_DEADLINE]
        endurance = floats[F_ENDURANCE]
        budget = floats[F_BUDGET]
        ca = floats[F_CA]
        cb = floats[F_CB]
        weight = floats[F_WEIGHT]
        # the hard constraints (dtapp.kernels.sfipp_constraints); the goal's hold is the
        # handover, which must stay clear of them too
        n_dir = ti.cast(ints[I_NDIR], ti.i32)
        mc_lo = ti.cast(ints[I_MCLO], ti.i32)
        n_mc = ti.cast(ints[I_NMC], ti.i32)
        base_cons = ti.cast(ints[I_BCONS], ti.i32)
        n_crows = ti.cast(ints[I_NCROWS], ti.i32)
        goal_hold = floats[F_GOAL_WAIT]
        nyz = ny * nz
        gx = goal_f // nyz
        gy = (goal_f // nz) % ny
        gz = goal_f % nz
        leg = ti.static(
            Leg(free, ints, floats, lm, nx, ny, nz, gx, gy, gz, goal_f, policy, kind, ca, cb,
                vs, speed, n_lm)
        )  # fmt: skip
        n_blk = 0
        scap = 0
        stamp = 0
        n_mark = 0
        horizon = 0.0
        goal_wait = 0.0
        late_reach = 0.0
        if ti.static(traffic):
            n_blk = ti.cast(ints[I_NBLK], ti.i32)
            scap = ti.cast(ints[I_SCAP], ti.i32)
            stamp = ti.cast(ints[I_STAMP], ti.i32)
            n_mark = ti.cast(ints[I_NMARK], ti.i32)
            horizon = floats[F_HORIZON]
            goal_wait = floats[F_GOAL_WAIT]
            late_reach = floats[F_LATE]

        node_i[0, 0] = start_f
        node_i[0, 1] = start_state
        node_i[0, 2] = -1
        node_f[0, 0] = depart
        node_f[0, 1] = depart
        node_f[0, 2] = ti.math.inf
        node_f[0, 3] = depart  # take-off time; -inf: still on the ground
        if on_ground != 0:
            node_f[0, 3] = -ti.math.inf
        n_nodes = 1
        n_slots = 0
        seq = 0
        h0 = heur_f(leg, start_f // nyz, (start_f // nz) % ny, start_f % nz)
        k0 = key_f(traffic, tr.blocks, n_blk, 0, depart, h0, weight, start_f == goal_f)
        size = push_f(heap_i, heap_f, 0, 0, k0[0], k0[1], 0, 0)
        expanded = ti.cast(0, ti.i64)
        status = EXHAUSTED
        goal_node = -1
        goal_c = 0
        pruned_deadline = 0
        pruned_endurance = 0

        while size > 0 and status == EXHAUSTED:
            key = heap_i[0, 0]
            tier = qf.tier(key)
            cn = key >> 2
            n = heap_i[0, 2]
            size = qf.pop(heap_i, heap_f, size)
            cf = node_i[n, 0]
            g = node_f[n, 0]
            i_end = node_f[n, 2]
            takeoff = node_f[n, 3]
            cx = cf // nyz
            cy = (cf // nz) % ny
            cz = cf % nz
            here = ti.Vector([0.0, 0.0, 0.0])
            if ti.static(traffic):
                here = ti.Vector([ti.cast(cx, ti.f64) * vs, ti.cast(cy, ti.f64) * vs,
                                  ti.cast(cz, ti.f64) * vs])  # fmt: skip
            go = 1
            if tier == 0:
                st = node_i[n, 1]
                if ti.static(traffic):
                    bucket = ti.min(cn, BUCKETS - 1)
                    if lf.dominated(tr.q, mark, label, st, bucket, g, gen, 0, here, horizon) != 0:
                        go = 0
                    elif mark[st, 0] != gen and n_slots >= scap:
                        status = FULL_SLOTS
                        go = 0
                    else:
                        row = lf.slot_row(mark, label, st, gen, n_slots) + bucket
                        lf.close(label, row, g, takeoff, expanded)
                elif mark[st, 1] == gen:
                    go = 0  # the state is closed (expanded once, as in the reference)
                else:
                    mark[st, 1] = gen
                    label[st, 1] = g
                if go != 0:
                    expanded += 1
                    if cf == goal_f:
                        status = FOUND
                        goal_node = n
                        goal_c = cn
                        break
                    if expanded >= max_exp:
                        status = BUDGET
                        break
            if go == 0:
                continue
            mv = mf.moves(leg, cf, cx, cy, cz, tier)
            moves = mv[0]
            hover = 1  # airborne at the node (not waiting on the ground)
            n_ground = 0
            # presence constraints: the node's state ends its presence at pe_cur; from the
            # ground, the take-off instant must lie in an allowed presence interval of cf
            st_n = node_i[n, 1]
            pe_cur = ti.math.inf
            if st_n >= base_cons and st_n < base_cons + n_crows:
                pe_cur = cons[st_n - base_cons, 3]
            ground_rows = ti.Vector([-1, -1])
            if takeoff == -ti.math.inf:
                pe_cur = ti.math.inf
                ground_rows = cf_.override(cons, n_dir, cf)
            if ti.static(traffic):  # noqa: SIM102 (static branch)
                if takeoff == -ti.math.inf:
                    hover = 0
                    # from the ground, also try taking off as each nearby UAV clears the hub
                    n_ground = fn.exits(tr.q, here, g, g + horizon)
            for j in range(26):
                if ((moves >> j) & 1) == 0:
                    continue
                q = j
                if j >= 13:
                    q = j + 1
                tx = cx + q // 9 - 1
                ty = cy + (q // 3) % 3 - 1
                tz = cz + q % 3 - 1
                tf = (tx * ny + ty) * nz + tz
                d = floats[F_DUR + j]
                is_goal = tf == goal_f
                there = ti.Vector([0.0, 0.0, 0.0])
                late = 0
                if ti.static(traffic):
                    there = ti.Vector([ti.cast(tx, ti.f64) * vs, ti.cast(ty, ti.f64) * vs,
                                       ti.cast(tz, ti.f64) * vs])  # fmt: skip
                    if late_reach > 0.0:
                        ldx = ti.cast(tx - gx, ti.f64) * vs
                        ldy = ti.cast(ty - gy, ti.f64) * vs
                        ldz = ti.cast(tz - gz, ti.f64) * vs
                        if ldx * ldx + ldy * ldy + ldz * ldz <= late_reach * late_reach:
                            late = 1
                ex = -1
                for e in range(n_ex):
                    if ex < 0 and ints[I_EXEMPT + e] == tf:
                        ex = e
                lo = 0
                hi = 1
                if ex < 0:
                    lo = ti.cast(offsets[tf], ti.i32)
                    hi = ti.cast(offsets[tf + 1], ti.i32)
                ov = cf_.override(cons, n_dir, tf)
                if ov[0] >= 0:
                    lo = ov[0]
                    hi = ov[1]
                hold = ti.select(is_goal, goal_hold, 0.0)
                # the last arrival of a path without a hold is not a presence: the UAV is
                # gone at the instant it lands (FORMATS rule 1)
                vanish = is_goal and goal_hold == 0.0
                hn = heur_f(leg, tx, ty, tz)
                for k in range(lo, hi):
                    s = 0.0
                    e_end = ti.math.inf
                    ps = -ti.math.inf
                    pe = ti.math.inf
                    state = base_ex + ex
                    if ov[0] >= 0:
                        s = cons[k, 0]
                        e_end = cons[k, 1]
                        ps = cons[k, 2]
                        pe = cons[k, 3]
                        state = base_cons + k
                    elif ex < 0:
                        s = starts[k]
                        e_end = ends[k]
                        state = k
                    td = ti.max(g, s - 0.5 * d)
                    mid = 0.5 * (td + (td + d))
                    while mid < s:  # rounding: depart one ulp later
                        td = mf.next_up(td)
                        mid = 0.5 * (td + (td + d))
                    if not vanish and td + d < ps:  # arrive within the presence interval
                        td = ps - d
                        while td + d < ps:
                            td = mf.next_up(td)
                    td = constrained(cons, mc_lo, n_mc, cf, j, td, ground_rows)
                    mid = 0.5 * (td + (td + d))
                    if mid > i_end:
                        continue  # cannot leave v before its interval closes
                    if td > pe_cur or (not vanish and td + d + hold > pe):
                        continue  # a presence constraint at v or v' forbids it
                    if not is_goal and e_end < td + d + 0.5 * d_min:
                        continue  # no time to leave v' again before it closes
                    x_max = td
                    if ti.static(traffic):
                        x_max = ti.min(i_end - 0.5 * d, td + horizon)
                        if not is_goal:
                            x_max = ti.min(x_max, e_end - d - 0.5 * d_min)
                        x_max = ti.min(x_max, pe_cur)
                        if not vanish:
                            x_max = ti.min(x_max, pe - d - hold)
                    # tries: the earliest departure, then the ground take-off candidates
                    # in (td, x_max]; each that conflicts also at its first free departure.
                    # A free departure x found from x0 is the answer from every start in
                    # [x0, x] (departure_search), so the later tries' walks are skipped:
                    # the memo (from, answer, its hover wait) of this move and interval.
                    memo = ti.Vector([ti.math.inf, ti.math.inf, -1.0])
                    for t in range(n_ground + 1):
                        xt = td
                        skip = 0
                        if ti.static(traffic):
                            if t > 0:
                                xt = constrained(cons, mc_lo, n_mc, cf, j, tr.q.exo[t - 1],
                                                 ground_rows)  # fmt: skip
                            if t > 0 and not (td < xt and xt <= x_max):
                                continue
                            # an earliest arrival already dominated at this node's conflicts
                            # is dropped with its wait variant, before any count (a later
                            # arrival past the deadline likewise)
                            g_try = xt + d
                            if g_try + hn > deadline:
                                pruned_deadline = 1
                                continue
                            t_try = takeoff
                            if t_try == -ti.math.inf:
                                t_try = xt
                            in_limits = g_try + hn <= ti.min(endurance, t_try + budget)
                            if not is_goal and in_limits:  # noqa: SIM102
                                if lf.dominated(tr.q, mark, label, state,
                                                ti.min(cn, BUCKETS - 1), g_try, gen, 1, there,
                                                horizon) != 0:  # fmt: skip
                                    skip = 1
                            if skip != 0 and late == 0:
                                continue
                        met = 0
                        # the earliest departure, its first free one if it meets someone,
                        # the late entry if it meets nobody or was dropped
                        for ph in range(ti.static(3 if traffic else 1)):
                            xp = xt
                            cnt = 0
                            if ti.static(traffic):
                                if ph == 0:
                                    if skip != 0:
                                        continue
                                    stamp = lf.next_stamp(tr.q.mark, stamp, n_mark)
                                    met = fn.transition_count(
                                        tr.q, here, there, g, hover, xt, d, stamp
                                    )
                                    cnt = met
                                else:
                                    idle = met == 0  # the wait variant: only after a meeting
                                    if ph == 2:  # the late entry: only after none
                                        idle = late == 0 or met != 0
                                    if idle:
                                        continue
                                    wait = ti.select(is_goal and ph == 1, goal_wait, 0.0)
                                    xp = ti.math.inf
                                    if ph == 2:
                                        xp = fn.free_departure(
                                            tr.q, here, there, g, hover, xt, d, x_max, wait, 1
                                        )
                                    else:
                                        xp = departure(tr.q, here, there, g, hover, xt, d,
                                                       x_max, wait, memo)  # fmt: skip
                                    # moved on past the constraints, then past the traffic
                                    # again, until both leave it
                                    xc = constrained(cons, mc_lo, n_mc, cf, j, xp, ground_rows)
                                    rounds = 0
                                    while (xc != xp and xc <= x_max
                                           and rounds < CONSTRAINT_ROUNDS):  # fmt: skip
                                        xp = departure(tr.q, here, there, g, hover, xc, d, x_max,
                                                       wait, memo)  # fmt: skip
                                        xc = constrained(cons, mc_lo, n_mc, cf, j, xp, ground_rows)
                                        rounds += 1
                                    if xc != xp:
                                        continue
                                    if not (xp <= x_max and 0.5 * (xp + (xp + d)) <= i_end):
                                        continue
                                    stamp = lf.next_stamp(tr.q.mark, stamp, n_mark)
                            # push the node departing at xp with cnt newly met UAVs
                            g2 = xp + d
                            t0 = takeoff
                            if t0 == -ti.math.inf:
                                t0 = xp
                            c_new = 0
                            if ti.static(traffic):
                                if is_goal:  # the handover wait; the union with the move's
                                    cnt += fn.hover_count(tr.q, there, g2, goal_wait, stamp)
                                c_new = ti.min(cn + cnt, C_MAX)
                                if c_new >= HARD:
                                    continue  # it meets a hard row
                            f2 = g2 + hn
                            if f2 > deadline:
                                pruned_deadline = 1
                                continue
                            if f2 > ti.min(endurance, t0 + budget):
                                pruned_endurance = 1
                                continue
                            bucket = ti.min(c_new, BUCKETS - 1)
                            if ti.static(traffic):
                                if lf.dominated(tr.q, mark, label, state, bucket, g2, gen, 1,
                                                there, horizon) != 0:  # fmt: skip
                                    continue
                            elif mark[state, 1] == gen:
                                continue  # the state is closed
                            elif mark[state, 0] == gen and label[state, 0] <= g2:
                                continue  # dominated by a node pushed earlier
                            if n_nodes >= cap:
                                status = FULL_NODES
                                continue
                            if size >= hcap:
                                status = FULL_HEAP
                                continue
                            if ti.static(traffic):
                                if mark[state, 0] != gen and n_slots >= scap:
                                    status = FULL_SLOTS
                                    continue
                                row = lf.slot_row(mark, label, state, gen, n_slots) + bucket
                                if g2 < label[row, S_OPEN_G]:
                                    label[row, S_OPEN_G] = g2
                                    label[row, S_OPEN_U] = ti.math.nan  # free_until: when needed
                            else:
                                mark[state, 0] = gen
                                label[state, 0] = g2
                            node_i[n_nodes, 0] = tf
                            node_i[n_nodes, 1] = state
                            node_i[n_nodes, 2] = n
                            node_f[n_nodes, 0] = g2
                            node_f[n_nodes, 1] = xp
                            node_f[n_nodes, 2] = e_end
                            node_f[n_nodes, 3] = t0
                            seq += 1
                            fo = key_f(traffic, tr.blocks, n_blk, c_new, g2, hn, weight, is_goal)
                            size = push_f(heap_i, heap_f, size, qf.entry(c_new, 0, policy),
                                          fo[0], fo[1], seq, n_nodes)  # fmt: skip
                            n_nodes += 1
            if tier == 0 and policy != POLICY_FALLBACK and mv[2] != mv[1]:
                if size >= hcap:
                    status = FULL_HEAP
                elif status == EXHAUSTED:
                    seq += 1
                    hc = heur_f(leg, cx, cy, cz)
                    f1 = key_f(traffic, tr.blocks, n_blk, cn, g, hc, weight, cf == goal_f)
                    f1 = mf.deferred(leg, f1, mv, g, cx, cy, cz, weight)
                    size = push_f(heap_i, heap_f, size, qf.entry(cn, 1, policy), f1[0], f1[1],
                                  seq, n)  # fmt: skip

        length = 0
        if status == FOUND:
            m = goal_node
            while m >= 0:
                path[length] = m
                length += 1
                m = node_i[m, 2]
        ints[I_OUT + O_STATUS] = status
        ints[I_OUT + O_EXPANDED] = expanded
        ints[I_OUT + O_GENERATED] = seq + 1
        ints[I_OUT + O_PATHLEN] = length
        ints[I_OUT + O_DEADLINE] = pruned_deadline
        ints[I_OUT + O_ENDURANCE] = pruned_endurance
        if ti.static(traffic):
            ints[I_OUT + O_CONFLICTS] = goal_c
            ints[I_OUT + O_STAMP] = stamp

    body_f = compile_kernel(search_body, "func")

    def search(
        free: U8_1, offsets: I64_1, starts: F64_1, ends: F64_1, lm: F64_2, ints: I64_1,
        floats: F64_1, mark: I32_2, label: F64_2, node_i: I32_2, node_f: F64_2, heap_i: I32_2,
        heap_f: F64_2, path: I32_1, cons: F64_2,
    ) -> None:  # fmt: skip
        ti.loop_config(serialize=True)
        for _ in range(1):
            body_f(
                free, offsets, starts, ends, lm, ints, floats, mark, label, node_i, node_f,
                heap_i, heap_f, path, cons, False, ti.static(Traffic(None, None)),
            )  # fmt: skip

    def search_traffic(
        free: U8_1, offsets: I64_1, starts: F64_1, ends: F64_1, lm: F64_2, ints: I64_1,
        floats: F64_1, mark: I32_2, tslot: F64_2, node_i: I32_2, node_f: F64_2,
        heap_i: I32_2, heap_f: F64_2, path: I32_1, seg_f: F64_2, seg_i: I32_2, ent: I32_2,
        head: I32_1, radius: F64_1, tmark: I32_1, blocks: F64_2, win: F64_2, exo: F64_1,
        cons: F64_2,
    ) -> None:  # fmt: skip
        ti.loop_config(serialize=True)
        for _ in range(1):
            pr = ti.Vector([floats[F_PR], floats[F_PR + 1], floats[F_PR + 2], floats[F_PR + 3],
                            floats[F_PR + 4]])  # fmt: skip
            me_row = ti.cast(ints[I_SELF], ti.i32)
            me_r = floats[F_RADIUS]
            q = ti.static(Query(seg_f, seg_i, ent, head, radius, tmark, win, exo, pr, me_row, me_r))
            body_f(
                free, offsets, starts, ends, lm, ints, floats, mark, tslot, node_i, node_f,
                heap_i, heap_f, path, cons, True, ti.static(Traffic(q, blocks)),
            )  # fmt: skip

    return SearchKernels(
        search=compile_kernel(search, "kernel"),
        search_traffic=compile_kernel(search_traffic, "kernel"),
    )


_compiled_traffic = False
_compile_lock = threading.Lock()


@contextlib.contextmanager
def light_optimization() -> Iterator[None]:
    """Compile the traffic kernel without Taichi's own "advanced" IR optimisations.

    Those passes (chiefly the control-flow store forwarding) grow superlinearly with the
    kernel: with every query inlined the traffic kernel takes about 90 s to compile with
    them, 4 s without; LLVM still optimises the result and the search is as fast (measured
    on the MCS traffic benchmark). The switch is Taichi's global compile config, so it is
    flipped only around the launches until the kernel exists (the offline cache keys on
    the config, so later processes load the same binary).
    """
    global _compiled_traffic
    if _compiled_traffic:
        yield
        return
    with _compile_lock:
        cfg = taichi().lang.impl.current_cfg()
        saved = cfg.advanced_optimization
        cfg.advanced_optimization = False
        try:
            yield
            _compiled_traffic = True
        finally:
            cfg.advanced_optimization = saved
