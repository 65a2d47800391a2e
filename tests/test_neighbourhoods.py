"""The LNS neighbourhood heuristics (the paper's Sec. 4.5 and ours): what each picks, and that
the repair each steers ends in a valid plan."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from dtapp import parse_scenario, validate
from dtapp.config import PlanConfig
from dtapp.model import Scenario, UavPath
from dtapp.plugin_manager import collect_parts, get_plugin_manager
from dtapp.plugins import neighbourhoods as nb
from dtapp.solve.iicr import solve_iicr
from dtapp.solve.neighbourhood import Led, RepairState
from tests import builders as b

REF = PlanConfig(planner="sfipp-st-reference", max_traffic_wait=40.0, time_limit=20.0)
BUILTIN = ["collision-graph", "random", "conflict-site", "blockers", "adaptive", "handovers"]


def crossing_in_the_way() -> Scenario:
    """``X`` crosses ``A``'s straight line just as ``A`` would pass and is planned first (the
    earlier deadline), so ``A`` waits and arrives late; ``B``'s delivery is 1 m from ``A``'s
    (conflict distance 1.3 m), its handover cannot end before ``A`` arrives, and its
    deadline is met after ``A``'s only if ``A`` flies straight and leaves on time. ``X``
    conflicts with nobody: only replanning it after ``A`` lets ``B`` in."""
    x = b.uav("X", hub=(4, 0, 0), delivery=(4, 8, 0), t_init=1.0, wait=1.0, deadline=11.0)
    a = b.uav("A", hub=(0, 4, 0), delivery=(8, 4, 0), t_init=1.0, wait=3.0, deadline=12.0)
    c = b.uav("B", hub=(13, 4, 0), delivery=(9, 4, 0), t_init=5.5, wait=3.0, deadline=12.8)
    return parse_scenario(b.scenario([x, a, c], shape=(14, 9, 1), safety_buffer=0.3))


def spied(name: str, calls: list[tuple[RepairState, list[int]]]) -> Any:
    """Default parts with ``spy-NAME``: the built-in ``name``, recording each choice."""
    parts = collect_parts(get_plugin_manager(autoload=False))
    inner = parts["neighbourhood"].create(name)

    def spy(state: RepairState, size: int, rng: np.random.Generator) -> list[int]:
        chosen = inner(state, size, rng)
        calls.append((state, chosen))
        return chosen

    parts["neighbourhood"].add(f"spy-{name}", lambda: spy, "records the built-in's choices")
    return parts


@pytest.mark.parametrize("name", BUILTIN)
def test_each_heuristic_picks_planned_uavs_round_a_conflict(name: str) -> None:
    s = crossing_in_the_way()
    calls: list[tuple[RepairState, list[int]]] = []
    config = dataclasses.replace(REF, neighbourhood=f"spy-{name}", max_iterations=40, seed=3)
    solution = solve_iicr(s, config, spied(name, calls))
    assert solution.stats["conflicts_initial"] >= 1 and calls
    for state, chosen in calls:
        assert chosen and len(chosen) == len(set(chosen)) <= config.neighbourhood_size
        assert set(chosen) <= set(state.paths)
        assert set(chosen) & set(state.conflicting())
    report = validate(s, solution)
    assert report.valid == (solution.status == "solved"), report.violations
    if solution.status != "solved":
        assert report.rules_broken() == {"separation"}


def test_blockers_are_the_uavs_in_the_way_of_the_free_flight() -> None:
    s = crossing_in_the_way()
    x, a, c = (s.fleet.ids.index(u) for u in "XAB")
    calls: list[tuple[RepairState, list[int]]] = []
    config = dataclasses.replace(REF, neighbourhood="spy-blockers", max_iterations=20, seed=1)
    solution = solve_iicr(s, config, spied("blockers", calls))
    state = calls[0][0]
    assert state.graph[a] == {c}  # X conflicts with nobody...
    assert state.blockers(a) == [x, c]  # ...but it is in A's way (first), and so is B
    assert all(x in chosen for _, chosen in calls)
    assert solution.status == "solved" and validate(s, solution).valid


def test_blockers_heuristic_takes_the_seed_its_partners_then_the_blockers() -> None:
    s = crossing_in_the_way()
    graph = {0: {1}, 1: {0}}
    found = {0: [5, 1, 6], 1: [7, 0]}
    state = RepairState(s, {}, graph, blockers=found.__getitem__)
    picks = {tuple(nb.blockers(state, 4, np.random.default_rng(k))) for k in range(12)}
    assert picks == {(0, 1, 5, 6), (0, 1, 5, 7)}
    assert {tuple(nb.blockers(state, 2, np.random.default_rng(k))) for k in range(12)} == {(0, 1)}


def test_adaptive_moves_the_drawn_arms_weight_towards_its_reward(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    s = crossing_in_the_way()
    heuristic = nb.Adaptive()
    rng = np.random.default_rng(0)
    conflict = (0.0, np.zeros(3))
    drawn: list[int] = []

    def state(pairs: int) -> RepairState:
        first = {(k, k + 1): conflict for k in range(pairs)}
        graph = {k: {k + 1} for k in range(pairs + 1)}
        return RepairState(s, {}, graph, first)

    def arm() -> int:
        assert heuristic._last is not None
        return heuristic._last[0]

    monkeypatch.setattr(nb, "_ARMS", {name: lambda st, n, g: [0] for name in nb.ADAPTIVE_ARMS})
    heuristic(state(10), 5, rng)
    first = arm()
    heuristic(state(6), 5, rng)  # the first arm removed 4 pairs
    assert heuristic.weights[first] == pytest.approx(0.9 + 0.1 * 4)
    second = arm()
    before = heuristic.weights[second]
    heuristic(state(6), 5, rng)  # nothing removed
    assert heuristic.weights[second] == pytest.approx(max(nb.MIN_WEIGHT, 0.9 * before))
    for _ in range(300):
        heuristic(state(6), 5, rng)
        drawn.append(arm())
    assert heuristic.weights.min() == pytest.approx(nb.MIN_WEIGHT)
    assert set(drawn) == set(range(len(nb.ADAPTIVE_ARMS)))  # none is ever shut out


def test_positions_at_interpolate_each_airborne_path() -> None:
    s = crossing_in_the_way()
    paths = {
        0: UavPath("X", np.array([[4, 0, 0], [4, 1, 0], [4, 1, 0], [4, 2, 1]]), np.array(
            [1.0, 2.0, 4.0, 4.0]
        )),
        1: UavPath("A", np.array([[0, 4, 0]]), np.array([3.0])),  # a single waypoint: never
        2: UavPath("B", np.array([[13, 4, 0], [12, 4, 0]]), np.array([2.5, 3.5])),
    }  # fmt: skip
    state = RepairState(s, paths, {})
    vs = s.grid.voxel_size
    for t, rows, points in [
        (0.5, [], []),
        (1.5, [0], [[4, 0.5, 0]]),
        (3.0, [0, 2], [[4, 1, 0], [12.5, 4, 0]]),  # hovering, and mid-move
        (3.5, [0], [[4, 1, 0]]),  # B has landed: its last instant is not airborne
        (4.0, [], []),  # X's zero-length last row ends it
    ]:
        got_rows, got_points = state.positions_at(t)
        assert got_rows.tolist() == rows, t
        np.testing.assert_allclose(got_points, np.array(points).reshape(-1, 3) * vs)


def test_handovers_replans_the_pair_first_then_the_traffic_at_their_deliveries(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(nb, "STALL", 0)  # this plan is repaired before any stall
    s = crossing_in_the_way()
    x, a, c = (s.fleet.ids.index(u) for u in "XAB")
    calls: list[tuple[RepairState, list[int]]] = []
    config = dataclasses.replace(REF, neighbourhood="spy-handovers", max_iterations=20, seed=0)
    solution = solve_iicr(s, config, spied("handovers", calls))
    led = [chosen for _, chosen in calls if isinstance(chosen, Led)]
    assert led, "no pair of neighbouring handovers was taken"
    for chosen in led:
        # A hands over first (deadline 12 s against 12.8 s); X passes B's delivery meanwhile
        assert chosen.lead == 2 and chosen[:2] == [a, c] and x in chosen[2:]
    assert solution.status == "solved" and validate(s, solution).valid


def test_handovers_is_the_collision_graph_until_a_stall_with_neighbouring_handovers() -> None:
    s = crossing_in_the_way()
    x, a, c = (s.fleet.ids.index(u) for u in "XAB")
    calls: list[tuple[RepairState, list[int]]] = []
    solve_iicr(s, dataclasses.replace(REF, neighbourhood="spy-handovers", max_iterations=1),
               spied("handovers", calls))  # fmt: skip
    paths = calls[0][0].paths
    conflict = (3.0, np.zeros(3))
    apart = RepairState(s, paths, {x: {a}, a: {x}}, {(x, a): conflict})  # 4 m apart
    close = RepairState(s, paths, {a: {c}, c: {a}}, {(a, c): conflict})
    for k in range(8):
        heuristic = nb.Handovers()
        heuristic.stalled = nb.STALL  # stalled, but no neighbouring handovers conflict
        heuristic.fewest = 0
        got = heuristic(apart, 3, np.random.default_rng(k))
        assert not isinstance(got, Led)
        assert got == nb.collision_graph(apart, 3, np.random.default_rng(k))
        fresh = nb.Handovers()(close, 3, np.random.default_rng(k))  # not stalled yet
        assert fresh == nb.collision_graph(close, 3, np.random.default_rng(k))
    assert nb.handover_group(close, c, 2) == [a, c]


def test_closest_approach_is_the_least_distance_over_the_window() -> None:
    s = crossing_in_the_way()
    paths = {
        0: UavPath("X", np.array([[4, 0, 0], [4, 4, 0], [4, 4, 0], [8, 4, 0]]), np.array(
            [1.0, 5.0, 7.0, 9.0]
        )),
        2: UavPath("B", np.array([[13, 4, 0], [9, 4, 0]]), np.array([2.0, 6.0])),
    }  # fmt: skip
    state = RepairState(s, paths, {})
    point = np.array([6.0, 4.0, 0.0]) * s.grid.voxel_size
    rng = np.random.default_rng(4)
    for _ in range(40):
        t_lo = float(rng.uniform(0, 10))
        t_hi = t_lo + float(rng.uniform(0, 4))
        rows, least = state.closest_approach(point, t_lo, t_hi)
        expect = {}
        for row, path in paths.items():
            ts = np.linspace(max(t_lo, path.times[0]), min(t_hi, path.times[-1]), 4001)
            if path.times[0] > t_hi or path.times[-1] < t_lo:
                continue
            at = np.stack([np.interp(ts, path.times, path.cells[:, k]) for k in range(3)], 1)
            expect[row] = float(np.linalg.norm(at * s.grid.voxel_size - point, axis=1).min())
        assert rows.tolist() == sorted(expect), (t_lo, t_hi)
        np.testing.assert_allclose(least, [expect[r] for r in sorted(expect)], atol=2e-3)
