"""Batch CBS and batch ECBS, the paper's other baselines (Sec. 5, after Ho et al., "Multi-Agent
Path Finding for UAV Traffic Management", AAMAS 2019).

Requests are grouped by ``t_init`` into consecutive windows of ``batch_window`` seconds
(:func:`batches`); the batches are solved in time order, each by a constraint-tree search
(:mod:`dtapp.solve.constraint_tree`) over its UAVs, with every earlier batch's paths fixed as
hard obstacles. A window longer than the fleet's span is plain CBS (ECBS) over the whole
fleet. Conflicts are rule 5's exact swept-sphere conflicts; the move model is the other
solvers' (26-connected moves at cruise speed, waits of any length, ground delay, NFZs hard),
so the plan of any of our solvers is a candidate for CBS too.

Missions. Outbound missions (the paper's Experiment 2) are one agent each. A roundtrip is
planned in two phases per batch: first the outbound legs, each holding its handover at the
delivery, by one tree search; then, with those fixed, the return legs from the handovers'
ends by a second. CBS is optimal within each phase (the returns' sum given the outbound
legs), not over the two together: a later return that an earlier arrival would allow is not
sought. Documented, and measured against the other solvers in the tests.

Guarantees. CBS: the batch's plan has the least flowtime among the plans that keep the
earlier batches fixed (and, for roundtrips, per phase), under the leg search's move model
(its waits for traffic up to ``max_traffic_wait`` and its order's quantum). ECBS: at most
``focal_weight`` times that. A UAV with no leg at all in its batch (against the fixed paths,
within its deadline and endurance) is rejected (``partial``). A batch whose tree search ends
without a conflict-free node (out of time or nodes, or no plan exists) ends the run
``failed``, with that search's best node (fewest conflicts) and the earlier batches; later
batches are not planned.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from dtapp.config import PlanConfig
from dtapp.model import Scenario, Solution, UavPath
from dtapp.plugin_manager import Parts, default_parts
from dtapp.search.constraints import LegConstraints
from dtapp.solve.cbs_agents import Agent, AgentPlan, LowLevel
from dtapp.solve.constraint_tree import Node, TreeStats, search_tree
from dtapp.solve.report import build_solution
from dtapp.solve.roundtrip import handover_end
from dtapp.solve.run import Progress, Run, Silent, start_run

DEFAULT_BATCH_WINDOW = 60.0
"""Seconds of ``t_init`` per batch by default (``PlanConfig.batch_window``): requests are
grouped as they arrive over a minute, Ho et al.'s batching of requests as they come in."""


TIE_SLACK = 1e-6
"""Seconds a leg may cost above its bound for fewer conflicts with the batch's other agents
(the low level's tie-break, see :meth:`~dtapp.solve.cbs_agents.LowLevel.plan_focal`): CBS's
plans are optimal to this much per UAV."""


def batches(scenario: Scenario, rows: list[int], window: float) -> list[list[int]]:
    """``rows`` grouped by ``t_init`` into consecutive windows of ``window`` seconds from the
    earliest (empty windows dropped), each batch in ``t_init`` order (then row)."""
    if not rows:
        return []
    t_init = scenario.fleet.t_init
    order = sorted(rows, key=lambda r: (float(t_init[r]), r))
    first = float(t_init[order[0]])
    groups: dict[int, list[int]] = {}
    for r in order:
        k = 0 if math.isinf(window) else int((float(t_init[r]) - first) // window)
        groups.setdefault(k, []).append(r)
    return [groups[k] for k in sorted(groups)]


@dataclass
class CbsStats:
    batches: int = 0
    expanded: int = 0
    generated: int = 0
    constraints: int = 0
    root_lower_bound: float = 0.0
    root_conflicts: int = 0
    largest_batch: int = 0
    outcome: str = "solved"
    interrupted: bool = False
    per_batch: list[dict[str, float]] = field(default_factory=list)

    def add(self, tree: TreeStats, size: int, outcome: str, seconds: float) -> None:
        self.expanded += tree.expanded
        self.generated += tree.generated
        self.constraints += tree.constraints
        self.root_lower_bound += tree.root_lb
        self.root_conflicts += tree.root_conflicts
        self.largest_batch = max(self.largest_batch, size)
        self.per_batch.append(
            {"agents": size, "expanded": tree.expanded, "seconds": round(seconds, 4)}
        )
        if outcome != "solved":
            self.outcome = outcome


def solve_cbs(
    scenario: Scenario,
    config: PlanConfig,
    parts: Parts | None = None,
    progress: Progress | None = None,
) -> Solution:
    """Batch CBS: optimal per batch (``config.batch_window``)."""
    return _solve(scenario, config, parts, progress, 1.0)


def solve_ecbs(
    scenario: Scenario,
    config: PlanConfig,
    parts: Parts | None = None,
    progress: Progress | None = None,
) -> Solution:
    """Batch ECBS: within ``config.focal_weight`` of the optimum per batch."""
    return _solve(scenario, config, parts, progress, config.focal_weight)


def _solve(
    scenario: Scenario,
    config: PlanConfig,
    parts: Parts | None,
    progress: Progress | None,
    weight: float,
) -> Solution:
    parts = parts or default_parts()
    progress = progress or Silent()
    run = start_run(scenario, config, parts)
    low = LowLevel(run)
    stats = CbsStats()
    window = config.batch_window if config.batch_window is not None else DEFAULT_BATCH_WINDOW
    rows = [r for r in range(len(scenario.fleet)) if r not in run.rejected]
    groups = batches(scenario, rows, window)
    planned = 0
    try:
        for group in groups:
            stats.batches += 1
            if not _batch(run, low, group, weight, stats, progress):
                break
            planned += len(group)
            progress.initial(planned, len(rows))
    except KeyboardInterrupt:  # between two tree searches (within one, the search stops)
        stats.interrupted = True
    interrupted = stats.interrupted
    if interrupted:
        stats.outcome = "interrupted"
    solution = build_solution(run, dict(run.paths), stats.expanded, [], interrupted)
    extra = {
        "batches": stats.batches,
        "batch_window": window if math.isfinite(window) else None,  # None: one batch
        "focal_weight": weight,
        "ct_expanded": stats.expanded,
        "ct_generated": stats.generated,
        "low_level_searches": low.searches,
        "constraints": stats.constraints,
        "root_lower_bound": stats.root_lower_bound,
        "root_conflicts": stats.root_conflicts,
        "largest_batch": stats.largest_batch,
        "batch_outcome": stats.outcome,
        "per_batch": stats.per_batch,
    }
    return dataclasses.replace(solution, stats={**solution.stats, **extra})


def _batch(
    run: Run, low: LowLevel, group: list[int], weight: float, stats: CbsStats, progress: Progress
) -> bool:
    """Plan one batch (both phases for roundtrips); ``False`` when its search failed (the
    best node's paths are kept, and the run ends)."""
    scenario = run.scenario
    fleet = scenario.fleet
    agents = {r: Agent(r) for r in group}
    solved, done = _phase(run, low, agents, weight, stats, progress)
    if not solved:
        # the best node's outbound missions are kept; a roundtrip without its return leg is
        # no plan at all (FORMATS rule 1), so those UAVs are left out with the reason
        for row, plan in done.items():
            if bool(fleet.outbound[row]):
                run.paths[row] = plan.path
            else:
                run.rejected[row] = (
                    "not planned: its batch's search ended with the outbound legs in conflict"
                )
        return False
    returns: dict[int, Agent] = {}
    for row, plan in done.items():
        low.fix(row, plan.path)  # hard for the return legs (a roundtrip's: until its hold ends)
        if bool(fleet.outbound[row]):
            run.paths[row] = plan.path
            continue
        k = handover_end(scenario, row, plan.path)
        returns[row] = Agent(
            row,
            back=True,
            depart=float(plan.path.times[k]) + float(fleet.wait[row]),
            takeoff=float(plan.path.times[0]),
        )
    outbound = {row: done[row].path for row in returns}
    if returns:
        solved, back = _phase(run, low, returns, weight, stats, progress)
        for row, plan in back.items():
            run.paths[row] = _joined(outbound[row], plan.path)
        for row in returns:
            low.unfix(row)
        if not solved:
            return False
    for row in group:
        if row in run.paths:
            low.fix(row, run.paths[row])
    return True


def _phase(
    run: Run,
    low: LowLevel,
    agents: dict[int, Agent],
    weight: float,
    stats: CbsStats,
    progress: Progress,
) -> tuple[bool, dict[int, AgentPlan]]:
    """One tree search over ``agents`` (those without any leg rejected first): whether it
    found a conflict-free node, and that node's plans (else its best node's)."""
    config = run.config
    for row, agent in list(agents.items()):
        if low.plan(agent, LegConstraints()) is None:
            run.rejected[row] = (
                "no return leg meets the endurance"
                if agent.back
                else "no conflict-free path alone meets its deadline and endurance"
            )
            del agents[row]
    if not agents:
        return True, {}

    def planner(
        agent: Agent, constraints: LegConstraints, peers: dict[int, UavPath]
    ) -> AgentPlan | None:
        return low.plan_focal(agent, constraints, weight, peers, TIE_SLACK)

    def on_expand(node: Node, tree: TreeStats) -> None:
        if tree.expanded % 50 == 0:
            progress.iteration(stats.expanded + tree.expanded, node.conflicts, run.elapsed())

    started = time.perf_counter()
    deadline = run.started + config.time_limit
    result = search_tree(
        run.scenario,
        agents,
        planner,
        weight,
        deadline,
        config.max_nodes,
        on_expand,
        slack=TIE_SLACK * len(agents),
    )
    stats.add(result.stats, len(agents), result.outcome, time.perf_counter() - started)
    plans = result.best.plans if result.best is not None else {}
    if result.outcome == "interrupted":
        stats.interrupted = True
    return result.outcome == "solved", plans


def _joined(outbound: UavPath, back: UavPath) -> UavPath:
    """A roundtrip from its outbound leg with the handover hold and its return leg."""
    same = back.times[0] == outbound.times[-1]
    cells = np.concatenate([outbound.cells, back.cells[1:] if same else back.cells])
    times = np.concatenate([outbound.times, back.times[1:] if same else back.times])
    return UavPath(uav=outbound.uav, cells=cells, times=times)
