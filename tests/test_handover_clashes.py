"""Handover clashes: pairs of UAVs proven unable to both be served, and what the solvers do."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from dtapp import parse_scenario, validate
from dtapp.kernels.distance_field import distance_field
from dtapp.model import Scenario
from dtapp.search.landmarks import hub_landmarks
from dtapp.search.planner import search_space
from dtapp.solve.handover_clashes import (
    _Flights,
    handover_clashes,
    handover_order,
    neighbouring_group,
)
from dtapp.solve.planning import plan
from dtapp.solve.priority import priority_order
from tests import builders as b
from tests.test_solver import REF, solve


def clashes(s: Scenario, landmarks: bool = False) -> list[tuple[str, str]]:
    """(kept, rejected) ids of the clashes the solvers would settle."""
    space = search_space(s)
    table = hub_landmarks(space.free, s.fleet.hub, space.corner_cutting) if landmarks else None
    found = handover_clashes(
        s, space.free, space.corner_cutting, priority_order(s, 0), landmarks=table
    )
    return [(s.fleet.ids[c.kept], s.fleet.ids[c.rejected]) for c in found]


def neighbours(j_deadline: float | None, **j_fields: Any) -> Scenario:
    """Adjacent deliveries on a line at z = 1 (gap 1 m, separation 1.5 m). ``i`` arrives at
    6 s and must (deadline 6.1 s), so ``j`` can only come after ``i`` has left: no earlier
    than 6 + 3 (handover) + 0.5 / 1 (clearing) = 9.5 s."""
    i = b.uav("i", hub=(1, 5, 1), delivery=(6, 5, 1), t_init=1.0, wait=3.0, deadline=6.1)
    fields: dict[str, Any] = dict(hub=(11, 5, 1), delivery=(7, 5, 1), t_init=1.01, wait=3.0)
    fields.update(j_fields)
    if j_deadline is not None:
        fields["deadline"] = j_deadline
    j = b.uav("j", **fields)
    return parse_scenario(b.scenario([i, j], shape=(13, 11, 3), safety_buffer=0.5))


def test_a_pair_that_cannot_both_be_served_is_found_and_the_later_one_yields() -> None:
    s = neighbours(9.4)
    assert clashes(s) == [("i", "j")]
    solution = solve(s)
    assert solution.status == "partial"
    assert solution.rejected == ("j",)
    assert "together with i" in solution.reasons["j"]
    assert [p.uav for p in solution.paths] == ["i"]


def test_planning_a_clash_anyway_leaves_the_conflict() -> None:
    s = neighbours(9.4)
    solution = plan(s, dataclasses.replace(REF, handover_clashes="plan", max_iterations=20))
    assert validate(s, solution).rules_broken() == {"separation"}
    assert solution.status == "failed" and solution.stats["conflicts"] == 1


def test_a_pair_just_inside_the_bound_is_no_clash_and_is_solved() -> None:
    s = neighbours(10.0)
    assert clashes(s) == []
    solution = solve(s, max_iterations=50)
    assert solution.status == "solved"
    arrival = {p.uav: p.times[p.cells.tolist().index(list(d))] for p, d in zip(
        solution.paths, ([6, 5, 1], [7, 5, 1]), strict=True)}  # fmt: skip
    assert arrival["j"] >= 9.5 - 1e-6  # the bound the check uses is met, not beaten


@pytest.mark.parametrize(
    "change",
    [
        dict(j_deadline=None),  # j may come as late as it likes
        dict(j_deadline=9.4, mission="outbound"),  # j is gone when it arrives
        dict(j_deadline=9.4, delivery=(8, 5, 1)),  # 2 m apart: no conflict at all
    ],
)
def test_no_clash_without_a_deadline_a_handover_or_a_conflict(change: dict[str, Any]) -> None:
    j_deadline = change.pop("j_deadline")
    s = neighbours(j_deadline, **change)
    assert clashes(s) == []


def test_a_uav_that_yields_settles_its_other_clashes() -> None:
    # B clashes with A and with C; A and C do not clash: B yields to C (the earliest
    # deadline), and A then stays
    a = b.uav("A", hub=(1, 5, 1), delivery=(6, 5, 1), t_init=1.0, wait=3.0, deadline=6.1)
    bb = b.uav("B", hub=(11, 5, 1), delivery=(7, 5, 1), t_init=1.5, wait=3.0, deadline=5.6)
    c = b.uav("C", hub=(11, 4, 1), delivery=(8, 5, 1), t_init=2.0, wait=3.0, deadline=5.5)
    data = b.scenario([a, bb, c], shape=(13, 11, 3), safety_buffer=0.5)
    s = parse_scenario(data)
    assert clashes(s) == [("C", "B")]
    assert clashes(s, landmarks=True) == [("C", "B")]
    alone = parse_scenario({**data, "uavs": [a, bb]})
    assert clashes(alone) == [("B", "A")]
    solution = solve(s)
    assert solution.status == "partial" and solution.rejected == ("B",)


def test_the_roundtrip_rule_is_applied_by_pp_too() -> None:
    solution = solve(neighbours(9.4), solver="pp")
    assert solution.status == "partial" and solution.rejected == ("j",)


@pytest.mark.parametrize("corner_cutting", [True, False])
def test_flight_queries_agree_with_the_full_distance_field(corner_cutting: bool) -> None:
    rng = np.random.default_rng(7)
    shape = (14, 12, 4)
    blocked = rng.random(shape) < 0.25
    free = np.argwhere(~blocked)
    picks = free[rng.choice(len(free), size=12, replace=False)].tolist()
    uavs = [
        b.uav(f"u{k}", hub=tuple(picks[2 * k]), delivery=tuple(picks[2 * k + 1]), deadline=99.0)
        for k in range(6)
    ]
    data = b.scenario(uavs, shape=shape, obstacles={"voxels": np.argwhere(blocked).tolist()})
    data["grid"]["corner_cutting"] = corner_cutting
    s = parse_scenario(data)
    space = search_space(s)
    flights = _Flights(s, space.free, corner_cutting, None)
    for row in range(len(s.fleet)):
        hub = tuple(int(v) for v in s.fleet.hub[row])
        field = distance_field(space.free, hub, corner_cutting).reshape(shape)  # type: ignore[arg-type]
        exact = float(field[tuple(s.fleet.delivery[row])])
        if exact < 0:
            assert not flights.within(row, 1e9)
            continue
        assert flights.within(row, exact + 1e-9)
        assert not flights.within(row, exact - 1e-6)


def three_neighbours() -> Scenario:
    """Three deliveries within 1.5 m (the separation) of each other: the three handovers (5 s
    each) must follow one another. ``Q`` (deadline 19 s) can be there at 17 s at the
    earliest, ``P`` at 11 s and ``R`` at 13 s. By deadline (``Q``, ``R`` 25 s, ``P`` 26 s),
    ``P`` would arrive at 28 s; only ``P``, ``Q``, ``R`` serves all three (``R`` at 22.5 s)."""
    p = b.uav("P", hub=(0, 5, 0), delivery=(10, 5, 0), radius=0.6, wait=5.0, deadline=26.0)
    q = b.uav("Q", hub=(11, 0, 0), delivery=(11, 5, 0), t_init=12.0, radius=0.6, wait=5.0)
    q["deadline"] = 19.0
    r = b.uav("R", hub=(20, 6, 0), delivery=(11, 6, 0), t_init=4.0, radius=0.6, wait=5.0)
    r["deadline"] = 25.0
    other = b.uav("far", hub=(0, 0, 0), delivery=(20, 0, 0), radius=0.6, wait=5.0)
    return parse_scenario(b.scenario([other, q, r, p], shape=(21, 8, 1), safety_buffer=0.3))


def test_a_group_of_neighbouring_handovers_is_ordered_by_its_slack() -> None:
    s = three_neighbours()
    far, q, r, p = range(4)
    assert sorted(neighbouring_group(s, q, range(4))) == [q, r, p]
    assert neighbouring_group(s, far, range(4)) == [far]
    assert handover_order(s, [q, r, p]) == [p, q, r]
    assert handover_order(s, [p, q]) == [q, p]  # alone, either fits as well: by deadline
    solution = plan(s, dataclasses.replace(REF, max_iterations=30))
    assert solution.status == "solved" and validate(s, solution).valid
    arrivals = [
        float(path.times[int(np.argmax(np.all(path.cells == s.fleet.delivery[row], axis=1)))])
        for row, path in zip((q, r, p), solution.paths[1:], strict=True)
    ]
    assert arrivals[2] < arrivals[0] < arrivals[1]  # P, then Q, then R
