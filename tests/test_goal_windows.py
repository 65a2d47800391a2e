"""The goal's blocked arrival times: exact against sampled distances, merged, and used."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from dtapp.kernels.conflicts import Segments
from dtapp.kernels.occupancy import PLAN_MARGIN, SoftObstacles
from dtapp.kernels.traffic import TrafficIndex
from dtapp.search.goal_windows import (
    _approach_end,
    approach_distance,
    blocked_arrivals,
    first_clear,
    goal_blocks,
    merge_open,
)
from dtapp.search.legs import LegRequest


def segments_of(rows: list[tuple[int, float, float, list[float], list[float]]]) -> Segments:
    return Segments(
        uav=np.array([r[0] for r in rows], np.int32),
        t0=np.array([r[1] for r in rows]),
        t1=np.array([r[2] for r in rows]),
        p0=np.array([r[3] for r in rows], np.float64),
        p1=np.array([r[4] for r in rows], np.float64),
    )


def test_a_hover_and_a_fly_by_block_what_they_should() -> None:
    radius = np.array([0.5, 1.0, 1.0])
    point = np.array([10.0, 10.0, 2.0])
    segments = segments_of(
        [
            (1, 5.0, 9.0, [10.0, 10.0, 2.0], [10.0, 10.0, 2.0]),  # hovers on the goal
            (2, 20.0, 30.0, [0.0, 10.0, 2.0], [20.0, 10.0, 2.0]),  # flies through at 2 m/s
            (0, 0.0, 100.0, [10.0, 10.0, 2.0], [10.0, 10.0, 2.0]),  # the UAV itself
            (1, 40.0, 50.0, [0.0, 0.0, 2.0], [0.0, 1.0, 2.0]),  # far away
        ]
    )
    blocks = blocked_arrivals(segments, radius, 0.5, 0.5, 0, point, wait=3.0)
    rho = 0.5 + 1.0 + 0.5 + PLAN_MARGIN
    # the hover blocks (5 - 3, 9); the fly-by is within rho on (25 - rho / 2, 25 + rho / 2)
    np.testing.assert_allclose(blocks[0], [2.0, 9.0], atol=1e-8)
    np.testing.assert_allclose(blocks[1], [25 - rho / 2 - 3.0, 25 + rho / 2], atol=1e-8)
    assert len(blocks) == 2
    assert first_clear(blocks, 1.0) == 1.0
    assert first_clear(blocks, 4.0) == blocks[0, 1]
    assert first_clear(blocks, 9.5) == 9.5
    assert first_clear(blocks, 25.0) == blocks[1, 1]
    # no hover: only the instants inside the balls
    bare = blocked_arrivals(segments, radius, 0.5, 0.5, 0, point, wait=0.0)
    np.testing.assert_allclose(bare[:, 0], [5.0, 25 - rho / 2], atol=1e-8)


def random_traffic(
    seed: int, count: int, box: tuple[float, float]
) -> tuple[np.ndarray, list[tuple[int, float, float, np.ndarray, np.ndarray]]]:
    """Radii of 8 UAVs and ``count`` seeded segments ``(uav 1..7, t0, t1, p0, p1)`` starting
    in the cube ``box``; every fourth one hovers."""
    rng = np.random.default_rng(seed)
    radius = rng.uniform(0.3, 1.5, 8)
    rows = []
    for k in range(count):
        t0 = float(rng.uniform(0, 50))
        p0 = rng.uniform(box[0], box[1], 3)
        p1 = p0 + rng.uniform(-4, 4, 3) * (k % 4 != 0)
        rows.append((int(rng.integers(1, 8)), t0, t0 + float(rng.uniform(0.5, 6)), p0, p1))
    return radius, rows


def test_blocked_times_match_sampled_distances() -> None:
    radius, rows = random_traffic(seed=4, count=60, box=(0.0, 12.0))
    segments = segments_of(rows)  # type: ignore[arg-type]
    point, mine, buffer, wait = np.array([6.0, 6.0, 6.0]), 0.7, 0.5, 2.0
    blocks = blocked_arrivals(segments, radius, buffer, mine, 0, point, wait)
    assert len(blocks) > 0

    def meets(t: float) -> bool:
        hover = np.linspace(t, t + wait, 201)
        for uav, a, b, p0, p1 in rows:
            inside = hover[(hover > a) & (hover < b)]
            at = p0 + (p1 - p0) * ((inside - a) / (b - a))[:, None]
            rho = mine + radius[uav] + buffer + PLAN_MARGIN
            if np.any(np.linalg.norm(at - point, axis=1) < rho - 1e-6):
                return True
        return False

    clear_seen = blocked_seen = 0
    for t in np.linspace(-5, 60, 1500):
        blocked = bool(np.any((blocks[:, 0] < t) & (t < blocks[:, 1])))
        if not blocked:
            assert not meets(float(t)), t  # never blocks less than the truth
            clear_seen += 1
        elif meets(float(t)):
            blocked_seen += 1
    assert clear_seen > 50 and blocked_seen > 50


def test_merge_keeps_touching_intervals_apart() -> None:
    merged = merge_open(np.array([3.0, 1.0, 2.0, 5.0]), np.array([4.0, 2.0, 3.5, 6.0]))
    np.testing.assert_array_equal(merged, [[1.0, 2.0], [2.0, 4.0], [5.0, 6.0]])
    assert merge_open(np.zeros(0), np.zeros(0)).shape == (0, 2)
    # the shared end instant 2.0 is free
    assert first_clear(merged, 2.0) == 2.0
    assert first_clear(merged, 1.5) == 2.0


def test_the_approach_extends_a_hover_block_by_the_time_to_fly_clear() -> None:
    radius = np.array([0.5, 1.0])
    point = np.array([10.0, 10.0, 2.0])
    # UAV 1 hovers 1 m from the goal on [5, 9]: an arrival before 9 + (rho - 1) / speed
    # would have been within rho of it on the way in
    segments = segments_of([(1, 5.0, 9.0, [11.0, 10.0, 2.0], [11.0, 10.0, 2.0])])
    rho = 0.5 + 1.0 + 0.5 + PLAN_MARGIN
    far = blocked_arrivals(segments, radius, 0.5, 0.5, 0, point, 3.0, speed=2.0, approach=50.0)
    np.testing.assert_allclose(far, [[2.0, 9.0 + (rho - 1.0) / 2.0]], atol=1e-8)
    # a start 0.5 m away: the UAV may still be on the ground until 0.25 s before arriving
    near = blocked_arrivals(segments, radius, 0.5, 0.5, 0, point, 3.0, speed=2.0, approach=0.5)
    np.testing.assert_allclose(near, [[2.0, 9.25]], atol=1e-8)


def test_approach_blocks_are_certain_conflicts_and_contain_the_hover_blocks() -> None:
    radius, rows = random_traffic(seed=5, count=50, box=(2.0, 10.0))
    segments = segments_of(rows)  # type: ignore[arg-type]
    point, mine, buffer, wait, speed, approach = np.array([6.0, 6.0, 6.0]), 0.7, 0.5, 2.0, 1.5, 2.5
    hover = blocked_arrivals(segments, radius, buffer, mine, 0, point, wait)
    cone = blocked_arrivals(segments, radius, buffer, mine, 0, point, wait, speed, approach)
    for lo, hi in hover:
        assert np.any((cone[:, 0] <= lo) & (hi <= cone[:, 1]))
    assert (cone[:, 1] - cone[:, 0]).sum() > (hover[:, 1] - hover[:, 0]).sum() + 0.1

    def certain(t: float) -> bool:
        # hovering at the goal on [t, t + wait], or on the way in: at tau the UAV is within
        # speed (t - tau) < approach of the goal
        before = np.linspace(t - approach / speed, t, 4001)[1:]
        after = np.linspace(t, t + wait, 2001)
        for uav, a, b, p0, p1 in rows:
            rho = mine + radius[uav] + buffer + PLAN_MARGIN
            for taus, slack in ((after, 0.0), (before, speed)):
                inside = taus[(taus > a) & (taus < b)]
                at = p0 + (p1 - p0) * ((inside - a) / (b - a))[:, None]
                d = np.linalg.norm(at - point, axis=1) + slack * (t - inside)
                if np.any(d < rho):
                    return True
        return False

    checked = 0
    for lo, hi in cone:
        for t in np.linspace(lo, hi, 40)[1:-1]:
            if min(t - lo, hi - t) > 0.01:
                assert certain(float(t)), t
                checked += 1
    assert checked > 50


def test_the_approach_end_is_the_exact_maximum_over_the_span() -> None:
    radius, rows = random_traffic(seed=7, count=80, box=(3.0, 9.0))
    segments = segments_of(rows)  # type: ignore[arg-type]
    point, mine, buffer = np.array([6.0, 6.0, 6.0]), 0.7, 0.5
    rho = mine + radius[segments.uav] + buffer
    span = segments.t1 - segments.t0
    u = (segments.p1 - segments.p0) / span[:, None]
    d0 = segments.p0 - point
    lo, hi = segments.t0.copy(), segments.t1.copy()  # any sub-span of the segment will do
    tried = 0
    for speed, approach in [(1.5, 2.5), (0.4, 10.0), (6.0, 0.3)]:
        ends = _approach_end(lo, hi, segments.t0, d0, u, rho, speed, approach)
        for k in range(len(lo)):
            tau = np.linspace(lo[k], hi[k], 20001)
            d = np.linalg.norm(d0[k] + u[k] * (tau - segments.t0[k])[:, None], axis=1)
            sampled = tau + np.clip(np.minimum(approach, rho[k] - d), 0.0, None) / speed
            step = (hi[k] - lo[k]) / 20000 * (1.0 + np.linalg.norm(u[k]) / speed)
            assert sampled.max() - 1e-9 <= ends[k] <= max(sampled.max(), hi[k]) + step + 1e-9
            tried += bool(sampled.max() > hi[k] + 1e-6)
    assert tried > 20  # the approach does extend many blocks


def test_blocks_from_the_index_read_only_what_can_still_block_and_agree_after_departure() -> None:
    # goal_blocks over a TrafficIndex reads the segments that end after the departure (less
    # a margin); from the earliest arrival on, its first clear instants are those of every
    # segment's blocks (the SoftObstacles store, read whole)
    radius, rows = random_traffic(seed=9, count=120, box=(0.0, 12.0))
    store = SoftObstacles(radius, 0.5)
    index = TrafficIndex(radius, 0.5)
    for uav in range(1, 8):
        mine = [r for r in rows if r[0] == uav]
        store.insert(uav, segments_of(mine))  # type: ignore[arg-type]
        index.insert(uav, segments_of(mine))  # type: ignore[arg-type]
    fewer = 0
    for depart in (0.0, 12.0, 25.0, 38.0):
        request = LegRequest(
            start=(0, 0, 3), goal=(3, 3, 3), depart=depart, speed=2.0, exempt=(), goal_wait=2.0,
            radius=0.7,
        )  # fmt: skip
        whole = goal_blocks(store, 2.0, request, 0)
        read = goal_blocks(index, 2.0, request, 0)
        fewer += int(len(read) < len(whole))
        earliest = depart + approach_distance(request, 2.0) / request.speed
        for t in np.linspace(earliest, 80.0, 800):
            assert first_clear(read, float(t)) == first_clear(whole, float(t)), (depart, t)
    assert fewer > 0  # the departure did leave traffic out


def test_blocks_up_to_the_latest_arrival_agree_and_later_ones_are_left_out() -> None:
    # with a deadline (or an endurance limit), goal_blocks reads only the segments that
    # begin before it plus the handover: every first clear instant up to it is the same as
    # with all the traffic, one past it stays past it, and later blocks are gone
    radius, rows = random_traffic(seed=9, count=90, box=(3.0, 9.0))
    index = TrafficIndex(radius, 0.5)
    store = SoftObstacles(radius, 0.5)
    for uav in range(1, 8):
        mine = segments_of([r for r in rows if r[0] == uav])  # type: ignore[arg-type]
        index.insert(uav, mine)
        store.insert(uav, mine)
    base = LegRequest(
        start=(0, 0, 3), goal=(3, 3, 3), depart=0.0, speed=2.0, exempt=(), goal_wait=2.0,
        radius=0.7,
    )  # fmt: skip
    whole = goal_blocks(index, 2.0, base, 0)
    earliest = approach_distance(base, 2.0) / base.speed
    cut = 0
    for limit in np.arange(8.0, 44.0, 0.7).tolist():
        for request in (
            replace(base, latest_arrival=limit),
            replace(base, latest_arrival_endurance=limit),
        ):
            for soft in (index, store):
                read = goal_blocks(soft, 2.0, request, 0)
                assert np.all(read[:, 0] <= limit + 2.0 + 1.0)
                cut += int(read[-1, 1] < whole[-1, 1])
                for t in np.linspace(earliest, limit, 400):
                    want = first_clear(whole, float(t))
                    got = first_clear(read, float(t))
                    assert got == want or (want > limit and got > limit), (limit, t)
    assert cut > 0  # the limits did leave traffic out
