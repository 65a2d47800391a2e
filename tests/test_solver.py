"""DTAPP-IICR and PP end to end on small scenarios; every plan checked by the validator."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from dtapp import parse_scenario, validate
from dtapp.config import PlanConfig
from dtapp.model import Scenario, Solution, UavPath
from dtapp.solve import roundtrip
from dtapp.solve.planning import plan
from dtapp.solve.priority import priority_order
from tests import builders as b

REF = PlanConfig(planner="sfipp-st-reference", max_traffic_wait=40.0, time_limit=20.0)


def solve(s: Scenario, **changes: Any) -> Solution:
    solution = plan(s, dataclasses.replace(REF, **changes))
    report = validate(s, solution)
    assert report.valid, report.violations
    return solution


def pair(a: dict[str, Any], c: dict[str, Any], **top: Any) -> Scenario:
    return parse_scenario(b.scenario([a, c], shape=(12, 12, 3), **top))


@pytest.mark.parametrize(
    "uavs",
    [
        # head-on, different sizes and speeds
        (dict(hub=(0, 5, 1), delivery=(11, 5, 1), speed=1.0, radius=0.5),
         dict(hub=(11, 5, 1), delivery=(0, 5, 1), speed=2.0, radius=1.2)),
        # pursuit: a fast UAV behind a slow one on the same line
        (dict(hub=(3, 5, 1), delivery=(11, 5, 1), speed=0.8, radius=0.7),
         dict(hub=(0, 5, 1), delivery=(10, 5, 1), speed=2.5, radius=0.6)),
        # crossing at the same time
        (dict(hub=(0, 6, 1), delivery=(11, 6, 1), speed=1.5, radius=0.9),
         dict(hub=(6, 0, 1), delivery=(6, 11, 1), speed=1.5, radius=1.1)),
    ],
)  # fmt: skip
def test_pairs_of_different_sizes_and_speeds(uavs: tuple[dict[str, Any], dict[str, Any]]) -> None:
    a = b.uav("a", t_init=1.0, wait=2.0, **uavs[0])
    c = b.uav("c", t_init=1.0, wait=2.0, **uavs[1])
    solution = solve(pair(a, c, safety_buffer=0.3))
    assert solution.status == "solved"


def test_shared_hub_equal_start_times_ground_delay() -> None:
    uavs = [
        b.uav(f"u{k}", hub=(1, 1, 0), delivery=(9, 2 + k, 2), t_init=5.0, radius=0.5, wait=2.0)
        for k in range(5)
    ]
    s = parse_scenario(b.scenario(uavs, shape=(12, 10, 4), safety_buffer=0.4))
    solution = solve(s)
    assert solution.status == "solved"
    assert solution.stats["takeoff_delay"]["max"] > 0.0


def test_nfz_over_the_only_corridor_opens_mid_mission() -> None:
    obstacles = np.zeros((12, 7, 2), dtype=bool)
    obstacles[6, :, :] = True
    obstacles[6, 3, :] = False  # the only door
    data = b.scenario(
        [b.uav("u", hub=(1, 3, 0), delivery=(10, 3, 0), t_init=1.0, wait=1.0)],
        shape=(12, 7, 2),
        obstacles={"voxels": np.argwhere(obstacles).tolist()},
        no_fly_zones=[
            {"id": "door", "voxels": [[6, 3, 0], [6, 3, 1]], "t_start": 0.0, "t_end": 20.0}
        ],
    )
    solution = solve(parse_scenario(data))
    assert solution.status == "solved"
    assert solution.paths[0].times[-1] > 20.0


def corridor_pair() -> Scenario:
    """A one-voxel corridor with one passing bay, used both ways by two UAVs whose deadlines
    leave no time to go round: PP plans u0 first (straight), then u1 has no conflict-free
    path by its deadline; a repair replans u0 against u1, and u0 waits in the bay (arriving
    at about 13.4 s)."""
    obstacles = np.ones((10, 3, 1), dtype=bool)
    obstacles[:, 1, 0] = False
    obstacles[4, 0, 0] = False  # a passing bay
    u0 = b.uav(
        "u0",
        hub=(0, 1, 0),
        delivery=(9, 1, 0),
        t_init=1.0,
        radius=0.4,
        mission="outbound",
        deadline=14.5,
    )
    u1 = b.uav(
        "u1",
        hub=(9, 1, 0),
        delivery=(0, 1, 0),
        t_init=1.5,
        radius=0.4,
        mission="outbound",
        deadline=14.5,
    )
    data = b.scenario(
        [u0, u1], shape=(10, 3, 1), obstacles={"voxels": np.argwhere(obstacles).tolist()}
    )
    return parse_scenario(data)


def test_pp_misses_deadlines_that_iicr_meets() -> None:
    s = corridor_pair()
    pp = solve(s, solver="pp")
    assert pp.status == "partial" and len(pp.rejected) == 1
    iicr = solve(s)
    assert iicr.status == "solved"


def test_a_uav_that_cannot_be_served_is_rejected_with_its_reason() -> None:
    good = b.uav("good", hub=(1, 1, 0), delivery=(5, 1, 0))
    late = b.uav("late", hub=(1, 3, 0), delivery=(9, 3, 0), deadline=3.0)  # needs 8 s
    s = parse_scenario(b.scenario([good, late], shape=(10, 5, 2)))
    solution = solve(s)
    assert solution.status == "partial"
    assert solution.rejected == ("late",)
    assert "deadline" in solution.reasons["late"]


def test_rejected_repairs_roll_back_and_the_best_plan_is_kept() -> None:
    # u1 hovers over u2's delivery for a long time and cannot do otherwise (its own mission),
    # u2's deadline forbids waiting: the conflict cannot be repaired; every repair attempt
    # is rolled back and the returned plan is the best found, with its conflict count (the
    # pair is a handover clash, planned anyway here: see test_handover_clashes.py)
    u1 = b.uav(
        "u1", hub=(5, 5, 0), delivery=(5, 5, 1), t_init=1.0, radius=1.0, wait=300.0, deadline=3.0
    )
    u2 = b.uav(
        "u2", hub=(0, 5, 1), delivery=(5, 5, 2), t_init=2.0, radius=1.0, wait=1.0, deadline=30.0
    )
    s = parse_scenario(b.scenario([u1, u2], shape=(11, 11, 4)))
    solution = plan(s, dataclasses.replace(REF, max_iterations=4, handover_clashes="plan"))
    report = validate(s, solution)
    assert report.rules_broken() == {"separation"}
    assert solution.status == "failed" and solution.stats["conflicts"] == 1
    assert solution.stats["iterations"] == 4
    assert solution.stats["conflicts_history"] == [1, 1, 1, 1]


def two_hub_fleet(seed: int, count: int) -> Scenario:
    """UAVs alternating between two hubs, seeded deliveries and speeds, close start times."""
    rng = np.random.default_rng(seed)
    uavs = [
        b.uav(f"u{k}", hub=(1, 1, 0) if k % 2 else (10, 10, 0),
              delivery=(int(rng.integers(2, 10)), int(rng.integers(2, 10)),
                        int(rng.integers(0, 3))),
              t_init=float(1 + k % 3), speed=float(rng.uniform(1, 2)), radius=0.5, wait=1.0)
        for k in range(count)
    ]  # fmt: skip
    return parse_scenario(b.scenario(uavs, shape=(12, 12, 3), safety_buffer=0.3))


def test_determinism() -> None:
    s = two_hub_fleet(seed=3, count=8)
    config = dataclasses.replace(REF, seed=5, max_iterations=5)
    one, two = plan(s, config), plan(s, config)
    assert one.status == two.status
    assert len(one.paths) == len(two.paths)
    for p, q in zip(one.paths, two.paths, strict=True):
        assert (
            p.uav == q.uav and np.array_equal(p.cells, q.cells) and np.array_equal(p.times, q.times)
        )
    timing = {"runtime_s", "compile_s", "solved_s"}
    assert {k: v for k, v in one.stats.items() if k not in timing} == {
        k: v for k, v in two.stats.items() if k not in timing
    }


def test_equal_start_times_are_shuffled_by_the_seed() -> None:
    uavs = [b.uav(f"u{k}", hub=(1, 1, 0), delivery=(5, k % 5, 1), t_init=1.0) for k in range(6)]
    s = parse_scenario(b.scenario(uavs, shape=(8, 8, 2)))
    orders = {tuple(priority_order(s, seed)) for seed in range(6)}
    assert len(orders) > 1
    assert priority_order(s, 4) == priority_order(s, 4)


def test_priority_by_deadline_or_start_time_and_auto_by_hub_sharing() -> None:
    uavs = [
        b.uav("none", t_init=0.5),
        b.uav("late", t_init=5.0, deadline=30.0),
        b.uav("early", t_init=3.0, deadline=30.0),
        b.uav("tight", t_init=9.0, deadline=20.0),
    ]
    s = parse_scenario(b.scenario(uavs))
    ids = s.fleet.ids
    assert [ids[r] for r in priority_order(s, 0)] == ["tight", "early", "late", "none"]
    assert [ids[r] for r in priority_order(s, 0, "t-init")] == ["none", "early", "late", "tight"]
    assert priority_order(s, 0, "deadline") == priority_order(s, 0)  # auto: 4 UAVs, 1 hub
    depot = parse_scenario(b.scenario(uavs + [b.uav(f"x{k}", t_init=2.0) for k in range(6)]))
    assert priority_order(depot, 0) == priority_order(depot, 0, "t-init")  # 10 on one hub


def handover_neighbours() -> Scenario:
    """Two deliveries 1 m apart (conflict distance 1.3 m), reached at about the same time:
    ``slow`` (t_init 1) could wait 30 s, ``tight`` (t_init 2) has no second to spare."""
    slow = b.uav("slow", hub=(0, 2, 0), delivery=(6, 2, 0), t_init=1.0, wait=5.0, deadline=40.0)
    tight = b.uav("tight", hub=(11, 2, 0), delivery=(7, 2, 0), t_init=2.0, wait=5.0, deadline=6.2)
    return parse_scenario(b.scenario([slow, tight], shape=(12, 5, 1), safety_buffer=0.3))


@pytest.mark.parametrize("planner", ["sfipp-st", "sfipp-st-reference"])
def test_deadline_order_lets_the_tight_uav_go_first(planner: str) -> None:
    s = handover_neighbours()
    by_start = plan(
        s, dataclasses.replace(REF, planner=planner, priority="t-init", max_iterations=0)
    )
    assert validate(s, by_start).rules_broken() == {"separation"}
    assert by_start.status == "failed" and by_start.stats["conflicts"] == 1
    solution = solve(s, planner=planner, max_iterations=0)
    assert solution.status == "solved" and solution.stats["iterations"] == 0
    at_delivery = {}
    for p in solution.paths:
        row = s.fleet.ids.index(p.uav)
        here = np.flatnonzero((p.cells == s.fleet.delivery[row]).all(axis=1))
        at_delivery[p.uav] = (float(p.times[here[0]]), float(p.times[here[-1]]))
    # tight flies straight in (4 s); slow waits until tight's handover is over
    assert at_delivery["tight"][0] == pytest.approx(6.0)
    assert at_delivery["slow"][0] > at_delivery["tight"][1]


def test_time_limit_bounds_the_initial_plan_too() -> None:
    s = parse_scenario(b.scenario([b.uav("a"), b.uav("c", hub=(1, 3, 0), delivery=(5, 3, 0))]))
    solution = plan(s, dataclasses.replace(REF, time_limit=1e-9))
    assert solution.status == "partial" and solution.paths == ()
    assert set(solution.reasons.values()) == {"not planned within the time limit"}
    assert validate(s, solution).valid


def test_capped_leg_searches_retried_give_the_same_plan(monkeypatch: pytest.MonkeyPatch) -> None:
    # with a tiny first cap every leg search stops and is retried with 4x the cap: the plan
    # is the one a single uncapped search gives
    from dtapp.solve import run

    s = two_hub_fleet(seed=4, count=6)
    config = PlanConfig(seed=2, max_iterations=3)
    whole = plan(s, config)
    monkeypatch.setattr(run, "FIRST_EXPANSION_CAP", 2)
    capped = plan(s, config)
    assert capped.status == whole.status and validate(s, capped).valid == validate(s, whole).valid
    for p, q in zip(whole.paths, capped.paths, strict=True):
        assert np.array_equal(p.cells, q.cells) and np.array_equal(p.times, q.times)
    assert capped.stats["expansions"] > whole.stats["expansions"]  # the retries were made


def test_a_capped_repair_search_keeps_the_old_path() -> None:
    # with a cap of one expansion no repair search can finish: every replanned UAV keeps its
    # path, so the repair changes nothing; with a generous cap the repair succeeds
    s = corridor_pair()
    initial = plan(s, dataclasses.replace(REF, max_iterations=0))
    assert initial.stats["conflicts"] == 1
    stuck = plan(s, dataclasses.replace(REF, max_iterations=3, repair_expansions=1))
    assert [p.times.tolist() for p in stuck.paths] == [p.times.tolist() for p in initial.paths]
    assert stuck.stats["conflicts_history"] == [1, 1, 1]
    assert stuck.rejected == ()
    assert solve(s, repair_expansions=10**6).status == "solved"


def window_scenario() -> Scenario:
    # "b" hands over for 15 s next to u's delivery, from 5 s: u's earliest arrival (8 s) is
    # blocked until b has left and flown clear
    blocker = b.uav("b", hub=(12, 4, 1), delivery=(8, 4, 1), t_init=1.0, wait=15.0, radius=0.5)
    u = b.uav("u", hub=(1, 4, 1), delivery=(7, 4, 1), t_init=2.0, wait=2.0, radius=0.5)
    return parse_scenario(b.scenario([blocker, u], shape=(14, 9, 3), safety_buffer=0.5))


@pytest.mark.parametrize("planner", ["sfipp-st", "sfipp-st-reference"])
def test_a_busy_delivery_delays_the_takeoff_to_its_clear_window(
    planner: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    s = window_scenario()
    kept: list[float] = []
    try_window = roundtrip.window_takeoff

    def spy(*args: Any) -> Any:
        leg, spent = try_window(*args)
        if leg is not None:
            kept.append(float(leg.times[0]))
        return leg, spent

    monkeypatch.setattr(roundtrip, "window_takeoff", spy)
    window = solve(s, planner=planner, max_iterations=0)
    assert len(kept) == 1 and kept[0] - 2.0 > 10.0  # u's try, taken off late, was kept
    full = solve(s, planner=planner, max_iterations=0, window_takeoff=False)
    assert window.status == full.status == "solved"
    u_window, u_full = window.paths[1], full.paths[1]
    assert u_window.uav == "u"

    def arrival(p: UavPath) -> float:
        return float(p.times[p.cells.tolist().index([7, 4, 1])])

    # the same (earliest conflict-free) arrival, reached by waiting on the ground
    assert abs(arrival(u_window) - arrival(u_full)) < 1e-6
    assert arrival(u_window) > 20.0
    assert u_window.times[0] == kept[0]


def parked_at_the_hub() -> Scenario:
    """``p`` hands over for 30 s next to ``u``'s hub (from 7.5 s); ``u`` (t_init 10) can only
    take off once ``p`` has left, further off than its traffic-wait horizon (5 s) reaches."""
    p = b.uav("p", hub=(9, 1, 0), delivery=(2, 1, 0), t_init=0.5, wait=30.0)
    u = b.uav("u", hub=(1, 1, 0), delivery=(1, 8, 0), t_init=10.0, wait=1.0)
    return parse_scenario(b.scenario([p, u], shape=(10, 10, 1), safety_buffer=0.3))


@pytest.mark.parametrize("planner", ["sfipp-st", "sfipp-st-reference"])
def test_a_takeoff_into_traffic_waits_for_the_hubs_clear_window(planner: str) -> None:
    s = parked_at_the_hub()
    short = dict(planner=planner, max_iterations=0, max_traffic_wait=5.0)
    without = plan(s, dataclasses.replace(REF, **short, window_takeoff=False))
    assert without.status == "failed" and without.stats["conflicts"] == 1
    assert validate(s, without).rules_broken() == {"separation"}
    solution = solve(s, **short)
    assert solution.status == "solved"
    parked, waiting = solution.paths
    leaves = float(parked.times[parked.cells.tolist().index([2, 1, 0]) + 1])  # 37.5 s
    # p flies off at 1 m/s: 0.3 s later it is 1.3 m (r_p + r_u + buffer) from u's hub
    assert waiting.uav == "u" and waiting.times[0] == pytest.approx(leaves + 0.3, abs=1e-5)
    assert solution.stats["takeoff_delay"]["max"] > 25.0


def leave_away_from_the_neighbour() -> Scenario:
    """``A`` (deadline 6 s) must hand over first, from about 5 s to 11 s at (6, 2); ``B``'s
    delivery is 1 m east of it (separation 2.5 m) and its deadline of 13 s leaves room
    only if ``B`` comes in from the east as ``A`` leaves west. ``A``'s hub lies north-east:
    every shortest return starts towards ``B``, so ``A`` must take a longer one, which it
    does only if its return is planned after ``B``."""
    a = b.uav("A", hub=(11, 8, 0), delivery=(6, 2, 0), speed=2.0, radius=1.0, wait=6.0)
    a["deadline"] = 6.0
    c = b.uav("B", hub=(13, 2, 0), delivery=(7, 2, 0), radius=1.0, wait=2.0, deadline=13.0)
    return parse_scenario(b.scenario([a, c], shape=(14, 10, 1), safety_buffer=0.5))


@pytest.mark.parametrize("planner", ["sfipp-st", "sfipp-st-reference"])
def test_neighbouring_handovers_are_planned_between_the_first_ones_legs(planner: str) -> None:
    s = leave_away_from_the_neighbour()
    config = PlanConfig(planner=planner, max_iterations=12, time_limit=60.0)
    apart = plan(s, dataclasses.replace(config, interleave_handovers=False))
    assert apart.status == "failed" and apart.stats["conflicts"] == 1
    together = plan(s, config)
    assert together.status == "solved", together.stats["conflicts_history"]
    assert validate(s, together).valid
    first = together.paths[0]
    leaves = int(np.flatnonzero(np.all(first.cells == [6, 2, 0], axis=1))[-1])
    assert first.cells[leaves + 1][0] < 6  # away from B, not towards its own hub
