"""The compiled SFIPP-ST leg search against its specification, the pure-Python reference."""

from __future__ import annotations

import math
import time
from collections import Counter
from typing import Any

import numpy as np
import pytest

from dtapp import parse_scenario
from dtapp.kernels import sfipp as ksfipp
from dtapp.kernels.conflicts import Segments
from dtapp.kernels.occupancy import SoftObstacles
from dtapp.legs import LegRequest, LegResult, SearchOptions, SearchSpace, heuristic_time
from dtapp.plugins.pruning import directional, directional_paper, no_pruning
from dtapp.pruning import OFFSETS
from dtapp.roundtrip import plan_roundtrip, search_space
from dtapp.sfipp import compiled_search, plan_leg_kernel
from dtapp.sfipp_reference import plan_leg_reference
from tests import builders as b
from tests.search_helpers import static_distances, validate_alone

RULES = (no_pruning, directional, directional_paper)
Cell = tuple[int, int, int]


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
            RULES[int(rng.integers(3))](),
            "octile" if rng.random() < 0.5 else "euclidean",
            max_expansions=int(rng.integers(1, 40)) if rng.random() < 0.05 else 50_000_000,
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


def assert_same(kernel: LegResult, reference: LegResult, what: str) -> None:
    assert kernel.status == reference.status, what
    assert (kernel.expanded, kernel.generated) == (reference.expanded, reference.generated), what
    np.testing.assert_array_equal(kernel.cells, reference.cells, err_msg=what)
    np.testing.assert_allclose(kernel.times, reference.times, rtol=0, atol=1e-9, err_msg=what)


def test_offsets_match_the_pruning_tables() -> None:
    np.testing.assert_array_equal(ksfipp.OFFSETS, OFFSETS)


def test_agrees_with_the_reference_on_random_instances() -> None:
    statuses: Counter[str] = Counter()
    bit_identical = 0
    for seed in range(120):
        space, requests = random_instance(seed)
        for i, (request, options) in enumerate(requests):
            what = f"seed {seed}, request {i}: {request}, {options.pruning.policy}"
            kernel = plan_leg_kernel(space, request, options)
            reference = plan_leg_reference(space, request, options)
            assert_same(kernel, reference, what)
            statuses[kernel.status] += 1
            bit_identical += int(np.array_equal(kernel.times, reference.times))
    # the instances exercise every outcome, and the times agree bit for bit
    assert set(statuses) == {"found", "unreachable", "deadline", "endurance"}, statuses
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


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_optimal_against_dijkstra_on_static_grids(corner_cutting: bool) -> None:
    for seed in range(10):
        rng = np.random.default_rng(500 + seed)
        obstacles = rng.random((12, 10, 5)) < 0.25
        start, goal = pick(rng, np.argwhere(~obstacles), 2)
        space = search_space(make_scenario(obstacles, corner_cutting, start, goal))
        dist = static_distances(~obstacles, corner_cutting, start)[goal]
        request = LegRequest(start=start, goal=goal, depart=3.0, speed=2.0, exempt=(start, goal))
        for heuristic in ("octile", "euclidean"):
            result = plan_leg_kernel(space, request, SearchOptions(no_pruning(), heuristic))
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


def test_sealed_goal_is_unreachable_fast() -> None:
    obstacles = np.zeros((16, 16, 6), dtype=bool)
    obstacles[6:11, 6:11, 0:4] = True
    obstacles[8, 8, 1] = False  # a hollow cell, sealed in
    start, goal = (1, 1, 0), (8, 8, 1)
    space = search_space(make_scenario(obstacles, True, start, goal))
    request = LegRequest(start=start, goal=goal, depart=1.0, speed=1.0, exempt=(start, goal))
    for rule in (no_pruning, directional):
        options = SearchOptions(rule())
        plan_leg_kernel(space, request, options)  # compile / load, allocate
        t0 = time.perf_counter()
        result = plan_leg_kernel(space, request, options)
        elapsed = time.perf_counter() - t0
        assert result.status == "unreachable"
        assert elapsed < 0.25, (rule.__name__, elapsed)
    options = SearchOptions(no_pruning())
    reference = plan_leg_reference(space, request, options)
    assert plan_leg_kernel(space, request, options).expanded == reference.expanded


def test_the_compiled_search_is_cached_per_space() -> None:
    obstacles = np.zeros((4, 4, 2), dtype=bool)
    space = search_space(make_scenario(obstacles, True, (0, 0, 0), (3, 3, 1)))
    assert compiled_search(space) is compiled_search(space)


def test_soft_obstacles_of_other_uavs_are_refused() -> None:
    obstacles = np.zeros((4, 4, 2), dtype=bool)
    space = search_space(make_scenario(obstacles, True, (0, 0, 0), (3, 3, 1)))
    request = LegRequest((0, 0, 0), (3, 3, 1), 1.0, 1.0, ((0, 0, 0), (3, 3, 1)))
    soft = SoftObstacles(radius=np.array([0.5, 0.5]), safety_buffer=0.0)
    segment = Segments(
        uav=np.array([1]), t0=np.array([0.0]), t1=np.array([9.0]),
        p0=np.zeros((1, 3)), p1=np.ones((1, 3)),
    )  # fmt: skip
    soft.insert(1, segment)
    own = plan_leg_kernel(space, request, SearchOptions(no_pruning()), soft, 1)
    assert own.found  # its own path is no obstacle
    with pytest.raises(NotImplementedError):
        plan_leg_kernel(space, request, SearchOptions(no_pruning()), soft, 0)
