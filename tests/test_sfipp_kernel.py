"""The compiled SFIPP-ST leg search against its specification, the pure-Python reference."""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections import Counter
from typing import Any

import numpy as np
import pytest

from dtapp import parse_scenario
from dtapp.kernels import sfipp as ksfipp
from dtapp.kernels.conflicts import Segments
from dtapp.kernels.occupancy import SoftObstacles
from dtapp.kernels.traffic import TrafficIndex
from dtapp.model import Scenario, UavPath
from dtapp.plugins.pruning import directional, directional_defer, directional_paper, no_pruning
from dtapp.search.goal_windows import goal_blocks
from dtapp.search.landmarks import LandmarkTable, hub_landmarks
from dtapp.search.legs import LegRequest, LegResult, SearchOptions, SearchSpace, heuristic_time
from dtapp.search.planner import LegPlanner, search_space
from dtapp.search.pruning import OFFSETS, PruningTable
from dtapp.search.sfipp import compiled_search, plan_leg_kernel, traffic_index
from dtapp.search.sfipp_reference import plan_leg_reference
from dtapp.segments import path_segments
from dtapp.solve.roundtrip import plan_roundtrip
from tests import builders as b
from tests.search_helpers import static_distances, validate_alone
from tests.test_sfipp_reference import wall_across
from tests.test_sfipp_traffic import check_all

RULES = (no_pruning, directional, directional_paper)
"""Drawn by index from three (so that the random instances stay as they were), see
:func:`drawn_rule`."""
Cell = tuple[int, int, int]


def drawn_rule(index: int, alternate: int) -> PruningTable:
    """``RULES[index]``, with the directional slot taken by ``directional-defer`` (the
    deferral behind every other node) for odd ``alternate``: every policy is covered."""
    if RULES[index] is directional and alternate % 2:
        return directional_defer()
    return RULES[index]()


def make_scenario(
    obstacles: np.ndarray,
    corner_cutting: bool,
    hub: Cell,
    delivery: Cell,
    zones: list[dict[str, Any]] | None = None,
) -> Any:
    data = b.scenario([b.uav(hub=hub, delivery=delivery)], shape=obstacles.shape)
    data["grid"]["corner_cutting"] = corner_cutting
    vox = np.argwhere(obstacles).tolist()
    if vox:
        data["obstacles"] = {"voxels": vox}
    if zones:
        data["no_fly_zones"] = zones
    return parse_scenario(data)


def pick(rng: np.random.Generator, cells: np.ndarray, k: int) -> list[Cell]:
    rows = cells[rng.choice(len(cells), k, replace=False)]
    return [(int(r[0]), int(r[1]), int(r[2])) for r in rows]


def random_instance(seed: int) -> tuple[SearchSpace, list[tuple[LegRequest, SearchOptions]]]:
    """A small random map with random NFZs, and a few random requests on it."""
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(6, 13)), int(rng.integers(5, 11)), int(rng.integers(2, 6)))
    obstacles = rng.random(shape) < rng.uniform(0.05, 0.35)
    free_cells = np.argwhere(~obstacles)
    if len(free_cells) < 4:
        obstacles[:] = False
        free_cells = np.argwhere(~obstacles)
    zones = []
    for k in range(int(rng.integers(0, 5))):
        lo = [int(rng.integers(0, n)) for n in shape]
        hi = [min(n, a + int(rng.integers(1, 5))) for a, n in zip(lo, shape, strict=True)]
        t0 = float(rng.uniform(0, 25))
        zones.append(
            {"id": f"z{k}", "boxes": [[*lo, *hi]], "t_start": t0, "t_end": t0 + rng.uniform(0, 15)}
        )
    hub, delivery = pick(rng, free_cells, 2)
    space = search_space(make_scenario(obstacles, bool(rng.integers(2)), hub, delivery, zones))
    requests = []
    for _ in range(4):
        start, goal = pick(rng, free_cells, 2)
        if rng.random() < 0.05:
            goal = start
        exempt: tuple[Cell, ...] = (start, goal)
        if rng.random() < 0.15:  # non-exempt ends use the SFI table like any voxel
            exempt = tuple(c for c in exempt if rng.random() < 0.5)
        depart = float(rng.uniform(0.5, 20))
        speed = float(rng.uniform(0.7, 3.0))
        h = heuristic_time(np.array(start), np.array(goal), "octile", 1.0, speed)
        deadline = endurance = budget = math.inf
        if rng.random() < 0.35:
            deadline = depart + h * float(rng.uniform(1.0, 2.0))
        if rng.random() < 0.35:
            endurance = depart + h * float(rng.uniform(1.0, 2.0))
        on_ground = bool(rng.random() < 0.3)  # waits on the ground, take-off chosen by search
        if on_ground and rng.random() < 0.6:
            budget = h * float(rng.uniform(1.0, 1.8))
        options = SearchOptions(
            drawn_rule(int(rng.integers(3)), len(requests)),
            "octile" if rng.random() < 0.5 else "euclidean",
            max_expansions=int(rng.integers(1, 40)) if rng.random() < 0.05 else 50_000_000,
            # every third request orders by g + 1.3 h (no draw: the instances stay as they were)
            heuristic_weight=1.3 if len(requests) % 3 == 2 else 1.0,
            # every other request also uses landmark fields (from its ends: exact bounds,
            # and from a third voxel), again without a draw
            landmarks=landmark_table(space, [goal, start, tuple(free_cells[0])], len(requests)),
        )
        request = LegRequest(
            start,
            goal,
            depart,
            speed,
            exempt,
            latest_arrival=deadline,
            latest_arrival_endurance=endurance,
            on_ground=on_ground,
            airborne_budget=budget,
        )
        requests.append((request, options))
    return space, requests


def landmark_table(space: SearchSpace, cells: list[Any], i: int) -> LandmarkTable | None:
    """For odd ``i``: landmarks at the first ``1 + i % 4`` of ``cells`` (the request's
    goal and start, a third voxel), with a goal row towards the goal from the second (when
    given); else none. For ``i % 4 == 3``, eleven more free voxels too: more rows than the
    batch planner ever hands over (the controller's many hubs)."""
    if i % 2 == 0:
        return None
    chosen = [tuple(int(c) for c in cell) for cell in cells[: 1 + i % 4]]
    if i % 4 == 3:
        free = np.argwhere(space.free)
        chosen += [tuple(int(c) for c in v) for v in free[:: max(1, len(free) // 11)][:11]]
    table = hub_landmarks(
        space.free, np.array(chosen), space.corner_cutting, limit=ksfipp.MAX_LANDMARKS - 1
    )
    assert table is not None
    return table.towards(cells[0], cells[1]) if len(cells) > 1 else table


def assert_same(kernel: LegResult, reference: LegResult, what: str) -> None:
    assert kernel.status == reference.status, what
    assert kernel.conflicts == reference.conflicts, what
    assert (kernel.expanded, kernel.generated) == (reference.expanded, reference.generated), what
    np.testing.assert_array_equal(kernel.cells, reference.cells, err_msg=what)
    np.testing.assert_allclose(kernel.times, reference.times, rtol=0, atol=1e-9, err_msg=what)


def test_offsets_match_the_pruning_tables() -> None:
    np.testing.assert_array_equal(ksfipp.OFFSETS, OFFSETS)


def test_agrees_with_the_reference_on_random_instances() -> None:
    statuses: Counter[str] = Counter()
    policies: Counter[str] = Counter()
    bit_identical = 0
    for seed in range(120):
        space, requests = random_instance(seed)
        for i, (request, options) in enumerate(requests):
            what = f"seed {seed}, request {i}: {request}, {options.pruning.policy}"
            kernel = plan_leg_kernel(space, request, options)
            reference = plan_leg_reference(space, request, options)
            assert_same(kernel, reference, what)
            statuses[kernel.status] += 1
            policies[options.pruning.policy] += int(kernel.found)
            bit_identical += int(np.array_equal(kernel.times, reference.times))
    # the instances exercise every outcome and pruning policy, and the times agree bit for
    # bit (an unreachable goal has its own test: a sealed delivery)
    assert {"found", "deadline", "endurance", "budget"} <= set(statuses), statuses
    assert min(policies[p] for p in ("fallback", "defer", "partial")) >= 40, policies
    assert bit_identical == sum(statuses.values())


def test_capacity_growth_and_generation_wrap_give_the_same_result() -> None:
    space, requests = random_instance(3)
    sfi = space.intervals
    tiny = ksfipp.CompiledSearch(
        space.free, sfi.offsets, sfi.starts, sfi.ends, space.voxel_size, space.corner_cutting, 2
    )
    tiny._gen = (1 << 31) - 3  # the next searches wrap the generation stamps
    for request, options in requests:
        reference = plan_leg_reference(space, request, options)
        for _ in range(3):
            out = tiny.plan(
                request.start, request.goal, request.depart, request.speed, request.exempt,
                np.linalg.norm(OFFSETS.astype(np.float64), axis=-1) * 1.0 / request.speed,
                options.pruning.keep, options.pruning.policy, options.heuristic,
                latest_arrival=request.latest_arrival,
                latest_arrival_endurance=request.latest_arrival_endurance,
                on_ground=request.on_ground, airborne_budget=request.airborne_budget,
                max_expansions=options.max_expansions,
            )  # fmt: skip
            assert out.status == reference.status
            assert (out.expanded, out.generated) == (reference.expanded, reference.generated)
            np.testing.assert_array_equal(out.times, reference.times)
    assert tiny.capacity > 2


HEURISTICS = ("octile", "euclidean")


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_optimal_against_dijkstra_on_static_grids(corner_cutting: bool) -> None:
    for seed in range(10):
        rng = np.random.default_rng(500 + seed)
        obstacles = rng.random((12, 10, 5)) < 0.25
        start, goal = pick(rng, np.argwhere(~obstacles), 2)
        space = search_space(make_scenario(obstacles, corner_cutting, start, goal))
        dist = static_distances(~obstacles, corner_cutting, start)[goal]
        request = LegRequest(start=start, goal=goal, depart=3.0, speed=2.0, exempt=(start, goal))
        for heuristic, rule in itertools.product(HEURISTICS, (no_pruning, directional)):
            result = plan_leg_kernel(space, request, SearchOptions(rule(), heuristic))
            if math.isinf(dist):
                assert result.status == "unreachable", f"seed {seed}"
            else:
                assert result.found, f"seed {seed}"
                assert result.arrival - 3.0 == pytest.approx(dist / 2.0, abs=1e-9), f"seed {seed}"


@pytest.mark.parametrize("seed", range(6))
def test_roundtrips_with_the_kernel_pass_the_validator(seed: int) -> None:
    rng = np.random.default_rng(seed)
    obstacles = rng.random((14, 12, 5)) < 0.15
    free_cells = np.argwhere(~obstacles)
    uavs = []
    for k in range(4):
        hub, delivery = pick(rng, free_cells, 2)
        uavs.append(
            b.uav(
                f"u{k}",
                hub=hub,
                delivery=delivery,
                t_init=float(rng.uniform(1, 20)),
                speed=float(rng.uniform(0.7, 3.0)),
                wait=float(rng.uniform(0, 5)),
            )
        )
    zones = []
    for k in range(3):
        x0, y0, t = int(rng.integers(0, 10)), int(rng.integers(0, 8)), float(rng.uniform(0, 30))
        zones.append(
            {
                "id": f"z{k}",
                "boxes": [[x0, y0, 0, x0 + 4, y0 + 4, 5]],
                "t_start": t,
                "t_end": t + float(rng.uniform(0, 20)),
            }
        )
    data = b.scenario(uavs, shape=obstacles.shape, no_fly_zones=zones)
    data["grid"]["corner_cutting"] = bool(seed % 2)
    data["obstacles"] = {"voxels": np.argwhere(obstacles).tolist()}
    s = parse_scenario(data)
    space = search_space(s)
    planned = 0
    for row in range(len(s.fleet)):
        for options in (SearchOptions(no_pruning()), SearchOptions(directional())):
            result = plan_roundtrip(s, space, row, options, plan_leg_kernel)
            same = plan_roundtrip(s, space, row, options, plan_leg_reference)
            assert (result.path is None) == (same.path is None), (seed, row)
            if result.path is None:
                continue
            assert same.path is not None
            np.testing.assert_array_equal(result.path.times, same.path.times)
            report = validate_alone(s, result.path)
            assert report.valid, (seed, row, report.violations)
            planned += 1
    assert planned > 0


def test_wall_across_the_straight_line_as_the_reference() -> None:
    # the deferral behind every other node detours there, the default does not
    s = wall_across()
    space = search_space(s)
    request = LegRequest((1, 2, 0), (7, 2, 0), 0.0, 1.0, ((1, 2, 0), (7, 2, 0)))
    arrivals = []
    for rule in (no_pruning, directional, directional_defer, directional_paper):
        options = SearchOptions(rule())
        kernel = plan_leg_kernel(space, request, options)
        assert_same(kernel, plan_leg_reference(space, request, options), rule.__name__)
        arrivals.append(kernel.arrival if kernel.found else math.inf)
    assert arrivals[0] == arrivals[1] < arrivals[2] < arrivals[3] == math.inf


def test_sealed_goal_is_unreachable_fast() -> None:
    obstacles = np.zeros((16, 16, 6), dtype=bool)
    obstacles[6:11, 6:11, 0:4] = True
    obstacles[8, 8, 1] = False  # a hollow cell, sealed in
    start, goal = (1, 1, 0), (8, 8, 1)
    space = search_space(make_scenario(obstacles, True, start, goal))
    request = LegRequest(start=start, goal=goal, depart=1.0, speed=1.0, exempt=(start, goal))
    for rule in (no_pruning, directional):
        options = SearchOptions(rule())
        result = plan_leg_kernel(space, request, options)
        assert result.status == "unreachable"
        # each free voxel (one safe interval each, no traffic) is expanded at most once
        assert result.expanded <= int(space.free.sum()), (rule.__name__, result.expanded)
    options = SearchOptions(no_pruning())
    reference = plan_leg_reference(space, request, options)
    assert plan_leg_kernel(space, request, options).expanded == reference.expanded


def test_the_compiled_search_is_cached_per_space() -> None:
    obstacles = np.zeros((4, 4, 2), dtype=bool)
    space = search_space(make_scenario(obstacles, True, (0, 0, 0), (3, 3, 1)))
    assert compiled_search(space) is compiled_search(space)


def test_own_path_is_no_obstacle() -> None:
    obstacles = np.zeros((4, 4, 2), dtype=bool)
    space = search_space(make_scenario(obstacles, True, (0, 0, 0), (3, 3, 1)))
    request = LegRequest((0, 0, 0), (3, 3, 1), 1.0, 1.0, ((0, 0, 0), (3, 3, 1)), radius=0.5)
    soft = SoftObstacles(radius=np.array([0.5, 0.5]), safety_buffer=0.0)
    segment = Segments(
        uav=np.array([1]), t0=np.array([0.0]), t1=np.array([9.0]),
        p0=np.zeros((1, 3)), p1=np.ones((1, 3)),
    )  # fmt: skip
    soft.insert(1, segment)
    options = SearchOptions(no_pruning())
    own = plan_leg_kernel(space, request, options, soft, 1)
    assert own.found and own.conflicts == 0  # its own path is no obstacle
    assert_same(own, plan_leg_reference(space, request, options, soft, 1), "own path")
    other = plan_leg_kernel(space, request, options, soft, 0)
    assert_same(other, plan_leg_reference(space, request, options, soft, 0), "other's path")
    assert other.conflicts == 1  # UAV 1 passes through the start voxel: met, and counted


# ----------------------------------------------------------------------------- with traffic


def traffic_scenario(seed: int, most: int = 7) -> tuple[Scenario, SearchOptions]:
    """A small random map and fleet (shared hubs, equal start times: ground delays and
    conflicts), NFZs, and random search options with a short traffic horizon."""
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(5, 10)), int(rng.integers(5, 10)), int(rng.integers(1, 4)))
    obstacles = rng.random(shape) < rng.uniform(0.0, 0.2)
    free_cells = np.argwhere(~obstacles)
    hubs = pick(rng, free_cells, int(rng.integers(1, 4)))
    deliveries = pick(rng, free_cells, int(rng.integers(2, 5)))
    uavs = []
    for k in range(int(rng.integers(3, most + 1))):
        hub = hubs[k % len(hubs)]
        delivery = deliveries[int(rng.integers(len(deliveries)))]
        if delivery == hub:
            continue
        t_init = float(rng.uniform(1, 12)) if rng.random() < 0.7 else 5.0
        speed = float(rng.uniform(0.8, 2.5))
        fields: dict[str, Any] = {}
        if rng.random() < 0.5:  # a tight deadline: waiting for traffic may not fit
            free_flight = float(np.abs(np.subtract(hub, delivery)).max()) * 1.8 / speed
            fields["deadline"] = t_init + 2.0 * free_flight + float(rng.uniform(0, 6))
        uavs.append(
            b.uav(
                f"u{k}",
                hub=hub,
                delivery=delivery,
                t_init=t_init,
                speed=speed,
                radius=float(rng.uniform(0.3, 1.0)),
                wait=float(rng.uniform(0, 4)),
                mission="outbound" if rng.random() < 0.25 else "roundtrip",
                **fields,
            )
        )
    zones = []
    for k in range(int(rng.integers(0, 3))):
        lo = [int(rng.integers(0, n)) for n in shape]
        hi = [min(n, a + int(rng.integers(1, 4))) for a, n in zip(lo, shape, strict=True)]
        t0 = float(rng.uniform(0, 25))
        zones.append(
            {"id": f"z{k}", "boxes": [[*lo, *hi]], "t_start": t0, "t_end": t0 + rng.uniform(1, 15)}
        )
    data = b.scenario(
        uavs, shape=shape, safety_buffer=float(rng.uniform(0, 0.5)), no_fly_zones=zones
    )
    data["grid"]["corner_cutting"] = bool(rng.integers(2))
    if obstacles.any():
        data["obstacles"] = {"voxels": np.argwhere(obstacles).tolist()}
    options = SearchOptions(
        drawn_rule(int(rng.integers(3)), seed),
        "octile" if rng.random() < 0.5 else "euclidean",
        max_traffic_wait=float(rng.choice([10.0, 30.0])),
    )
    return parse_scenario(data), options


def plan_in_order(
    s: Scenario,
    options: SearchOptions,
    planner: LegPlanner,
    store: SoftObstacles | TrafficIndex,
) -> tuple[dict[int, UavPath], dict[int, int]]:
    """Prioritized planning in fleet order, each path a soft obstacle for the next; the
    paths and conflict counts of the UAVs that have one."""
    space = search_space(s)
    paths, counts = {}, {}
    for row in range(len(s.fleet)):
        result = plan_roundtrip(s, space, row, options, planner, store)  # type: ignore[arg-type]
        if result.path is not None:
            store.insert(row, path_segments(result.path, row, s.grid.voxel_size))
            paths[row] = result.path
            counts[row] = result.conflicts
    return paths, counts


def test_agrees_with_the_reference_with_traffic() -> None:
    # every leg of every roundtrip, planned in fleet order with the reference against the
    # paths before it: on-ground outbound legs (ground delays, handover wait) and airborne
    # return legs; the kernel gets the same SoftObstacles (mirrored into a TrafficIndex)
    seen: Counter[str] = Counter()
    for seed in range(24):
        s, options = traffic_scenario(seed)
        options = dataclasses.replace(
            options, late_entries=seed % 3 == 2, blocked_arrivals=seed % 4 != 3
        )
        space = search_space(s)
        soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)

        def both(
            space: SearchSpace,
            request: LegRequest,
            options: SearchOptions,
            soft: SoftObstacles | None,
            row: int,
            seed: int = seed,
        ) -> LegResult:
            reference = plan_leg_reference(space, request, options, soft, row)
            kernel = plan_leg_kernel(space, request, options, soft, row)
            assert_same(kernel, reference, f"seed {seed}, UAV {row}: {request}")
            np.testing.assert_array_equal(kernel.times, reference.times, err_msg=f"seed {seed}")
            seen["leg"] += 1
            seen["conflicts"] += int(reference.conflicts > 0)
            seen["handover"] += int(request.goal_wait > 0)
            seen["airborne"] += int(not request.on_ground)
            seen["late entries"] += int(options.late_entries)
            seen["none" if options.pruning.keep.all() else options.pruning.policy] += 1
            seen["no blocked arrivals"] += int(not options.blocked_arrivals and soft is not None)
            if reference.found and request.on_ground:
                seen["ground delay"] += int(reference.times[0] > request.depart)
            return reference

        for row in range(len(s.fleet)):
            result = plan_roundtrip(s, space, row, options, both, soft)
            if result.path is not None:
                soft.insert(row, path_segments(result.path, row, s.grid.voxel_size))
    print(seen)
    checked = ("conflicts", "handover", "airborne", "ground delay", "partial", "defer")
    for what in (*checked, "no blocked arrivals"):
        assert seen[what] >= 5, seen
    assert seen["conflicts"] < seen["leg"] / 2, seen


def test_random_legs_against_traffic_agree() -> None:
    # random requests (every status, exempt or not, expansion limits, own row or none)
    # against traffic planned by the kernel in a TrafficIndex
    statuses: Counter[str] = Counter()
    conflicted = 0
    for seed in range(20):
        s, options = traffic_scenario(1000 + seed)
        space = search_space(s)
        index = TrafficIndex(s.fleet.radius, s.safety_buffer, cell=3.0, bucket=2.0)
        plan_in_order(s, options, plan_leg_kernel, index)
        soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
        for row in sorted(index.rows()):
            soft.insert(row, index._segments_of(row))
        rng = np.random.default_rng(seed)
        free_cells = np.argwhere(~s.obstacle_mask)
        for i in range(5):
            start, goal = pick(rng, free_cells, 2)
            depart, speed = float(rng.uniform(0.5, 15)), float(rng.uniform(0.7, 2.5))
            h = heuristic_time(np.array(start), np.array(goal), "octile", 1.0, speed)
            deadline = endurance = budget = math.inf
            if rng.random() < 0.35:
                deadline = depart + h * float(rng.uniform(1.0, 2.0))
            if rng.random() < 0.35:
                endurance = depart + h * float(rng.uniform(1.0, 2.0))
            on_ground = bool(rng.random() < 0.5)
            if on_ground and rng.random() < 0.6:
                budget = h * float(rng.uniform(1.0, 1.8))
            request = LegRequest(
                start,
                goal,
                depart,
                speed,
                (start, goal) if rng.random() < 0.85 else (),
                latest_arrival=deadline,
                latest_arrival_endurance=endurance,
                on_ground=on_ground,
                airborne_budget=budget,
                radius=float(rng.uniform(0.3, 1.2)),
                goal_wait=float(rng.uniform(0, 5)) if rng.random() < 0.5 else 0.0,
            )
            opts = SearchOptions(
                drawn_rule(int(rng.integers(3)), i),
                "octile" if rng.random() < 0.5 else "euclidean",
                max_expansions=int(rng.integers(1, 40)) if rng.random() < 0.1 else 50_000_000,
                max_traffic_wait=float(rng.choice([10.0, 30.0])),
                heuristic_weight=1.5 if i % 3 == 1 else 1.0,
                landmarks=landmark_table(space, [goal, tuple(s.fleet.hub[0])], i),
                late_entries=i % 2 == 1,
                blocked_arrivals=i != 3,
            )
            me = int(rng.integers(-1, len(s.fleet)))
            what = f"seed {seed}, request {i}: {request}, row {me}"
            kernel = plan_leg_kernel(space, request, opts, index, me)
            reference = plan_leg_reference(space, request, opts, soft, me)
            assert_same(kernel, reference, what)
            np.testing.assert_array_equal(kernel.times, reference.times, err_msg=what)
            statuses[kernel.status] += 1
            conflicted += int(kernel.conflicts > 0)
    # (an unreachable goal has its own test: a sealed delivery)
    assert {"found", "deadline", "endurance", "budget"} <= set(statuses), statuses
    assert conflicted >= 5


def compare_in_order(s: Scenario, options: SearchOptions) -> tuple[list[UavPath], list[int]]:
    """Plan in fleet order with the kernel (TrafficIndex) and with the reference (numpy
    store): the same paths and conflict counts; returns the kernel's (all found)."""
    index = TrafficIndex(s.fleet.radius, s.safety_buffer)
    paths, counts = plan_in_order(s, options, plan_leg_kernel, index)
    soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
    same, same_counts = plan_in_order(s, options, plan_leg_reference, soft)
    assert counts == same_counts and len(paths) == len(s.fleet)
    for row, path in paths.items():
        np.testing.assert_array_equal(path.cells, same[row].cells)
        np.testing.assert_array_equal(path.times, same[row].times)
    return [paths[row] for row in range(len(s.fleet))], [counts[row] for row in range(len(s.fleet))]


NONE = SearchOptions(no_pruning())


def test_crossing_traffic_is_waited_for_with_zero_conflicts() -> None:
    uavs = [
        b.uav("u0", hub=(0, 5, 0), delivery=(10, 5, 0), t_init=1.0, radius=1.0, mission="outbound"),
        b.uav("u1", hub=(5, 0, 0), delivery=(5, 10, 0), t_init=1.0, radius=1.0, mission="outbound"),
    ]
    s = parse_scenario(b.scenario(uavs, shape=(11, 11, 1), safety_buffer=0.5))
    paths, counts = compare_in_order(s, NONE)
    assert counts == [0, 0]
    assert check_all(s, paths).valid
    assert paths[1].times[-1] > 1.0 + 10.0  # it let u0 pass first


def test_shared_hub_with_equal_start_times_needs_ground_delay() -> None:
    uavs = [
        b.uav(f"u{k}", hub=(1, 1, 0), delivery=(8, 1 + 2 * k, 2), t_init=5.0, radius=0.5, wait=2.0)
        for k in range(4)
    ]
    s = parse_scenario(b.scenario(uavs, shape=(10, 10, 4), safety_buffer=0.3))
    paths, counts = compare_in_order(s, NONE)
    assert counts == [0, 0, 0, 0]
    report = check_all(s, paths)
    assert report.valid, report.violations
    takeoffs = sorted(float(p.times[0]) for p in paths)
    assert takeoffs[0] == 5.0 and takeoffs[-1] > 5.0  # later ones waited on the ground


def test_head_on_in_a_corridor_waits_for_the_other_to_clear() -> None:
    obstacles = np.ones((12, 3, 1), dtype=bool)
    obstacles[:, 1, 0] = False  # a one-voxel corridor along x
    uavs = [
        b.uav("u0", hub=(0, 1, 0), delivery=(11, 1, 0), t_init=1.0, radius=0.4, mission="outbound"),
        b.uav("u1", hub=(11, 1, 0), delivery=(0, 1, 0), t_init=1.0, radius=0.4, mission="outbound"),
    ]
    data = b.scenario(uavs, shape=(12, 3, 1), obstacles={"voxels": np.argwhere(obstacles).tolist()})
    s = parse_scenario(data)
    paths, counts = compare_in_order(s, NONE)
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
    paths, counts = compare_in_order(s, NONE)
    assert counts[0] == 0 and counts[1] >= 1
    report = check_all(s, paths)
    assert report.rules_broken() == {"separation"}
    assert [p[:2] for p in report.conflicting_pairs] == [("u0", "u1")]


def test_many_uavs_hovering_in_the_way_are_waited_out() -> None:
    # 48 UAVs hover in a corridor for about 100 s: each is listed in some 26 time buckets of
    # the index, so a free-departure query visits every one about 26 times; the windows
    # must be counted once each, not overflow (then the kernel would fly through them)
    obstacles = np.ones((12, 3, 1), dtype=bool)
    obstacles[:, 1, 0] = False
    space = search_space(make_scenario(obstacles, True, (0, 1, 0), (11, 1, 0)))
    n = 48
    soft = SoftObstacles(radius=np.full(n + 1, 0.4), safety_buffer=0.0)
    for k in range(1, n + 1):
        hover = Segments(
            uav=np.array([k]), t0=np.array([0.0]), t1=np.array([100.0 + 0.1 * k]),
            p0=np.array([[6.0, 1.0, 0.0]]), p1=np.array([[6.0, 1.0, 0.0]]),
        )  # fmt: skip
        soft.insert(k, hover)
    request = LegRequest((0, 1, 0), (11, 1, 0), 1.0, 1.0, ((0, 1, 0), (11, 1, 0)), radius=0.4)
    options = SearchOptions(no_pruning())
    kernel = plan_leg_kernel(space, request, options, soft, 0)
    assert_same(kernel, plan_leg_reference(space, request, options, soft, 0), "hovering")
    assert kernel.conflicts == 0 and kernel.arrival > 100.0 + 0.1 * n


def test_traffic_capacity_growth_and_stamp_wrap_give_the_same_result() -> None:
    s, options = traffic_scenario(7)
    space = search_space(s)
    index = TrafficIndex(s.fleet.radius, s.safety_buffer)
    soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
    requests: list[tuple[LegRequest, int]] = []

    def record(
        space: SearchSpace,
        request: LegRequest,
        options: SearchOptions,
        soft: SoftObstacles | None,
        row: int,
    ) -> LegResult:
        # replayed below against the final traffic: without blocks made for the traffic of now
        requests.append((dataclasses.replace(request, goal_blocks=None), row))
        return plan_leg_reference(space, request, options, soft, row)

    for row in range(len(s.fleet)):
        result = plan_roundtrip(s, space, row, options, record, soft)
        assert result.path is not None
        segments = path_segments(result.path, row, s.grid.voxel_size)
        soft.insert(row, segments)
        index.insert(row, segments)
    sfi = space.intervals
    tiny = ksfipp.CompiledSearch(
        space.free, sfi.offsets, sfi.starts, sfi.ends, space.voxel_size, space.corner_cutting, 2
    )
    index.mark[0] = (1 << 31) - 40  # the next searches wrap the distinct-UAV stamps
    tiny._gen = (1 << 31) - 3  # and the generation stamps
    conflicted = 0
    for request, row in requests:
        reference = plan_leg_reference(space, request, options, soft, row)
        for _ in range(2):
            out = tiny.plan(
                request.start, request.goal, request.depart, request.speed, request.exempt,
                np.linalg.norm(OFFSETS.astype(np.float64), axis=-1) * 1.0 / request.speed,
                options.pruning.keep, options.pruning.policy, options.heuristic,
                latest_arrival=request.latest_arrival,
                latest_arrival_endurance=request.latest_arrival_endurance,
                on_ground=request.on_ground, airborne_budget=request.airborne_budget,
                max_expansions=options.max_expansions, traffic=index, self_row=row,
                radius=request.radius, goal_wait=request.goal_wait,
                max_traffic_wait=options.max_traffic_wait,
                goal_blocks=goal_blocks(index, space.voxel_size, request, row),
            )  # fmt: skip
            assert out.status == reference.status
            assert out.conflicts == reference.conflicts
            assert (out.expanded, out.generated) == (reference.expanded, reference.generated)
            np.testing.assert_array_equal(out.times, reference.times)
        conflicted += int(reference.conflicts > 0)
    assert conflicted > 0
    assert tiny.capacity > 2 and tiny.slot_capacity > 1
    assert int(index.mark.max()) < (1 << 30)  # wrapped


def test_soft_obstacles_are_mirrored_incrementally() -> None:
    s, options = traffic_scenario(3)
    space = search_space(s)
    soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
    paths, _ = plan_in_order(s, options, plan_leg_reference, soft)
    mirror = traffic_index(soft)
    assert traffic_index(soft) is mirror  # unchanged store: the same index, not rebuilt
    assert mirror.rows() == soft.rows()
    fresh = TrafficIndex(s.fleet.radius, s.safety_buffer)
    for row, path in paths.items():
        fresh.insert(row, path_segments(path, row, s.grid.voxel_size))
    soft.remove(0)  # in place: row 0 leaves, row 1 gets another path
    fresh.remove(0)
    other = path_segments(paths[max(paths)], 1, s.grid.voxel_size)
    soft.insert(1, other)
    fresh.insert(1, other)
    assert traffic_index(soft) is mirror and mirror.rows() == soft.rows() == fresh.rows()
    for row in range(len(s.fleet)):
        request = LegRequest(
            (int(s.fleet.hub[row][0]), int(s.fleet.hub[row][1]), int(s.fleet.hub[row][2])),
            (int(s.fleet.delivery[row][0]), int(s.fleet.delivery[row][1]),
             int(s.fleet.delivery[row][2])),
            float(s.fleet.t_init[row]), float(s.fleet.speed[row]), (), on_ground=True,
            radius=float(s.fleet.radius[row]), goal_wait=float(s.fleet.wait[row]),
        )  # fmt: skip
        request = LegRequest(**{**request.__dict__, "exempt": (request.start, request.goal)})
        via_mirror = plan_leg_kernel(space, request, options, soft, row)
        via_index = plan_leg_kernel(space, request, options, fresh, row)
        assert_same(via_mirror, via_index, f"row {row}")
        assert_same(via_mirror, plan_leg_reference(space, request, options, soft, row), f"{row}")
    for row in sorted(soft.rows()):  # emptied: no traffic left
        soft.remove(row)
    assert traffic_index(soft) is mirror and mirror.rows() == set()
    soft.insert(2, other)
    assert traffic_index(soft).rows() == {2}
    # a store whose rows are not contiguous blocks is grouped by row, in segment order
    mixed = SoftObstacles(radius=np.full(3, 0.5), safety_buffer=0.1)
    mixed.uav, mixed.t0 = np.array([2, 1, 2, 1], np.int32), np.arange(4.0)
    mixed.t1, mixed.p0, mixed.p1 = mixed.t0 + 1.0, np.zeros((4, 3)), np.ones((4, 3))
    index = traffic_index(mixed)
    assert index.rows() == {1, 2}
    np.testing.assert_array_equal(index._segments_of(1).t0, [1.0, 3.0])
    np.testing.assert_array_equal(index._segments_of(2).t0, [0.0, 2.0])
