"""The validator on tiny hand-written plans: each rule valid and invalid, and its edges."""

from __future__ import annotations

import math
from typing import Any

import pytest

from dtapp import parse_scenario, parse_solution, validate
from dtapp.check import ValidationReport
from dtapp.kernels.conflicts import find_conflicts, find_conflicts_reference
from tests import builders as b

CHECKERS = {"taichi": find_conflicts, "reference": find_conflicts_reference}


@pytest.fixture(params=sorted(CHECKERS))
def checker(request: pytest.FixtureRequest) -> Any:
    return CHECKERS[request.param]


def check(
    scenario: dict[str, Any], solution: dict[str, Any], checker: Any = find_conflicts
) -> ValidationReport:
    return validate(parse_scenario(scenario), parse_solution(solution), checker)


def one_uav(**fields: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    s = b.scenario([b.uav(**fields)])
    u = s["uavs"][0]
    rows = b.roundtrip_rows(
        tuple(u["hub"]), tuple(u["delivery"]), u["t_init"], u["wait"], u["speed"]
    )
    return s, b.solution([b.path(u["id"], rows)])


def rules(report: ValidationReport) -> set[str]:
    return set(report.rules_broken())


# ----------------------------------------------------------------- a valid plan and its figures


def test_valid_roundtrip_and_its_figures() -> None:
    s, sol = one_uav()
    report = check(s, sol)
    assert report.valid, report.violations
    # out 4 s, wait 2 s, back 4 s from t_init = 1
    assert report.flowtime == pytest.approx(10.0)
    assert report.lower_bound == pytest.approx(10.0)
    assert report.flowtime_ratio == pytest.approx(1.0)
    assert report.makespan == pytest.approx(11.0)
    assert report.takeoff_delay == {"median": 0.0, "p95": 0.0, "max": 0.0}


def test_ground_delay_counts_in_flowtime_not_endurance() -> None:
    s, sol = one_uav(endurance=10.0)
    for row in sol["paths"][0]["waypoints"]:
        row[3] += 5.0
    report = check(s, sol)
    assert report.valid, report.violations
    assert report.flowtime == pytest.approx(15.0)
    assert report.takeoff_delay["max"] == pytest.approx(5.0)


# ----------------------------------------------------------------- mutation: exactly one rule each


def _shift(rows: list[list[float]], start: int, dt: float) -> None:
    for row in rows[start:]:
        row[3] += dt


MUTATIONS: dict[str, Any] = {
    "motion: wrong duration": ("motion", lambda s, rows: rows[2].__setitem__(3, rows[2][3] + 0.01)),
    "motion: jump": (
        "motion",
        lambda s, rows: rows[2].__setitem__(0, rows[2][0] + 1) or _shift(rows, 2, 0),
    ),
    "motion: outside grid": ("motion", lambda s, rows: rows[2].__setitem__(1, -1)),
    "roundtrip: early take-off": ("roundtrip", lambda s, rows: _shift(rows, 0, -0.5)),
    "roundtrip: does not return": ("roundtrip", lambda s, rows: rows.__delitem__(slice(-2, None))),
    "delivery: short wait": ("delivery", lambda s, rows: _shift(rows, 5, -0.5)),
    "delivery: deadline": ("delivery", lambda s, rows: s["uavs"][0].update(deadline=4.9)),
    "delivery: endurance": ("delivery", lambda s, rows: s["uavs"][0].update(endurance=9.9)),
    "obstacles: in a building": (
        "obstacles",
        lambda s, rows: s.update(obstacles={"voxels": [[3, 1, 0]]}),
    ),
    "nfz: through an active zone": (
        "nfz",
        lambda s, rows: s.update(
            no_fly_zones=[{"id": "z", "voxels": [[3, 1, 0]], "t_start": 0.0, "t_end": 100.0}]
        ),
    ),
    "separation: a second UAV hovers on the route": ("separation", lambda s, rows: None),
    "claims: wrong conflict count": ("claims", lambda s, rows: None),
}


@pytest.mark.parametrize("name", sorted(MUTATIONS))
def test_each_mutation_is_flagged_by_exactly_its_rule(name: str) -> None:
    rule, edit = MUTATIONS[name]
    s, sol = one_uav()
    rows = sol["paths"][0]["waypoints"]
    assert check(s, sol).valid
    edit(s, rows)
    if rule == "separation":
        # hovers 1 m above the route while u0 passes below: R = 0.5 + 1.0
        s["uavs"].append(
            b.uav("u1", hub=(3, 1, 1), delivery=(3, 1, 2), radius=1.0, mission="outbound")
        )
        sol["paths"].append(b.path("u1", [[3, 1, 1, 1.0], [3, 1, 1, 20.0], [3, 1, 2, 21.0]]))
    if rule == "claims":
        sol["stats"] = {"conflicts": 1}
    report = check(s, sol)
    assert rules(report) == {rule}, report.violations


def test_corner_rule_only_without_corner_cutting() -> None:
    s = b.scenario([b.uav(hub=(1, 1, 0), delivery=(2, 2, 0))], obstacles={"voxels": [[2, 1, 0]]})
    rows = b.roundtrip_rows((1, 1, 0), (2, 2, 0), 1.0, 2.0)
    sol = b.solution([b.path("u0", rows)])
    assert check(s, sol).valid
    s["grid"]["corner_cutting"] = False
    report = check(s, sol)
    assert rules(report) == {"obstacles"}
    assert "cuts the corner" in report.violations[0].message


# ----------------------------------------------------------------- NFZ timing (midpoint rule)

# the UAV flies [1,1,0] -> [5,1,0] at 1 m/s from t = 1: it enters [3,1,0] at t = 2.5 (the
# midpoint of the move [2,1,0] -> [3,1,0]) and leaves it at t = 3.5.


def _nfz(
    t_start: float, t_end: float, voxel: tuple[int, int, int] = (3, 1, 0)
) -> list[dict[str, Any]]:
    return [{"id": "z", "voxels": [list(voxel)], "t_start": t_start, "t_end": t_end}]


@pytest.mark.parametrize(
    ("t_start", "t_end", "valid"),
    [
        (0.0, 2.5 - 1e-3, True),  # closes just before the UAV enters
        (0.0, 2.5 + 1e-3, False),  # closes just after
        (0.0, 2.5 + 0.5e-6, True),  # overlap within the 1e-6 s tolerance
        (0.0, 2.5 + 2e-6, False),  # overlap beyond it
        (3.5 + 1e-3, 8.0, True),  # opens just after the UAV has left
        (3.5 - 1e-3, 8.0, False),  # opens just before
        (3.5 - 0.5e-6, 8.0, True),
        (2.9, 3.1, False),  # active while the UAV is inside
        (6.0, 7.5, True),  # active while the UAV waits at the delivery, elsewhere
    ],
)
def test_nfz_midpoint_rule(t_start: float, t_end: float, valid: bool) -> None:
    s, sol = one_uav()
    s["no_fly_zones"] = _nfz(t_start, t_end)
    report = check(s, sol)
    assert report.valid is valid, report.violations
    assert rules(report) <= {"nfz"}


def test_nfz_hub_and_delivery_are_exempt_for_their_own_uav_only() -> None:
    s, sol = one_uav()
    s["no_fly_zones"] = [
        {"id": "hub", "voxels": [[1, 1, 0]], "t_start": 0.0, "t_end": 100.0},
        {"id": "drop", "voxels": [[5, 1, 0]], "t_start": 0.0, "t_end": 100.0},
    ]
    assert check(s, sol).valid
    s["uavs"].append(b.uav("u1", hub=(0, 1, 0), delivery=(6, 1, 0), t_init=50.0))
    rows = b.roundtrip_rows((0, 1, 0), (6, 1, 0), 50.0, 2.0)
    sol["paths"].append(b.path("u1", rows))
    report = check(s, sol)
    assert rules(report) == {"nfz"}
    assert {v.uavs for v in report.violations} == {("u1",)}
    assert len(report.violations) == 2


def test_nfz_during_a_wait_is_a_violation() -> None:
    s, sol = one_uav(delivery=(3, 1, 0))
    rows = sol["paths"][0]["waypoints"]
    # hover at [2,1,0] for 10 s on the way out while the zone is active there
    s["uavs"][0]["delivery"] = [3, 1, 0]
    rows[:] = [
        [1, 1, 0, 1.0],
        [2, 1, 0, 2.0],
        [2, 1, 0, 12.0],
        [3, 1, 0, 13.0],
        [3, 1, 0, 15.0],
        [2, 1, 0, 16.0],
        [1, 1, 0, 17.0],
    ]
    assert check(s, sol).valid
    s["no_fly_zones"] = _nfz(5.0, 6.0, (2, 1, 0))
    assert rules(check(s, sol)) == {"nfz"}


# ----------------------------------------------------------------- separation geometry


def _outbound(
    uid: str,
    hub: tuple[int, int, int],
    delivery: tuple[int, int, int],
    t: float,
    speed: float,
    radius: float,
) -> tuple[dict[str, Any], dict[str, Any]]:
    u = b.uav(
        uid, hub=hub, delivery=delivery, t_init=t, speed=speed, radius=radius, mission="outbound"
    )
    return u, b.path(uid, b.straight_rows(hub, delivery, t, speed))


def _pair(
    a: tuple[Any, ...], c: tuple[Any, ...], buffer: float = 0.0
) -> tuple[dict[str, Any], dict[str, Any]]:
    ua, pa = _outbound("a", *a)
    uc, pc = _outbound("c", *c)
    return b.scenario([ua, uc], shape=(12, 12, 6), safety_buffer=buffer), b.solution([pa, pc])


def test_head_on_conflict_of_different_sizes(checker: Any) -> None:
    s, sol = _pair(((1, 5, 1), (9, 5, 1), 1.0, 1.0, 0.5), ((9, 5, 1), (1, 5, 1), 1.0, 2.0, 1.5))
    report = check(s, sol, checker)
    assert rules(report) == {"separation"}
    ((a, c, t),) = report.conflicting_pairs
    assert (a, c) == ("a", "c")
    # closing speed 3 m/s from 8 m apart; a violation starts at distance 2.0 - 1e-6
    assert t == pytest.approx(1.0 + (8.0 - (2.0 - 1e-6)) / 3.0, abs=1e-9)


def test_head_on_passes_with_vertical_separation(checker: Any) -> None:
    s, sol = _pair(
        ((1, 5, 1), (9, 5, 1), 1.0, 1.0, 0.5), ((9, 5, 3), (1, 5, 3), 1.0, 2.0, 0.9), buffer=0.5
    )
    assert check(s, sol, checker).valid
    s["uavs"][1]["radius"] = 1.1  # R = 2.1 > 2 m apart
    assert rules(check(s, sol, checker)) == {"separation"}


def test_pursuit_same_speed_is_safe_faster_follower_is_not(checker: Any) -> None:
    s, sol = _pair(
        ((3, 5, 1), (11, 5, 1), 1.0, 1.0, 0.5), ((1, 5, 1), (9, 5, 1), 1.0, 1.0, 1.0), buffer=0.4
    )
    assert check(s, sol, checker).valid  # 2 m apart all the way, R = 1.9
    s, sol = _pair(
        ((3, 5, 1), (11, 5, 1), 1.0, 1.0, 0.5), ((1, 5, 1), (9, 5, 1), 1.0, 2.0, 1.0), buffer=0.4
    )
    report = check(s, sol, checker)
    assert rules(report) == {"separation"}


def test_crossing_conflict_depends_on_timing(checker: Any) -> None:
    # a crosses (5,5,1) at t = 5, c at t = 5 as well: conflict; c 4 s later: clear
    s, sol = _pair(((1, 5, 1), (9, 5, 1), 1.0, 1.0, 0.6), ((5, 1, 1), (5, 9, 1), 1.0, 1.0, 0.6))
    assert rules(check(s, sol, checker)) == {"separation"}
    s, sol = _pair(((1, 5, 1), (9, 5, 1), 1.0, 1.0, 0.6), ((5, 1, 1), (5, 9, 1), 5.0, 1.0, 0.6))
    assert check(s, sol, checker).valid


@pytest.mark.parametrize(("buffer", "valid"), [(0.500001, True), (0.500003, False)])
def test_separation_exactly_at_the_tolerance(buffer: float, valid: bool, checker: Any) -> None:
    # two hovering UAVs exactly 2 m apart; R - 1e-6 == 2.0 exactly for buffer 0.500001
    ua = b.uav("a", hub=(2, 2, 1), delivery=(2, 2, 2), radius=1.0, mission="outbound")
    uc = b.uav("c", hub=(4, 2, 1), delivery=(4, 2, 2), radius=0.5, mission="outbound")
    s = b.scenario([ua, uc], safety_buffer=buffer)
    sol = b.solution(
        [
            b.path("a", [[2, 2, 1, 1.0], [2, 2, 1, 5.0], [2, 2, 2, 6.0]]),
            b.path("c", [[4, 2, 1, 1.0], [4, 2, 1, 5.0], [4, 2, 2, 6.0]]),
        ]
    )
    assert check(s, sol, checker).valid is valid


def test_shared_hub_land_and_take_off_at_the_same_instant(checker: Any) -> None:
    ua = b.uav("a", hub=(1, 1, 0), delivery=(4, 1, 0), t_init=1.0, wait=1.0)
    uc = b.uav("c", hub=(1, 1, 0), delivery=(1, 4, 0), t_init=1.0, wait=1.0)
    s = b.scenario([ua, uc])
    rows_a = b.roundtrip_rows((1, 1, 0), (4, 1, 0), 1.0, 1.0)  # lands at t = 8
    land = rows_a[-1][3]
    rows_c = b.roundtrip_rows((1, 1, 0), (1, 4, 0), land, 1.0)
    sol = b.solution([b.path("a", rows_a), b.path("c", rows_c)])
    assert check(s, sol, checker).valid
    rows_c = b.roundtrip_rows((1, 1, 0), (1, 4, 0), land - 1e-3, 1.0)
    sol = b.solution([b.path("a", rows_a), b.path("c", rows_c)])
    report = check(s, sol, checker)
    assert rules(report) == {"separation"}
    assert report.violations[0].voxel == (1, 1, 0)


# ----------------------------------------------------------------- motion and time tolerances


@pytest.mark.parametrize(
    ("error", "valid"), [(0.5e-6, True), (-0.5e-6, True), (2e-6, False), (-2e-6, False)]
)
def test_move_duration_tolerance(error: float, valid: bool) -> None:
    s, sol = one_uav()
    rows = sol["paths"][0]["waypoints"]
    _shift(rows, 1, error)
    report = check(s, sol)
    assert report.valid is valid, report.violations
    assert rules(report) <= {"motion"}


def test_duration_tolerance_scales_with_long_moves() -> None:
    s, sol = one_uav(speed=0.1)
    rows = sol["paths"][0]["waypoints"]  # 10 s moves: tolerance 1e-5 s
    _shift(rows, 1, 5e-6)
    assert check(s, sol).valid
    _shift(rows, 1, 1e-5)
    assert rules(check(s, sol)) == {"motion"}


@pytest.mark.parametrize(
    ("field", "value", "valid"),
    [
        ("t_init", 1.0 + 0.5e-6, True),
        ("t_init", 1.0 + 2e-6, False),
        ("deadline", 5.0 - 0.5e-6, True),
        ("deadline", 5.0 - 2e-6, False),
        ("endurance", 10.0 - 0.5e-6, True),
        ("endurance", 10.0 - 2e-6, False),
        ("wait", 2.0 + 0.5e-6, True),
        ("wait", 2.0 + 2e-6, False),
    ],
)
def test_time_tolerances(field: str, value: float, valid: bool) -> None:
    s, sol = one_uav()
    s["uavs"][0][field] = value
    report = check(s, sol)
    assert report.valid is valid, report.violations


def test_outbound_mission_ends_at_the_delivery_without_wait() -> None:
    s = b.scenario([b.uav(mission="outbound", wait=50.0, deadline=6.0, endurance=4.0)])
    sol = b.solution([b.path("u0", b.straight_rows((1, 1, 0), (5, 1, 0), 1.0))])
    assert check(s, sol).valid
    s["uavs"][0]["mission"] = "roundtrip"
    assert rules(check(s, sol)) == {"roundtrip", "delivery"}


def test_empty_and_single_row_paths() -> None:
    s, sol = one_uav()
    sol["paths"][0]["waypoints"] = []
    assert rules(check(s, sol)) == {"roundtrip"}
    sol["paths"][0]["waypoints"] = [[1, 1, 0, 1.0]]
    assert rules(check(s, sol)) == {"delivery"}


# ----------------------------------------------------------------- claims


def test_claims_status_rejected_and_stats() -> None:
    s, sol = one_uav()
    s["uavs"].append(b.uav("u1", hub=(1, 8, 0), delivery=(5, 8, 0)))
    assert rules(check(s, sol)) == {"claims"}  # solved, but u1 has no path
    sol["status"] = "partial"
    assert rules(check(s, sol)) == {"claims"}  # u1 missing and not rejected
    sol["rejected"] = ["u1"]
    assert rules(check(s, sol)) == {"claims"}  # no reason
    sol["reasons"] = {"u1": "no path meets its deadline"}
    assert check(s, sol).valid
    sol["stats"] = {"flowtime": 10.0, "conflicts": 0}
    assert check(s, sol).valid
    sol["stats"] = {"flowtime": 10.1}
    assert rules(check(s, sol)) == {"claims"}


def test_claims_unknown_and_duplicate_paths() -> None:
    s, sol = one_uav()
    sol["paths"].append(b.clone(sol["paths"][0]))
    report = check(s, sol)
    assert rules(report) == {"claims"} and "second path" in report.violations[0].message
    sol["paths"][1]["uav"] = "ghost"
    report = check(s, sol)
    assert rules(report) == {"claims"} and "unknown UAV" in report.violations[0].message


def test_claims_failed_status_needs_conflicts() -> None:
    s, sol = one_uav()
    sol["status"] = "failed"
    assert rules(check(s, sol)) == {"claims"}
    s2, sol2 = _pair(((1, 5, 1), (9, 5, 1), 1.0, 1.0, 0.5), ((9, 5, 1), (1, 5, 1), 1.0, 2.0, 1.5))
    sol2["status"] = "failed"
    sol2["stats"] = {"conflicts": 1}
    assert rules(check(s2, sol2)) == {"separation"}


def test_flowtime_matches_the_definition() -> None:
    s, sol = one_uav(speed=2.0, hub=(0, 0, 0), delivery=(3, 2, 1))
    report = check(s, sol)
    assert report.valid
    one_way = (math.sqrt(3) - math.sqrt(2)) * 1 + (math.sqrt(2) - 1) * 2 + 3
    assert report.lower_bound == pytest.approx(2 * one_way / 2.0 + 2.0)
    assert report.flowtime == pytest.approx(report.lower_bound)


# ----------------------------------------------------------------- review findings


def test_nfz_hover_split_into_many_rows_is_one_stay() -> None:
    s, sol = one_uav()
    rows = sol["paths"][0]["waypoints"]
    # rows[2] is [3,1,0] at t = 3; hover there 1e-4 s as 200 rows of 5e-7 s
    hover = [[3, 1, 0, 3.0 + 5e-7 * k] for k in range(1, 201)]
    rows[3:3] = hover
    _shift(rows, 3 + len(hover), 1e-4)
    assert check(s, sol).valid
    s["no_fly_zones"] = _nfz(3.0000001, 3.0000999)
    assert rules(check(s, sol)) == {"nfz"}


def test_nfz_overlap_across_arrival_and_departure_halves_adds_up() -> None:
    s, sol = one_uav()
    # [3,1,0] is occupied on [2.5, 3] (arrival half) and [3, 3.5) (departure half)
    s["no_fly_zones"] = _nfz(3.0 - 0.8e-6, 3.0 + 0.8e-6)
    assert rules(check(s, sol)) == {"nfz"}


def test_wait_may_not_go_back_in_time_at_all() -> None:
    s, sol = one_uav()
    rows = sol["paths"][0]["waypoints"]
    rows.insert(5, [5, 1, 0, rows[4][3] - 5e-7])
    assert rules(check(s, sol)) == {"motion"}


def test_failed_status_must_state_its_conflict_count() -> None:
    s2, sol2 = _pair(((1, 5, 1), (9, 5, 1), 1.0, 1.0, 0.5), ((9, 5, 1), (1, 5, 1), 1.0, 2.0, 1.5))
    sol2["status"] = "failed"
    assert rules(check(s2, sol2)) == {"separation", "claims"}


def test_huge_nfz_box_is_checked_without_listing_its_voxels() -> None:
    s, sol = one_uav()
    s["grid"]["shape"] = [500, 500, 100]
    s["no_fly_zones"] = [
        {"id": "all", "boxes": [[0, 0, 0, 500, 500, 100]], "t_start": 0.0, "t_end": 1.0}
    ]
    assert check(s, sol).valid  # closes as the UAV takes off; hub exempt anyway
    s["no_fly_zones"][0]["t_end"] = 2.0
    assert rules(check(s, sol)) == {"nfz"}
