"""Fixtures for batch conflict-based search (CBS / ECBS): tiny outbound scenarios whose optimal
flowtime is derived by hand, small seeded random batches, and a brute-force optimum over
priority orders and ground delays to hold those solvers to.

Units of the hand-written cases: voxels of :data:`VOXEL` metres flown at :data:`CRUISE` m/s,
so one voxel edge takes one second, and every UAV has the radius :data:`RADIUS`. With the
safety buffer :data:`BUFFER`, two UAVs must stay more than :data:`SEPARATION` = 3.6 m =
0.9 voxel apart (FORMATS.md rule 5): two adjacent voxel centres (one voxel apart) are far
enough, but two UAVs cannot pass each other, or share a voxel, in a 1-voxel-wide corridor.
A UAV is airborne during ``[t_0, t_L)``: it is absent while it waits on the ground and
vanishes at the instant it lands at its delivery (an outbound mission).

The optima are infima: rule 5 is strict, so a waiting UAV may leave at any instant after the
one at which the separation would be exactly 3.6 m, never at it. dtapp's searches keep
``PLAN_MARGIN`` (1e-6 m) more than that, which makes a planned wait longer than the infimum
by ``1e-6 m`` over the rate at which the critical distance grows: 3.5e-7 s at the tangent
approaches below (``sqrt(2) * 1e-6 / 4``) and 1.25e-7 s in the pursuit (``1e-6 / 8``).
Metre-sized voxels at 1 m/s would make it 1.4e-6 s, beyond the 1e-6 s to which the cases
are checked; that is why the voxels are 4 m wide.

The tangency used twice below: UAV ``p`` flies a straight line at one voxel per second,
passing the point ``X`` at time ``t_p``, and UAV ``q`` flies the perpendicular line through
``X`` at the same speed, reaching ``X`` at ``t_p + c`` (or leaving it, for negative ``c``).
Their distance in voxels is ``sqrt((t - t_p)^2 + (t - t_p - c)^2)``, least at the midpoint
time, ``|c| / sqrt(2)``. So they keep 0.9 voxel apart exactly when
``|c| > 0.9 * sqrt(2) = 1.2728``, provided both are on those lines (airborne, moving) at
the midpoint time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from dtapp import parse_scenario, validate
from dtapp.config import PlanConfig
from dtapp.model import Scenario, Solution, UavPath, lower_bound_times
from dtapp.plugin_manager import default_parts
from dtapp.segments import path_segments
from dtapp.solve.roundtrip import plan_roundtrip
from dtapp.solve.run import start_run
from tests import builders as b

SQ2 = math.sqrt(2.0)
VOXEL = 4.0
"""Voxel edge of the hand-written cases, metres."""
CRUISE = 4.0
"""Speed of one voxel per second, m/s."""
RADIUS = 1.55
BUFFER = 0.5
SEPARATION = 2 * RADIUS + BUFFER
"""3.6 m: 0.9 voxel."""
TANGENT = 0.9 * SQ2
"""1.2728 s: the least time between two perpendicular passes of one point (docstring)."""


@dataclass(frozen=True)
class Case:
    """A hand-written scenario and its optimal flowtime, derived by hand (the builder's
    comments) and matched by :func:`brute_force_optimum`."""

    name: str
    scenario: Scenario
    optimum: float


def _outbound(
    uav_id: str,
    hub: tuple[int, int, int],
    delivery: tuple[int, int, int],
    t_init: float,
    voxels_per_s: float = 1.0,
    **fields: Any,
) -> dict[str, Any]:
    return b.uav(
        uav_id,
        hub=hub,
        delivery=delivery,
        t_init=t_init,
        speed=voxels_per_s * CRUISE,
        radius=RADIUS,
        wait=0.0,
        mission="outbound",
        **fields,
    )


def _scenario(
    name: str,
    uavs: list[dict[str, Any]],
    shape: tuple[int, int, int],
    free: list[tuple[int, int, int]] | None = None,
) -> Scenario:
    """The case as a dtapp scenario; with ``free``, every other voxel is an obstacle."""
    data = b.scenario(uavs, shape=shape, name=name, safety_buffer=BUFFER)
    data["grid"] = {"shape": list(shape), "voxel_size": VOXEL, "corner_cutting": False}
    if free is not None:
        blocked = np.ones(shape, dtype=bool)
        for cell in free:
            blocked[cell] = False
        data["obstacles"] = {"voxels": np.argwhere(blocked).tolist()}
    return parse_scenario(data)


def head_on_bay() -> Case:
    """Head-on in a corridor with one passing bay.

    The corridor is y = 1, x = 0..8, one voxel high; the bay is the one free voxel (5, 0)
    beside it. ``a`` flies (0,1) -> (8,1) from t = 1.5, ``b`` (8,1) -> (0,1) from t = 1.0;
    each needs 8 s alone (lower bound 16).

    - ``b`` in the bay (optimal): ``a`` flies straight, at x = t - 1.5, and never waits
      (flowtime 8). ``b`` is at (5,1) at 4.0 and in the bay at 5.0, while ``a`` is still at
      x <= 3.5, at least 1.5 voxels away; in the bay ``b`` is one voxel from the corridor,
      which is enough. ``a`` passes (5,1) at 6.5; ``b`` climbs back out along x = 5,
      perpendicular to ``a``'s line, and is back at (5,1) at 6.5 + TANGENT at the earliest
      (at the midpoint time ``b`` is still climbing and ``a`` flying on), so it leaves the
      bay at 5.5 + TANGENT and lands at (0,1) 6 s later: flowtime 10.5 + TANGENT (its 8 s,
      2 s into and out of the bay, 0.5 + TANGENT in it). Total 18.5 + TANGENT.
    - ``a`` in the bay: ``a`` climbs down from (5,1) at 6.5, so ``b`` is at (5,1) no earlier
      than 6.5 + TANGENT (a delay of 2.5 + TANGENT), and ``a`` back there no earlier than
      TANGENT after that (flowtime 8 + 2 TANGENT): total 18.5 + 3 TANGENT = 22.32.
    - no bay: the one flying second takes off when the other lands on its hub. ``b`` first
      lands at 9.0 and ``a`` flies from then: total 8 + 15.5 = 23.5 (``a`` first: 24.5).
      This is PP's plan: it plans ``b`` first (the earlier ``t_init``), straight, and then
      ``a`` has no way past it.

    Optimum: 18.5 + 0.9 sqrt(2) = 19.772792...
    """
    free = [(x, 1, 0) for x in range(9)] + [(5, 0, 0)]
    uavs = [
        _outbound("a", (0, 1, 0), (8, 1, 0), 1.5),
        _outbound("b", (8, 1, 0), (0, 1, 0), 1.0),
    ]
    return Case("head-on-bay", _scenario("head-on-bay", uavs, (9, 2, 1), free), 18.5 + TANGENT)


def crossing() -> Case:
    """Two corridors crossing at one voxel, both UAVs due there at the same time.

    A plus of free voxels, one high: y = 2 for x = 0..4 and x = 2 for y = 0..4, crossing at
    C = (2,2). ``a`` flies (0,2) -> (4,2), ``b`` (2,0) -> (2,4), both from t = 1.0 and both
    due at C at 3.0; 4 s each alone (lower bound 8). There is no way round, so one passes C
    at least TANGENT after the other: say ``a`` passes at 3.0 and ``b`` at 3.0 + TANGENT.
    ``b`` can do that: it hovers at (2,1) (one voxel from ``a``'s line, enough) until
    2.0 + TANGENT, then flies on without stopping; at the midpoint time 3.0 + TANGENT / 2
    it is on its move into C, 0.64 voxel short of it, and ``a`` 0.64 voxel past it. Either
    order costs the same. Optimum: 8 + 0.9 sqrt(2) = 9.272792... (PP finds it too.)
    """
    free = [(x, 2, 0) for x in range(5)] + [(2, y, 0) for y in range(5)]
    uavs = [
        _outbound("a", (0, 2, 0), (4, 2, 0), 1.0),
        _outbound("b", (2, 0, 0), (2, 4, 0), 1.0),
    ]
    return Case("crossing", _scenario("crossing", uavs, (5, 5, 1), free), 8.0 + TANGENT)


def pursuit() -> Case:
    """A fast UAV behind a slow one in a corridor with no room to overtake.

    The grid is the corridor: x = 0..8, one voxel wide and high. ``f`` (2 voxels/s) flies
    (0,0,0) -> (8,0,0) from t = 1.0: 4 s alone. ``s`` (1 voxel/s) flies (2,0,0) -> (7,0,0),
    its hub on ``f``'s way, from t = 1.5: 5 s alone. Lower bound 9. Neither can pass the
    other in the air, so one flies ahead of the other all the way.

    - ``f`` ahead (optimal): ``f`` flies straight, at x = 2 (t - 1), and lands at 5.0
      (flowtime 4), passing over ``s``'s hub while ``s`` waits on the ground. ``s`` takes
      off once ``f`` is 0.9 past the hub, at x = 2.9: at 2.45 (the gap then only grows), and
      lands at 7.45: flowtime 5.95 (a ground delay of 0.95). Total 9.95.
    - ``s`` ahead: ``s`` flies at x = t + 0.5 at the earliest and lands at 6.5. Up to that
      instant ``f`` must stay more than 0.9 behind it, so ``f`` is at x <= 6.1 at 6.5 and
      lands no earlier than 6.5 + 1.9 / 2 = 7.45: flowtime 6.45 or more, total 11.45 or more.

    Optimum: 9.95 (also PP's plan: it plans ``f`` first, the earlier ``t_init``).
    """
    uavs = [
        _outbound("f", (0, 0, 0), (8, 0, 0), 1.0, voxels_per_s=2.0),
        _outbound("s", (2, 0, 0), (7, 0, 0), 1.5),
    ]
    return Case("pursuit", _scenario("pursuit", uavs, (9, 1, 1)), 9.95)


CASES = (head_on_bay, crossing, pursuit)
"""The builders of the hand-written cases."""


def random_outbound_batch(
    seed: int,
    n_uavs: int = 3,
    *,
    shape: tuple[int, int, int] = (8, 8, 2),
    n_obstacles: int = 6,
    t_spread: float = 1.0,
) -> Scenario:
    """A small seeded random outbound batch, small enough for :func:`brute_force_optimum`.

    ``n_obstacles`` random obstacle voxels; each UAV flies from one side of the grid to the
    opposite one (west to east, east to west, south to north or north to south, a random
    row or column and level at each end), so that routes cross or meet head-on; take-offs
    within ``t_spread`` seconds of t = 1, speeds 1-2 m/s, radii 0.3-0.5 m, voxels of 1 m,
    a buffer of 0.5 m, no corner cutting, no deadlines. The same arguments give the same
    scenario."""
    rng = np.random.default_rng(seed)
    nx, ny, nz = shape
    blocked = np.zeros(shape, dtype=bool)
    flat = rng.choice(nx * ny * nz, size=n_obstacles, replace=False)
    blocked.flat[flat] = True
    used: set[tuple[int, int, int]] = set()

    def free_cell(xs: Sequence[int], ys: Sequence[int]) -> tuple[int, int, int]:
        for _ in range(1000):
            cell = (int(rng.choice(xs)), int(rng.choice(ys)), int(rng.integers(nz)))
            if not blocked[cell] and cell not in used:
                used.add(cell)
                return cell
        raise ValueError("no free cell left on that side")

    low, high, all_x, all_y = (0,), (nx - 1,), range(nx), range(ny)
    uavs = []
    for k in range(n_uavs):
        side = int(rng.integers(4))
        if side < 2:
            ends = [free_cell(low, all_y), free_cell(high, all_y)]
        else:
            ends = [free_cell(all_x, (0,)), free_cell(all_x, (ny - 1,))]
        hub, delivery = ends if side % 2 == 0 else ends[::-1]
        uavs.append(
            b.uav(
                f"r{k}",
                hub=hub,
                delivery=delivery,
                t_init=round(1.0 + float(rng.uniform(0.0, t_spread)), 3),
                speed=round(float(rng.uniform(1.0, 2.0)), 2),
                radius=round(float(rng.uniform(0.3, 0.5)), 2),
                wait=0.0,
                mission="outbound",
            )
        )
    data = b.scenario(uavs, shape=shape, name=f"random-outbound-{seed}", safety_buffer=BUFFER)
    data["grid"]["corner_cutting"] = False
    data["obstacles"] = {"voxels": np.argwhere(blocked).tolist()}
    return parse_scenario(data)


BRUTE_FORCE = PlanConfig(solver="pp")
"""What :func:`brute_force_optimum` searches with by default: PP's own configuration."""


def brute_force_optimum(
    scenario: Scenario,
    *,
    delay_step: float = 1.0,
    max_delay: float = 2.0,
    config: PlanConfig = BRUTE_FORCE,
) -> tuple[float, Solution]:
    """The least flowtime of prioritised planning over every priority order and every
    combination of extra ground delays, and its plan.

    Precisely: let ``D = {0, delay_step, 2 delay_step, ...}`` up to ``max_delay`` (just
    ``{0}`` when ``delay_step <= 0``). For every order ``(i_1, ..., i_n)`` of the UAVs and
    every vector of delays ``(d_1, ..., d_n)`` in ``D^n``, plan ``i_1``, ..., ``i_n`` in
    turn: UAV ``i_k`` by dtapp's PP machinery (one uncapped
    :func:`~dtapp.solve.roundtrip.plan_roundtrip` with the leg planner, options and search
    space of :func:`~dtapp.solve.run.start_run` for ``config``, which is what the capped
    tries of :meth:`~dtapp.solve.run.Run.plan_one` come to), with its ``t_init`` raised by
    ``d_k`` (so its take-off is at ``t_init + d_k`` or later, a ground delay the search may
    lengthen) and the paths of ``i_1``, ..., ``i_{k-1}`` as the soft obstacles. The leg search
    minimises soft conflicts first, then the arrival time, so a path with no conflict is the
    earliest-arriving conflict-free one it finds; a path with a conflict, or none at all,
    makes that combination infeasible. The answer is the least flowtime (FORMATS.md: the sum
    of ``t_L - t_init``, with the scenario's own ``t_init``) over the feasible combinations;
    of equal ones, the first in the order of enumeration (orders lexicographic by fleet row,
    then delays ascending, the earlier UAVs' first). Combinations are enumerated depth-first,
    sharing prefixes, and a prefix is abandoned when its flowtime so far plus ``d_k`` plus the
    FORMATS lower bounds of the UAVs left cannot beat the best so far; that never changes the
    answer (up to rounding).

    So it is the optimum of PP over those orders and delays, not over all valid plans: a plan
    in which some UAV is not the search's earliest conflict-free path given the ones before
    it, or takes off at a delay the search does not reach from any ``t_init + d`` with ``d``
    in ``D``, is not seen, nor is a conflict-free path the leg search misses (it misses
    some: a fast UAV that must hover behind a slow one voxel by voxel along a corridor can
    be given a path with a conflict although a conflict-free one exists). With
    ``config = BRUTE_FORCE`` (PP's defaults) PP's own plan is one of the combinations (its
    order, no delays), so when PP plans every UAV, the answer is at most PP's flowtime.

    Costs up to ``n! |D|^n`` leg searches: for a handful of UAVs on a tiny grid only.
    The plan is checked with :func:`dtapp.validate` before it is returned (``AssertionError``
    otherwise); ``ValueError`` when no combination is feasible. The solution's ``stats``
    also hold the best ``order`` (UAV ids), its ``delays`` (id -> seconds) and the number of
    leg ``searches`` made.
    """
    if not max_delay >= 0.0:
        raise ValueError(f"max_delay: must be >= 0, got {max_delay}")
    fleet = scenario.fleet
    n = len(fleet)
    steps = math.floor(max_delay / delay_step + 1e-9) if delay_step > 0 else 0
    delays = [k * delay_step for k in range(steps + 1)]
    delayed = {d: _delayed(scenario, d) for d in delays}
    run = start_run(scenario, config, default_parts())
    lower = lower_bound_times(fleet, scenario.grid.voxel_size)
    vs = scenario.grid.voxel_size
    best = _Best()
    paths: dict[int, UavPath] = {}
    prefix: list[tuple[int, float]] = []

    def visit(left: tuple[int, ...], so_far: float) -> None:
        if not left:
            if so_far < best.flowtime:
                best.flowtime, best.paths, best.prefix = so_far, dict(paths), list(prefix)
            return
        rest = float(lower[list(left)].sum())
        for row in left:
            for d in delays:
                if so_far + rest + d >= best.flowtime:
                    break  # the delays ascend: no later one can do better
                best.searches += 1
                result = plan_roundtrip(
                    delayed[d], run.space, row, run.options, run.leg_planner, run.soft
                )
                if result.stopped:
                    raise RuntimeError(f"{fleet.ids[row]}: {result.reason}")
                if result.path is None or result.conflicts:
                    continue
                paths[row] = result.path
                prefix.append((row, d))
                run.soft.insert(row, path_segments(result.path, row, vs))
                flown = float(result.path.times[-1] - fleet.t_init[row])
                visit(tuple(r for r in left if r != row), so_far + flown)
                run.soft.remove(row)
                prefix.pop()
                del paths[row]

    visit(tuple(range(n)), 0.0)
    if best.paths is None:
        raise ValueError(f"{scenario.name}: no order and delays give a conflict-free plan")
    rows = sorted(best.paths)
    flowtime = float(sum(best.paths[r].times[-1] - fleet.t_init[r] for r in rows))
    solution = Solution(
        scenario=scenario.name,
        status="solved",
        paths=tuple(best.paths[r] for r in rows),
        stats={
            "flowtime": flowtime,
            "conflicts": 0,
            "order": [fleet.ids[r] for r, _ in best.prefix],
            "delays": {fleet.ids[r]: d for r, d in best.prefix},
            "searches": best.searches,
        },
    )
    report = validate(scenario, solution)
    assert report.valid, report.violations
    return flowtime, solution


def independent_flowtime(scenario: Scenario, config: PlanConfig = BRUTE_FORCE) -> float:
    """The sum over UAVs of the flowtime of each one's earliest path with the others ignored
    (the leg search of :func:`brute_force_optimum` with no soft obstacles, which is plain
    SIPP and exact): the cost of CBS's root node, a lower bound of every valid plan's
    flowtime and at least FORMATS's."""
    run = start_run(scenario, config, default_parts())
    fleet = scenario.fleet
    total = 0.0
    for row in range(len(fleet)):
        result = plan_roundtrip(scenario, run.space, row, run.options, run.leg_planner)
        if result.path is None:
            raise ValueError(f"{fleet.ids[row]}: {result.reason}")
        total += float(result.path.times[-1] - fleet.t_init[row])
    return total


@dataclass
class _Best:
    flowtime: float = math.inf
    paths: dict[int, UavPath] | None = None
    prefix: list[tuple[int, float]] = field(default_factory=list)
    searches: int = 0


def _delayed(scenario: Scenario, delay: float) -> Scenario:
    """``scenario`` with every UAV's ``t_init`` raised by ``delay`` seconds."""
    return replace(scenario, fleet=replace(scenario.fleet, t_init=scenario.fleet.t_init + delay))
