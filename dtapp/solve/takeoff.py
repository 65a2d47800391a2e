"""Take-off on the ground until a clear window (an improvement on the paper, part of
Alg. 3's ``PlanRoundTrip``; see :mod:`dtapp.solve.roundtrip`).

**Window take-off** (``SearchOptions.window_takeoff``, an improvement on the paper): when the
other UAVs' traffic at the delivery blocks every conflict-free arrival until an instant ``F``
later than the earliest flight could arrive (:mod:`dtapp.search.goal_windows`), the outbound leg is
first tried with a take-off delayed on the ground to ``F`` minus the shortest static flight
time, under a small expansion cap, then likewise for the next two clear windows. A
conflict-free path arriving before its window closes is kept: no conflict-free arrival is
earlier than ``F``, so one kept from the first window is at most that window's length later
than the earliest (from a later window there is no such bound). Any other outcome falls back
to the full search from ``t_init``. Without it, the search must
expand every conflict-free state that could reach the delivery before ``F`` (hundreds of
thousands for a delivery next to a busy hub) before it finds a path that waits them out.

The same option covers the hub: when the best outbound path found meets another UAV
before it can be clear of the hub (within ``(r + max r + buffer) / v`` of its take-off),
the leg is tried again taken off in each of the
hub's next clear windows that is long enough to fly clear (up to :data:`HUB_TRIES`, under
the same cap); the first conflict-free one is kept. The leg search's own ground take-offs
are the first few instants traffic leaves the hub within its traffic-wait horizon; at a
saturated depot every one of them can be followed by another take-off or landing before
the UAV is clear.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from dtapp.formats.tolerances import SEPARATION_TOL
from dtapp.kernels.conflicts import ConflictIndex, Segments
from dtapp.search.goal_windows import first_clear, goal_blocks, nearby_traffic
from dtapp.search.legs import LegRequest, LegResult, SearchOptions, SearchSpace
from dtapp.search.planner import LegPlanner, SoftStore

WINDOW_TRIES = 3
"""Clear windows tried, in order, before the full search."""


def window_takeoff(
    space: SearchSpace,
    request: LegRequest,
    blocks: NDArray[np.float64],
    flight: float,
    options: SearchOptions,
    leg_planner: LegPlanner,
    soft: SoftStore,
    row: int,
) -> tuple[LegResult | None, int]:
    """The outbound leg taken off for one of the delivery's first clear windows (``blocks``:
    its blocked arrivals), or ``None`` (not tried: the earliest arrival is not blocked; or
    none kept), and the expansions."""
    earliest = request.depart + flight
    opens = first_clear(blocks, earliest)
    if opens <= earliest:
        return None, 0
    capped = replace(options, max_expansions=min(options.max_expansions, options.window_expansions))
    spent = 0
    for _ in range(WINDOW_TRIES):
        if opens > request.latest_arrival:
            break
        later = blocks[blocks[:, 0] >= opens]
        closes = float(later[0, 0]) if len(later) else math.inf
        leg = leg_planner(space, replace(request, depart=opens - flight), capped, soft, row)
        spent += leg.expanded
        if leg.found and leg.conflicts == 0 and leg.arrival < closes:
            return leg, spent
        if not len(later):
            break
        opens = float(later[0, 1])
    return None, spent


HUB_TRIES = 6
"""Clear windows of the hub tried, in order, after a take-off into traffic."""


def hub_takeoff(
    space: SearchSpace,
    request: LegRequest,
    best: LegResult | None,
    flight: float,
    options: SearchOptions,
    leg_planner: LegPlanner,
    soft: SoftStore,
    row: int,
) -> tuple[LegResult | None, int]:
    """The outbound leg taken off in one of the hub's next clear windows, when the best path
    found (``best``) meets another UAV before it can be clear of the hub, or none was found
    (``None``: every path meets a hard row); ``None`` when not tried or none conflict-free;
    and the expansions.

    The leg search offers a take-off at the first few instants nearby traffic leaves the hub
    within its traffic-wait horizon; at a saturated depot those can all be followed by
    someone's take-off or landing before the UAV is clear. The hub's clear windows (the
    instants nobody is near it, :func:`dtapp.search.goal_windows.blocked_arrivals` with no wait and
    no approach) that are long enough for the UAV to fly clear are tried instead, each
    under the window take-off's expansion cap."""
    vs = space.voxel_size
    takeoff = request.depart if best is None else float(best.times[0])
    smallest = float(soft.radius.min()) if len(soft.radius) else 0.0
    largest = float(soft.radius.max()) if len(soft.radius) else 0.0
    clear = (request.radius + smallest + soft.safety_buffer) / request.speed
    away = (request.radius + largest + soft.safety_buffer) / request.speed
    if best is not None and not _meets_traffic_before(
        best, takeoff + away, soft, row, vs, request.radius
    ):
        return None, 0  # its conflicts are further on
    blocks = goal_blocks(soft, vs, replace(request, goal=request.start, goal_wait=0.0), row)
    if not len(blocks):
        return None, 0  # nobody is near the hub: its clear windows are all time
    capped = replace(options, max_expansions=min(options.max_expansions, options.window_expansions))
    closes = np.append(blocks[1:, 0], math.inf)
    spent = tries = 0
    for opens, shut in zip(blocks[:, 1].tolist(), closes.tolist(), strict=True):
        if opens <= takeoff or shut - opens < clear:
            continue
        if opens + flight > request.latest_arrival or tries == HUB_TRIES:
            break
        tries += 1
        leg = leg_planner(space, replace(request, depart=opens), capped, soft, row)
        spent += leg.expanded
        if leg.found and leg.conflicts == 0:
            return leg, spent
    return None, spent


def _meets_traffic_before(
    leg: LegResult, until: float, soft: SoftStore, row: int, vs: float, radius: float
) -> bool:
    """Whether ``leg`` comes too close to another UAV before ``until`` (FORMATS.md rule 5)."""
    early = (leg.times[:-1] < until) & (leg.times[1:] > leg.times[:-1])
    own = Segments(
        np.full(int(early.sum()), row, np.int32),
        leg.times[:-1][early],
        leg.times[1:][early],
        leg.cells[:-1][early] * vs,
        leg.cells[1:][early] * vs,
    )
    start = leg.cells[0] * vs
    flown = float(np.max(np.linalg.norm(own.p1 - start, axis=1), initial=0.0))
    others = nearby_traffic(soft, start, radius + flown)
    live = (others.uav != row) & (others.t1 > others.t0)
    others = Segments(
        others.uav[live], others.t0[live], others.t1[live], others.p0[live], others.p1[live]
    )
    if not len(own) or not len(others):
        return False
    index = ConflictIndex(others, soft.radius, soft.safety_buffer, SEPARATION_TOL)
    return len(index.query(own, radius, exclude=row).a) > 0
