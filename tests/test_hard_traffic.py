"""Hard rows of the traffic: obstacles the leg search never meets (a controller's approved
flights), beside the soft rows whose meetings it counts as conflicts."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from dtapp import parse_scenario
from dtapp.formats.tolerances import SEPARATION_TOL
from dtapp.kernels.conflicts import ConflictIndex, Segments
from dtapp.kernels.occupancy import SoftObstacles
from dtapp.kernels.traffic import TrafficIndex
from dtapp.search.legs import LegRequest, LegResult, SearchOptions, heuristic_time
from dtapp.search.planner import search_space
from dtapp.search.sfipp import plan_leg_kernel, traffic_index
from dtapp.search.sfipp_reference import plan_leg_reference
from dtapp.segments import path_segments
from dtapp.solve.roundtrip import RoundtripResult, plan_roundtrip
from tests import builders as b
from tests.test_sfipp_kernel import (
    NONE,
    assert_same,
    drawn_rule,
    pick,
    plan_in_order,
    traffic_scenario,
)
from tests.test_sfipp_traffic import check_all


def _hover_over_the_delivery(hard: bool) -> RoundtripResult:
    # u0 hovers over u1's delivery for a long time; u1's deadline forbids waiting it out
    u0 = b.uav("u0", hub=(5, 5, 0), delivery=(5, 5, 1), t_init=1.0, radius=1.0, wait=500.0)
    u1 = b.uav(
        "u1", hub=(0, 5, 1), delivery=(5, 5, 2), t_init=2.0, radius=1.0, wait=1.0, deadline=30.0
    )
    s = parse_scenario(b.scenario([u0, u1], shape=(11, 11, 4)))
    space = search_space(s)
    first = plan_roundtrip(s, space, 0, NONE, plan_leg_kernel, None)
    assert first.path is not None
    index = TrafficIndex(s.fleet.radius, s.safety_buffer)
    index.insert(0, path_segments(first.path, 0, s.grid.voxel_size), hard=hard)
    return plan_roundtrip(s, space, 1, NONE, plan_leg_kernel, index)


def test_an_unavoidable_meeting_with_a_hard_row_leaves_no_path() -> None:
    soft = _hover_over_the_delivery(hard=False)
    hard = _hover_over_the_delivery(hard=True)
    assert soft.path is not None and soft.conflicts >= 1  # soft: the meeting is counted
    assert hard.path is None and not hard.stopped  # hard: no move may meet it


def test_crossing_a_hard_row_waits_for_it() -> None:
    uavs = [
        b.uav("u0", hub=(0, 5, 0), delivery=(10, 5, 0), t_init=1.0, radius=1.0, mission="outbound"),
        b.uav("u1", hub=(5, 0, 0), delivery=(5, 10, 0), t_init=1.0, radius=1.0, mission="outbound"),
    ]
    s = parse_scenario(b.scenario(uavs, shape=(11, 11, 1), safety_buffer=0.5))
    space = search_space(s)
    first = plan_roundtrip(s, space, 0, NONE, plan_leg_kernel, None)
    assert first.path is not None
    index = TrafficIndex(s.fleet.radius, s.safety_buffer)
    index.insert(0, path_segments(first.path, 0, s.grid.voxel_size), hard=True)
    second = plan_roundtrip(s, space, 1, NONE, plan_leg_kernel, index)
    assert second.path is not None and second.conflicts == 0
    assert check_all(s, [first.path, second.path]).valid


def test_hard_flags_survive_set_hard_and_compaction() -> None:
    s, options = traffic_scenario(7)
    index = TrafficIndex(s.fleet.radius, s.safety_buffer)
    paths, _ = plan_in_order(s, options, plan_leg_kernel, index)
    rows = sorted(paths)
    assert len(rows) >= 3
    for row in rows:
        index.insert(row, path_segments(paths[row], row, s.grid.voxel_size), hard=row % 2 == 0)
    index.set_hard(rows[1])
    assert index.hard_rows() == {r for r in rows if r % 2 == 0} | {rows[1]}
    index.set_hard(rows[1], False)
    for _ in range(3):  # enough removals and inserts to compact the pool
        for row in rows:
            index.insert(row, index._segments_of(row), hard=row in index.hard_rows())
    assert index.hard_rows() == {r for r in rows if r % 2 == 0}
    alive = index.seg_i[: index.n_seg]
    flagged = {int(u) for u, a in zip(alive[:, 0], alive[:, 1], strict=True) if a == 2}
    assert flagged == index.hard_rows()
    with pytest.raises(KeyError):
        index.set_hard(10_000)


def test_the_mirror_follows_the_hard_rows_of_its_store() -> None:
    s, options = traffic_scenario(11)
    soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
    paths, _ = plan_in_order(s, options, plan_leg_reference, soft)
    row = min(paths)
    assert traffic_index(soft).hard_rows() == set()
    soft.insert(row, path_segments(paths[row], row, s.grid.voxel_size), hard=True)
    assert traffic_index(soft).hard_rows() == {row}
    soft.remove(row)
    assert traffic_index(soft).hard_rows() == set()


def test_random_legs_against_hard_and_soft_traffic_agree() -> None:
    # the kernel and the reference on random requests against traffic whose rows are hard
    # at random; a found leg never meets a hard row
    statuses: Counter[str] = Counter()
    differs = 0
    for seed in range(16):
        s, options = traffic_scenario(2000 + seed)
        space = search_space(s)
        index = TrafficIndex(s.fleet.radius, s.safety_buffer, cell=3.0, bucket=2.0)
        paths, _ = plan_in_order(s, options, plan_leg_kernel, index)
        rng = np.random.default_rng(seed)
        soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
        for row in sorted(paths):
            hard = bool(rng.random() < 0.6)
            index.insert(row, index._segments_of(row), hard=hard)
            soft.insert(row, index._segments_of(row), hard=hard)
        free_cells = np.argwhere(~s.obstacle_mask)
        for i in range(6):
            start, goal = pick(rng, free_cells, 2)
            depart, speed = float(rng.uniform(0.5, 12)), float(rng.uniform(0.7, 2.5))
            h = heuristic_time(np.array(start), np.array(goal), "octile", 1.0, speed)
            request = LegRequest(
                start,
                goal,
                depart,
                speed,
                (start, goal),
                latest_arrival=depart + h * float(rng.uniform(1.2, 3.0))
                if rng.random() < 0.5
                else math.inf,
                on_ground=bool(rng.random() < 0.5),
                radius=float(rng.uniform(0.3, 1.2)),
                goal_wait=float(rng.uniform(0, 5)) if rng.random() < 0.5 else 0.0,
            )
            opts = SearchOptions(
                drawn_rule(int(rng.integers(3)), i),
                max_traffic_wait=float(rng.choice([10.0, 30.0])),
                heuristic_weight=1.5 if i % 3 == 1 else 1.0,
                late_entries=i % 2 == 1,
            )
            what = f"seed {seed}, request {i}: {request}"
            kernel = plan_leg_kernel(space, request, opts, index, -1)
            reference = plan_leg_reference(space, request, opts, soft, -1)
            assert_same(kernel, reference, what)
            np.testing.assert_array_equal(kernel.times, reference.times, err_msg=what)
            statuses[kernel.status] += 1
            everyone = plan_leg_kernel(space, request, opts, _all_soft(index), -1)
            differs += int(everyone.status != kernel.status or everyone.conflicts > 0)
            if kernel.found:
                _assert_meets_no_hard_row(kernel, request, index, s.grid.voxel_size)
    assert {"found", "deadline"} <= set(statuses), statuses
    assert differs >= 5  # the hard rows changed the answer often enough to test something


def _all_soft(index: TrafficIndex) -> TrafficIndex:
    copy = TrafficIndex(index.radius, index.safety_buffer, cell=3.0, bucket=2.0)
    for row in sorted(index.rows()):
        copy.insert(row, index._segments_of(row))
    return copy


def _assert_meets_no_hard_row(
    leg: LegResult, request: LegRequest, index: TrafficIndex, vs: float
) -> None:
    every = index.segments()
    keep = np.isin(every.uav, sorted(index.hard_rows()))
    if not keep.any():
        return
    hard = Segments(every.uav[keep], every.t0[keep], every.t1[keep], every.p0[keep], every.p1[keep])
    moving = np.flatnonzero(leg.times[1:] > leg.times[:-1])
    t0, t1 = leg.times[:-1][moving], leg.times[1:][moving]
    p0, p1 = leg.cells[:-1][moving] * vs, leg.cells[1:][moving] * vs
    if request.goal_wait > 0:  # the handover at the goal
        t0, t1 = np.append(t0, leg.arrival), np.append(t1, leg.arrival + request.goal_wait)
        p0, p1 = np.vstack([p0, leg.cells[-1] * vs]), np.vstack([p1, leg.cells[-1] * vs])
    own = Segments(np.zeros(len(t0), np.int32), t0, t1, p0.astype(float), p1.astype(float))
    conflicts = ConflictIndex(hard, index.radius, index.safety_buffer, SEPARATION_TOL)
    assert len(conflicts.query(own, request.radius, exclude=-1).a) == 0


def _pocket_case(hard: bool) -> tuple[RoundtripResult, Segments]:
    # x delivers at the end of a corridor with a side pocket at (3, 1). Just after x's
    # handover, y hovers in the pocket for 300 s, within separation of the corridor voxel
    # (3, 0): x cannot fly back within the return search's 120 s of waiting. Taking off
    # later, x waits before the pocket on its way out instead, and flies back once y is gone.
    obstacles = np.ones((6, 2, 1), dtype=bool)
    obstacles[:, 0, 0] = False
    obstacles[3, 1, 0] = False
    uavs = [
        b.uav("x", hub=(0, 0, 0), delivery=(5, 0, 0), t_init=1.0, radius=0.6),
        b.uav("y", hub=(3, 1, 0), delivery=(3, 0, 0), t_init=1.0, radius=0.6, mission="outbound"),
    ]
    data = b.scenario(uavs, shape=(6, 2, 1), obstacles={"voxels": np.argwhere(obstacles).tolist()})
    s = parse_scenario(data)
    pocket = np.array([[3.0, 1.0, 0.0]])
    hover = Segments(np.array([1], np.int32), np.array([7.0]), np.array([307.0]), pocket, pocket)
    index = TrafficIndex(s.fleet.radius, s.safety_buffer)
    index.insert(1, hover, hard=hard)
    return plan_roundtrip(s, search_space(s), 0, NONE, plan_leg_kernel, index), hover


def test_a_return_blocked_by_a_hard_row_is_flown_after_a_later_take_off() -> None:
    soft, _ = _pocket_case(hard=False)
    assert soft.path is not None and soft.return_conflicts >= 1  # soft: back through y
    result, hover = _pocket_case(hard=True)
    path = result.path
    assert path is not None and result.conflicts == 0
    assert float(path.times[0]) >= 1.0 + 2 * 120.0  # two later take-offs tried
    moving = np.flatnonzero(path.times[1:] > path.times[:-1])
    own = Segments(
        np.zeros(len(moving), np.int32),
        path.times[:-1][moving],
        path.times[1:][moving],
        path.cells[:-1][moving].astype(float),
        path.cells[1:][moving].astype(float),
    )
    clash = ConflictIndex(hover, np.array([0.6, 0.6]), 0.0, SEPARATION_TOL)
    assert len(clash.query(own, 0.6, exclude=0).a) == 0
