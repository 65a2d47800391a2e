"""SFIPP-ST with soft obstacles (other UAVs' paths): waiting for traffic, conflict counts."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from dtapp import parse_scenario, validate
from dtapp.kernels.occupancy import SoftObstacles
from dtapp.kernels.traffic import LATE_MARGIN, TrafficIndex
from dtapp.model import Scenario, Solution, UavPath
from dtapp.plugins.pruning import directional, no_pruning
from dtapp.search.legs import LegRequest, SearchOptions
from dtapp.search.planner import search_space
from dtapp.search.sfipp import plan_leg_kernel
from dtapp.search.sfipp_reference import plan_leg_reference
from dtapp.segments import path_segments
from dtapp.solve.roundtrip import plan_roundtrip, until_handover_end
from tests import builders as b

NONE = SearchOptions(no_pruning())


def plan_in_order(s: Scenario, options: SearchOptions = NONE) -> tuple[list[UavPath], list[int]]:
    """Prioritized planning in fleet order, each path a soft obstacle for the next."""
    space = search_space(s)
    soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
    paths, counts = [], []
    for row in range(len(s.fleet)):
        result = plan_roundtrip(s, space, row, options, plan_leg_reference, soft)
        assert result.path is not None, result.reason
        soft.insert(row, path_segments(result.path, row, s.grid.voxel_size))
        paths.append(result.path)
        counts.append(result.conflicts)
    return paths, counts


def check_all(s: Scenario, paths: list[UavPath]) -> Any:
    return validate(s, Solution(scenario=s.name, status="solved", paths=tuple(paths)))


def test_crossing_traffic_is_waited_for_with_zero_conflicts() -> None:
    # u0 flies west -> east along y = 5; u1 crosses south -> north over the same point at the
    # same time, unless it waits
    s = parse_scenario(
        b.scenario(
            [
                b.uav(
                    "u0",
                    hub=(0, 5, 0),
                    delivery=(10, 5, 0),
                    t_init=1.0,
                    radius=1.0,
                    mission="outbound",
                ),
                b.uav(
                    "u1",
                    hub=(5, 0, 0),
                    delivery=(5, 10, 0),
                    t_init=1.0,
                    radius=1.0,
                    mission="outbound",
                ),
            ],
            shape=(11, 11, 1),
            safety_buffer=0.5,
        )
    )
    paths, counts = plan_in_order(s)
    assert counts == [0, 0]
    assert check_all(s, paths).valid
    assert paths[1].times[-1] > 1.0 + 10.0  # it let u0 pass first


def test_shared_hub_with_equal_start_times_needs_ground_delay() -> None:
    uavs = [
        b.uav(f"u{k}", hub=(1, 1, 0), delivery=(8, 1 + 2 * k, 2), t_init=5.0, radius=0.5, wait=2.0)
        for k in range(4)
    ]
    s = parse_scenario(b.scenario(uavs, shape=(10, 10, 4), safety_buffer=0.3))
    paths, counts = plan_in_order(s)
    assert counts == [0, 0, 0, 0]
    report = check_all(s, paths)
    assert report.valid, report.violations
    takeoffs = sorted(float(p.times[0]) for p in paths)
    assert takeoffs[0] == 5.0 and takeoffs[-1] > 5.0  # later ones waited on the ground


def test_head_on_in_a_corridor_waits_for_the_other_to_clear() -> None:
    obstacles = np.ones((12, 3, 1), dtype=bool)
    obstacles[:, 1, 0] = False  # a one-voxel corridor along x
    data = b.scenario(
        [
            b.uav(
                "u0", hub=(0, 1, 0), delivery=(11, 1, 0), t_init=1.0, radius=0.4, mission="outbound"
            ),
            b.uav(
                "u1", hub=(11, 1, 0), delivery=(0, 1, 0), t_init=1.0, radius=0.4, mission="outbound"
            ),
        ],
        shape=(12, 3, 1),
        obstacles={"voxels": np.argwhere(obstacles).tolist()},
    )
    s = parse_scenario(data)
    paths, counts = plan_in_order(s)
    assert counts == [0, 0]
    assert check_all(s, paths).valid
    assert paths[1].times[0] >= paths[0].times[-1]  # took off once u0 had landed


def test_unavoidable_conflict_is_counted_and_the_path_still_returned() -> None:
    # u0 hovers over u1's delivery for a long time; u1's deadline forbids waiting it out
    u0 = b.uav("u0", hub=(5, 5, 0), delivery=(5, 5, 1), t_init=1.0, radius=1.0, wait=500.0)
    u1 = b.uav(
        "u1", hub=(0, 5, 1), delivery=(5, 5, 2), t_init=2.0, radius=1.0, wait=1.0, deadline=30.0
    )
    s = parse_scenario(b.scenario([u0, u1], shape=(11, 11, 4)))
    paths, counts = plan_in_order(s)
    assert counts[0] == 0 and counts[1] >= 1
    report = check_all(s, paths)
    assert report.rules_broken() == {"separation"}
    assert [p[:2] for p in report.conflicting_pairs] == [("u0", "u1")]


@pytest.mark.parametrize("seed", range(5))
def test_zero_conflict_paths_really_are_clear(seed: int) -> None:
    rng = np.random.default_rng(seed)
    uavs = []
    hubs = [(1, 1, 0), (10, 10, 0), (1, 10, 0)]
    for k in range(8):
        hub = hubs[k % 3]
        delivery = (int(rng.integers(0, 12)), int(rng.integers(0, 12)), int(rng.integers(0, 4)))
        if delivery == hub:
            delivery = (6, 6, 2)
        t_init, speed = float(rng.uniform(1, 15)), float(rng.uniform(0.8, 2.5))
        free_flight = float(np.abs(np.subtract(hub, delivery)).max()) * 1.8 / speed
        uavs.append(
            b.uav(
                f"u{k}",
                hub=hub,
                delivery=delivery,
                t_init=t_init,
                speed=speed,
                radius=float(rng.uniform(0.3, 0.8)),
                wait=float(rng.uniform(0, 4)),
                deadline=t_init + 2.0 * free_flight + 10.0,
            )
        )
    s = parse_scenario(b.scenario(uavs, shape=(12, 12, 4), safety_buffer=0.2))
    # a short traffic horizon keeps the pure-Python reference quick
    for options in (
        SearchOptions(no_pruning(), max_traffic_wait=30.0),
        SearchOptions(directional(), max_traffic_wait=30.0),
    ):
        paths, counts = plan_in_order(s, options)
        report = check_all(s, paths)
        assert report.rules_broken() <= {"separation"}, (seed, report.violations)
        clear = {s.fleet.ids[i] for i, c in enumerate(counts) if c == 0}
        for a, c, _ in report.conflicting_pairs:
            later = max(s.fleet.index[a], s.fleet.index[c])
            assert s.fleet.ids[later] not in clear, (seed, a, c)


def test_reference_answers_the_same_from_the_compiled_index() -> None:
    # the solvers keep a TrafficIndex; the reference planner reads it as its NumPy store
    s = parse_scenario(
        b.scenario(
            [
                b.uav("u0", hub=(0, 5, 0), delivery=(10, 5, 0), t_init=1.0, radius=1.0),
                b.uav("u1", hub=(5, 0, 0), delivery=(5, 10, 0), t_init=1.0, radius=1.0),
                b.uav("u2", hub=(0, 0, 0), delivery=(10, 10, 1), t_init=2.0, radius=0.6),
            ],
            shape=(11, 11, 3),
        )
    )
    space = search_space(s)
    soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
    index = TrafficIndex(s.fleet.radius, s.safety_buffer)
    for row in (0, 1):
        path = plan_roundtrip(s, space, row, NONE, plan_leg_reference, soft).path
        assert path is not None
        segments = path_segments(path, row, s.grid.voxel_size)
        soft.insert(row, segments)
        index.insert(row, segments)
    from_soft = plan_roundtrip(s, space, 2, NONE, plan_leg_reference, soft)
    from_index = plan_roundtrip(s, space, 2, NONE, plan_leg_reference, index)
    assert from_soft.path is not None and from_index.path is not None
    assert np.array_equal(from_soft.path.cells, from_index.path.cells)
    assert np.array_equal(from_soft.path.times, from_index.path.times)
    assert (from_soft.conflicts, from_soft.expanded) == (from_index.conflicts, from_index.expanded)


def neighbouring_deliveries() -> Scenario:
    """A corridor: ``A`` (2 m/s from x = 0 at 5 s) hands over at x = 5 from 7.5 s to
    13.5 s; ``B`` (1 m/s from x = 13 at 1 s) delivers at x = 6, 1 m away, with the
    separation 2.5 m and a deadline of 15.1 s. Only one plan serves ``B``: fly to x = 8
    (reached at 6 s, 2.5 m from ``A``'s handover and more), hover there until 13 s, then
    fly in as ``A`` leaves, arriving at 15 s."""
    a = b.uav("A", hub=(0, 0, 0), delivery=(5, 0, 0), t_init=5.0, speed=2.0, radius=1.0)
    a.update(wait=6.0, deadline=8.0)
    c = b.uav("B", hub=(13, 0, 0), delivery=(6, 0, 0), radius=1.0, wait=2.0)
    c["deadline"] = 15.1
    return parse_scenario(b.scenario([a, c], shape=(14, 1, 1), safety_buffer=0.5))


@pytest.mark.parametrize("planner", [plan_leg_reference, plan_leg_kernel])
def test_a_late_entry_waits_out_a_neighbours_handover(planner: Any) -> None:
    s = neighbouring_deliveries()
    space = search_space(s)
    first = plan_roundtrip(s, space, 0, NONE, planner)
    assert first.path is not None
    soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
    soft.insert(0, path_segments(until_handover_end(s, 0, first.path), 0, 1.0))
    search = replace(NONE, window_takeoff=False)  # the search alone, no delayed take-off
    plain = plan_roundtrip(s, space, 1, search, planner, soft)
    # B reaches x = 8 and 7 before A comes near; a later arrival at x = 8 is dominated by
    # that one, which could hover there, and hovering at x = 7 meets A: no wait is tried
    assert plain.path is not None and plain.conflicts > 0
    late = plan_roundtrip(s, space, 1, replace(search, late_entries=True), planner, soft)
    assert late.path is not None and late.conflicts == 0
    times, xs = late.path.times, late.path.cells[:, 0]
    k = int(np.argmax(xs == 6))  # the arrival
    assert xs[k - 2] == 8 and times[k - 2] == pytest.approx(13.0 + LATE_MARGIN)
    assert times[k] == pytest.approx(15.0 + LATE_MARGIN) and times[k] <= 15.1


def a_goal_blocked_for_a_minute() -> tuple[Scenario, SoftObstacles]:
    """``u0`` hands over at (20, 8, 1) from about 19 s to 79 s; ``u1``, airborne at
    (1, 8, 1) from 1 s, must arrive there with nobody near (19 m of flight, open air)."""
    u0 = b.uav("u0", hub=(20, 1, 1), delivery=(20, 8, 1), t_init=12.0, radius=0.5, wait=60.0)
    u1 = b.uav("u1", hub=(1, 8, 1), delivery=(20, 8, 1), t_init=1.0, radius=0.5, wait=2.0)
    s = parse_scenario(b.scenario([u0, u1], shape=(24, 17, 3), safety_buffer=0.5))
    soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
    first = plan_roundtrip(s, search_space(s), 0, NONE, plan_leg_kernel)
    assert first.path is not None
    soft.insert(0, path_segments(first.path, 0, s.grid.voxel_size))
    return s, soft


@pytest.mark.parametrize("weight", [1.0, 1.5, 3.0])
def test_a_weighted_search_waits_near_a_blocked_goal_not_everywhere(weight: float) -> None:
    # the weighted order ranks a state in a blocked period by its first clear arrival plus
    # the weighting of its remaining flight, as an unblocked one is ranked: otherwise a
    # state far from the goal, whose g + w h only grows by h's weighting, outranks every
    # state that waits near the goal, and the search waits in every voxel of the map first
    s, soft = a_goal_blocked_for_a_minute()
    space = search_space(s)
    request = LegRequest(
        start=(1, 8, 1), goal=(20, 8, 1), depart=1.0, speed=1.0, exempt=((1, 8, 1), (20, 8, 1)),
        radius=0.5, goal_wait=2.0,
    )  # fmt: skip
    options = replace(NONE, heuristic_weight=weight)
    kernel = plan_leg_kernel(space, request, options, soft, 1)
    reference = plan_leg_reference(space, request, options, soft, 1)
    assert kernel.found and kernel.conflicts == 0
    assert np.array_equal(kernel.cells, reference.cells)
    assert np.array_equal(kernel.times, reference.times)
    assert kernel.expanded == reference.expanded
    plain = plan_leg_kernel(space, request, NONE, soft, 1)
    assert kernel.arrival <= plain.arrival + (weight - 1.0) * 19.0 + 1e-9
    assert kernel.expanded <= 2 * plain.expanded


def shared_hub_traffic(seed: int, planned: int) -> tuple[Scenario, SoftObstacles]:
    """A seeded random day at three ground hubs; the first ``planned`` UAVs' roundtrips
    (planned in order) are the traffic."""
    rng = np.random.default_rng(seed)
    n, size = int(rng.integers(10, 40)), int(rng.integers(14, 30))
    hubs = [(int(rng.integers(0, size)), int(rng.integers(0, size)), 0) for _ in range(3)]
    uavs = []
    for k in range(n):
        delivery = (int(rng.integers(0, size)), int(rng.integers(0, size)), int(rng.integers(0, 4)))
        uavs.append(
            b.uav(
                f"u{k}", hub=hubs[k % 3], delivery=delivery if delivery != hubs[k % 3] else
                (size // 2, size // 2, 2), t_init=float(rng.uniform(1, 30)),
                speed=float(rng.uniform(0.8, 2.0)), radius=float(rng.uniform(0.3, 0.8)),
                wait=float(rng.uniform(2, 20)),
            )
        )  # fmt: skip
    s = parse_scenario(b.scenario(uavs, shape=(size, size, 4), safety_buffer=0.3))
    space = search_space(s)
    soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
    for row in range(planned):
        path = plan_roundtrip(s, space, row, SearchOptions(directional()), plan_leg_kernel, soft)
        if path.path is not None:
            soft.insert(row, path_segments(path.path, row, s.grid.voxel_size))
    return s, soft


def test_the_weighted_order_dives_to_a_blocked_goal_as_the_plain_one_arrives() -> None:
    # with weight 1.5, a blocked state ranked at its bare first clear arrival (not with the
    # weighting that every unblocked g + 1.5 h carries) left the search expanding as many
    # states as the plain order (1,740 here); ranked with its weighting it expands 19,
    # arriving no later
    s, soft = shared_hub_traffic(seed=18, planned=11)
    fleet, row = s.fleet, 11
    hub = tuple(int(v) for v in fleet.hub[row])
    delivery = tuple(int(v) for v in fleet.delivery[row])
    request = LegRequest(
        start=hub, goal=delivery, depart=float(fleet.t_init[row]), speed=float(fleet.speed[row]),
        exempt=(hub, delivery), radius=float(fleet.radius[row]), goal_wait=float(fleet.wait[row]),
    )  # fmt: skip
    space = search_space(s)
    plain = plan_leg_kernel(space, request, SearchOptions(directional()), soft, row)
    options = SearchOptions(directional(), heuristic_weight=1.5)
    weighted = plan_leg_kernel(space, request, options, soft, row)
    reference = plan_leg_reference(space, request, options, soft, row)
    assert plain.found and weighted.found and weighted.conflicts == plain.conflicts == 0
    assert plain.expanded > 1000
    assert weighted.expanded < 100
    assert weighted.arrival <= plain.arrival + 1e-9
    assert np.array_equal(weighted.cells, reference.cells)
    assert np.array_equal(weighted.times, reference.times)


def one_busy_hub(seed: int, n: int, size: int) -> tuple[Scenario, TrafficIndex]:
    """``n`` UAVs from one ground hub within 11 s, the first ``n - 1`` planned in order as
    hard rows (a controller's approved flights)."""
    rng = np.random.default_rng(seed)
    hub = (size // 2, size // 2, 0)
    uavs = []
    for k in range(n):
        delivery = (int(rng.integers(0, size)), int(rng.integers(0, size)), int(rng.integers(0, 3)))
        uavs.append(
            b.uav(
                f"u{k}", hub=hub, delivery=delivery if delivery != hub else (0, 0, 1),
                t_init=float(rng.uniform(1, 12)), speed=float(rng.uniform(0.8, 2.0)),
                radius=float(rng.uniform(0.3, 0.6)), wait=float(rng.uniform(2, 10)),
            )
        )  # fmt: skip
    s = parse_scenario(b.scenario(uavs, shape=(size, size, 3), safety_buffer=0.3))
    space = search_space(s)
    index = TrafficIndex(s.fleet.radius, s.safety_buffer)
    options = SearchOptions(directional(), heuristic_weight=1.5)
    for row in range(n - 1):
        result = plan_roundtrip(s, space, row, options, plan_leg_kernel, index)
        if result.path is not None:
            index.insert(row, path_segments(result.path, row, s.grid.voxel_size), hard=True)
    return s, index


@pytest.mark.parametrize(("seed", "n", "size"), [(5, 35, 8), (10, 40, 9)])
def test_ground_take_offs_at_a_busy_hub_match_the_reference(seed: int, n: int, size: int) -> None:
    # the last UAV takes off from a hub the others leave every second or so: its ground
    # start tries a take-off as each of them clears the hub, and the free departure found
    # from one try is the answer from the later tries it covers (the kernel reuses it,
    # sfipp_kernel's memo; the reference walks the traffic again). A reused answer off by
    # half a second changes these searches' expansions.
    s, index = one_busy_hub(seed, n, size)
    fleet, row = s.fleet, n - 1
    hub = tuple(int(v) for v in fleet.hub[row])
    delivery = tuple(int(v) for v in fleet.delivery[row])
    space = search_space(s)
    options = SearchOptions(directional(), heuristic_weight=1.5)
    for depart in (float(fleet.t_init[row]), 3.0, 8.0):
        request = LegRequest(
            start=hub, goal=delivery, depart=depart, speed=float(fleet.speed[row]),
            exempt=(hub, delivery), on_ground=True, radius=float(fleet.radius[row]),
            goal_wait=float(fleet.wait[row]),
        )  # fmt: skip
        kernel = plan_leg_kernel(space, request, options, index, row)
        reference = plan_leg_reference(space, request, options, index, row)
        assert kernel.found and kernel.status == reference.status
        assert np.array_equal(kernel.cells, reference.cells)
        assert np.array_equal(kernel.times, reference.times)
        assert (kernel.expanded, kernel.conflicts) == (reference.expanded, reference.conflicts)
