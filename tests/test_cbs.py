"""Batch CBS and batch ECBS (the paper's Sec. 5 baselines): hand-derived optima, the brute
force, the other solvers as upper bounds, ECBS's bound, the branching's soundness and
progress, limits and infeasible batches, roundtrips, the CLI."""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
import pytest

from dtapp.check import validate
from dtapp.cli import main
from dtapp.config import PlanConfig
from dtapp.formats import load_solution
from dtapp.kernels.occupancy import PLAN_MARGIN
from dtapp.model import Scenario, Solution, UavPath
from dtapp.plugin_manager import default_parts
from dtapp.search.constraints import Move, Presence
from dtapp.solve.bookkeeping import conflict_pairs
from dtapp.solve.cbs import DEFAULT_BATCH_WINDOW, batches
from dtapp.solve.cbs_agents import Agent, LowLevel
from dtapp.solve.cbs_branching import branch, piece_at
from dtapp.solve.constraint_tree import Node, TreeStats, search_tree
from dtapp.solve.planning import plan
from dtapp.solve.run import start_run
from tests import builders as b
from tests.cbs_cases import CASES, brute_force_optimum, random_outbound_batch

ONE_BATCH = float("inf")


def solve(s: Scenario, solver: str, **options: float | int | None) -> Solution:
    config = PlanConfig(solver=solver, **options)  # type: ignore[arg-type]
    solution = plan(s, config)
    report = validate(s, solution)
    if solution.status != "failed":
        assert report.valid, report.violations[:3]
    else:  # a failed plan breaks separation only, and says how often
        assert report.rules_broken() <= {"separation"}, report.violations[:3]
    return solution


def mcs_batch(seed: int, first: int, n: int, density: float = 0.1) -> Scenario:
    """``n`` consecutive UAVs (by ``t_init``) of an outbound MCS-1000 instance."""
    gen = default_parts()["generator"].create("mcs")
    s = gen.generate(gen.config_type(agents=1000, mission="outbound", seed=seed, density=density))
    rows = np.argsort(s.fleet.t_init, kind="stable")[first : first + n]
    f = s.fleet
    columns = ("hub", "delivery", "t_init", "speed", "radius", "wait", "deadline", "endurance")
    fleet = dataclasses.replace(
        f,
        ids=tuple(f.ids[r] for r in rows),
        outbound=f.outbound[rows],
        extensions=tuple(f.extensions[r] for r in rows) if f.extensions else (),
        **{k: getattr(f, k)[rows] for k in columns},
    )
    return dataclasses.replace(s, fleet=fleet)


def independent_conflicts(s: Scenario) -> int:
    """Conflicting pairs among every UAV's earliest leg planned alone (CBS's root, before
    its tie-break)."""
    run = start_run(s, PlanConfig(solver="cbs"), default_parts())
    low = LowLevel(run)
    from dtapp.search.constraints import LegConstraints

    paths: dict[int, UavPath] = {}
    for row in range(len(s.fleet)):
        p = low.plan(Agent(row), LegConstraints())
        assert p is not None
        paths[row] = p.path
    return len(conflict_pairs(s, paths, sorted(paths)))


@pytest.mark.parametrize("build", CASES, ids=lambda c: c.__name__)
def test_hand_written_batches_reach_their_hand_derived_optimum(build) -> None:  # type: ignore[no-untyped-def]
    case = build()
    cbs = solve(case.scenario, "cbs", batch_window=ONE_BATCH, time_limit=60.0)
    assert cbs.status == "solved"
    # planned waits keep PLAN_MARGIN more separation than the infimum: < 1e-6 s per case
    assert cbs.stats["flowtime"] == pytest.approx(case.optimum, abs=1e-6)
    ecbs = solve(case.scenario, "ecbs", batch_window=ONE_BATCH, time_limit=60.0)
    assert ecbs.status == "solved"
    assert ecbs.stats["flowtime"] <= 1.2 * cbs.stats["flowtime"] + 1e-9


def test_cbs_matches_or_beats_the_brute_force_over_orders_and_delays() -> None:
    # the brute force is the best prioritised plan over every order and ground delay; CBS
    # also finds plans no priority order gives (both UAVs bending), so it is never above it,
    # and equal to it where that enumeration holds the optimum (seed 4, 66 tree nodes)
    below = 0
    for seed in (0, 2, 3, 4, 5, 6, 7):
        s = random_outbound_batch(seed, 3)
        best, _ = brute_force_optimum(s)
        cbs = solve(s, "cbs", batch_window=ONE_BATCH, time_limit=60.0)
        assert cbs.status == "solved", seed
        flowtime = cbs.stats["flowtime"]
        assert flowtime <= best + 1e-6, (seed, flowtime, best)
        assert flowtime >= cbs.stats["lower_bound"] - 1e-9
        assert flowtime >= cbs.stats["root_lower_bound"] - 3e-6  # the root: no one waits
        if seed == 4:
            assert flowtime == pytest.approx(best, abs=1e-6)
        below += int(flowtime < best - 1e-6)
    assert below >= 3  # the enumeration misses the optimum often: CBS searches wider


@pytest.mark.parametrize(("seed", "first"), [(3, 0), (3, 100), (4, 200), (2, 100)])
def test_random_batches_cbs_is_no_worse_than_pp_iicr_ecbs_and_ecbs_within_w(
    seed: int, first: int
) -> None:
    s = mcs_batch(seed, first, 12)
    cbs = solve(s, "cbs", batch_window=ONE_BATCH, time_limit=60.0)
    assert cbs.status == "solved"
    tol = 1e-6 * len(s.fleet)  # the low level's tie-break slack per UAV
    for other in ("pp", "dtapp-iicr"):
        sol = solve(s, other, time_limit=60.0)
        if sol.status == "solved":
            assert cbs.stats["flowtime"] <= sol.stats["flowtime"] + tol, other
    for weight in (1.2, 1.5):
        ecbs = solve(s, "ecbs", batch_window=ONE_BATCH, focal_weight=weight, time_limit=60.0)
        assert ecbs.status == "solved"
        assert cbs.stats["flowtime"] <= ecbs.stats["flowtime"] + tol
        assert ecbs.stats["flowtime"] <= weight * cbs.stats["flowtime"] + tol


def test_cbs_proves_a_12_uav_optimum_with_conflicts_within_two_minutes() -> None:
    s = mcs_batch(4, 200, 12)
    assert float(s.fleet.radius.max()) <= 2.0 and s.safety_buffer == 0.5
    assert independent_conflicts(s) >= 2
    started = time.perf_counter()
    cbs = solve(s, "cbs", batch_window=ONE_BATCH, time_limit=120.0)
    assert time.perf_counter() - started < 120.0
    assert cbs.status == "solved" and cbs.stats["ct_expanded"] > 0
    assert cbs.stats["batches"] == 1 and cbs.stats["batch_outcome"] == "solved"
    pp = solve(s, "pp")
    assert cbs.stats["flowtime"] <= pp.stats["flowtime"] + 1e-5


def dense_batch(n: int, span: float, seed: int) -> Scenario:
    """An outbound MCS fleet of ``n`` UAVs whose start times are squeezed into ``span``
    seconds (deadlines moved with them)."""
    gen = default_parts()["generator"].create("mcs")
    s = gen.generate(gen.config_type(agents=n, mission="outbound", seed=seed, density=0.1))
    f = s.fleet
    t0 = float(f.t_init.min())
    squeezed = 1.0 + (f.t_init - t0) * (span / (float(f.t_init.max()) - t0))
    moved = squeezed - f.t_init
    fleet = dataclasses.replace(f, t_init=squeezed, deadline=f.deadline + moved)
    return dataclasses.replace(s, fleet=fleet)


def test_ecbs_solves_a_40_uav_batch_with_a_dozen_conflicts_within_two_minutes() -> None:
    s = dense_batch(40, 30.0, 2)
    assert 10 <= independent_conflicts(s) <= 20  # 15
    started = time.perf_counter()
    ecbs = solve(s, "ecbs", focal_weight=1.5, time_limit=120.0)  # the default batch window
    assert time.perf_counter() - started < 120.0
    assert ecbs.status == "solved"
    assert ecbs.stats["batch_window"] == DEFAULT_BATCH_WINDOW
    assert ecbs.stats["flowtime"] <= 1.5 * ecbs.stats["root_lower_bound"] + 1e-5


def test_the_same_conflict_never_comes_back_on_a_branch() -> None:
    s = random_outbound_batch(1, 4)  # a hard batch: the tree grows deep before the limit
    run = start_run(s, PlanConfig(solver="cbs"), default_parts())
    low = LowLevel(run)
    agents = {r: Agent(r) for r in range(len(s.fleet))}
    seen: list[Node] = []

    def on_expand(node: Node, stats: TreeStats) -> None:
        seen.append(node)

    result = search_tree(
        s,
        agents,
        lambda agent, cons, peers: low.plan_focal(agent, cons, 1.0, peers, 1e-6),
        1.0,
        time.perf_counter() + 20.0,
        400,
        on_expand,
    )
    assert result.stats.expanded > 50
    deepest = max(len(n.branch_conflicts()) for n in seen)
    assert deepest >= 5
    for node in seen:
        # a conflict is the pair, its instant and the two pieces flown then: the same pair
        # may meet again at that instant, but never by the same two actions
        history = []
        walk: Node | None = node
        while walk is not None:
            assert walk.first is not None
            i, j, t = walk.first
            history.append((i, j, t, piece_at(walk.paths[i], t), piece_at(walk.paths[j], t)))
            walk = walk.parent
        assert len(set(history)) == len(history), history
        # every constraint added on the way down is kept by the node's own plans
        walk = node
        while walk is not None and walk.split is not None:
            row, constraint = walk.split
            plan_of = node.plans[row]
            from dtapp.search.constraints import LegConstraints, broken

            one = LegConstraints(
                (constraint,) if isinstance(constraint, Presence) else (),
                (constraint,) if isinstance(constraint, Move) else (),
            )
            assert broken(one, plan_of.leg.cells, plan_of.leg.times) == []
            walk = walk.parent


def _position(path: UavPath, t: float, vs: float) -> np.ndarray | None:
    """Where ``path`` is at ``t`` (metres), ``None`` outside ``[t_0, t_L)``."""
    times = path.times
    if t < times[0] or t >= times[-1]:
        return None
    k = int(np.searchsorted(times, t, side="right") - 1)
    a, c = float(times[k]), float(times[k + 1])
    p0, p1 = path.cells[k] * vs, path.cells[k + 1] * vs
    return np.asarray(p0 + (p1 - p0) * ((t - a) / (c - a) if c > a else 0.0))


def _shifted(path: UavPath, k: int, new_start: float) -> UavPath:
    """``path`` with row ``k`` and every later row moved so that row ``k`` is at
    ``new_start`` (the earlier rows hover at row ``k - 1`` until then)."""
    times = path.times.copy()
    times[k:] += new_start - times[k]
    return UavPath(uav=path.uav, cells=path.cells, times=times)


def test_every_pair_of_branch_constraints_is_sound() -> None:
    # sample conflicts of two short flights; for departures (or presences) that break both
    # constraints, the two UAVs must come closer than the planning threshold
    rng = np.random.default_rng(7)
    s = random_outbound_batch(2, 2)
    vs = s.grid.voxel_size
    rho = float(s.fleet.radius.sum()) + s.safety_buffer + PLAN_MARGIN
    checked = 0
    for _ in range(300):
        cells = []
        for _ in range(2):
            start = rng.integers(0, 4, 3)
            step = rng.integers(-1, 2, 3)
            if not step.any():
                step[0] = 1
            cells.append(np.array([start, start, start + step, start + 2 * step]))
        t0 = rng.uniform(0, 2, 2)
        paths = []
        for u in range(2):
            d = float(np.linalg.norm(cells[u][2] - cells[u][1])) * vs / float(s.fleet.speed[u])
            hover = float(rng.choice([0.0, rng.uniform(0.1, 2.0)]))
            rows = cells[u] if hover > 0 else cells[u][1:]
            times = [t0[u]] + ([t0[u] + hover] if hover > 0 else [])
            times += [times[-1] + d, times[-1] + 2 * d]
            paths.append(UavPath(uav=s.fleet.ids[u], cells=rows, times=np.array(times)))
        pairs = conflict_pairs(s, {0: paths[0], 1: paths[1]}, [0, 1])
        if not len(pairs):
            continue
        t = float(pairs.time[0])
        c0, c1 = branch(s, 0, paths[0], 1, paths[1], t)
        for _ in range(20):
            moved = [_breaking(paths[u], c, rng) for u, c in ((0, c0), (1, c1))]
            if moved[0] is None or moved[1] is None:
                continue
            (p0, tau0), (p1, tau1) = moved  # type: ignore[misc]
            # the instants at which each breaks its constraint: both must be too close there
            closest = min(
                _gap(p0, p1, tt, vs)
                for tt in np.linspace(min(tau0, tau1), max(tau0, tau1) + 3.0, 400)
            )
            assert closest < rho, (paths, c0, c1)
            checked += 1
    assert checked >= 100


def _gap(a: UavPath, c: UavPath, t: float, vs: float) -> float:
    pa, pc = _position(a, t, vs), _position(c, t, vs)
    return math.inf if pa is None or pc is None else float(np.linalg.norm(pa - pc))


def _breaking(
    path: UavPath, c: Presence | Move, rng: np.random.Generator
) -> tuple[UavPath, float] | None:
    """``path`` shifted in time so that it breaks constraint ``c`` at a random instant of its
    window (the piece the constraint names moved there), and that instant."""
    for k in range(len(path.times) - 1):
        here = tuple(int(v) for v in path.cells[k])
        there = tuple(int(v) for v in path.cells[k + 1])
        if isinstance(c, Move) and here == c.cell and there == c.target:
            x = float(rng.uniform(c.t1, c.t2))
            return _shifted(path, k, x), x
        if isinstance(c, Presence) and here == c.cell:
            earliest = float(path.times[k - 1]) if k > 0 else -math.inf
            lo, hi = max(c.t1, earliest), c.t2
            if not hi > lo:
                return None
            x = float(rng.uniform(lo, hi))
            return _shifted(path, k, x), x
    return None


def test_an_infeasible_batch_ends_failed_within_its_limit() -> None:
    # head-on in a corridor with no bay, both deadlines too tight for either to wait
    free = [(x, 0, 0) for x in range(8)]
    uavs = [
        b.uav("e", hub=(0, 0, 0), delivery=(7, 0, 0), t_init=1.0, speed=4.0, radius=1.55,
              wait=0.0, mission="outbound", deadline=9.5),
        b.uav("w", hub=(7, 0, 0), delivery=(0, 0, 0), t_init=1.0, speed=4.0, radius=1.55,
              wait=0.0, mission="outbound", deadline=9.5),
    ]  # fmt: skip
    from tests.cbs_cases import _scenario

    s = _scenario("no-bay", uavs, (8, 1, 1), free)
    for solver in ("cbs", "ecbs"):
        started = time.perf_counter()
        sol = solve(s, solver, batch_window=ONE_BATCH, time_limit=20.0)
        assert time.perf_counter() - started < 25.0
        assert sol.status in ("failed", "partial")
        assert sol.stats["batch_outcome"] in ("infeasible", "limit") or sol.status == "partial"


def test_a_hard_batch_stops_at_the_time_limit_with_its_best_node() -> None:
    s = random_outbound_batch(1, 4)
    started = time.perf_counter()
    sol = solve(s, "cbs", batch_window=ONE_BATCH, time_limit=3.0)
    assert time.perf_counter() - started < 10.0
    assert sol.status == "failed" and sol.stats["batch_outcome"] == "limit"
    assert 0 < sol.stats["conflicts"] <= sol.stats["root_conflicts"] + 2
    assert len(sol.paths) == 4


def test_a_roundtrip_batch_that_fails_leaves_no_half_planned_roundtrip() -> None:
    hard = random_outbound_batch(1, 4)
    f = hard.fleet
    fleet = dataclasses.replace(f, outbound=np.zeros(len(f), bool))
    s = dataclasses.replace(hard, fleet=fleet)
    sol = solve(s, "cbs", batch_window=ONE_BATCH, time_limit=3.0)
    assert sol.stats["batch_outcome"] == "limit"
    assert all(len(p.times) and np.array_equal(p.cells[0], p.cells[-1]) for p in sol.paths)
    assert len(sol.paths) + len(sol.rejected) == 4 and sol.rejected


def test_roundtrips_plan_in_two_phases_and_validate() -> None:
    gen = default_parts()["generator"].create("mcs")
    s = gen.generate(gen.config_type(agents=30, mission="roundtrip", seed=3))
    for solver in ("cbs", "ecbs"):
        sol = solve(s, solver, time_limit=120.0)
        assert sol.status == "solved", sol.stats["batch_outcome"]
        pp = solve(s, "pp")
        if solver == "cbs":
            assert sol.stats["flowtime"] <= pp.stats["flowtime"] * 1.05


def test_batches_group_start_times_into_windows() -> None:
    uavs = [b.uav(f"u{k}", t_init=t) for k, t in enumerate([5.0, 1.0, 30.0, 61.5, 62.0, 200.0])]
    s = __import__("dtapp").parse_scenario(b.scenario(uavs))
    assert batches(s, list(range(6)), 60.0) == [[1, 0, 2], [3, 4], [5]]
    assert batches(s, list(range(6)), ONE_BATCH) == [[1, 0, 2, 3, 4, 5]]
    assert batches(s, [5, 3], 60.0) == [[3], [5]]


def test_cli_plans_with_cbs_and_rejects_a_bad_focal_weight(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "cbs.json"
    assert main(["plan", "--example", "mcs-10", "--solver", "cbs", "-o", str(out), "--quiet"]) == 0
    solution = load_solution(out)
    assert solution.status == "solved" and solution.stats["solver"] == "cbs"
    assert solution.stats["batches"] >= 1 and "ct_expanded" in solution.stats
    code = main(
        ["plan", "--example", "mcs-10", "--solver", "ecbs", "--focal-weight", "0.5", "-o",
         str(tmp_path / "bad.json")]
    )  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code != 0 and len(err) == 1 and "--focal-weight" in err[0]
    assert not (tmp_path / "bad.json").exists()


def test_ctrl_c_keeps_the_best_node_of_the_batch_being_searched(tmp_path: Path) -> None:
    import json
    import os
    import signal
    import subprocess
    import sys

    from dtapp.formats.scenario import save_scenario

    scenario = tmp_path / "hard.json"
    save_scenario(random_outbound_batch(1, 4), scenario)  # a batch CBS cannot finish
    out = tmp_path / "plan.json"
    env = dict(os.environ, DTAPP_DISABLE_PLUGIN_AUTOLOAD="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "dtapp.cli", "plan", str(scenario), "-o", str(out), "--solver",
         "cbs", "--batch-window", "inf", "--time-limit", "600", "--quiet"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    time.sleep(25.0)  # past the start-up (kernels loaded or compiled) and into the search
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    plan = json.loads(out.read_text())
    assert plan["stats"]["interrupted"] is True and plan["stats"]["batch_outcome"] == "interrupted"
    assert len(plan["paths"]) == 4 and plan["status"] == "failed"
    from dtapp.formats import load_scenario

    report = validate(load_scenario(scenario), load_solution(out))
    assert report.rules_broken() == {"separation"}
