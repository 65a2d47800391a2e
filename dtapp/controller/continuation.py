"""Replanning an approved flight that a new no-fly zone cuts (FORMATS.md C3; the issue of
dynamic airspace the paper's title names).

- Not yet airborne at the announcement ``t``: planned again whole, taking off at
  ``max(t_init, t)`` or later, with its deadline and endurance.
- Airborne: it finishes the move it is in (a hover may end at ``t``), and a new path goes on
  from that voxel and instant: to the delivery, the handover and back if it has not reached
  the delivery yet (deadline and endurance still apply), back to the hub from the end of
  the handover if it is handing over, or back from where it is if the handover is done.
  Everything up to ``t`` is the old path's.

The other approved flights are hard: a new path is taken only with no conflict with any of
them, and only when it passes every rule of FORMATS.md for this UAV (the validator's own
path check). Otherwise there is no new path, and the operation becomes contingent.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from dtapp.check.path_rules import path_violations
from dtapp.kernels.traffic import TrafficIndex
from dtapp.model import Scenario, UavPath
from dtapp.search.legs import LegRequest, LegResult, SearchOptions, heuristic_time
from dtapp.solve.roundtrip import plan_roundtrip

from .context import PlanningContext
from .traffic import LiveTraffic


def replan(
    ctx: PlanningContext, live: LiveTraffic, slot: int, path: UavPath, t: float
) -> UavPath | None:
    """A new path for the operation in ``slot`` (flying ``path``) after a constraint
    announced at ``t``, or ``None`` when none keeps every rule and clear of the other live
    flights. The slot's traffic is left as it was; the caller approves the new path."""
    airborne = float(path.times[0]) <= t
    t_init = float(live.t_init[slot])
    live.clear(slot)
    try:
        if not airborne:
            live.set_t_init(slot, max(t_init, t))
        scenario = ctx.scenario(live.fleet())
        options = ctx.options(live.hub[[slot]])
        if not airborne:
            space = ctx.space(scenario)
            result = plan_roundtrip(scenario, space, slot, options, ctx.leg_planner, live.index)
            new = result.path if result.path is not None and result.conflicts == 0 else None
        else:
            new = _continued(ctx, scenario, slot, path, t, options, live.index)
        if new is not None and path_violations(scenario, slot, new):
            new = None
    finally:
        live.set_t_init(slot, t_init)
        live.put(slot, path)
    return new


def _continued(
    ctx: PlanningContext,
    scenario: Scenario,
    row: int,
    path: UavPath,
    t: float,
    options: SearchOptions,
    traffic: TrafficIndex,
) -> UavPath | None:
    fleet = scenario.fleet
    hub, delivery = _cell(fleet.hub[row]), _cell(fleet.delivery[row])
    speed, radius = float(fleet.speed[row]), float(fleet.radius[row])
    wait = float(fleet.wait[row])
    takeoff = float(path.times[0])
    endurance = _limit(float(fleet.endurance[row]))
    cells, times = kept_rows(path, t)
    at = np.flatnonzero(np.all(cells == fleet.delivery[row], axis=1))
    start, depart = _cell(cells[-1]), float(times[-1])
    legs: list[LegResult] = []
    if not len(at):
        vs = scenario.grid.voxel_size
        outbound = bool(fleet.outbound[row])
        tail = (
            0.0
            if outbound
            else wait + heuristic_time(np.array(delivery), np.array(hub), "octile", vs, speed)
        )
        request = LegRequest(
            start=start,
            goal=delivery,
            depart=depart,
            speed=speed,
            exempt=(hub, delivery),
            latest_arrival=_limit(float(fleet.deadline[row])),
            latest_arrival_endurance=takeoff + endurance - tail,
            radius=radius,
            goal_wait=0.0 if outbound else wait,
        )
        towards = options
        if options.landmarks is not None:
            towards = replace(options, landmarks=options.landmarks.towards(delivery, hub))
        out = _leg(ctx, scenario, request, towards, traffic, row)
        if out is None:
            return None
        legs.append(out)
        if outbound:
            return _joined(path.uav, cells, times, legs)
        start, depart = delivery, out.arrival + wait
    else:
        depart = max(depart, float(times[at[0]]) + wait)
    request = LegRequest(
        start=start,
        goal=hub,
        depart=depart,
        speed=speed,
        exempt=(hub, delivery),
        latest_arrival_endurance=takeoff + endurance,
        radius=radius,
    )
    back = _leg(ctx, scenario, request, options, traffic, row)
    if back is None:
        return None
    legs.append(back)
    return _joined(path.uav, cells, times, legs)


def kept_rows(path: UavPath, t: float) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The rows of airborne ``path`` that stand at the announcement ``t``: up to the end of
    the move under way at ``t``, or, hovering at ``t``, up to ``t`` itself."""
    times = path.times
    k = int(np.searchsorted(times, t, side="right")) - 1
    if np.array_equal(path.cells[k], path.cells[k + 1]):
        cells, kept = path.cells[: k + 1], times[: k + 1]
        if t > kept[-1]:
            cells = np.concatenate([cells, cells[-1:]])
            kept = np.concatenate([kept, [t]])
        return cells, kept
    return path.cells[: k + 2], times[: k + 2]


def _leg(
    ctx: PlanningContext,
    scenario: Scenario,
    request: LegRequest,
    options: SearchOptions,
    traffic: TrafficIndex,
    row: int,
) -> LegResult | None:
    if request.goal == request.start:
        return LegResult(
            "found",
            np.array([request.start], np.int64),
            np.array([request.depart], np.float64),
            0,
            0,
        )
    space = ctx.space(scenario)
    leg = ctx.leg_planner(space, request, options, traffic, row)
    return leg if leg.found and leg.conflicts == 0 else None


def _joined(
    uav: str, cells: NDArray[np.int64], times: NDArray[np.float64], legs: list[LegResult]
) -> UavPath:
    all_cells, all_times = [cells], [times]
    for leg in legs:
        same = bool(np.array_equal(leg.cells[0], all_cells[-1][-1])) and (
            leg.times[0] == all_times[-1][-1]
        )
        all_cells.append(leg.cells[1:] if same else leg.cells)
        all_times.append(leg.times[1:] if same else leg.times)
    return UavPath(uav, np.concatenate(all_cells), np.concatenate(all_times))


def _limit(value: float) -> float:
    return math.inf if math.isnan(value) else value


def _cell(c: NDArray[np.int64]) -> tuple[int, int, int]:
    return (int(c[0]), int(c[1]), int(c[2]))
