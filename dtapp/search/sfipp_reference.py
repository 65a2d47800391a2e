"""SFIPP-ST in pure Python: the readable specification of the compiled search (Sec. 4.2).

Safe-interval A* over (voxel, safe flight interval) states, Algorithm 1 with FORMATS.md as
the law where the paper's pseudo-code is loose:

- **Occupancy by the midpoint rule.** A move of duration ``d`` departing ``v`` at ``td``
  leaves ``v`` and enters ``v'`` at ``mid = 0.5 * (td + (td + d))``. It is allowed from a
  node in safe interval ``I`` of ``v`` into safe interval ``I'`` of ``v'`` when
  ``mid <= I.end`` and ``mid >= I'.start``, and ``v'`` stays open long enough for the
  shortest move out of it (``I'.end >= td + d + d_min / 2``; the goal is exempt). The
  paper's Algorithm 1 only asks the arrival time to lie in ``I'``.
- **Waiting** happens inside ``v``'s own safe interval, by departing later. Each move is
  tried at the earliest departure that fits ``I'`` (``td = max(g, I'.start - d / 2)``) and,
  when that one conflicts with soft obstacles, also at the earliest later departure free of
  them (within ``max_traffic_wait`` and the hard limits): the UAV hovers, or on the ground
  at the start of an outbound leg waits before taking off, to let traffic pass. A try whose
  earliest arrival (away from the goal, within the limits) is already dominated at the
  node's own conflict count (see Dominance) is dropped before its conflicts are counted,
  and its wait variant with it: counting would only serve to find that variant, which is
  rarely of use (679 of 12.5 million such tries in an MCS-1000 initial plan would have
  pushed one) while the counts were a third of the search's time. With
  ``SearchOptions.late_entries`` (a repair's second UAV of two neighbouring handovers,
  :func:`dtapp.solve.repair.handover_neighbours`), a try into a voxel near the goal (within
  :func:`~dtapp.kernels.traffic.late_entry_reach`) that meets nobody, or was dropped so, is
  also tried at its *late entry* (``ReferenceTraffic.free_departure``, ``late``): the first free
  departure after the next traffic it would meet has passed, ``LATE_MARGIN`` later. The
  earliest try into the voxel next to a busy delivery meets nobody while the delivery is
  still empty, and every later arrival where the UAV waits is dominated by that earliest
  one, so without it the search never hovers out of reach until a neighbour's handover
  ends. The margin lets the neighbour leave along any route that opens the gap. The paper's
  separate wait action "to the next safe interval" of ``v`` would hover inside an active
  NFZ (the interval gap *is* the NFZ) and is never taken.
- **Soft conflicts** ``c``: a transition (the hover before a move, and the move) adds the
  number of distinct other UAVs it comes closer to than ``r_i + r_j + safety_buffer``
  (exact closest approach, :mod:`dtapp.kernels.occupancy`); reaching the goal of an
  outbound leg adds those met during the handover wait. A hover is never split into
  several transitions, so ``c`` does not depend on how waits are written as rows. A try
  meeting a *hard* row (``SoftObstacles.hard``) is dropped; its free departure is still tried.
- **Order**: OPEN pops the lowest ``(c, behind, f, at_f, rank, seq)`` (:func:`order_entry`) —
  fewest conflicts first, as in the paper, then ``behind``, then ``f = g + w h`` rounded
  down to a multiple of :data:`ORDER_QUANTUM` seconds, then ``at_f``, then ``rank = -g``
  (deeper nodes on ties), then insertion order (deterministic). The rounding makes
  estimates that differ only by float noise tie, so that the deepest of them goes first:
  with an exact heuristic (a landmark at the goal, octile in open air) every voxel of every
  optimal path has ``f`` within a few ulps of the optimum, and an exact comparison would
  expand them all before the goal. The first arrival found is at most one quantum later
  than the earliest. ``behind`` is 1 for the deferred
  expansions of the ``defer`` pruning policy (expanded only when no other node of as few
  conflicts is left), ``at_f`` for those of the ``partial`` policy (after the nodes of equal
  ``f``), both 0 otherwise: a pruned neighbour that avoids traffic beats a promising one that
  meets it.
- **Blocked arrivals** (with traffic and ``SearchOptions.blocked_arrivals``,
  :mod:`dtapp.search.goal_windows`): a state with no conflict whose earliest arrival ``g + h``
  falls in a time at which no conflict-free arrival is possible is *raised*: its ``f`` becomes
  the first clear instant after it plus the weighting ``(w - 1) h`` of its remaining flight that
  an unraised ``g + w h`` has. On equal ``f`` a node at the goal goes first (rank ``-inf``),
  then raised states nearest the goal first and, at one state, earliest ``g`` first (rank
  ``-(RAISED - (h RAISED_H + g))``), then the rest, deepest first. Nearest first dives towards
  the goal through the blocked period; earliest first at one state keeps its labels in the order
  of their arrivals, which the closed-state rule below needs (a later label expanded first would
  close the state to an earlier one).
- **Dominance**: an arrival at ``g1`` dominates a later one at ``g2`` at the same (voxel,
  interval) state when it has no more conflicts (by bucket ``min(c, 3)``) and hovering there
  from ``g1`` to ``g2`` meets no soft obstacle: it could wait and do the same. So each node
  carries ``free_until``, the first instant hovering at its voxel would conflict (``inf``
  without traffic, at most ``max_traffic_wait`` ahead otherwise). A new node is dropped when
  the best open node of its state and of a bucket no higher dominates it, or one of the
  last four expanded ones is still free at ``g`` (``g <= free_until``: the state stays closed
  for earlier arrivals too, as in A* without re-opening; a deferred expansion never re-opens
  it); a popped node is skipped likewise. Without traffic this is plain SIPP: each state is
  expanded once per bucket.
- **Ground delay**: from the ground at the start of an outbound leg, each first move is also
  tried departing at the first ``EXITS`` (8) instants at which nearby traffic clears the hub.
- **Pruning** (Algorithm 2) comes as a table (:mod:`dtapp.search.pruning`); the goal is always kept.
  ``fallback``: if no *free* neighbour is promising, all free neighbours are expanded.
  ``defer`` and ``partial``: the free, non-promising neighbours are expanded by a deferred
  (tier-1) entry of the node; under ``partial`` its ``f`` is the least ``(g + d) + w h`` of
  those neighbours, without the raise of blocked arrivals, and ``rank = -g``. None of
  them departs before ``g``, so none of their nodes is ordered before the entry: this is
  partial expansion A*. Without traffic its first arrival at the goal is then the earliest
  (within the order's quantum, for the consistent octile, straight-line and landmark
  heuristics at ``w = 1``), as without pruning.
- **Limits**: a node whose ``g + h`` exceeds the deadline, or the endurance limit, is
  pruned; FAILURE then names the limit that pruned. With ``on_ground`` the endurance limit
  is the node's own take-off time plus ``airborne_budget``.
- **Heuristic**: octile 26-connected distance over speed (exact in open air), or the
  paper's straight-line distance.
- **Constraints** (``LegRequest.constraints``, batch CBS's): as
  :mod:`dtapp.kernels.sfipp_constraints` states, via :mod:`dtapp.search.reference_constraints`.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from dtapp.kernels.occupancy import (
    SoftObstacles,
)
from dtapp.kernels.sfipp import RAISED, RAISED_H
from dtapp.kernels.traffic import EXITS, TrafficIndex, late_entry_reach
from dtapp.search.goal_windows import first_clear
from dtapp.search.legs import (
    LegRequest,
    LegResult,
    LegStatus,
    SearchOptions,
    SearchSpace,
    heuristic_time,
    move_duration,
)
from dtapp.search.pruning import OFFSETS, sector_index
from dtapp.search.reference_constraints import CONSTRAINT_ROUNDS, ReferenceConstraints
from dtapp.search.reference_order import (
    departure_at,
    moves_to,
    order_entry,
    order_key,
    passable,
    step,
)
from dtapp.search.reference_path import backtrack
from dtapp.search.reference_traffic import ReferenceTraffic

Cell = tuple[int, int, int]
BUCKETS = 4
"""Conflict buckets of the dominance test: c = 0, 1, 2 and 3 or more."""
CLOSED_LABELS = 4
"""Expanded arrivals remembered per (state, bucket), round robin."""
GROUND_CANDIDATES = EXITS
"""Extra take-off times tried from the ground: the first instants traffic leaves the hub."""

_EMPTY_CELLS = np.zeros((0, 3), np.int64)
_EMPTY_TIMES = np.zeros(0, np.float64)


def plan_leg_reference(
    space: SearchSpace,
    request: LegRequest,
    options: SearchOptions,
    soft: SoftObstacles | TrafficIndex | None = None,
    self_row: int = -1,
) -> LegResult:
    """Plan one leg; see the module docstring for the exact semantics."""
    goal = np.asarray(request.goal, np.int64)
    exempt = {tuple(int(c) for c in e) for e in request.exempt}
    vs, speed = space.voxel_size, request.speed
    durations = move_duration(OFFSETS, vs, speed)
    d_min = vs / speed
    keep, policy = options.pruning.keep, options.pruning.policy
    traffic = ReferenceTraffic(soft, self_row, request.radius, vs)
    blocks = request.goal_blocks if options.blocked_arrivals else np.zeros((0, 2), np.float64)
    if blocks is None:
        blocks = traffic.goal_blocks(request)

    cons = ReferenceConstraints(space, request, exempt)
    flat, intervals, constrained = cons.flat, cons.intervals, cons.constrained
    table = cons.table

    landmarks = options.landmarks
    goal_landmarks = (
        None if landmarks is None else landmarks.goal_distances(request.start, request.goal)
    )

    def h(c: Cell) -> float:
        bound = 0.0 if goal_landmarks is None else landmarks.bound(c, goal_landmarks)  # type: ignore[union-attr]
        return heuristic_time(np.asarray(c), goal, options.heuristic, vs, speed, bound)

    start_cell: Cell = (int(request.start[0]), int(request.start[1]), int(request.start[2]))
    goal_cell: Cell = (int(goal[0]), int(goal[1]), int(goal[2]))
    start_k = 0
    if not request.on_ground and table.override(flat(start_cell)) is not None:
        inside = [
            k
            for k, (_, _, ps, pe) in enumerate(intervals(start_cell))
            if ps <= request.depart <= pe
        ]
        if not inside:  # airborne inside a forbidden presence window
            return LegResult("unreachable", _EMPTY_CELLS, _EMPTY_TIMES, 0, 0)
        start_k = inside[0]
    takeoff0 = math.nan if request.on_ground else request.depart
    # nodes, column-wise: cell, state, arrival g, conflicts c, take-off t0, departure from the
    # parent, parent, end of the node's safe interval
    cells: list[Cell] = [start_cell]
    states: list[tuple[Cell, int]] = [(start_cell, start_k)]
    arrival, conflicts, takeoff = [request.depart], [0], [takeoff0]
    departed, parent, interval_end = [request.depart], [-1], [math.inf]
    presence_end = [
        math.inf if request.on_ground else intervals(start_cell)[start_k][3]
    ]  # the node's state's presence end
    horizon = options.max_traffic_wait
    open_best: dict[tuple[tuple[Cell, int], int], tuple[float, float]] = {}
    closed: dict[tuple[tuple[Cell, int], int], list[tuple[float, float]]] = {}
    free_until: list[float] = [
        math.inf if request.on_ground else traffic.free_until(start_cell, request.depart, horizon)
    ]

    def dominated(state: tuple[Cell, int], bucket: int, g: float, with_open: bool) -> bool:
        """Whether a node of no more conflicts reached ``state`` no later and could have
        hovered there, meeting nobody, until ``g`` — or the state is closed for ``g``: an
        expanded node's window reaches ``g`` (no re-opening for earlier arrivals)."""
        for b in range(bucket + 1):
            if any(g <= until for _, until in closed.get((state, b), ())):
                return True
            if with_open and (state, b) in open_best:
                g1, until = open_best[(state, b)]
                if g1 <= g <= until:
                    return True
        return False

    seq = 0
    weight = options.heuristic_weight

    def key(c: int, g: float, hv: float, cell: Cell) -> tuple[float, float]:
        """The order's ``f`` and tie rank (see the module notes)."""
        f, rank = g + weight * hv, -g
        if len(blocks):
            if cell == goal_cell:
                rank = -math.inf
            elif c == 0:
                clear = first_clear(blocks, g + hv) + (weight - 1.0) * hv
                if clear > f:
                    f, rank = clear, -(RAISED - (hv * RAISED_H + g))
        return order_key(f), rank

    heap = [
        order_entry(0, False, policy, *key(0, request.depart, h(start_cell), start_cell), seq, 0)
    ]
    pruned_deadline = pruned_endurance = False
    expanded = 0

    def push(
        n: int, k: int, e: float, x: float, d: float, met: set[int], nxt: Cell, pe: float
    ) -> None:
        nonlocal seq, pruned_deadline, pruned_endurance
        g2 = x + d
        t0 = takeoff[n] if not math.isnan(takeoff[n]) else x
        if nxt == goal_cell:
            met = met | traffic.goal_wait(goal_cell, g2, request.goal_wait)
        if not traffic.hard.isdisjoint(met):
            return  # it meets a hard row
        c_new = conflicts[n] + len(met)
        f2 = g2 + h(nxt)
        if f2 > request.latest_arrival:
            pruned_deadline = True
            return
        endurance = min(request.latest_arrival_endurance, t0 + request.airborne_budget)
        if f2 > endurance:
            pruned_endurance = True
            return
        state = (nxt, k)
        bucket = min(c_new, BUCKETS - 1)
        if dominated(state, bucket, g2, with_open=True):
            return
        until = traffic.free_until(nxt, g2, horizon)
        if (state, bucket) not in open_best or g2 < open_best[(state, bucket)][0]:
            open_best[(state, bucket)] = (g2, until)
        free_until.append(until)
        cells.append(nxt)
        states.append(state)
        arrival.append(g2)
        conflicts.append(c_new)
        takeoff.append(t0)
        departed.append(x)
        parent.append(n)
        interval_end.append(e)
        presence_end.append(pe)
        seq += 1
        entry = order_entry(c_new, False, policy, *key(c_new, g2, h(nxt), nxt), seq, len(cells) - 1)
        heapq.heappush(heap, entry)

    def needless(n: int, k: int, x: float, d: float, nxt: Cell) -> bool:
        """Whether the try departing at ``x`` can be dropped before counting its conflicts:
        its arrival is past the deadline (so is its wait variant's), or, away from the goal
        and within the endurance limit, already dominated at ``n``'s own conflicts (its wait
        variant is dropped with it; see the module notes)."""
        nonlocal pruned_deadline
        g2 = x + d
        f2 = g2 + h(nxt)
        if f2 > request.latest_arrival:
            pruned_deadline = True
            return True
        if nxt == goal_cell:
            return False
        t0 = takeoff[n] if not math.isnan(takeoff[n]) else x
        if f2 > min(request.latest_arrival_endurance, t0 + request.airborne_budget):
            return False
        return dominated((nxt, k), min(conflicts[n], BUCKETS - 1), g2, with_open=True)

    late_reach = 0.0
    if options.late_entries and traffic.soft is not None:
        soft = traffic.soft
        late_reach = late_entry_reach(request.radius, float(soft.radius.max()), soft.safety_buffer)

    def near_goal(c: Cell) -> bool:
        """Whether moves into ``c`` get late entries (within ``late_reach`` of the goal)."""
        if late_reach <= 0.0:
            return False
        dx = (c[0] - goal_cell[0]) * vs
        dy = (c[1] - goal_cell[1]) * vs
        dz = (c[2] - goal_cell[2]) * vs
        return dx * dx + dy * dy + dz * dz <= late_reach * late_reach

    def relax(n: int, js: list[int]) -> None:
        c, g, i_end = cells[n], arrival[n], interval_end[n]
        hover = not math.isnan(takeoff[n])  # airborne at c (not waiting on the ground)
        pe_cur = presence_end[n] if hover else math.inf
        ground = None if hover else table.override(flat(c))
        # from the ground, also try taking off as each nearby UAV clears the hub
        ground_delays = [] if hover else traffic.exits(c, g, g + horizon)[:GROUND_CANDIDATES]
        for j in js:
            d = float(durations[j])
            o = OFFSETS[j]
            nxt = (c[0] + int(o[0]), c[1] + int(o[1]), c[2] + int(o[2]))
            is_goal = nxt == goal_cell
            late = near_goal(nxt)
            hold = request.goal_wait if is_goal else 0.0
            # the last arrival of a leg without a hold is not a presence (the UAV is gone)
            vanish = is_goal and request.goal_wait == 0.0
            for k, (s, e, ps, pe) in enumerate(intervals(nxt)):
                x = departure_at(max(g, s - 0.5 * d), d, s)
                if not vanish and x + d < ps:  # arrive within the presence interval
                    x = ps - d
                    while x + d < ps:
                        x = math.nextafter(x, math.inf)
                x = constrained(c, j, x, ground)
                if 0.5 * (x + (x + d)) > i_end:
                    continue  # cannot leave c before its interval closes
                if x > pe_cur or (not vanish and x + d + hold > pe):
                    continue  # a presence constraint at c or nxt forbids it
                if not is_goal and e < x + d + 0.5 * d_min:
                    continue  # no time to leave nxt again before it closes
                x_max = min(i_end - 0.5 * d, x + horizon)
                if not is_goal:
                    x_max = min(x_max, e - d - 0.5 * d_min)
                x_max = min(x_max, pe_cur)
                if not vanish:
                    x_max = min(x_max, pe - d - hold)
                later = (constrained(c, j, t, ground) for t in ground_delays)
                tries = [x] + [t for t in later if x < t <= x_max]
                for x_try in tries:
                    met = None
                    if needless(n, k, x_try, d, nxt):
                        if not late or x_try + d + h(nxt) > request.latest_arrival:
                            continue
                    else:
                        met = traffic.transition(c, nxt, g, hover, x_try, d)
                        push(n, k, e, x_try, d, met, nxt, pe)
                    if late and not met:
                        x_late = traffic.free_departure(
                            c, nxt, g, hover, x_try, d, x_max, late=True
                        )
                        wait_variant(n, k, e, x_late, d, nxt, pe, x_max, i_end, j, ground, 0.0)
                    if not met:
                        continue
                    wait = request.goal_wait if is_goal else 0.0
                    x_free = traffic.free_departure(c, nxt, g, hover, x_try, d, x_max, wait)
                    wait_variant(n, k, e, x_free, d, nxt, pe, x_max, i_end, j, ground, wait)

    def wait_variant(
        n: int, k: int, e: float, x: float, d: float, nxt: Cell, pe: float, x_max: float,
        i_end: float, j: int, ground: tuple[int, int] | None, wait: float,
    ) -> None:  # fmt: skip
        """Push the try departing at the free departure ``x`` (met nobody): moved on past any
        constraint, then past the traffic again, until both leave it (the kernel's loop)."""
        c, hover = cells[n], not math.isnan(takeoff[n])
        xc = constrained(c, j, x, ground)
        for _ in range(CONSTRAINT_ROUNDS):
            if xc == x or not xc <= x_max:
                break
            x = traffic.free_departure(c, nxt, arrival[n], hover, xc, d, x_max, wait)
            xc = constrained(c, j, x, ground)
        if xc == x and x <= x_max and 0.5 * (x + (x + d)) <= i_end:
            push(n, k, e, x, d, set(), nxt, pe)

    while heap:
        c_n, behind, _, at_f, _, _, n = heapq.heappop(heap)
        c = cells[n]
        tier = behind | at_f
        if tier == 0:
            bucket = min(c_n, BUCKETS - 1)
            if dominated(states[n], bucket, arrival[n], with_open=False):
                continue
            done = closed.setdefault((states[n], bucket), [])
            label = (arrival[n], free_until[n])
            if len(done) < CLOSED_LABELS:
                done.append(label)
            else:
                done[expanded % CLOSED_LABELS] = label
            expanded += 1
            if c == goal_cell:
                rows = backtrack(n, cells, arrival, departed, parent, request.on_ground)
                return LegResult("found", *rows, expanded, seq + 1, c_n)
            if expanded >= options.max_expansions:
                return LegResult("budget", _EMPTY_CELLS, _EMPTY_TIMES, expanded, seq + 1)
        valid = [j for j in range(26) if passable(space, c, j)]
        sector = int(sector_index(goal - np.asarray(c)))
        promising = [j for j in valid if keep[sector, j] or moves_to(c, j, goal_cell)]
        if tier == 1:
            relax(n, [j for j in valid if j not in promising])
            continue
        if policy == "fallback" and not promising:
            promising = valid
        relax(n, promising)
        if policy != "fallback" and len(promising) < len(valid):
            seq += 1
            g = arrival[n]
            if policy == "partial":  # the least order f any of its nodes can get
                rest = [j for j in valid if j not in promising]
                f = min((g + float(durations[j])) + weight * h(step(c, j)) for j in rest)
                order = (order_key(f), -g)
            else:
                order = key(c_n, g, h(c), c)
            heapq.heappush(heap, order_entry(c_n, True, policy, *order, seq, n))
    status: LegStatus = (
        "deadline" if pruned_deadline else "endurance" if pruned_endurance else "unreachable"
    )
    return LegResult(status, _EMPTY_CELLS, _EMPTY_TIMES, expanded, seq + 1)
