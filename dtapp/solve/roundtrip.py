"""A UAV's whole mission from its legs: take-off, outbound, handover wait, return (Alg. 3's
``PlanRoundTrip``).

The take-off time is chosen here, not inside the leg search: the UAV waits on the ground
(not airborne, so free of NFZs and of endurance) and takes off at the first of a few
candidate times for which both legs meet the deadline and the endurance: ``t_init``, then
each instant an NFZ closes after it. Each leg search then starts airborne at a known time,
which keeps the safe-interval dominance exact (an earlier arrival always dominates).
Outbound missions have one leg and end on arrival.

The take-off may also be delayed to a clear window at the delivery or the hub
(:mod:`dtapp.solve.takeoff`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from dtapp.model import Scenario, UavPath
from dtapp.search.goal_windows import goal_blocks
from dtapp.search.legs import LegRequest, LegResult, SearchOptions, SearchSpace, heuristic_time
from dtapp.search.planner import LegPlanner, SoftStore
from dtapp.solve.takeoff import hub_takeoff, window_takeoff


@dataclass(frozen=True, eq=False)
class RoundtripResult:
    """A planned path, or the reason there is none; search counters over all tries."""

    path: UavPath | None
    reason: str
    expanded: int
    legs_planned: int
    conflicts: int = 0
    """Soft conflicts of the path (sum over its legs, see :mod:`dtapp.search.sfipp_reference`)."""
    return_conflicts: int = 0
    """Those of its return leg (0 for outbound missions)."""
    stopped: bool = False
    """A leg search hit ``SearchOptions.max_expansions``: nothing is proven (try a larger cap)."""


RETURN_RETRIES = 2
"""Later take-offs tried when the return leg finds no way back through hard rows (see
:func:`plan_roundtrip`)."""


def _retry(
    candidates: list[float], k: int, retries: set[float], takeoff: float, options: SearchOptions
) -> bool:
    """Queue a take-off ``max_traffic_wait`` after ``takeoff`` among the candidates still to
    try (from ``k``), unless :data:`RETURN_RETRIES` are spent; whether one was queued."""
    later = takeoff + options.max_traffic_wait
    if len(retries) >= RETURN_RETRIES or later in candidates:
        return False
    retries.add(later)
    candidates.insert(k + int(np.searchsorted(candidates[k:], later)), later)
    return True


def _into_traffic(out: LegResult, soft: SoftStore) -> bool:
    """Whether the best outbound leg found meets traffic, or none was found although hard
    rows (approved flights) are in the traffic: a path the search would have found through
    them, were they soft, may be free in a later clear window of the hub."""
    if out.found:
        return out.conflicts > 0
    return out.status != "budget" and bool(soft.hard_rows())


def takeoff_candidates(scenario: Scenario, t_init: float) -> list[float]:
    """``t_init``, then every NFZ closing time after it, in order."""
    later = sorted({z.t_end for z in scenario.no_fly_zones if z.t_end > t_init})
    return [t_init, *later]


def plan_roundtrip(
    scenario: Scenario,
    space: SearchSpace,
    row: int,
    options: SearchOptions,
    leg_planner: LegPlanner,
    soft: SoftStore | None = None,
) -> RoundtripResult:
    """Plan UAV ``row``'s mission against ``soft`` (the other UAVs' paths, never its own).

    The path passes every rule of FORMATS.md for this UAV alone; conflicts with the soft
    obstacles are minimised first, then the arrival time (per leg).

    With hard rows in the traffic (a controller's approved flights), a return leg that finds
    no way back is not the end: the outbound leg is planned again taking off
    ``max_traffic_wait`` seconds after its last take-off (its delivery windows tried again
    from there; a retried outbound leg that fails moves on likewise), up to
    :data:`RETURN_RETRIES` times. A UAV that delivers next to a busy hub
    may arrive in a clear window and then find every departure within the return search's
    waits blocked by approved flights; arriving later, it meets other ones. Without hard
    rows a return leg that fails has no path at all, conflicts allowed, and nothing is
    retried."""
    fleet = scenario.fleet
    hub = _cell(fleet.hub[row])
    delivery = _cell(fleet.delivery[row])
    speed = float(fleet.speed[row])
    wait = float(fleet.wait[row])
    outbound = bool(fleet.outbound[row])
    deadline = _limit(fleet.deadline[row])
    endurance = _limit(fleet.endurance[row])
    vs = space.voxel_size
    landmarks = options.landmarks
    bound = 0.0
    out_options = options
    if landmarks is not None:
        bound = landmarks.bound(delivery, landmarks.goal_distances(delivery, hub))
    h_out = heuristic_time(np.array(hub), np.array(delivery), "octile", vs, speed, bound)
    h_back = 0.0 if outbound else h_out
    tail = 0.0 if outbound else wait + h_back
    radius = float(fleet.radius[row])
    expanded = legs = 0
    reason = "no take-off time was tried"
    candidates = takeoff_candidates(scenario, float(fleet.t_init[row]))
    retries: set[float] = set()
    blocks = None
    k = 0
    while k < len(candidates):
        t0 = candidates[k]
        k += 1
        if t0 + h_out > deadline:
            reason = reason if legs else "no path can meet the deadline"
            break
        if landmarks is not None and out_options is options:
            out_options = replace(options, landmarks=landmarks.towards(delivery, hub))
        request = LegRequest(
            start=hub,
            goal=delivery,
            depart=t0,
            speed=speed,
            exempt=(hub, delivery),
            latest_arrival=deadline,
            on_ground=True,
            airborne_budget=endurance - tail,
            radius=radius,
            goal_wait=0.0 if outbound else wait,
        )
        out = None
        if options.window_takeoff and soft is not None and (legs == 0 or t0 in retries):
            # the blocks are the same for every take-off: computed once for all the tries
            if blocks is None:
                blocks = goal_blocks(soft, vs, request, row)
            request = replace(request, goal_blocks=blocks)
            out, spent = window_takeoff(
                space, request, blocks, h_out, out_options, leg_planner, soft, row
            )
            expanded += spent
        if out is None:
            out = leg_planner(space, request, out_options, soft, row)
            expanded += out.expanded
            if options.window_takeoff and soft is not None and _into_traffic(out, soft):
                retry, spent = hub_takeoff(
                    space, request, out if out.found else None, h_out, out_options, leg_planner,
                    soft, row,
                )  # fmt: skip
                expanded += spent
                out = retry or out
        legs += 1
        if out.status == "budget":
            return RoundtripResult(None, _reason(out, "outbound"), expanded, legs, stopped=True)
        if not out.found:
            reason = _reason(out, "outbound")
            if t0 in retries and _retry(candidates, k, retries, t0, options):
                continue
            if out.status == "unreachable":
                break
            continue
        if outbound:
            return RoundtripResult(_path(fleet.ids[row], [out]), "", expanded, legs, out.conflicts)
        back = leg_planner(
            space,
            _return_request(scenario, row, out.arrival, float(out.times[0])),
            options,
            soft,
            row,
        )
        expanded += back.expanded
        legs += 1
        if back.status == "budget":
            return RoundtripResult(None, _reason(back, "return"), expanded, legs, stopped=True)
        if back.found:
            path = _path(fleet.ids[row], [out, back])
            conflicts = out.conflicts + back.conflicts
            return RoundtripResult(
                path, "", expanded, legs, conflicts, return_conflicts=back.conflicts
            )
        reason = _reason(back, "return")
        hard = soft is not None and bool(soft.hard_rows())
        if hard and _retry(candidates, k, retries, float(out.times[0]), options):
            continue
        if back.status == "unreachable":
            break
    return RoundtripResult(None, reason, expanded, legs)


def handover_end(scenario: Scenario, row: int, path: UavPath) -> int:
    """Index of the first row of roundtrip ``path`` (UAV ``row``'s) at its delivery: its
    arrival; the handover lasts ``wait`` seconds from there."""
    at = np.all(path.cells == scenario.fleet.delivery[row], axis=1)
    return int(np.argmax(at))


def until_handover_end(scenario: Scenario, row: int, path: UavPath, linger: float = 0.0) -> UavPath:
    """``path`` up to the end of its handover: the outbound flight and the wait, and a hover
    of ``linger`` more seconds at the delivery."""
    k = handover_end(scenario, row, path)
    end = float(path.times[k]) + float(scenario.fleet.wait[row]) + linger
    cells, times = path.cells[: k + 1], path.times[: k + 1]
    if end > times[-1]:
        cells = np.concatenate([cells, cells[-1:]])
        times = np.concatenate([times, [end]])
    return UavPath(uav=path.uav, cells=cells, times=times)


def replan_return(
    scenario: Scenario,
    space: SearchSpace,
    row: int,
    path: UavPath,
    options: SearchOptions,
    leg_planner: LegPlanner,
    soft: SoftStore,
) -> RoundtripResult:
    """UAV ``row``'s roundtrip ``path`` with the return leg planned again against ``soft``
    (never holding the UAV itself), from the end of the same handover; the outbound flight is
    kept as it is. ``conflicts`` and ``return_conflicts`` count the new return leg's; no path
    when no return meets the endurance."""
    fleet = scenario.fleet
    k = handover_end(scenario, row, path)
    request = _return_request(scenario, row, float(path.times[k]), float(path.times[0]))
    back = leg_planner(space, request, options, soft, row)
    if not back.found:
        return RoundtripResult(
            None, _reason(back, "return"), back.expanded, 1, stopped=back.status == "budget"
        )
    outbound = LegResult("found", path.cells[: k + 1], path.times[: k + 1], 0, 0)
    new = _path(fleet.ids[row], [outbound, back])
    return RoundtripResult(
        new, "", back.expanded, 1, back.conflicts, return_conflicts=back.conflicts
    )


def _return_request(scenario: Scenario, row: int, arrival: float, takeoff: float) -> LegRequest:
    """UAV ``row``'s return leg after arriving at its delivery at ``arrival``, having taken
    off at ``takeoff``: from the end of the handover, within the endurance."""
    fleet = scenario.fleet
    hub, delivery = _cell(fleet.hub[row]), _cell(fleet.delivery[row])
    return LegRequest(
        start=delivery,
        goal=hub,
        depart=arrival + float(fleet.wait[row]),
        speed=float(fleet.speed[row]),
        exempt=(hub, delivery),
        latest_arrival_endurance=takeoff + _limit(fleet.endurance[row]),
        radius=float(fleet.radius[row]),
    )


def _reason(leg: LegResult, which: str) -> str:
    return {
        "unreachable": f"the {which} leg's goal cannot be reached",
        "deadline": "no path meets the deadline",
        "endurance": "no path meets the endurance",
        "budget": f"the {which} leg's search stopped at its expansion cap",
    }.get(leg.status, leg.status)


def _limit(value: float) -> float:
    return math.inf if np.isnan(value) else float(value)


def _cell(c: NDArray[np.int64]) -> tuple[int, int, int]:
    return (int(c[0]), int(c[1]), int(c[2]))


def _path(uav: str, legs: list[LegResult]) -> UavPath:
    cells = [legs[0].cells]
    times = [legs[0].times]
    for leg in legs[1:]:
        # the next leg starts where the last ended, after the handover wait
        same = leg.times[0] == times[-1][-1]
        cells.append(leg.cells[1:] if same else leg.cells)
        times.append(leg.times[1:] if same else leg.times)
    return UavPath(uav=uav, cells=np.concatenate(cells), times=np.concatenate(times))
