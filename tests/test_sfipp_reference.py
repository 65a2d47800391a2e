"""The pure-Python SFIPP-ST leg search and roundtrip planner (hard constraints)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from dtapp import parse_scenario
from dtapp.plugins.pruning import directional, directional_defer, directional_paper, no_pruning
from dtapp.search.legs import LegRequest, SearchOptions
from dtapp.search.planner import search_space
from dtapp.search.sfipp_reference import plan_leg_reference
from dtapp.solve.roundtrip import plan_roundtrip
from tests import builders as b
from tests.search_helpers import static_distances, validate_alone

NONE = SearchOptions(no_pruning())


def random_map(
    seed: int, shape: tuple[int, int, int] = (12, 10, 5), density: float = 0.25
) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.random(shape) < density


def scenario_from(
    obstacles: np.ndarray, corner_cutting: bool, uavs: list[dict[str, Any]], **top: Any
) -> Any:
    data = b.scenario(uavs, shape=obstacles.shape, **top)
    data["grid"]["corner_cutting"] = corner_cutting
    vox = np.argwhere(obstacles).tolist()
    if vox:
        data["obstacles"] = {"voxels": vox}
    return parse_scenario(data)


@pytest.mark.parametrize("rule", [no_pruning, directional])
@pytest.mark.parametrize("corner_cutting", [True, False])
@pytest.mark.parametrize("heuristic", ["octile", "euclidean"])
@pytest.mark.parametrize("seed", range(6))
def test_optimal_against_dijkstra_on_static_grids(
    seed: int, corner_cutting: bool, heuristic: str, rule: Any
) -> None:
    obstacles = random_map(seed)
    rng = np.random.default_rng(100 + seed)
    free_cells = np.argwhere(~obstacles)
    start, goal = (
        tuple(int(v) for v in free_cells[k]) for k in rng.choice(len(free_cells), 2, replace=False)
    )
    s = scenario_from(obstacles, corner_cutting, [b.uav(hub=start, delivery=goal)])
    space = search_space(s)
    dist = static_distances(~obstacles, corner_cutting, start)[goal]
    request = LegRequest(start=start, goal=goal, depart=3.0, speed=2.0, exempt=(start, goal))
    result = plan_leg_reference(space, request, SearchOptions(rule(), heuristic))
    if math.isinf(dist):
        assert result.status == "unreachable", f"seed {seed}"
    else:
        assert result.found, f"seed {seed}"
        assert result.arrival - 3.0 == pytest.approx(dist / 2.0, abs=1e-9), f"seed {seed}"


@pytest.mark.parametrize("seed", range(8))
def test_roundtrips_on_random_instances_pass_the_validator(seed: int) -> None:
    rng = np.random.default_rng(seed)
    obstacles = random_map(seed, (14, 12, 5), 0.15)
    free_cells = np.argwhere(~obstacles)
    uavs = []
    for k in range(4):
        hub, delivery = (
            tuple(int(v) for v in free_cells[i])
            for i in rng.choice(len(free_cells), 2, replace=False)
        )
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
        x0, y0 = int(rng.integers(0, 10)), int(rng.integers(0, 8))
        t = float(rng.uniform(0, 30))
        zones.append(
            {
                "id": f"z{k}",
                "boxes": [[x0, y0, 0, x0 + 4, y0 + 4, 5]],
                "t_start": t,
                "t_end": t + float(rng.uniform(0, 20)),
            }
        )
    s = scenario_from(obstacles, bool(seed % 2), uavs, no_fly_zones=zones)
    space = search_space(s)
    for row in range(len(s.fleet)):
        for options in (NONE, SearchOptions(directional())):
            result = plan_roundtrip(s, space, row, options, plan_leg_reference)
            if result.path is None:
                continue
            report = validate_alone(s, result.path)
            assert report.valid, (seed, row, report.violations)


def corridor(t_end: float, detour: bool, **uav: Any) -> Any:
    """A wall at x = 5 with one door at y = 2 under an NFZ active [0, t_end]; maybe a far gap."""
    obstacles = np.zeros((11, 12, 1), dtype=bool)
    obstacles[5, :, 0] = True
    obstacles[5, 2, 0] = False  # the door
    if detour:
        obstacles[5, 11, 0] = False  # a gap far away
    zone = {"id": "door", "voxels": [[5, 2, 0]], "t_start": 0.0, "t_end": t_end}
    return scenario_from(
        obstacles,
        True,
        [b.uav(hub=(1, 2, 0), delivery=(9, 2, 0), mission="outbound", **uav)],
        no_fly_zones=[zone],
    )


def test_waits_for_the_nfz_to_close_when_that_is_faster() -> None:
    s = corridor(t_end=6.0, detour=True)
    result = plan_roundtrip(s, search_space(s), 0, NONE, plan_leg_reference)
    assert result.path is not None
    assert validate_alone(s, result.path).valid
    cells = result.path.cells.tolist()
    assert [5, 2, 0] in cells  # through the door
    times = result.path.times
    door = cells.index([5, 2, 0])
    # enters the door voxel (at the midpoint of the move) exactly when the zone closes
    assert 0.5 * (times[door - 1] + times[door]) == pytest.approx(6.0)


def test_goes_around_when_that_is_faster() -> None:
    s = corridor(t_end=60.0, detour=True)
    result = plan_roundtrip(s, search_space(s), 0, NONE, plan_leg_reference)
    assert result.path is not None
    assert validate_alone(s, result.path).valid
    assert [5, 11, 0] in result.path.cells.tolist()
    assert result.path.times[-1] < 60.0


def test_ground_delay_when_the_endurance_forbids_hovering() -> None:
    s = corridor(t_end=40.0, detour=False, endurance=12.0)  # 8 s of flight, no 35 s hover
    fleet = s.fleet
    result = plan_roundtrip(s, search_space(s), 0, NONE, plan_leg_reference)
    assert result.path is not None
    assert result.path.times[0] > fleet.t_init[0]  # waited on the ground
    assert validate_alone(s, result.path).valid


def test_sealed_delivery_fails_quickly() -> None:
    obstacles = np.zeros((20, 20, 6), dtype=bool)
    obstacles[8:13, 8:13, 0:4] = True
    obstacles[10, 10, 1] = False  # a hollow cell, sealed in
    s = scenario_from(obstacles, True, [b.uav(hub=(1, 1, 0), delivery=(10, 10, 1))])
    result = plan_roundtrip(s, search_space(s), 0, NONE, plan_leg_reference)
    assert result.path is None and "cannot be reached" in result.reason
    assert result.legs_planned == 1


def test_deadline_failure_names_the_deadline() -> None:
    s = parse_scenario(b.scenario([b.uav(deadline=3.0)]))  # 4 s of flight needed
    result = plan_roundtrip(s, search_space(s), 0, NONE, plan_leg_reference)
    assert result.path is None and result.reason == "no path can meet the deadline"
    s = parse_scenario(b.scenario([b.uav(endurance=9.0)]))  # 10 s needed
    result = plan_roundtrip(s, search_space(s), 0, NONE, plan_leg_reference)
    assert result.path is None and result.reason == "no path meets the endurance"


def u_wall() -> Any:
    """The goal east, behind a wall; the start inside a U open to the west (one level, so
    that no climb towards the goal's level counts as aligned)."""
    obstacles = np.zeros((14, 9, 1), dtype=bool)
    obstacles[8, 2:7, :] = True
    obstacles[3:9, 2, :] = True
    obstacles[3:9, 6, :] = True
    return scenario_from(
        obstacles, True, [b.uav(hub=(6, 4, 0), delivery=(11, 4, 0), mission="outbound")]
    )


def test_literal_algorithm_2_fails_behind_a_u_wall_and_the_default_does_not() -> None:
    s = u_wall()
    space = search_space(s)
    literal = plan_roundtrip(s, space, 0, SearchOptions(directional_paper()), plan_leg_reference)
    assert literal.path is None
    default = plan_roundtrip(s, space, 0, SearchOptions(directional()), plan_leg_reference)
    assert default.path is not None and validate_alone(s, default.path).valid


def wall_across() -> Any:
    """The goal due east behind a three-voxel wall across the straight line (one level, no
    corner cutting): every promising move heads east, so the way round is all pruned."""
    obstacles = np.zeros((10, 6, 1), dtype=bool)
    obstacles[4, 1:4, 0] = True
    return scenario_from(
        obstacles, False, [b.uav(hub=(1, 2, 0), delivery=(7, 2, 0), mission="outbound")]
    )


def test_deferring_behind_every_node_detours_and_the_default_does_not() -> None:
    s = wall_across()
    space = search_space(s)
    start, goal = (1, 2, 0), (7, 2, 0)
    request = LegRequest(start=start, goal=goal, depart=0.0, speed=1.0, exempt=(start, goal))
    shortest = static_distances(~s.obstacle_mask, False, start)[goal]
    assert shortest == pytest.approx(2 + 4 * math.sqrt(2))  # under the wall's end, diagonally
    # deferred behind every other node, the pruned moves wait until the promising ones have
    # flown east into the wall; the first arrival then comes round the wall's end the long way
    defer = plan_leg_reference(space, request, SearchOptions(directional_defer()))
    assert defer.found and defer.arrival == pytest.approx(6 + 2 * math.sqrt(2))
    assert [tuple(c) for c in defer.cells[:4]] == [(1, 2, 0), (2, 2, 0), (3, 2, 0), (3, 1, 0)]
    # deferred to the least f they can reach, the pruned moves come in time: the optimum
    default = plan_leg_reference(space, request, SearchOptions(directional()))
    assert default.found and default.arrival == pytest.approx(shortest)
    assert default.arrival == plan_leg_reference(space, request, NONE).arrival


def test_directional_pruning_expands_less_in_open_air() -> None:
    s = parse_scenario(b.scenario([b.uav(hub=(0, 0, 0), delivery=(19, 13, 4))], shape=(20, 20, 6)))
    space = search_space(s)
    full = plan_roundtrip(s, space, 0, NONE, plan_leg_reference)
    pruned = plan_roundtrip(s, space, 0, SearchOptions(directional()), plan_leg_reference)
    assert full.path is not None and pruned.path is not None
    assert pruned.path.times[-1] == pytest.approx(full.path.times[-1])  # no detour in open air
    assert pruned.expanded <= full.expanded
