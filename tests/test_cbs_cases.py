"""The CBS fixtures of tests/cbs_cases.py: the brute force finds each hand-derived optimum,
its plans are valid, and PP's plan is never better."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from dtapp import validate
from dtapp.config import PlanConfig
from dtapp.model import Scenario
from dtapp.solve.planning import plan
from tests.cbs_cases import (
    BUFFER,
    CASES,
    SEPARATION,
    VOXEL,
    Case,
    brute_force_optimum,
    head_on_bay,
    independent_flowtime,
    random_outbound_batch,
)

TOL = 1e-6


def formats_lower_bound(scenario: Scenario) -> float:
    """FORMATS.md's lower bound of an outbound fleet: the octile distance over the speed."""
    fleet = scenario.fleet
    d = np.sort(np.abs(fleet.delivery - fleet.hub), axis=1).astype(np.float64)
    octile = (np.sqrt(3.0) - np.sqrt(2.0)) * d[:, 0] + (np.sqrt(2.0) - 1.0) * d[:, 1] + d[:, 2]
    assert fleet.outbound.all()
    return float((octile * scenario.grid.voxel_size / fleet.speed).sum())


@pytest.mark.parametrize("build", CASES, ids=lambda build: build.__name__)
def test_cases_are_tiny_outbound_batches(build: Callable[[], Case]) -> None:
    s = build().scenario
    assert 2 <= len(s.fleet) <= 3 and s.fleet.outbound.all()
    assert 1 <= s.grid.shape[2] <= 3 and not s.grid.corner_cutting and not s.no_fly_zones
    assert s.safety_buffer == BUFFER == 0.5 and (s.fleet.radius <= 2.0).all()
    assert s.grid.voxel_size == VOXEL
    assert abs(SEPARATION - 0.9 * VOXEL) < 1e-12


@pytest.mark.parametrize("build", CASES, ids=lambda build: build.__name__)
def test_brute_force_finds_the_hand_derived_optimum(build: Callable[[], Case]) -> None:
    case = build()
    flowtime, solution = brute_force_optimum(case.scenario)
    assert flowtime == pytest.approx(case.optimum, abs=TOL)
    report = validate(case.scenario, solution)
    assert report.valid, report.violations
    assert report.flowtime == pytest.approx(flowtime, abs=1e-9)
    assert len(solution.paths) == len(case.scenario.fleet)
    assert formats_lower_bound(case.scenario) <= independent_flowtime(case.scenario) + TOL
    assert independent_flowtime(case.scenario) < case.optimum - 0.1  # the conflict is forced


@pytest.mark.parametrize("build", CASES, ids=lambda build: build.__name__)
def test_pp_is_no_better_than_the_optimum(build: Callable[[], Case]) -> None:
    case = build()
    pp = plan(case.scenario, PlanConfig(solver="pp"))
    report = validate(case.scenario, pp)
    assert report.valid, report.violations
    assert pp.status == "solved"
    assert pp.stats["flowtime"] >= case.optimum - TOL


def test_pp_misses_the_bay() -> None:
    # PP plans b first (the earlier t_init) straight through the corridor; a then waits on
    # the ground until b lands on a's hub at 9.0 (cbs_cases.head_on_bay)
    case = head_on_bay()
    pp = plan(case.scenario, PlanConfig(solver="pp"))
    assert pp.stats["flowtime"] == pytest.approx(23.5, abs=TOL)


def test_random_batches_are_reproducible() -> None:
    a, b = random_outbound_batch(5, 4), random_outbound_batch(5, 4)
    assert a.fleet.ids == b.fleet.ids
    for key in ("hub", "delivery", "t_init", "speed", "radius"):
        assert np.array_equal(getattr(a.fleet, key), getattr(b.fleet, key))
    assert np.array_equal(a.obstacle_mask, b.obstacle_mask)
    assert a.fleet.outbound.all()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_brute_force_on_random_batches(seed: int) -> None:
    scenario = random_outbound_batch(seed, 4)
    flowtime, solution = brute_force_optimum(scenario)
    report = validate(scenario, solution)
    assert report.valid, report.violations
    assert solution.status == "solved" and len(solution.paths) == 4
    assert flowtime >= formats_lower_bound(scenario) - TOL
    assert report.lower_bound == pytest.approx(formats_lower_bound(scenario), abs=1e-9)
    # the UAVs get in each other's way: the optimum is above each one's own earliest flight
    assert flowtime > independent_flowtime(scenario) + 1e-3
    # more delays, no worse; PP's own plan is one of the combinations
    no_delays, _ = brute_force_optimum(scenario, max_delay=0.0)
    assert flowtime <= no_delays + 1e-9
    pp = plan(scenario, PlanConfig(solver="pp"))
    if pp.status == "solved":
        assert pp.stats["flowtime"] >= no_delays - 1e-9
