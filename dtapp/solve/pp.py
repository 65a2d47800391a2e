"""Prioritised planning, the paper's baseline (Sec. 5): the same order and planner as
DTAPP-IICR, the other UAVs hard. A UAV whose best path still has a conflict is rejected (the
search minimises conflicts first, so a conflict-free path is found whenever one exists
within the limits)."""

from __future__ import annotations

from dtapp.config import PlanConfig
from dtapp.model import Scenario, Solution
from dtapp.plugin_manager import Parts, default_parts
from dtapp.solve.report import build_solution
from dtapp.solve.run import Progress, Silent, start_run


def solve_pp(
    scenario: Scenario,
    config: PlanConfig,
    parts: Parts | None = None,
    progress: Progress | None = None,
) -> Solution:
    """Prioritised planning with the other UAVs as hard obstacles (the paper's baseline)."""
    parts = parts or default_parts()
    progress = progress or Silent()
    run = start_run(scenario, config, parts)
    interrupted = False
    try:
        run.plan_in_order(progress, hard=True)
    except KeyboardInterrupt:
        interrupted = True
    return build_solution(run, dict(run.paths), 0, [], interrupted)
