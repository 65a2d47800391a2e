"""One batch of requests, planned against the approved flights (the paper's Alg. 3 with the
airspace's approved paths as hard obstacles; FORMATS.md, "Request streams", C2).

The new UAVs take free slots of the live traffic (:mod:`dtapp.controller.traffic`), with
their earliest take-off moved to ``max(t_init, d)`` for the decision time ``d``, and are
planned by the configured solver's machinery over that table: DTAPP-IICR's prioritised
initial plan and LNS repair, or PP's single pass. The approved paths are hard rows of the
same traffic index (:mod:`dtapp.controller.traffic`): no leg search meets one, and a repair
picks only new UAVs, whose pairs are among themselves.

Order: by ``t_init`` when the batch's UAVs crowd their hubs, else earliest deadline first
(:func:`~dtapp.solve.priority.priority_order`'s ``auto`` rule, ties in arrival order). The
initial plan goes through that order (the paper's), or, with ``initial_plan="by-hub"``,
through each hub's group apart and then merged (:mod:`dtapp.controller.initial`), so that a
helper process can plan some of the groups.

A new UAV whose delivery the approved flights block, from its earliest arrival to its
deadline, is rejected before any search (:mod:`dtapp.controller.blocked`; by hub, as its
group's planning begins).

When the repair's iteration cap is reached with pairs left, new UAVs are rejected until
none is left, one at a time, the one in the most pairs first (a pair with an approved
flight counts its new UAV alone), ties to the later in the order. Every approved path is
thus kept conflict-free.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from dtapp.formats.tolerances import SEPARATION_TOL
from dtapp.kernels.conflicts import ConflictIndex, ConflictPairs, Segments
from dtapp.model import Fleet, UavPath
from dtapp.segments import fleet_segments, segment_boxes
from dtapp.solve.bookkeeping import collision_graph
from dtapp.solve.free_flights import FreeFlights
from dtapp.solve.handover_clashes import handover_clashes
from dtapp.solve.neighbourhood import Led, RepairState
from dtapp.solve.priority import SHARED_HUB_LOAD
from dtapp.solve.repair import repair
from dtapp.solve.run import Run, Silent

from .blocked import reject_blocked
from .context import PlanningContext
from .initial import plan_by_hub
from .traffic import LiveTraffic

if TYPE_CHECKING:
    from .helper import PlanningHelper

UNSETTLED = "no conflict-free path was found against the approved flights and its batch"
TOO_LATE = "decided after its deadline"


@dataclass(frozen=True, eq=False)
class BatchResult:
    """Per new request (by its index in the batch): its slot and path, or the reason it
    has none."""

    slots: dict[int, int]
    paths: dict[int, UavPath]
    reasons: dict[int, str]
    iterations: int
    initial_pairs: int
    expanded: int


def batch_run(ctx: PlanningContext, live: LiveTraffic, slots: list[int], hubs: np.ndarray) -> Run:
    """The run that plans the new UAVs in ``slots`` of ``live`` against its approved
    flights, with the landmark fields of ``hubs`` (every hub seen so far)."""
    config = ctx.config
    fleet = live.fleet()
    scenario = ctx.scenario(fleet)
    return Run(
        scenario=scenario,
        config=config,
        leg_planner=ctx.leg_planner,
        options=ctx.options(hubs),
        rng=np.random.default_rng(config.seed),
        started=time.perf_counter(),
        soft=live.index,
        space=ctx.space(scenario),
        order=_order(fleet, slots, config.priority),
    )


def plan_batch(
    ctx: PlanningContext,
    live: LiveTraffic,
    new: list[Fleet],
    d: float,
    initial_plan: str = "sequential",
    helper: PlanningHelper | None = None,
) -> BatchResult:
    """Plan the one-row fleets ``new`` at decision time ``d`` against the approved flights
    of ``live``; the accepted ones keep their slots (their paths approved in ``live``), the
    others' slots are freed. ``initial_plan``: the initial plan, in order or by hub
    (:mod:`dtapp.controller.initial`, with ``helper`` planning some hubs' groups)."""
    config = ctx.config
    fixed_paths = dict(live.paths)
    slots = [live.take(uav, max(float(uav.t_init[0]), d)) for uav in new]
    run = batch_run(ctx, live, slots, live.hub[slots])
    fleet, scenario = run.scenario.fleet, run.scenario
    for row in run.order:
        deadline = float(fleet.deadline[row])
        if not math.isnan(deadline) and deadline <= float(fleet.t_init[row]):
            run.rejected[row] = TOO_LATE
    if initial_plan != "by-hub":  # by hub: as each group's planning begins
        reject_blocked(run, run.order)
    _reject_clashes(ctx, run, slots, new)
    if initial_plan == "by-hub":
        plan_by_hub(run, config.solver == "pp", ctx, slots, helper)
    else:
        run.plan_in_order(Silent(), hard=config.solver == "pp")
    vs = scenario.grid.voxel_size
    index = _index(run, live, d, vs)
    pairs = index.pairs()
    initial = len(pairs)
    iterations = 0
    movable = set(slots)
    moved = False
    if config.solver != "pp":
        free = FreeFlights(run)
        cap = config.max_iterations if config.max_iterations is not None else 0
        # with one new UAV planned there is nothing else to move: a search again is the same
        while (
            len(pairs)
            and len(run.paths) >= 2
            and iterations < cap
            and run.elapsed() < config.time_limit
        ):
            iterations += 1
            graph, first = collision_graph(pairs)
            state = RepairState(
                scenario,
                {**fixed_paths, **run.paths},
                graph,
                first,
                blockers=functools.partial(free.blockers, index),
            )
            picked = ctx.neighbourhood(state, config.neighbourhood_size, run.rng)
            chosen = _movable(picked, pairs, movable)
            pairs, accepted = repair(run, index, pairs, chosen, run.order)
            if accepted:
                index = _index(run, live, d, vs)
                moved = True
        if moved:
            # the repair counted a moved path against the index of the paths before it,
            # whose approved segments are those near the old paths; the index of the
            # paths as they are checks the moved ones against every approved flight
            pairs = index.pairs()
    _settle(run, pairs, movable)
    result = BatchResult(
        slots=dict(enumerate(slots)),
        paths={k: run.paths[slot] for k, slot in enumerate(slots) if slot in run.paths},
        reasons={k: run.rejected[slot] for k, slot in enumerate(slots) if slot in run.rejected},
        iterations=iterations,
        initial_pairs=initial,
        expanded=run.expanded,
    )
    for k, slot in enumerate(slots):
        if k in result.paths:
            live.set_t_init(slot, float(new[k].t_init[0]))
            live.put(slot, result.paths[k], indexed=True)
        else:
            live.free(slot)
    return result


def _order(fleet: Fleet, slots: list[int], priority: str) -> list[int]:
    """The batch's planning order (see the module docstring)."""
    arrival = np.arange(len(slots))
    t_init = fleet.t_init[slots]
    hubs = len(np.unique(fleet.hub[slots], axis=0)) if slots else 1
    by_start = priority == "t-init" or (priority == "auto" and len(slots) >= SHARED_HUB_LOAD * hubs)
    if by_start:
        keys = np.lexsort((arrival, t_init))
    else:
        deadline = np.where(np.isnan(fleet.deadline[slots]), np.inf, fleet.deadline[slots])
        keys = np.lexsort((arrival, t_init, deadline))
    return [slots[int(k)] for k in keys]


def _index(run: Run, live: LiveTraffic, d: float, voxel_size: float) -> ConflictIndex:
    """The conflict index of the batch's current paths and of the approved segments (after
    ``d``) that come within any separation of one of their segments: an approved segment
    whose box is farther from every new segment's box, or flies at other times, can
    conflict with none of them. The approved ones are gathered from the traffic's hash grid
    (:meth:`~dtapp.kernels.traffic.TrafficIndex.hard_near`), around each new segment: a
    busy day's paths have hundreds of segments each, and the box of a whole path would take
    in some 170 times as many approved segments as its own segments' boxes (120,000
    against 700 in a service run's last batches), each one costing the index its cells
    and pairs."""
    rows = sorted(run.paths)
    planned = fleet_segments([run.paths[r] for r in rows], rows, voxel_size)
    fleet = run.scenario.fleet
    reach = 2.0 * float(fleet.radius.max(initial=0.0)) + run.scenario.safety_buffer
    fixed = live.index.hard_near(segment_boxes(planned, reach + SEPARATION_TOL), after=d)
    both = Segments(
        np.concatenate([fixed.uav, planned.uav]),
        np.concatenate([fixed.t0, planned.t0]),
        np.concatenate([fixed.t1, planned.t1]),
        np.concatenate([fixed.p0, planned.p0]).reshape(-1, 3),
        np.concatenate([fixed.p1, planned.p1]).reshape(-1, 3),
    )
    return ConflictIndex(both, fleet.radius, run.scenario.safety_buffer, SEPARATION_TOL)


def _movable(chosen: list[int], pairs: ConflictPairs, movable: set[int]) -> list[int]:
    """The heuristic's pick without approved rows; when nothing is left, the new UAVs of
    the first conflicting pair."""
    lead = chosen.lead if isinstance(chosen, Led) else 0
    kept_lead = [r for r in chosen[:lead] if r in movable]
    rest = [r for r in chosen[lead:] if r in movable]
    if kept_lead or rest:
        return Led(kept_lead + rest, len(kept_lead)) if lead else rest
    a, b = int(pairs.a[0]), int(pairs.b[0])
    return [r for r in (a, b) if r in movable]


def _settle(run: Run, pairs: ConflictPairs, movable: set[int]) -> None:
    """Reject new UAVs until no pair is left (see the module docstring)."""
    rank = {row: k for k, row in enumerate(run.order)}
    left = [(int(a), int(b)) for a, b in zip(pairs.a.tolist(), pairs.b.tolist(), strict=True)]
    while left:
        count: dict[int, int] = {}
        for a, b in left:
            for r in (a, b):
                if r in movable:
                    count[r] = count.get(r, 0) + 1
        worst = max(count, key=lambda r: (count[r], rank.get(r, -1)))
        run.soft.remove(worst)
        del run.paths[worst]
        run.rejected[worst] = UNSETTLED
        left = [(a, b) for a, b in left if worst not in (a, b)]


def _reject_clashes(ctx: PlanningContext, run: Run, slots: list[int], new: list[Fleet]) -> None:
    """Handover clashes among the batch's new UAVs (:mod:`dtapp.solve.handover_clashes`)."""
    if ctx.config.handover_clashes != "reject" or len(new) < 2:
        return
    alone = ctx.scenario(Fleet.concat(new))
    position = {slot: k for k, slot in enumerate(slots)}
    local = [position[r] for r in run.order]
    for clash in handover_clashes(
        alone, run.space.free, run.space.corner_cutting, local, run.options.landmarks
    ):
        run.rejected[slots[clash.rejected]] = clash.reason(alone.fleet.ids)
