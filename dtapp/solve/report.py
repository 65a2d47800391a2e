"""The run's result as a :class:`~dtapp.model.Solution`: the best plan's paths, the
rejected UAVs with their reasons, the status the plan earns (FORMATS.md), and the stats."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from dtapp.model import Scenario, Solution, Status, UavPath, lower_bound_times
from dtapp.solve.bookkeeping import conflict_pairs
from dtapp.solve.run import Run

if TYPE_CHECKING:
    from dtapp.solve.improve import Improvement


def flowtime(scenario: Scenario, paths: dict[int, UavPath]) -> float:
    t_init = scenario.fleet.t_init
    return float(sum(path.times[-1] - t_init[row] for row, path in paths.items()))


def build_solution(
    run: Run,
    paths: dict[int, UavPath],
    iterations: int,
    history: list[int],
    interrupted: bool,
    conflicts_initial: int = 0,
    solved: tuple[float, float] | None = None,
    improvement: Improvement | None = None,
) -> Solution:
    scenario = run.scenario
    fleet = scenario.fleet
    rows = sorted(paths)
    pairs = conflict_pairs(scenario, paths, rows)
    reasons = dict(run.rejected)
    for row in range(len(fleet)):
        if row not in paths and row not in reasons:
            reasons[row] = "interrupted before it was planned" if interrupted else "not planned"
    status: Status = "failed" if len(pairs) else "partial" if reasons else "solved"
    total = flowtime(scenario, paths)
    delays = np.array([paths[r].times[0] - fleet.t_init[r] for r in rows]) if rows else np.zeros(1)
    runtime = run.elapsed()
    stats = {
        "runtime_s": runtime,
        "iterations": iterations,
        "conflicts": len(pairs),
        "conflicts_history": history,
        "conflicts_initial": conflicts_initial,
        "flowtime": total,
        "lower_bound": float(lower_bound_times(fleet, scenario.grid.voxel_size)[rows].sum()),
        "takeoff_delay": {
            "median": float(np.median(delays)),
            "p95": float(np.percentile(delays, 95)),
            "max": float(delays.max()),
        },
        "expansions": run.expanded,
        "solved_s": solved[0] if solved is not None else None if len(pairs) else runtime,
        "flowtime_solved": solved[1] if solved is not None else None if len(pairs) else total,
        "improve_iterations": improvement.iterations if improvement is not None else 0,
        "improvements": improvement.accepted if improvement is not None else 0,
        "flowtime_history": [list(h) for h in improvement.history] if improvement else [],
        "interrupted": interrupted,
        "solver": run.config.solver,
        "planner": run.config.planner,
        "seed": run.config.seed,
    }
    rejected = tuple(fleet.ids[r] for r in sorted(reasons))
    return Solution(
        scenario=scenario.name,
        status=status,
        paths=tuple(paths[r] for r in rows),
        rejected=rejected,
        reasons={fleet.ids[r]: reasons[r] for r in sorted(reasons)},
        stats=stats,
    )
