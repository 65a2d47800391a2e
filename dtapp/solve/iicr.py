"""DTAPP-IICR (the paper's Sec. 4.4, Algorithm 3).

**Initial plan**: UAVs in priority order (:func:`~dtapp.solve.priority.priority_order`: the
paper's ``t_init``, or earliest deadline first where the UAVs do not share hubs), each
planned with SFIPP-ST against the paths planned so far as soft obstacles. A UAV that no path
serves within its deadline and endurance, whatever the others do (the leg search fails on
hard constraints alone: other UAVs are never hard for it), is rejected with the reason.

**Repair** (LNS, Sec. 4.5): while conflicting pairs remain and time and the iteration cap
allow, a neighbourhood heuristic picks UAVs and :func:`~dtapp.solve.repair.repair` replans
them. Conflicts are recounted for the replanned UAVs only: the other UAVs' paths sit in a
:class:`~dtapp.kernels.conflicts.ConflictIndex` (the replanned ones switched off) that each
new path is queried against, and the index is rebuilt only after an accepted repair
(:mod:`dtapp.solve.bookkeeping`). The best plan found is kept; an interrupt (Ctrl-C) ends
the run with it.

**Improvement** (``config.improve`` seconds, not in the paper): once the plan is
conflict-free, large neighbourhood search on flowtime (:mod:`dtapp.solve.improve`), through
the same repair with a stricter acceptance: all new paths conflict-free and the flowtime
lower.
"""

from __future__ import annotations

import functools

from dtapp.config import PlanConfig
from dtapp.model import Scenario, Solution, UavPath
from dtapp.plugin_manager import Parts, default_parts
from dtapp.solve.bookkeeping import all_pairs, collision_graph, conflict_index
from dtapp.solve.free_flights import FreeFlights
from dtapp.solve.improve import Improvement
from dtapp.solve.neighbourhood import RepairState
from dtapp.solve.repair import repair
from dtapp.solve.report import build_solution, flowtime
from dtapp.solve.run import Progress, Silent, start_run


def solve_iicr(
    scenario: Scenario,
    config: PlanConfig,
    parts: Parts | None = None,
    progress: Progress | None = None,
) -> Solution:
    """DTAPP-IICR: prioritised initial plan, then LNS repair (see the module docstring)."""
    parts = parts or default_parts()
    progress = progress or Silent()
    run = start_run(scenario, config, parts)
    neighbourhood = parts["neighbourhood"].create(config.neighbourhood)
    order = run.order
    history: list[int] = []
    iterations = 0
    initial = 0
    best: tuple[int, dict[int, UavPath]] | None = None
    solved: tuple[float, float] | None = None  # planning seconds and flowtime when first solved
    improvement: Improvement | None = None
    interrupted = False
    try:
        run.plan_in_order(progress)
        pairs = all_pairs(run)
        initial = len(pairs)
        best = (len(pairs), dict(run.paths))
        graph, first = collision_graph(pairs)
        index = conflict_index(run)
        free = FreeFlights(run)
        while len(pairs) and run.elapsed() < config.time_limit:
            if config.max_iterations is not None and iterations >= config.max_iterations:
                break
            iterations += 1
            state = RepairState(
                scenario, run.paths, graph, first, blockers=functools.partial(free.blockers, index)
            )
            chosen = neighbourhood(state, config.neighbourhood_size, run.rng)
            new_pairs, accepted = repair(run, index, pairs, chosen, order)
            if accepted:
                pairs = new_pairs
                graph, first = collision_graph(pairs)
                index = conflict_index(run)
                if len(pairs) < best[0]:
                    best = (len(pairs), dict(run.paths))
            history.append(len(pairs))
            progress.iteration(iterations, len(pairs), run.elapsed())
        if not len(pairs):
            solved = (run.elapsed(), flowtime(scenario, run.paths))
            if config.improve > 0:
                improvement = Improvement(run, index, free, pairs, order, solved[1])
                until = min(config.time_limit, solved[0] + config.improve)
                for accepted in improvement.steps(until):
                    if accepted:
                        best = (0, dict(run.paths))
                    progress.improvement(
                        improvement.iterations, improvement.flowtime, run.elapsed()
                    )
    except KeyboardInterrupt:
        interrupted = True
    paths = best[1] if best is not None else dict(run.paths)
    return build_solution(
        run, paths, iterations, history, interrupted, initial, solved, improvement
    )
