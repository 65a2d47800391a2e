"""Hub distance fields (the landmark heuristic): the kernel against its reference and scipy,
admissibility, exactness on return legs, and the work it saves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dtapp import parse_scenario
from dtapp.check import validate
from dtapp.config import PlanConfig
from dtapp.kernels.distance_field import UNREACHABLE, FieldBuilder, distance_field
from dtapp.kernels.sfipp import MAX_LANDMARKS
from dtapp.kernels.sfipp_layout import LAZY
from dtapp.plugins.pruning import directional, no_pruning
from dtapp.search.landmarks import (
    distance_field_reference,
    goal_field_reference,
    hub_landmarks,
)
from dtapp.search.legs import LegRequest, SearchOptions, heuristic_time
from dtapp.search.planner import search_space
from dtapp.search.sfipp import plan_leg_kernel
from dtapp.search.sfipp_reference import plan_leg_reference
from dtapp.solve.planning import plan
from dtapp.solve.roundtrip import plan_roundtrip
from tests import builders as b
from tests.search_helpers import static_distances


def random_free(seed: int, shape: tuple[int, int, int] = (13, 11, 5)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    free = rng.random(shape) > rng.uniform(0.1, 0.4)
    free[0, 0, 0] = True
    if seed % 2:  # a sealed free voxel in the far corner
        free[-2:, -2:, -2:] = False
        free[-1, -1, -1] = True
    return free


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_kernel_field_equals_the_reference_bit_for_bit(corner_cutting: bool) -> None:
    pockets = 0
    for seed in range(12):
        free = random_free(seed)
        kernel = distance_field(free, (0, 0, 0), corner_cutting)
        reference = distance_field_reference(free, (0, 0, 0), corner_cutting)
        np.testing.assert_array_equal(kernel, reference)
        # an independent Dijkstra (scipy) agrees to rounding; unreachable voxels are -1
        other = static_distances(free, corner_cutting, (0, 0, 0)).reshape(-1)
        reached = np.isfinite(other)
        np.testing.assert_allclose(kernel[reached], other[reached], rtol=1e-12)
        assert np.all(kernel[~reached] == UNREACHABLE)
        pockets += int(np.count_nonzero(~reached & free.reshape(-1)) > 0)
    assert pockets > 0  # some free voxels were cut off from the source


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_goal_row_equals_the_reference_and_bounds_the_true_distance(corner_cutting: bool) -> None:
    exact_inside = 0
    for seed in range(10):
        free = random_free(seed, (14, 12, 4))
        builder = FieldBuilder(free, corner_cutting)
        guide = builder.full((0, 0, 0))
        cells = np.argwhere(free.reshape(-1) & (guide >= 0)).ravel()
        rng = np.random.default_rng(seed)
        for flat_goal in rng.choice(cells, 3, replace=False):
            goal = tuple(int(v) for v in np.unravel_index(flat_goal, free.shape))
            slack = float(rng.choice([0.0, 1.5, 4.0]))
            row = builder.towards(goal, guide, slack)  # type: ignore[arg-type]
            np.testing.assert_array_equal(
                row,
                goal_field_reference(free, goal, corner_cutting, guide, slack),  # type: ignore[arg-type]
            )
            truth = distance_field_reference(free, goal, corner_cutting)  # type: ignore[arg-type]
            known = truth >= 0
            assert np.all(row[known] <= truth[known] + 1e-9)
            exact = known & (np.abs(row - truth) < 1e-12)
            # at least the shortest flight from the landmark is exact
            assert exact[0] and truth[0] == pytest.approx(guide[flat_goal], abs=1e-12)
            exact_inside += int(np.count_nonzero(exact))
    assert exact_inside > 100


def test_a_source_inside_an_obstacle_is_refused() -> None:
    free = np.ones((3, 3, 3), bool)
    free[1, 1, 1] = False
    with pytest.raises(ValueError, match="not a free voxel"):
        distance_field(free, (1, 1, 1), True)


def test_bound_is_admissible_and_exact_towards_a_landmark() -> None:
    free = random_free(3, (16, 16, 4))
    cells = np.argwhere(free)
    rng = np.random.default_rng(0)
    hubs = cells[rng.choice(len(cells), 3, replace=False)]
    table = hub_landmarks(free, hubs, True)
    assert table is not None and len(table) == 3 and table.goal is None
    for a in cells[rng.choice(len(cells), 40, replace=False)]:
        truth = distance_field_reference(free, tuple(int(v) for v in a), True)
        for goal in cells[rng.choice(len(cells), 10, replace=False)]:
            bound = table.bound(a, table.goal_distances(hubs[0], goal))
            exact = truth[table.flat(goal)]
            if exact >= 0:
                assert bound <= exact
    # towards a landmark the bound is the field itself, less the margin: exact
    hub = tuple(int(v) for v in table.cells[0])
    assert 0 < table.margin < 1e-7
    for v in cells[:50]:
        d = table.at(v)[0]
        if d >= 0:
            assert table.bound(v, table.goal_distances(cells[7], hub)) == d - table.margin
    # a search from a landmark does not use it; the goal row only serves its goal
    assert table.goal_distances(hub, cells[7])[0] == -1
    assert table.goal_distances(cells[7], hub)[0] == 0
    goal = tuple(int(v) for v in cells[9])
    assert table.towards(goal, hub) is table and table.goal == goal
    assert table.goal_distances(hub, goal)[-1] == 0
    assert table.goal_distances(hub, cells[10])[-1] == -1
    truth = distance_field_reference(free, goal, True)  # type: ignore[arg-type]
    for v in cells[:60]:
        exact = truth[table.flat(v)]
        assert table.bound(v, table.goal_distances(hub, goal)) <= exact


def test_the_goal_row_written_where_exact_reads_as_the_whole_row() -> None:
    # goal after goal, the row holds the exact values and LAZY elsewhere; read through the
    # table (as the search's heuristic reads it) it equals the row written voxel by voxel
    free = random_free(4, (14, 12, 5))
    cells = np.argwhere(free)
    rng = np.random.default_rng(3)
    hubs = cells[rng.choice(len(cells), 2, replace=False)]
    table = hub_landmarks(free, hubs, True)
    assert table is not None
    fresh = FieldBuilder(free, True)
    lazy_seen = 0
    for goal in cells[rng.choice(len(cells), 12, replace=False)]:
        hub = hubs[int(rng.integers(2))]
        target = tuple(int(v) for v in goal)
        if table.distance[table.row_of(hub), table.flat(target)] < 0:
            continue
        table.towards(target, hub)
        whole = fresh.towards(target, table.distance[table.row_of(hub)], table.goal_slack)
        only_row = np.full(len(table) + 1, UNREACHABLE)
        only_row[-1] = 0.0
        read = np.array([table.bound(v, only_row) + table.margin for v in cells])
        np.testing.assert_array_equal(read, np.maximum(whole[[table.flat(v) for v in cells]], 0))
        lazy_seen += int(np.count_nonzero(table.distance[-1] == LAZY))
    assert lazy_seen > 0


def test_a_known_table_lends_its_fields_to_the_next() -> None:
    free = random_free(6)
    cells = np.argwhere(free)
    hubs = cells[[3, 40, 90]]
    first = hub_landmarks(free, hubs[:2], True)
    assert first is not None
    computed: list[tuple[int, int, int]] = []
    full = first.builder.full

    def counting(source: tuple[int, int, int]) -> np.ndarray:
        computed.append(source)
        return full(source)

    first.builder.full = counting  # type: ignore[method-assign]
    second = hub_landmarks(free, hubs, True, known=first)
    assert second is not None and computed == [tuple(int(v) for v in hubs[2])]
    fresh = hub_landmarks(free, hubs, True)
    assert fresh is not None
    np.testing.assert_array_equal(second.cells, fresh.cells)
    np.testing.assert_array_equal(second.distance, fresh.distance)


def test_exact_only_hands_a_search_to_a_hub_that_hubs_field_alone() -> None:
    free = random_free(7)
    cells = np.argwhere(free)
    hubs = cells[[5, 50, 100]]
    plain = hub_landmarks(free, hubs, True)
    exact = hub_landmarks(free, hubs, True, exact_only=True)
    assert plain is not None and exact is not None
    start, other = cells[20], cells[30]
    for hub in hubs:
        row = exact.row_of(hub)
        values = exact.goal_distances(start, hub)
        assert values[row] == 0.0 and np.count_nonzero(values >= 0) == 1
        assert np.count_nonzero(plain.goal_distances(start, hub) >= 0) > 1
        for v in cells[:40]:  # the bound is still the exact field
            assert exact.bound(v, values) == pytest.approx(
                plain.bound(v, plain.goal_distances(start, hub))
            )
    # towards a voxel that is no landmark, from anywhere, nothing changes
    np.testing.assert_array_equal(
        exact.goal_distances(start, other), plain.goal_distances(start, other)
    )
    np.testing.assert_array_equal(
        exact.goal_distances(hubs[0], other), plain.goal_distances(hubs[0], other)
    )


def test_too_many_hubs_give_no_table() -> None:
    free = np.ones((10, 10, 2), bool)
    hubs = np.array([[x, y, 0] for y in (0, 9) for x in range(9)])
    assert hub_landmarks(free, hubs[:8], True) is None
    assert hub_landmarks(free, hubs[:7], True) is not None
    assert hub_landmarks(free, hubs[:0], True) is None
    # a larger limit (the controller's) stops at what the kernel takes
    wide = hub_landmarks(free, hubs[:15], True, limit=MAX_LANDMARKS - 1)
    assert wide is not None and len(wide) == 15
    assert hub_landmarks(free, hubs[:16], True, limit=MAX_LANDMARKS - 1) is None
    assert hub_landmarks(free, hubs[:16], True, limit=99) is None


def wall_scenario() -> object:
    """A long wall between hub and delivery with one gap far to the side: octile badly
    under-rates every voxel near the wall."""
    data = b.scenario(
        [b.uav(hub=(2, 20, 0), delivery=(38, 20, 0), speed=2.0, wait=3.0)], shape=(40, 40, 2)
    )
    data["obstacles"] = {"boxes": [[20, 0, 0, 22, 37, 2]]}
    return parse_scenario(data)


def test_landmarks_keep_the_optimum_and_cut_the_expansions() -> None:
    s = wall_scenario()
    space = search_space(s)
    table = hub_landmarks(space.free, s.fleet.hub, space.corner_cutting)
    plain = SearchOptions(no_pruning())
    strong = SearchOptions(no_pruning(), landmarks=table)
    a = plan_roundtrip(s, space, 0, plain, plan_leg_kernel)
    c = plan_roundtrip(s, space, 0, strong, plan_leg_kernel)
    assert a.path is not None and c.path is not None
    assert c.path.times[-1] == a.path.times[-1]  # the same (optimal) return time
    assert c.expanded * 5 < a.expanded, (c.expanded, a.expanded)
    # the reference agrees with the kernel under landmarks
    request = LegRequest(start=(38, 20, 0), goal=(2, 20, 0), depart=5.0, speed=2.0, exempt=())
    for options in (strong, SearchOptions(directional(), landmarks=table)):
        k = plan_leg_kernel(space, request, options)
        r = plan_leg_reference(space, request, options)
        assert (k.expanded, k.generated) == (r.expanded, r.generated)
        np.testing.assert_array_equal(k.times, r.times)


def test_a_deadline_only_a_detour_breaks_is_rejected_before_any_search() -> None:
    s = wall_scenario()
    space = search_space(s)
    hub, delivery = np.array([2, 20, 0]), np.array([38, 20, 0])
    octile = heuristic_time(hub, delivery, "octile", 1.0, 2.0)
    data = b.scenario(
        [b.uav(hub=(2, 20, 0), delivery=(38, 20, 0), speed=2.0, deadline=1.0 + octile * 1.2)],
        shape=(40, 40, 2),
    )
    data["obstacles"] = {"boxes": [[20, 0, 0, 22, 37, 2]]}
    s = parse_scenario(data)
    table = hub_landmarks(space.free, s.fleet.hub, space.corner_cutting)
    result = plan_roundtrip(
        s, space, 0, SearchOptions(no_pruning(), landmarks=table), plan_leg_kernel
    )
    assert result.path is None and "deadline" in result.reason
    assert result.legs_planned == 0  # the detour's length alone proves it


def test_auto_uses_landmarks_in_a_city_and_the_plans_validate() -> None:
    from dtapp.plugin_manager import default_parts

    generator = default_parts()["generator"].create("city")
    s = generator.generate(generator.config_type(agents=6, seed=2))
    results = {
        mode: plan(s, PlanConfig(landmarks=mode, seed=1, time_limit=120))  # type: ignore[arg-type]
        for mode in ("auto", "off")
    }
    for solution in results.values():
        assert validate(s, solution).valid
    auto, off = results["auto"], results["off"]
    assert auto.status == off.status == "solved"
    assert auto.stats["expansions"] < off.stats["expansions"]
    assert math.isclose(auto.stats["flowtime"], off.stats["flowtime"], rel_tol=0.02)


def test_goal_detour_leaves_out_the_rows_of_unobstructed_flights_only() -> None:
    # open air but for a wall across y = 6: a goal in the hub's open half is a straight
    # flight (no row), one behind the wall a detour (its row); the bound stays admissible
    free = np.ones((12, 13, 4), np.bool_)
    free[1:11, 6, :] = False
    hub = np.array([[5, 2, 1]])
    table = hub_landmarks(free, hub, True, goal_detour=1.0)
    assert table is not None
    table.towards((9, 4, 2), (5, 2, 1))
    assert table.goal is None
    behind = (5, 10, 1)
    table.towards(behind, (5, 2, 1))
    assert table.goal == behind
    truth = distance_field_reference(free, behind, True)
    values = table.goal_distances((5, 2, 1), behind)
    for v in np.argwhere(free)[::7]:
        assert table.bound(v, values) <= truth[table.flat(v)]
    # a straight flight after it keeps the last row (which serves that goal alone)
    table.towards((2, 3, 1), (5, 2, 1))
    assert table.goal == behind
    assert table.goal_distances((5, 2, 1), (2, 3, 1))[-1] == UNREACHABLE
    # without goal_detour every goal gets its row
    always = hub_landmarks(free, hub, True)
    assert always is not None and always.towards((9, 4, 2), (5, 2, 1)).goal == (9, 4, 2)
