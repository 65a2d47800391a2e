"""Hard constraints in the leg search (batch CBS's low level): the kernel agrees with the
reference bit for bit, and every returned leg keeps every constraint."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter

import numpy as np

from dtapp.search.constraints import LegConstraints, Move, Presence, broken
from dtapp.search.legs import LegResult
from dtapp.search.sfipp import plan_leg_kernel
from dtapp.search.sfipp_reference import plan_leg_reference
from tests.test_sfipp_kernel import assert_same, random_instance

Cell = tuple[int, int, int]


def biting_constraints(rng: np.random.Generator, leg: LegResult, k: int) -> LegConstraints:
    """``k`` constraints drawn on ``leg``'s own rows, so that most of them bite: presence
    round a row's time at its voxel, or a window round one of its move's departures."""
    presence: list[Presence] = []
    moves: list[Move] = []
    n = len(leg.times)
    for _ in range(k):
        r = int(rng.integers(0, n))
        c: Cell = tuple(int(v) for v in leg.cells[r])  # type: ignore[assignment]
        t = float(leg.times[r])
        width = float(rng.uniform(0.05, 4.0))
        lo = t - float(rng.uniform(0.0, width))
        if r + 1 < n and not np.array_equal(leg.cells[r], leg.cells[r + 1]) and rng.random() < 0.5:
            target: Cell = tuple(int(v) for v in leg.cells[r + 1])  # type: ignore[assignment]
            moves.append(Move(c, target, lo, lo + width))
        elif r > 0:  # never at the start voxel before the departure: keep the start legal
            presence.append(Presence(c, lo, lo + width))
    return LegConstraints(tuple(presence), tuple(moves))


def test_constrained_searches_agree_with_the_reference_and_keep_every_constraint() -> None:
    outcomes: Counter[str] = Counter()
    bitten = 0
    for seed in range(60):
        space, requests = random_instance(seed)
        rng = np.random.default_rng(1000 + seed)
        for i, (request, options) in enumerate(requests):
            free = plan_leg_reference(space, request, options)
            if not free.found or len(free.times) < 2:
                continue
            constrained = dataclasses.replace(
                request, constraints=biting_constraints(rng, free, int(rng.integers(1, 6)))
            )
            what = f"seed {seed}, request {i}: {constrained}"
            kernel = plan_leg_kernel(space, constrained, options)
            reference = plan_leg_reference(space, constrained, options)
            assert_same(kernel, reference, what)
            outcomes[kernel.status] += 1
            if kernel.found:
                assert constrained.constraints is not None
                assert broken(constrained.constraints, kernel.cells, kernel.times) == [], what
                # (the drawn pruning rules and weights are not all optimal: no order check)
                bitten += int(not np.array_equal(kernel.times, free.times))
    assert outcomes["found"] >= 100 and bitten >= 30, (outcomes, bitten)


def test_a_presence_window_is_waited_out_or_flown_round() -> None:
    space, requests = random_instance(3)
    request, options = requests[0]
    free = plan_leg_kernel(space, request, options)
    assert free.found and len(free.times) >= 3
    mid: Cell = tuple(int(v) for v in free.cells[1])  # type: ignore[assignment]
    t = float(free.times[1])
    cons = LegConstraints(presence=(Presence(mid, t - 1.0, t + 1.0),))
    leg = plan_leg_kernel(space, dataclasses.replace(request, constraints=cons), options)
    assert leg.found and broken(cons, leg.cells, leg.times) == []
    assert leg.arrival >= free.arrival
    # the window is open: being there exactly at its end is allowed
    at = [float(leg.times[k]) for k in range(len(leg.times)) if tuple(leg.cells[k]) == mid]
    assert all(x <= t - 1.0 or x >= t + 1.0 for x in at)


def test_an_airborne_start_inside_a_forbidden_window_is_unreachable() -> None:
    space, requests = random_instance(5)
    request, options = requests[0]
    airborne = dataclasses.replace(request, on_ground=False, airborne_budget=math.inf)
    cons = LegConstraints(
        presence=(Presence(airborne.start, airborne.depart - 1, airborne.depart + 1),)
    )
    for plan in (plan_leg_kernel, plan_leg_reference):
        leg = plan(space, dataclasses.replace(airborne, constraints=cons), options)
        assert leg.status == "unreachable"


def test_the_handover_hold_at_the_goal_keeps_clear_of_a_window() -> None:
    space, requests = random_instance(7)
    request, options = requests[1]
    held = dataclasses.replace(request, goal_wait=5.0)
    free = plan_leg_kernel(space, held, options)
    assert free.found
    goal_t = free.arrival
    cons = LegConstraints(presence=(Presence(held.goal, goal_t + 2.0, goal_t + 3.0),))
    leg = plan_leg_kernel(space, dataclasses.replace(held, constraints=cons), options)
    ref = plan_leg_reference(space, dataclasses.replace(held, constraints=cons), options)
    assert_same(leg, ref, "hold")
    if leg.found:
        assert broken(cons, leg.cells, leg.times, hold=5.0) == []
        assert leg.arrival >= goal_t + 3.0 or leg.arrival + 5.0 <= goal_t + 2.0


def test_no_constraints_is_the_plain_search() -> None:
    space, requests = random_instance(11)
    for request, options in requests:
        a = plan_leg_kernel(space, request, options)
        b = plan_leg_kernel(
            space, dataclasses.replace(request, constraints=LegConstraints()), options
        )
        assert_same(a, b, str(request))


def test_constrained_searches_with_traffic_agree_with_the_reference() -> None:
    from dtapp import parse_scenario
    from dtapp.kernels.occupancy import SoftObstacles
    from dtapp.plugins.pruning import directional, no_pruning
    from dtapp.search.legs import LegRequest, SearchOptions
    from dtapp.search.planner import search_space
    from dtapp.segments import path_segments
    from dtapp.solve.roundtrip import plan_roundtrip
    from tests import builders as b

    compared = changed = 0
    for seed in range(8):
        rng = np.random.default_rng(seed)
        hubs = [(1, 1, 0), (8, 8, 0), (1, 8, 0)]
        uavs = []
        for k in range(7):
            hub = hubs[k % 3]
            delivery = (int(rng.integers(0, 10)), int(rng.integers(0, 10)), int(rng.integers(0, 3)))
            if delivery == hub:
                delivery = (5, 5, 2)
            uavs.append(
                b.uav(f"u{k}", hub=hub, delivery=delivery, t_init=float(rng.uniform(1, 10)),
                      speed=float(rng.uniform(0.8, 2.5)), radius=float(rng.uniform(0.3, 0.8)),
                      wait=float(rng.uniform(0, 4)))
            )  # fmt: skip
        s = parse_scenario(b.scenario(uavs, shape=(10, 10, 3), safety_buffer=0.2))
        space = search_space(s)
        soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
        options = SearchOptions(directional() if seed % 2 else no_pruning(), max_traffic_wait=30.0)
        for row in range(len(s.fleet) - 1):
            result = plan_roundtrip(s, space, row, options, plan_leg_reference, soft)
            if result.path is not None:
                soft.insert(row, path_segments(result.path, row, s.grid.voxel_size))
        row = len(s.fleet) - 1
        f = s.fleet
        hub = tuple(int(v) for v in f.hub[row])
        delivery = tuple(int(v) for v in f.delivery[row])
        request = LegRequest(
            start=hub, goal=delivery, depart=float(f.t_init[row]), speed=float(f.speed[row]),
            exempt=(hub, delivery), on_ground=True, radius=float(f.radius[row]),
            goal_wait=float(f.wait[row]),
        )  # fmt: skip
        free = plan_leg_reference(space, request, options, soft, row)
        if not free.found or len(free.times) < 2:
            continue
        for _ in range(3):
            cons = biting_constraints(rng, free, int(rng.integers(1, 5)))
            constrained = dataclasses.replace(request, constraints=cons)
            kernel = plan_leg_kernel(space, constrained, options, soft, row)
            reference = plan_leg_reference(space, constrained, options, soft, row)
            assert_same(kernel, reference, f"seed {seed}: {cons}")
            compared += 1
            if kernel.found:
                assert broken(cons, kernel.cells, kernel.times, hold=request.goal_wait) == []
                changed += int(not np.array_equal(kernel.times, free.times))
    assert compared >= 15 and changed >= 5, (compared, changed)


def test_a_departure_past_a_constraint_is_moved_past_the_traffic_again() -> None:
    # the soft UAV sits by the middle of the move during [0, 5] and [7.5, 9]: departures
    # free of it are [4.72, 6.78] and from 8.72; a move constraint on [4, 7) leaves only the
    # second, which the search must still find (constraint, then traffic, then both settled)
    from dtapp import parse_scenario
    from dtapp.kernels.conflicts import Segments
    from dtapp.kernels.occupancy import SoftObstacles
    from dtapp.plugins.pruning import no_pruning
    from dtapp.search.legs import LegRequest, SearchOptions
    from dtapp.search.planner import search_space
    from tests import builders as b

    uavs = [b.uav(u, hub=(0, 0, 0), delivery=(1, 0, 0), speed=1.0, radius=0.1) for u in "ij"]
    s = parse_scenario(b.scenario(uavs, shape=(2, 1, 1), safety_buffer=0.1))
    space = search_space(s)
    soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
    near, far = [0.5, 0.2, 0.0], [0.5, 50.0, 0.0]
    soft.insert(
        1,
        Segments(
            uav=np.array([1, 1, 1, 1], np.int32),
            t0=np.array([0.0, 5.0, 7.5, 9.0]),
            t1=np.array([5.0, 7.5, 9.0, 20.0]),
            p0=np.array([near, far, near, far]),
            p1=np.array([near, far, near, far]),
        ),
    )
    options = SearchOptions(no_pruning(), max_traffic_wait=30.0)
    cases = [
        (LegConstraints(), 4.7, 4.8),
        (LegConstraints(moves=(Move((0, 0, 0), (1, 0, 0), 4.0, 7.0),)), 8.7, 8.8),
    ]
    for airborne in (True, False):
        if not airborne:  # on the ground, a presence window at the hub bars the take-off
            cases[1] = (LegConstraints(presence=(Presence((0, 0, 0), 4.0, 7.0),)), 8.7, 8.8)
        for cons, lo, hi in cases:
            request = LegRequest(
                start=(0, 0, 0), goal=(1, 0, 0), depart=0.0, speed=1.0,
                exempt=((0, 0, 0), (1, 0, 0)), radius=0.1, on_ground=not airborne,
                constraints=cons,
            )  # fmt: skip
            kernel = plan_leg_kernel(space, request, options, soft, 0)
            reference = plan_leg_reference(space, request, options, soft, 0)
            assert_same(kernel, reference, str(cons))
            assert kernel.found and kernel.conflicts == 0, (airborne, cons, kernel.times)
            departure = float(kernel.times[-2])
            assert lo < departure < hi, (airborne, cons, kernel.times)
