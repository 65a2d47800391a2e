"""A batch's initial plan by hub (``ControllerConfig.initial = "by-hub"``): the paper's
prioritised initial plan (Alg. 3, lines 1-5) cut into groups that can be planned apart.

The batch's UAVs are grouped by hub, each group in the batch's order. Each group is planned
in that order against the approved flights and its own earlier UAVs alone, as if the other
groups were not there; its paths are then taken out of the traffic again. The groups'
plans are thus independent of each other, so that they can be planned in any order and in
another process (:mod:`dtapp.controller.helper`) with the same result: the decisions do not
depend on which process planned which group, or on whether a second one was there at all.

Then, in the batch's order, each UAV keeps its group's path unless that path meets the path
of an earlier UAV of another group: such a UAV is planned again, against every path kept
or planned again before it. The conflicts left go to the batch's repair, as after the
paper's initial plan.

Why by hub: flights of one hub meet most where they take off and land, and a group plans
them one after the other, as the paper's order would. Planned apart, the UAVs of a service
run's saturated batches met an earlier one of another group in 10% of the cases (168 of
1,653), while planned each alone they met an earlier one in 47% (776 of 1,653): cutting a
batch into single UAVs leaves half of them to plan twice.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from dtapp.formats.tolerances import SEPARATION_TOL
from dtapp.kernels.conflicts import ConflictIndex
from dtapp.model import Fleet, UavPath
from dtapp.segments import fleet_segments, path_segments
from dtapp.solve.run import Run, Silent

from .blocked import reject_blocked

if TYPE_CHECKING:
    from .context import PlanningContext
    from .helper import PlanningHelper


@dataclass(frozen=True)
class Planned:
    """One UAV's outcome in its group's plan: a path and its conflict counts, or a reason."""

    path: UavPath | None
    conflicts: int = 0
    return_conflicts: int = 0
    reason: str = ""


@dataclass(frozen=True)
class GroupPlan:
    outcomes: dict[int, Planned]
    expanded: int


def hub_groups(fleet: Fleet, rows: list[int]) -> list[list[int]]:
    """``rows`` grouped by hub, each group in the order of ``rows``; the groups in the
    order of their first rows."""
    groups: dict[tuple[int, int, int], list[int]] = {}
    for row in rows:
        hub = fleet.hub[row]
        groups.setdefault((int(hub[0]), int(hub[1]), int(hub[2])), []).append(row)
    return list(groups.values())


def plan_group(run: Run, rows: list[int], hard: bool) -> GroupPlan:
    """Plan ``rows`` in order, each against the traffic and the rows before it, and take
    them out of ``run`` again (paths, counts, rejections, soft rows). First, while only the
    approved flights are in the traffic, reject those whose delivery they block
    (:mod:`dtapp.controller.blocked`), so that the helper shares that work too."""
    before = run.expanded
    reject_blocked(run, rows)
    run.plan_rows(rows, Silent(), hard)
    outcomes = {}
    for row in rows:
        if row in run.paths:
            path = run.paths.pop(row)
            run.soft.remove(row)
            conflicts, returns = run.conflicts.pop(row), run.return_conflicts.pop(row)
            outcomes[row] = Planned(path, conflicts, returns)
        else:
            outcomes[row] = Planned(None, reason=run.rejected.pop(row))
    return GroupPlan(outcomes, run.expanded - before)


def plan_by_hub(
    run: Run,
    hard: bool,
    ctx: PlanningContext,
    slots: list[int],
    helper: PlanningHelper | None = None,
) -> None:
    """The initial plan by hub (module docstring): the groups planned here and, when
    ``helper`` is given and ready, some in its process; then merged in the batch's order."""
    rows = [row for row in run.order if row not in run.rejected]
    groups = hub_groups(run.scenario.fleet, rows)
    if helper is not None and not (len(groups) >= 2 and helper.begin(ctx, slots, groups, hard)):
        helper = None  # not ready, or nothing to share: every group planned here
    plans: dict[int, GroupPlan] = {}
    while True:
        k = helper.claim() if helper is not None else len(plans)
        if k is None or k >= len(groups):
            break
        plans[k] = plan_group(run, groups[k], hard)
    local = set(plans)
    if helper is not None:
        plans.update(helper.finish())
    for k, group in enumerate(groups):
        if k not in plans:  # the helper's, had it stopped
            plans[k] = plan_group(run, group, hard)
            local.add(k)
    outcomes: dict[int, Planned] = {}
    for k in range(len(groups)):
        outcomes.update(plans[k].outcomes)
        if k not in local:
            run.expanded += plans[k].expanded
    _merge(run, rows, groups, outcomes, hard)


def _merge(
    run: Run,
    rows: list[int],
    groups: list[list[int]],
    outcomes: dict[int, Planned],
    hard: bool,
) -> None:
    """Keep each group's paths in the batch's order, planning again each UAV whose path
    meets an earlier one of another group (module docstring)."""
    vs = run.scenario.grid.voxel_size
    group_of = {row: k for k, group in enumerate(groups) for row in group}
    paths = {row: path for row in rows if (path := outcomes[row].path) is not None}
    again: set[int] = set()
    if len(paths) >= 2:
        segments = fleet_segments(list(paths.values()), list(paths), vs)
        fleet = run.scenario.fleet
        pairs = ConflictIndex(
            segments, fleet.radius, run.scenario.safety_buffer, SEPARATION_TOL
        ).pairs()
        rank = {row: k for k, row in enumerate(rows)}
        for a, b in zip(pairs.a.tolist(), pairs.b.tolist(), strict=True):
            if group_of[a] != group_of[b]:
                again.add(a if rank[a] > rank[b] else b)
    for row in rows:
        outcome = outcomes[row]
        if outcome.path is None:
            run.rejected[row] = outcome.reason
        elif row in again:
            run.plan_rows([row], Silent(), hard)
        else:
            run.paths[row] = outcome.path
            run.conflicts[row] = outcome.conflicts
            run.return_conflicts[row] = outcome.return_conflicts
            run.soft.insert(row, path_segments(outcome.path, row, vs))


__all__ = ["GroupPlan", "Planned", "hub_groups", "plan_by_hub", "plan_group"]
