"""The high level of batch CBS and ECBS: a best-first search of the constraint tree over one
batch of agents (Sharon et al.'s CBS, Barer et al.'s ECBS, as Ho et al. 2019 apply them to
UTM; the paper's Sec. 5 baselines).

Each node holds one path per agent, planned by the low level under the node's constraints
(:mod:`dtapp.solve.cbs_agents`), its cost (the sum of the agents' costs), its lower bound
``lb`` (the sum of the agents' lower bounds; the cost itself for CBS) and its number of
conflicting pairs, counted by the fleet conflict kernel. A node is expanded at its first
conflict (the earliest violation of any pair; ties by the pair's rows): two children, each
with one more constraint on one of the two UAVs (:mod:`dtapp.solve.cbs_branching`), whose
agent is planned again.

Node choice is ECBS's focal rule: among the open nodes whose cost is at most ``W`` times the
least open ``lb``, the fewest conflicts, then the least cost, then the oldest. With ``W = 1``
and the optimal low level this is CBS with conflicts as the tie-break, so the first
conflict-free node is optimal; with ``W > 1`` its cost is at most ``W`` times the batch's
optimum (the low level's legs cost at most ``W`` times their own bounds).

The search stops at a conflict-free node (``solved``), when the open list is empty (no plan
of the batch exists: ``infeasible``), at the node limit or at the deadline (``limit``), or
at Ctrl-C (``interrupted``, with the best node so far).
Nodes whose replanned agent has no leg at all are not generated.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

from dtapp.model import Scenario, UavPath
from dtapp.search.constraints import LegConstraints, Move, Presence
from dtapp.solve.bookkeeping import conflict_pairs
from dtapp.solve.cbs_agents import Agent, AgentPlan
from dtapp.solve.cbs_branching import Constraint, branch

Outcome = Literal["solved", "infeasible", "limit", "interrupted"]
Planner = Callable[[Agent, LegConstraints, dict[int, UavPath]], AgentPlan | None]
"""``(agent, its constraints, the node's paths by row) -> plan or None``."""

BOUND_TOLERANCE = 1e-9
"""Seconds of slack in the focal bound (sums of leg costs differ in the last bits)."""


@dataclass(eq=False)
class Node:
    """One node of the constraint tree."""

    plans: dict[int, AgentPlan]
    """The agents' plans, by UAV row."""
    constraints: dict[int, LegConstraints]
    conflicts: int
    first: tuple[int, int, float] | None
    """The first violation: the two rows and its instant (``None`` without conflicts)."""
    parent: Node | None = None
    split: tuple[int, Constraint] | None = None
    """The constraint this node added to its parent's, and on which UAV."""
    cost: float = field(init=False)
    lb: float = field(init=False)

    def __post_init__(self) -> None:
        self.cost = sum(p.cost for p in self.plans.values())
        self.lb = sum(p.lb for p in self.plans.values())

    @property
    def paths(self) -> dict[int, UavPath]:
        return {r: p.path for r, p in self.plans.items()}

    def branch_conflicts(self) -> list[tuple[int, int, float]]:
        """The first violations that the nodes on the way from the root to here were split
        at, root first."""
        out: list[tuple[int, int, float]] = []
        node = self.parent
        while node is not None:
            assert node.first is not None
            out.append(node.first)
            node = node.parent
        return out[::-1]


@dataclass
class TreeStats:
    expanded: int = 0
    generated: int = 0
    constraints: int = 0
    root_lb: float = 0.0
    root_conflicts: int = 0


@dataclass(frozen=True, eq=False)
class TreeResult:
    outcome: Outcome
    best: Node | None
    """The conflict-free node (``solved``), else the node with the fewest conflicts seen."""
    stats: TreeStats


def search_tree(
    scenario: Scenario,
    agents: dict[int, Agent],
    planner: Planner,
    weight: float,
    deadline: float,
    max_nodes: int,
    on_expand: Callable[[Node, TreeStats], None] | None = None,
    slack: float = 0.0,
) -> TreeResult:
    """Search the constraint tree of ``agents`` (by row); ``deadline`` is a
    ``time.perf_counter()`` instant; ``slack`` seconds widen the focal bound (the low
    level's own slack over all agents). Every agent must have a plan at the root (the caller
    rejects the ones that have none)."""
    search = _TreeSearch(scenario, agents, planner, weight, slack)
    try:
        return search.run(deadline, max_nodes, on_expand)
    except KeyboardInterrupt:
        return TreeResult("interrupted", search.best, search.stats)


class _TreeSearch:
    """One tree search's state: the open lists (by bound, waiting by cost, focal by
    conflicts) and the best node seen."""

    def __init__(
        self,
        scenario: Scenario,
        agents: dict[int, Agent],
        planner: Planner,
        weight: float,
        slack: float,
    ) -> None:
        self.scenario, self.agents, self.planner = scenario, agents, planner
        self.weight, self.slack = weight, slack
        self.stats = TreeStats()
        self.best: Node | None = None
        self._seq = itertools.count()
        self._by_lb: list[tuple[float, int, Node]] = []
        self._waiting: list[tuple[float, int, Node]] = []
        self._focal: list[tuple[int, float, int, Node]] = []

    def _push(self, node: Node) -> None:
        k = next(self._seq)
        heapq.heappush(self._by_lb, (node.lb, k, node))
        heapq.heappush(self._waiting, (node.cost, k, node))

    def _root(self) -> Node:
        plans: dict[int, AgentPlan] = {}
        for row, agent in self.agents.items():
            plan = self.planner(agent, LegConstraints(), {r: p.path for r, p in plans.items()})
            if plan is None:
                raise ValueError(f"agent {row} has no leg at the root")
            plans[row] = plan
        return _node(self.scenario, plans, {row: LegConstraints() for row in self.agents})

    def run(
        self,
        deadline: float,
        max_nodes: int,
        on_expand: Callable[[Node, TreeStats], None] | None,
    ) -> TreeResult:
        stats = self.stats
        root = self._root()
        stats.root_lb, stats.root_conflicts, stats.generated = root.lb, root.conflicts, 1
        self.best = root
        self._push(root)
        closed: set[int] = set()
        bound = -1.0
        while self._by_lb:
            while self._by_lb and id(self._by_lb[0][2]) in closed:
                heapq.heappop(self._by_lb)
            if not self._by_lb:
                break
            bound = max(bound, self.weight * self._by_lb[0][0] + self.slack + BOUND_TOLERANCE)
            while self._waiting and (self._waiting[0][0] <= bound or not self._focal):
                cost, k, waiting = heapq.heappop(self._waiting)
                heapq.heappush(self._focal, (waiting.conflicts, cost, k, waiting))
            node = heapq.heappop(self._focal)[3]
            closed.add(id(node))
            if (node.conflicts, node.cost) < (self.best.conflicts, self.best.cost):
                self.best = node
            if node.first is None:
                return TreeResult("solved", node, stats)
            if stats.expanded >= max_nodes or time.perf_counter() >= deadline:
                return TreeResult("limit", self.best, stats)
            stats.expanded += 1
            if on_expand is not None:
                on_expand(node, stats)
            self._expand(node)
        return TreeResult("infeasible", self.best, stats)

    def _expand(self, node: Node) -> None:
        assert node.first is not None
        i, j, t = node.first
        paths = node.paths
        pair = branch(self.scenario, i, paths[i], j, paths[j], t)
        for row, constraint in zip((i, j), pair, strict=True):
            constraints = dict(node.constraints)
            constraints[row] = _with(constraints[row], constraint)
            self.stats.constraints += 1
            others = {r: p for r, p in paths.items() if r != row}
            plan = self.planner(self.agents[row], constraints[row], others)
            if plan is None:
                continue
            plans = dict(node.plans)
            plans[row] = plan
            self._push(_node(self.scenario, plans, constraints, node, (row, constraint)))
            self.stats.generated += 1


def _node(
    scenario: Scenario,
    plans: dict[int, AgentPlan],
    constraints: dict[int, LegConstraints],
    parent: Node | None = None,
    split: tuple[int, Constraint] | None = None,
) -> Node:
    rows = sorted(plans)
    pairs = conflict_pairs(scenario, {r: plans[r].path for r in rows}, rows)
    first = None
    if len(pairs):
        k = min(
            range(len(pairs)),
            key=lambda m: (float(pairs.time[m]), int(pairs.a[m]), int(pairs.b[m])),
        )
        first = (int(pairs.a[k]), int(pairs.b[k]), float(pairs.time[k]))
    return Node(plans, constraints, len(pairs), first, parent, split)


def _with(constraints: LegConstraints, c: Constraint) -> LegConstraints:
    if isinstance(c, Presence):
        return LegConstraints((*constraints.presence, c), constraints.moves)
    assert isinstance(c, Move)
    return LegConstraints(constraints.presence, (*constraints.moves, c))
