"""DTAPP-IICR (the paper's Sec. 4.4, Algorithm 3) and the PP baseline.

**Initial plan**: UAVs in priority order (:func:`priority_order`: the paper's ``t_init``, or
earliest deadline first where the UAVs do not share hubs), each planned with SFIPP-ST
against the paths planned so far as soft obstacles. A UAV that no path serves within its
deadline and endurance, whatever the others do (the leg search fails on hard constraints
alone: other UAVs are never hard for it), is rejected with the reason.

**Repair** (LNS, Sec. 4.5): while conflicting pairs remain and time and the iteration cap
allow, a neighbourhood heuristic picks UAVs; their paths leave the soft-obstacle store; they
are replanned one by one in priority order, each new path a soft obstacle for the next; the
repair is accepted or rolled back by ``config.acceptance`` (see :class:`~dtapp.config.
PlanConfig`). Conflicts are recounted for the replanned UAVs only: the other UAVs' paths sit
in a :class:`~dtapp.kernels.conflicts.ConflictIndex` (the replanned ones switched off) that
each new path is queried against, and the index is rebuilt only after an accepted repair.
The best plan found is kept; an interrupt (Ctrl-C) ends the run with it. A neighbourhood
may lead with rows to be replanned first (:class:`~dtapp.repair.Led`); when it leads with
neighbouring handovers (the ``handovers`` heuristic), each is interleaved with the one
before it (``config.interleave_handovers``, not in the paper): it is planned, with late
entries, while that one shows only its outbound flight and handover, and that one's return
is planned after it (:func:`_handover_neighbours`).

**Improvement** (``config.improve`` seconds, not in the paper): once the plan is
conflict-free, large neighbourhood search on flowtime (:mod:`dtapp.improve`), through the
same repair with a stricter acceptance: all new paths conflict-free and the flowtime lower.

**PP** (the paper's baseline): the same order and planner, other UAVs hard: a UAV whose best
path still has a conflict is rejected (the search minimises conflicts first, so a
conflict-free path is found whenever one exists within the limits).
"""

from __future__ import annotations

import functools
import itertools
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from dtapp.config import PlanConfig, Priority
from dtapp.handover_clashes import (
    handover_clashes,
    missing_separation,
    neighbouring_handovers,
)
from dtapp.improve import GAIN_TOL, IMPROVE_EXPANSIONS, delay_neighbourhood, pick_delayed
from dtapp.kernels.conflicts import ConflictIndex, ConflictPairs, Segments, find_conflicts
from dtapp.kernels.traffic import TrafficIndex
from dtapp.landmarks import hub_landmarks
from dtapp.legs import LegRequest, SearchOptions, SearchSpace
from dtapp.model import Scenario, Solution, Status, UavPath, lower_bound_times
from dtapp.plugin_manager import Parts, default_parts
from dtapp.repair import Led, RepairState
from dtapp.roundtrip import (
    LegPlanner,
    RoundtripResult,
    plan_roundtrip,
    replan_return,
    search_space,
    until_handover_end,
)
from dtapp.segments import fleet_segments, path_segments
from dtapp.tolerances import SEPARATION_TOL

CAPPED = "its repair search ran out of expansions"
FIRST_EXPANSION_CAP = 250_000
"""Expansions a leg search may take before the time limit is checked again (then 4x more)."""


class Progress(Protocol):
    """Where a run reports how it is going (the CLI draws it on stderr)."""

    def initial(self, planned: int, total: int) -> None: ...

    def iteration(self, iteration: int, conflicts: int, elapsed: float) -> None: ...

    def improvement(self, iteration: int, flowtime: float, elapsed: float) -> None: ...


class _Silent:
    def initial(self, planned: int, total: int) -> None:
        pass

    def iteration(self, iteration: int, conflicts: int, elapsed: float) -> None:
        pass

    def improvement(self, iteration: int, flowtime: float, elapsed: float) -> None:
        pass


@dataclass
class _Run:
    """Mutable state of one run."""

    scenario: Scenario
    config: PlanConfig
    leg_planner: LegPlanner
    options: SearchOptions
    rng: np.random.Generator
    started: float
    soft: TrafficIndex
    space: SearchSpace
    paths: dict[int, UavPath] = field(default_factory=dict)
    conflicts: dict[int, int] = field(default_factory=dict)
    return_conflicts: dict[int, int] = field(default_factory=dict)
    rejected: dict[int, str] = field(default_factory=dict)
    expanded: int = 0

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def plan_one(
        self, row: int, cap: int | None = None, late_entries: bool = False
    ) -> UavPath | None:
        # Leg searches are capped so that the time limit is checked between tries: a capped
        # try that proved nothing is repeated with a 4x cap (same result as one uncapped
        # search, at most a third more work) unless its likely cost overruns the limit.
        # With ``cap``, one try of at most that many expansions (the reason says CAPPED).
        base = replace(self.options, late_entries=True) if late_entries else self.options
        if cap is not None:
            options = replace(base, max_expansions=cap)
            result = plan_roundtrip(
                self.scenario, self.space, row, options, self.leg_planner, self.soft
            )
            self.expanded += result.expanded
            return self._keep(row, result, CAPPED)
        cap = min(FIRST_EXPANSION_CAP, base.max_expansions)
        while True:
            started = time.perf_counter()
            options = replace(base, max_expansions=cap)
            result = plan_roundtrip(
                self.scenario, self.space, row, options, self.leg_planner, self.soft
            )
            self.expanded += result.expanded
            if not result.stopped or cap >= base.max_expansions:
                break
            cap = min(4 * cap, base.max_expansions)
            if self.elapsed() + 4 * (time.perf_counter() - started) > self.config.time_limit:
                self.rejected[row] = "not planned within the time limit"
                return None
        return self._keep(row, result, result.reason)

    def _keep(self, row: int, result: RoundtripResult, stopped_reason: str) -> UavPath | None:
        if result.path is None:
            self.rejected[row] = stopped_reason if result.stopped else result.reason
            return None
        self.paths[row] = result.path
        self.conflicts[row] = result.conflicts
        self.return_conflicts[row] = result.return_conflicts
        self.soft.insert(row, path_segments(result.path, row, self.scenario.grid.voxel_size))
        return result.path

    def show_until_handover_end(self, row: int, then: int) -> None:
        """Leave only ``row``'s outbound flight and handover in the soft obstacles, before
        ``then`` is planned. When ``then`` is the faster, the handover is shown longer, by the
        difference of the times the two need to fly the missing separation: ``then``, coming
        in as soon as it may, arrives when ``row``, leaving at the handover's end straight
        away from it, is out of reach."""
        fleet, vs = self.scenario.fleet, self.scenario.grid.voxel_size
        need = missing_separation(self.scenario, row, then)
        linger = max(0.0, need / float(fleet.speed[row]) - need / float(fleet.speed[then]))
        shown = until_handover_end(self.scenario, row, self.paths[row], linger)
        self.soft.insert(row, path_segments(shown, row, vs))

    def replan_return(self, row: int) -> None:
        """Plan ``row``'s return leg again against the other UAVs as they are now, from the
        end of the same handover (one try, capped as a first try is); without a new return,
        the old one stays."""
        vs = self.scenario.grid.voxel_size
        self.soft.remove(row)
        capped = replace(
            self.options, max_expansions=min(FIRST_EXPANSION_CAP, self.options.max_expansions)
        )
        result = replan_return(
            self.scenario, self.space, row, self.paths[row], capped, self.leg_planner, self.soft
        )
        self.expanded += result.expanded
        if result.path is not None:
            self.conflicts[row] += result.return_conflicts - self.return_conflicts[row]
            self.return_conflicts[row] = result.return_conflicts
            self.paths[row] = result.path
        self.soft.insert(row, path_segments(self.paths[row], row, vs))


SHARED_HUB_LOAD = 10
"""UAVs per distinct hub, on average, from which ``priority="auto"`` orders by ``t_init``."""


def priority_order(scenario: Scenario, seed: int, by: Priority = PlanConfig.priority) -> list[int]:
    """The planning order (Alg. 3, lines 1-3): by ``t_init`` (the paper's urgency) or
    earliest deadline first with ``t_init`` breaking ties (no deadline sorts last); the
    remaining ties in a seeded random order. ``auto``: by ``t_init`` where hubs are shared
    (``SHARED_HUB_LOAD``), else by deadline.

    A UAV planned early keeps its shortest flight; one planned late waits for the traffic
    where it meets it, which works when the traffic it meets was planned before it and is
    over by then. Where many UAVs share a hub (a city's depots), they meet at take-off, and
    the start-time order lets each wait on the ground for those before it. Where each UAV
    has its own hub (MCS), they meet at the deliveries, and the deadline (``t_init`` plus
    a multiple of the flight time) orders them much as their handovers are ordered: a
    short mission's deadline leaves it seconds of slack, and planned after a long mission
    that started earlier but hands over later, it often cannot wait. MCS-1000: 13-17
    conflicting pairs after the initial plan by deadline, 46-60 by ``t_init``; city-500
    (whose deadlines include the wait for every NFZ to close, so say little about
    urgency): 4 by ``t_init``, 10 by deadline (``benchmarks/results/solver.md``)."""
    fleet = scenario.fleet
    rng = np.random.default_rng(seed)
    tie = rng.permutation(len(fleet))
    if by == "auto":
        hubs = len(np.unique(fleet.hub, axis=0)) if len(fleet) else 1
        by = "t-init" if len(fleet) >= SHARED_HUB_LOAD * hubs else "deadline"
    if by == "t-init":
        return [int(r) for r in np.lexsort((tie, fleet.t_init))]
    deadline = np.where(np.isnan(fleet.deadline), np.inf, fleet.deadline)
    return [int(r) for r in np.lexsort((tie, fleet.t_init, deadline))]


def _start(scenario: Scenario, config: PlanConfig, parts: Parts) -> _Run:
    started = time.perf_counter()
    space = search_space(scenario)
    landmarks = None
    if config.landmarks == "auto":
        landmarks = hub_landmarks(space.free, scenario.fleet.hub, space.corner_cutting)
    options = SearchOptions(
        pruning=parts["pruning"].create(config.pruning),
        heuristic=config.heuristic,
        max_traffic_wait=config.max_traffic_wait,
        heuristic_weight=config.heuristic_weight,
        landmarks=landmarks,
        window_takeoff=config.window_takeoff,
    )
    return _Run(
        scenario=scenario,
        config=config,
        leg_planner=parts["planner"].create(config.planner),
        options=options,
        rng=np.random.default_rng(config.seed),
        started=started,
        soft=TrafficIndex(scenario.fleet.radius, scenario.safety_buffer),
        space=space,
    )


def _reject_clashes(run: _Run, order: list[int]) -> None:
    """Reject one UAV of each pair that cannot both be served (``config.handover_clashes``)."""
    if run.config.handover_clashes != "reject":
        return
    space = run.space
    scenario = run.scenario
    for clash in handover_clashes(
        scenario, space.free, space.corner_cutting, order, run.options.landmarks
    ):
        run.rejected[clash.rejected] = clash.reason(scenario.fleet.ids)


def _pairs(scenario: Scenario, paths: dict[int, UavPath], rows: list[int]) -> ConflictPairs:
    """Conflicting pairs (rule 5) among the paths of ``rows``."""
    segments = fleet_segments([paths[r] for r in rows], rows, scenario.grid.voxel_size)
    return find_conflicts(segments, scenario.fleet.radius, scenario.safety_buffer, SEPARATION_TOL)


def _all_pairs(run: _Run) -> ConflictPairs:
    return _pairs(run.scenario, run.paths, sorted(run.paths))


class _FreeFlights:
    """Each UAV's roundtrip planned as if it flew alone, planned once when first asked for;
    the UAVs in its way are those whose current paths conflict with it."""

    def __init__(self, run: _Run) -> None:
        self._run = run
        self._paths: dict[int, UavPath | None] = {}

    def known(self, row: int) -> UavPath | None:
        """The free flight of ``row`` if it was planned already."""
        return self._paths.get(row)

    def path(self, row: int) -> UavPath | None:
        if row not in self._paths:
            run = self._run
            options = replace(run.options, max_expansions=FIRST_EXPANSION_CAP)
            result = plan_roundtrip(run.scenario, run.space, row, options, run.leg_planner)
            run.expanded += result.expanded
            self._paths[row] = result.path
        return self._paths[row]

    def blockers(self, index: ConflictIndex, row: int) -> list[int]:
        path = self.path(row)
        if path is None:
            return []
        scenario = self._run.scenario
        hits = index.query(
            path_segments(path, row, scenario.grid.voxel_size),
            float(scenario.fleet.radius[row]),
            exclude=row,
        )
        by_time = np.lexsort((hits.b, hits.time))
        return list(dict.fromkeys(int(r) for r in hits.b[by_time]))


def _graph(
    pairs: ConflictPairs,
) -> tuple[dict[int, set[int]], dict[tuple[int, int], tuple[float, np.ndarray]]]:
    graph: dict[int, set[int]] = {}
    first: dict[tuple[int, int], tuple[float, np.ndarray]] = {}
    for a, b, t, pa in zip(
        pairs.a.tolist(), pairs.b.tolist(), pairs.time.tolist(), pairs.pos_a, strict=True
    ):
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set()).add(a)
        first[(a, b)] = (t, pa)
    return graph, first


def solve_iicr(
    scenario: Scenario,
    config: PlanConfig,
    parts: Parts | None = None,
    progress: Progress | None = None,
) -> Solution:
    """DTAPP-IICR: prioritised initial plan, then LNS repair (see the module docstring)."""
    parts = parts or default_parts()
    progress = progress or _Silent()
    run = _start(scenario, config, parts)
    neighbourhood = parts["neighbourhood"].create(config.neighbourhood)
    order = priority_order(scenario, config.seed, config.priority)
    _reject_clashes(run, order)
    history: list[int] = []
    iterations = 0
    initial = 0
    best: tuple[int, dict[int, UavPath]] | None = None
    solved: tuple[float, float] | None = None  # planning seconds and flowtime when first solved
    improvement: _Improvement | None = None
    interrupted = False
    try:
        for k, row in enumerate(order):
            if row in run.rejected:  # a handover clash, settled before planning
                pass
            elif run.elapsed() >= config.time_limit:
                run.rejected[row] = "not planned within the time limit"
            else:
                run.plan_one(row)
            progress.initial(k + 1, len(order))
        pairs = _all_pairs(run)
        initial = len(pairs)
        best = (len(pairs), dict(run.paths))
        graph, first = _graph(pairs)
        index = _index(run)
        free = _FreeFlights(run)
        while len(pairs) and run.elapsed() < config.time_limit:
            if config.max_iterations is not None and iterations >= config.max_iterations:
                break
            iterations += 1
            state = RepairState(
                scenario, run.paths, graph, first, blockers=functools.partial(free.blockers, index)
            )
            chosen = neighbourhood(state, config.neighbourhood_size, run.rng)
            new_pairs, accepted = _repair(run, index, pairs, chosen, order)
            if accepted:
                pairs = new_pairs
                graph, first = _graph(pairs)
                index = _index(run)
                if len(pairs) < best[0]:
                    best = (len(pairs), dict(run.paths))
            history.append(len(pairs))
            progress.iteration(iterations, len(pairs), run.elapsed())
        if not len(pairs):
            solved = (run.elapsed(), _flowtime(scenario, run.paths))
            if config.improve > 0:
                improvement = _Improvement(run, index, free, pairs, order, solved[1])
                until = min(config.time_limit, solved[0] + config.improve)
                for accepted in improvement.steps(until):
                    if accepted:
                        best = (0, dict(run.paths))
                    progress.improvement(
                        improvement.iterations, improvement.flowtime, run.elapsed()
                    )
    except KeyboardInterrupt:
        interrupted = True
    paths = best[1] if best is not None else dict(run.paths)
    return _solution(run, paths, iterations, history, interrupted, initial, solved, improvement)


def _flowtime(scenario: Scenario, paths: dict[int, UavPath]) -> float:
    t_init = scenario.fleet.t_init
    return float(sum(path.times[-1] - t_init[row] for row, path in paths.items()))


class _Improvement:
    """The flowtime phase (:mod:`dtapp.improve`) on a conflict-free plan."""

    def __init__(
        self,
        run: _Run,
        index: ConflictIndex,
        free: _FreeFlights,
        no_pairs: ConflictPairs,
        order: list[int],
        flowtime: float,
    ) -> None:
        self.run = run
        self.index = index
        self.free = free
        self.no_pairs = no_pairs
        self.order = order
        self.flowtime = flowtime
        """The current plan's flowtime."""
        fleet = run.scenario.fleet
        self.bound = lower_bound_times(fleet, run.scenario.grid.voxel_size)
        self.excess = np.zeros(len(fleet))
        for row in run.paths:
            self._update(row)
        self.failures = np.zeros(len(fleet), np.int64)
        self.iterations = 0
        self.accepted = 0
        self.history: list[tuple[float, float]] = []
        """Planning seconds and flowtime after each kept improvement."""

    def _update(self, row: int) -> None:
        # the flowtime above the free flight's once that is known, else above the bound
        alone = self.free.known(row)
        end = self.run.paths[row].times[-1]
        if alone is not None:
            self.excess[row] = max(end - alone.times[-1], 0.0)
        else:
            self.excess[row] = end - self.run.scenario.fleet.t_init[row] - self.bound[row]

    def steps(self, until: float) -> Iterator[bool]:
        """Improvement iterations until ``until`` (planning seconds), the iteration cap, or
        no UAV left to draw; yields whether each iteration's new paths were kept."""
        run = self.run
        cap = run.config.max_iterations
        while run.elapsed() < until and (cap is None or self.iterations < cap):
            seed = pick_delayed(self.excess, self.failures, run.rng)
            if seed is None:
                return
            alone = self.free.path(seed)
            if alone is None or alone.times[-1] >= run.paths[seed].times[-1] - GAIN_TOL:
                self.excess[seed] = 0.0  # as fast as it would be alone: nothing to gain
                continue
            self._update(seed)
            self.iterations += 1
            chosen = delay_neighbourhood(seed, self.free.blockers(self.index, seed))
            _, accepted = _repair(run, self.index, self.no_pairs, chosen, self.order, seed)
            if accepted:
                self.accepted += 1
                self.index = _index(run)
                for row in chosen:
                    self._update(row)
                self.flowtime = _flowtime(run.scenario, run.paths)
                self.history.append((run.elapsed(), self.flowtime))
            else:
                self.failures[seed] += 1
            yield accepted


def _index(run: _Run) -> ConflictIndex:
    rows = sorted(run.paths)
    segments = fleet_segments([run.paths[r] for r in rows], rows, run.scenario.grid.voxel_size)
    return ConflictIndex(
        segments, run.scenario.fleet.radius, run.scenario.safety_buffer, SEPARATION_TOL
    )


def _repair(
    run: _Run,
    index: ConflictIndex,
    pairs: ConflictPairs,
    chosen: list[int],
    order: list[int],
    delayed: int | None = None,
) -> tuple[ConflictPairs, bool]:
    """Replan ``chosen``; keep the new paths (True) or restore the old ones (False).

    With ``delayed`` (the improvement phase, :mod:`dtapp.improve`), that UAV is replanned
    first, each search is capped at ``IMPROVE_EXPANSIONS``, and the new paths are kept only
    if all are conflict-free and their flowtime is lower."""
    improving = delayed is not None
    interleaved = {} if improving else _handover_neighbours(run, chosen)
    rank = {row: k for k, row in enumerate(order)}
    lead = [r for r in chosen[: chosen.lead] if r in run.paths] if isinstance(chosen, Led) else []
    chosen = sorted((set(chosen) & set(run.paths)) - set(lead), key=rank.__getitem__)
    if run.config.repair_order == "random":
        chosen = [chosen[int(k)] for k in run.rng.permutation(len(chosen))]
    chosen = lead + chosen
    if delayed is not None:
        chosen = [delayed, *(r for r in chosen if r != delayed)]
    cap = IMPROVE_EXPANSIONS if improving else run.config.repair_expansions or None
    returns_after = {second: first for first, second in interleaved.items()}
    old = {r: run.paths[r] for r in chosen}
    old_conflicts = {r: (run.conflicts[r], run.return_conflicts[r]) for r in chosen}
    for r in chosen:
        run.soft.remove(r)
        del run.paths[r]
    strict = improving or run.config.acceptance == "conflict-free"

    def replanned(r: int) -> bool:
        """Plan ``r`` (out of the store): whether the repair may go on."""
        path = run.plan_one(r, cap=cap, late_entries=r in returns_after)
        if path is None and run.rejected.get(r) == CAPPED and not improving:
            del run.rejected[r]  # kept as it was: its search ran out of expansions
            path = run.paths[r] = old[r]
            run.conflicts[r], run.return_conflicts[r] = old_conflicts[r]
            run.soft.insert(r, path_segments(old[r], r, run.scenario.grid.voxel_size))
        if path is None:
            run.rejected.pop(r, None)  # it was served before: this is a failed repair only
            return False
        if r in interleaved:
            run.show_until_handover_end(r, interleaved[r])
        return not (strict and run.conflicts[r] > 0)

    ok = True
    for r in chosen:
        ok = replanned(r)
        if ok and r in returns_after:
            first = returns_after[r]
            run.replan_return(first)
            if strict:
                ok = run.conflicts[first] == 0
            elif run.return_conflicts[first] > 0:
                # no return keeps clear of r: plan r again, seeing the whole of first's (the
                # recount settles the pair; first's count may still hold it)
                run.soft.remove(r)
                del run.paths[r]
                ok = replanned(r)
        if not ok:
            break
    new_pairs = pairs
    if ok:
        new_pairs = _recount(run, index, pairs, chosen)
        if improving:
            gain = sum(old[r].times[-1] - run.paths[r].times[-1] for r in chosen)
            ok = not len(new_pairs) and gain > GAIN_TOL
        elif run.config.acceptance == "fewer-pairs" and len(new_pairs) > len(pairs):
            ok = False
    if not ok:
        for r in chosen:
            run.soft.remove(r)
            run.paths.pop(r, None)
        for r in chosen:
            run.paths[r] = old[r]
            run.conflicts[r], run.return_conflicts[r] = old_conflicts[r]
            run.soft.insert(r, path_segments(old[r], r, run.scenario.grid.voxel_size))
        return pairs, False
    return new_pairs, True


def _handover_neighbours(run: _Run, chosen: list[int]) -> dict[int, int]:
    """``{first: second}`` for each two consecutive rows ``chosen`` leads with (the
    ``handovers`` heuristic's pick, :class:`~dtapp.repair.Led`) that are neighbouring
    handovers, when ``config.interleave_handovers`` is on: the second is planned between the
    first's handover and its return, with late entries (a chain of them in turn).

    One of two such UAVs must leave before the other arrives; when the second's deadline
    leaves little room, it must come in on the side away from the first as the first leaves
    away from it. Planned one after the other, the first's return (planned with its outbound,
    before the second exists) takes any of its equally short routes, often one that closes
    that window; planned after the second, it keeps clear of it. The second must hover out
    of the first's reach until the handover ends, which the search tries only with late
    entries (:attr:`~dtapp.legs.SearchOptions.late_entries`)."""
    if not run.config.interleave_handovers or not isinstance(chosen, Led):
        return {}
    lead = [r for r in chosen[: chosen.lead] if r in run.paths]
    return {
        first: second
        for first, second in itertools.pairwise(lead)
        if neighbouring_handovers(run.scenario, first, second)
    }


def _recount(
    run: _Run, index: ConflictIndex, pairs: ConflictPairs, chosen: list[int]
) -> ConflictPairs:
    """The plan's conflicting pairs after replanning ``chosen``, checking only their paths."""
    vs = run.scenario.grid.voxel_size
    fleet = run.scenario.fleet
    involved = set(chosen)
    keep = np.array(
        [
            a not in involved and b not in involved
            for a, b in zip(pairs.a.tolist(), pairs.b.tolist(), strict=True)
        ],
        bool,
    )
    parts_a, parts_b, parts_t = [pairs.a[keep]], [pairs.b[keep]], [pairs.time[keep]]
    parts_pa, parts_pb = [pairs.pos_a[keep]], [pairs.pos_b[keep]]
    for r in chosen:
        index.set_active(r, False)
    try:
        for r in chosen:
            hits = index.query(
                path_segments(run.paths[r], r, vs), float(fleet.radius[r]), exclude=r
            )
            a = np.minimum(hits.a, hits.b).astype(np.int32)
            b = np.maximum(hits.a, hits.b).astype(np.int32)
            swap = hits.a > hits.b
            parts_a.append(a)
            parts_b.append(b)
            parts_t.append(hits.time)
            parts_pa.append(np.where(swap[:, None], hits.pos_b, hits.pos_a))
            parts_pb.append(np.where(swap[:, None], hits.pos_a, hits.pos_b))
    finally:
        for r in chosen:
            index.set_active(r, True)
    among = _pairs(run.scenario, run.paths, chosen)
    parts_a.append(among.a)
    parts_b.append(among.b)
    parts_t.append(among.time)
    parts_pa.append(among.pos_a)
    parts_pb.append(among.pos_b)
    a, b = np.concatenate(parts_a), np.concatenate(parts_b)
    order = np.lexsort((b, a))
    return ConflictPairs(
        a=a[order],
        b=b[order],
        time=np.concatenate(parts_t)[order],
        pos_a=np.concatenate(parts_pa)[order],
        pos_b=np.concatenate(parts_pb)[order],
    )


def solve_pp(
    scenario: Scenario,
    config: PlanConfig,
    parts: Parts | None = None,
    progress: Progress | None = None,
) -> Solution:
    """Prioritised planning with the other UAVs as hard obstacles (the paper's baseline)."""
    parts = parts or default_parts()
    progress = progress or _Silent()
    run = _start(scenario, config, parts)
    order = priority_order(scenario, config.seed, config.priority)
    _reject_clashes(run, order)
    interrupted = False
    try:
        for k, row in enumerate(order):
            if row in run.rejected:  # a handover clash, settled before planning
                pass
            elif run.elapsed() >= config.time_limit:
                run.rejected[row] = "not planned within the time limit"
            elif run.plan_one(row) is not None and run.conflicts[row] > 0:
                run.soft.remove(row)
                del run.paths[row]
                run.rejected[row] = "no conflict-free path meets its deadline and endurance"
            progress.initial(k + 1, len(order))
    except KeyboardInterrupt:
        interrupted = True
    return _solution(run, dict(run.paths), 0, [], interrupted)


def _solution(
    run: _Run,
    paths: dict[int, UavPath],
    iterations: int,
    history: list[int],
    interrupted: bool,
    conflicts_initial: int = 0,
    solved: tuple[float, float] | None = None,
    improvement: _Improvement | None = None,
) -> Solution:
    scenario = run.scenario
    fleet = scenario.fleet
    rows = sorted(paths)
    pairs = _pairs(scenario, paths, rows)
    reasons = dict(run.rejected)
    for row in range(len(fleet)):
        if row not in paths and row not in reasons:
            reasons[row] = "interrupted before it was planned" if interrupted else "not planned"
    status: Status = "failed" if len(pairs) else "partial" if reasons else "solved"
    flowtime = _flowtime(scenario, paths)
    delays = np.array([paths[r].times[0] - fleet.t_init[r] for r in rows]) if rows else np.zeros(1)
    runtime = run.elapsed()
    stats = {
        "runtime_s": runtime,
        "iterations": iterations,
        "conflicts": len(pairs),
        "conflicts_history": history,
        "conflicts_initial": conflicts_initial,
        "flowtime": flowtime,
        "lower_bound": float(lower_bound_times(fleet, scenario.grid.voxel_size)[rows].sum()),
        "takeoff_delay": {
            "median": float(np.median(delays)),
            "p95": float(np.percentile(delays, 95)),
            "max": float(delays.max()),
        },
        "expansions": run.expanded,
        "solved_s": solved[0] if solved is not None else None if len(pairs) else runtime,
        "flowtime_solved": solved[1] if solved is not None else None if len(pairs) else flowtime,
        "improve_iterations": improvement.iterations if improvement is not None else 0,
        "improvements": improvement.accepted if improvement is not None else 0,
        "flowtime_history": [list(h) for h in improvement.history] if improvement else [],
        "interrupted": interrupted,
        "solver": run.config.solver,
        "planner": run.config.planner,
        "seed": run.config.seed,
    }
    rejected = tuple(fleet.ids[r] for r in sorted(reasons))
    return Solution(
        scenario=scenario.name,
        status=status,
        paths=tuple(paths[r] for r in rows),
        rejected=rejected,
        reasons={fleet.ids[r]: reasons[r] for r in sorted(reasons)},
        stats=stats,
    )


Solver = Callable[[Scenario, PlanConfig, "Parts | None", "Progress | None"], Solution]
"""``(scenario, config, parts, progress) -> Solution``: what a solver plugin's factory returns."""


def plan(
    scenario: Scenario, config: PlanConfig | None = None, progress: Progress | None = None
) -> Solution:
    """Plan every UAV of ``scenario`` with the solver ``config.solver`` names.

    The kernels are compiled (or loaded from the cache) before the clock starts: the
    solution's ``stats.compile_s`` is that time, ``stats.runtime_s`` the planning time."""
    config = config or PlanConfig()
    parts = default_parts()
    solver = parts["solver"].create(config.solver)
    compile_s = warm_up(scenario, parts["planner"].create(config.planner))
    solution: Solution = solver(scenario, config, parts, progress)
    stats = dict(solution.stats)
    stats["compile_s"] = compile_s
    return Solution(
        scenario=solution.scenario,
        status=solution.status,
        paths=solution.paths,
        rejected=solution.rejected,
        reasons=solution.reasons,
        stats=stats,
    )


def warm_up(scenario: Scenario, leg_planner: LegPlanner) -> float:
    """Run two trivial legs, alone and beside traffic, so that loading or compiling the
    kernels (the traffic kernel's load alone takes seconds) is not counted as planning."""
    started = time.perf_counter()
    fleet = scenario.fleet
    if len(fleet):
        hub = tuple(int(c) for c in fleet.hub[0])
        request = LegRequest(start=hub, goal=hub, depart=1.0, speed=1.0, exempt=(hub,))  # type: ignore[arg-type]
        space = search_space(scenario)
        options = SearchOptions(default_parts()["pruning"].create("none"))
        leg_planner(space, request, options, None, -1)
        # one segment of UAV 0, far from the hub in time: the index is busy, nobody is met
        traffic = TrafficIndex(fleet.radius, scenario.safety_buffer)
        point = np.array([hub], np.float64) * scenario.grid.voxel_size
        far = Segments(np.zeros(1, np.int32), np.array([1e6]), np.array([1e6 + 1]), point, point)
        traffic.insert(0, far)
        leg_planner(space, request, options, traffic, -1)
    return time.perf_counter() - started
