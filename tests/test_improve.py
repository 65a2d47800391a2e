"""The flowtime improvement after the first conflict-free plan (:mod:`dtapp.solve.improve`)."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from dtapp import parse_scenario, validate
from dtapp.config import PlanConfig
from dtapp.model import Scenario, Solution
from dtapp.solve.iicr import solve_iicr
from dtapp.solve.improve import IMPROVE_SIZE, IMPROVE_TRIES, delay_neighbourhood, pick_delayed
from dtapp.solve.planning import plan
from tests import builders as b

REF = PlanConfig(planner="sfipp-st-reference", max_traffic_wait=40.0, time_limit=20.0)


def transit_over_a_handover() -> Scenario:
    return parse_scenario(transit_over_a_handover_data())


def transit_over_a_handover_data() -> dict[str, Any]:
    """``transit`` (the earlier deadline, so planned first) flies straight along ``y = 3``
    and back, over ``late``'s delivery at about 7 s and 18 s; ``late`` would hand over there
    from 7 s to 17 s. Planned second, ``late`` waits until ``transit`` is back past; planned
    first, it is not delayed, and ``transit`` steps round the handover at a cost of about
    1.7 s each way (conflict distance 1.3 m)."""
    transit = b.uav(
        "transit", hub=(0, 3, 0), delivery=(11, 3, 0), t_init=1.0, wait=1.0, deadline=20.0
    )
    late = b.uav("late", hub=(6, 0, 0), delivery=(6, 3, 0), t_init=4.0, wait=10.0,
                 deadline=40.0)  # fmt: skip
    return b.scenario([transit, late], shape=(12, 7, 3), safety_buffer=0.3)


def checked(s: Scenario, **changes: Any) -> Solution:
    solution = plan(s, dataclasses.replace(REF, **changes))
    report = validate(s, solution)
    assert report.valid, report.violations
    return solution


def handover_start(s: Scenario, solution: Solution, uav: str) -> float:
    row = s.fleet.ids.index(uav)
    path = next(p for p in solution.paths if p.uav == uav)
    here = np.flatnonzero((path.cells == s.fleet.delivery[row]).all(axis=1))
    return float(path.times[here[0]])


@pytest.mark.parametrize("planner", ["sfipp-st", "sfipp-st-reference"])
def test_the_delayed_uav_goes_first_and_the_flowtime_drops(planner: str) -> None:
    s = transit_over_a_handover()
    first = checked(s, planner=planner)
    assert first.status == "solved" and first.stats["iterations"] == 0
    assert handover_start(s, first, "late") > 18.0  # after transit's way back
    assert first.stats["improve_iterations"] == 0 and first.stats["flowtime_history"] == []
    assert 0 < first.stats["solved_s"] <= first.stats["runtime_s"]

    improved = checked(s, planner=planner, improve=10.0)
    stats = improved.stats
    assert improved.status == "solved" and stats["conflicts"] == 0
    assert stats["flowtime_solved"] == pytest.approx(first.stats["flowtime"])
    assert stats["improvements"] >= 1 and stats["improve_iterations"] >= stats["improvements"]
    assert stats["flowtime"] < first.stats["flowtime"] - 5.0
    assert handover_start(s, improved, "late") == pytest.approx(7.0)  # its free flight
    flowtimes = [f for _, f in stats["flowtime_history"]]
    assert flowtimes[-1] == pytest.approx(stats["flowtime"])
    before = [stats["flowtime_solved"], *flowtimes[:-1]]
    assert all(b < a for a, b in zip(before, flowtimes, strict=True))
    # late flies as if alone; transit's tries to go straight again fail, then it is not
    # drawn any more and the phase ends before its 10 s
    assert stats["improve_iterations"] <= 1 + IMPROVE_TRIES
    assert stats["runtime_s"] < stats["solved_s"] + 10.0


def test_the_phase_is_deterministic_under_an_iteration_cap() -> None:
    from tests.test_solver import two_hub_fleet

    s = two_hub_fleet(seed=3, count=8)
    config = dataclasses.replace(REF, seed=2, improve=60.0, max_iterations=6)
    one, two = plan(s, config), plan(s, config)
    assert validate(s, one).valid
    assert one.stats["improve_iterations"] <= 6
    for p, q in zip(one.paths, two.paths, strict=True):
        assert np.array_equal(p.cells, q.cells) and np.array_equal(p.times, q.times)
    timing = {"runtime_s", "compile_s", "solved_s", "flowtime_history"}
    assert {k: v for k, v in one.stats.items() if k not in timing} == {
        k: v for k, v in two.stats.items() if k not in timing
    }
    assert [f for _, f in one.stats["flowtime_history"]] == [
        f for _, f in two.stats["flowtime_history"]
    ]


class _StopWhenImproving:
    def initial(self, planned: int, total: int) -> None:
        pass

    def iteration(self, iteration: int, conflicts: int, elapsed: float) -> None:
        pass

    def improvement(self, iteration: int, flowtime: float, elapsed: float) -> None:
        raise KeyboardInterrupt


def test_an_interrupt_while_improving_keeps_a_conflict_free_plan() -> None:
    s = transit_over_a_handover()
    solution = solve_iicr(s, dataclasses.replace(REF, improve=10.0), None, _StopWhenImproving())
    assert solution.status == "solved" and solution.stats["interrupted"]
    assert validate(s, solution).valid
    assert solution.stats["improve_iterations"] == 1


def test_pick_delayed_draws_by_excess_and_fewer_failures() -> None:
    rng = np.random.default_rng(0)
    excess = np.array([0.0, 4.0, 0.0, 1.0])
    failures = np.zeros(4, np.int64)
    draws = [pick_delayed(excess, failures, rng) for _ in range(400)]
    assert set(draws) == {1, 3}
    assert 0.7 < draws.count(1) / 400 < 0.9  # weight 4 against 1
    failures[1] = 2  # weight 4 / 9 against 1
    draws = [pick_delayed(excess, failures, rng) for _ in range(400)]
    assert 0.6 < draws.count(3) / 400 < 0.8
    failures[1] = IMPROVE_TRIES  # no longer drawn
    assert {pick_delayed(excess, failures, rng) for _ in range(50)} == {3}
    assert pick_delayed(np.zeros(4), failures, rng) is None
    assert pick_delayed(np.array([-2.0, 0.0]), np.zeros(2, np.int64), rng) is None


def test_delay_neighbourhood_is_the_uav_and_those_in_its_way() -> None:
    assert delay_neighbourhood(5, [7, 5, 2]) == [5, 7, 2]
    many = delay_neighbourhood(0, list(range(1, 100)))
    assert many == list(range(IMPROVE_SIZE))
    assert delay_neighbourhood(3, []) == [3]
