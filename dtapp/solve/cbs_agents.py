"""The agents of batch CBS/ECBS and their low level: one leg of one UAV, planned by the
compiled SFIPP-ST search under the agent's constraints (Ho et al. 2019's low level, the
paper's Sec. 5 baselines).

An agent is a UAV's outbound leg (with its handover hold at the delivery when the mission
is a roundtrip) or, in a batch's second phase, its return leg from the end of that handover.
The earlier batches' paths, and in the second phase the batch's own outbound legs, are hard
obstacles: they are the search's traffic, and a path is accepted only with no conflict with
them (the search minimises conflicts first, so it returns the earliest arrival among the
conflict-free paths when there is one). The agent's cost is its arrival minus ``t_init``:
its share of the flowtime (FORMATS), the whole of it for an outbound mission and for the
return leg of a roundtrip.

ECBS's low level is a focal search in two calls: the earliest arrival under the constraints
(its cost is the agent's lower bound ``lb``), then the path with the fewest conflicts with
the batch's other agents among those arriving by ``t_init + W lb`` (the search's deadline,
with the other agents as soft traffic). A path of the second call that meets a hard
obstacle is dropped for the first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dtapp.formats.tolerances import SEPARATION_TOL
from dtapp.kernels.conflicts import ConflictIndex, ConflictPairs
from dtapp.kernels.traffic import TrafficIndex
from dtapp.model import Scenario, UavPath
from dtapp.search.constraints import LegConstraints
from dtapp.search.legs import LegRequest, LegResult, heuristic_time
from dtapp.segments import fleet_segments, path_segments
from dtapp.solve.roundtrip import takeoff_candidates, until_handover_end
from dtapp.solve.run import Run


@dataclass(frozen=True)
class Agent:
    """One leg of UAV ``row``: ``back`` is the return leg, from the end of the handover
    (``depart``) of an outbound leg that took off at ``takeoff``."""

    row: int
    back: bool = False
    depart: float = math.nan
    takeoff: float = math.nan


@dataclass(frozen=True, eq=False)
class AgentPlan:
    """An agent's leg (its rows; the handover hold appended for a roundtrip's outbound
    leg), its cost and its lower bound (equal to the cost for an optimal leg)."""

    path: UavPath
    leg: LegResult
    cost: float
    lb: float


class LowLevel:
    """The agents' leg searches of one run, with the hard obstacles kept up to date."""

    def __init__(self, run: Run) -> None:
        self.run = run
        scenario = run.scenario
        self.hard = run.soft
        """The fixed paths (earlier batches, the batch's outbound legs in its second phase)."""
        self.mixed = TrafficIndex(scenario.fleet.radius, scenario.safety_buffer)
        """The fixed paths and the batch's other agents' current paths (ECBS's focal search)."""
        self._shown: dict[int, UavPath] = {}
        self._fixed: dict[int, UavPath] = {}
        self._fixed_index: ConflictIndex | None = None
        self.searches = 0

    def fix(self, row: int, path: UavPath) -> None:
        """Make ``path`` a hard obstacle for every later search."""
        vs = self.run.scenario.grid.voxel_size
        self.hard.insert(row, path_segments(path, row, vs))
        self.mixed.insert(row, path_segments(path, row, vs))
        self._fixed[row] = path
        self._shown.pop(row, None)
        self._fixed_index = None

    def unfix(self, row: int) -> None:
        self.hard.remove(row)
        self.mixed.remove(row)
        self._fixed.pop(row, None)
        self._fixed_index = None

    def plan(self, agent: Agent, constraints: LegConstraints) -> AgentPlan | None:
        """The agent's earliest arrival under ``constraints`` with no conflict with a fixed
        path, or ``None`` (no such leg within its deadline and endurance)."""
        leg = self._search(agent, constraints, self.hard, math.inf)
        if leg is None or leg.conflicts:
            return None
        return self._plan_of(agent, leg, None)

    def plan_focal(
        self,
        agent: Agent,
        constraints: LegConstraints,
        weight: float,
        peers: dict[int, UavPath],
        slack: float = 0.0,
    ) -> AgentPlan | None:
        """ECBS's low level: ``plan``'s leg gives the bound ``lb``; then the fewest conflicts
        with ``peers`` (the batch's other agents, by row) among the legs of cost at most
        ``weight * lb + slack`` that meet no fixed path. With ``weight`` 1 and a tiny
        ``slack`` this is CBS's conflict-avoidance tie-break: a leg of optimal cost (to
        ``slack``) that meets the fewest other agents."""
        best = self.plan(agent, constraints)
        if best is None or (weight <= 1.0 and slack <= 0.0):
            return best
        met = self._peer_conflicts(best.path, agent.row, peers)
        if met == 0:
            return best
        self._show(peers, agent.row)
        t_init = float(self.run.scenario.fleet.t_init[agent.row])
        focal = self._search(agent, constraints, self.mixed, t_init + weight * best.lb + slack)
        if focal is None or focal.conflicts >= met:
            return best
        plan = self._plan_of(agent, focal, best.lb)
        if self._meets_fixed(plan.path, agent.row):
            return best
        return plan

    def _search(
        self, agent: Agent, constraints: LegConstraints, traffic: TrafficIndex, latest: float
    ) -> LegResult | None:
        run = self.run
        busy = traffic.n_seg > traffic.n_dead
        for request in _requests(run.scenario, agent, constraints, run.space.voxel_size):
            if latest < request.latest_arrival:
                request = replace(request, latest_arrival=latest)
            self.searches += 1
            leg = run.leg_planner(
                run.space, request, run.options, traffic if busy else None, agent.row
            )
            run.expanded += leg.expanded
            if leg.found:
                return leg
            if leg.status not in ("endurance", "deadline") or agent.back:
                return None
        return None

    def _plan_of(self, agent: Agent, leg: LegResult, lb: float | None) -> AgentPlan:
        scenario = self.run.scenario
        fleet = scenario.fleet
        path = UavPath(uav=fleet.ids[agent.row], cells=leg.cells, times=leg.times)
        if not agent.back and not bool(fleet.outbound[agent.row]):
            path = until_handover_end(scenario, agent.row, path)
        cost = leg.arrival - float(fleet.t_init[agent.row])
        return AgentPlan(path, leg, cost, cost if lb is None else lb)

    def _show(self, peers: dict[int, UavPath], me: int) -> None:
        """Bring the batch's other agents in :attr:`mixed` to ``peers`` (only the rows that
        changed are re-inserted)."""
        vs = self.run.scenario.grid.voxel_size
        for row in [r for r in self._shown if r not in peers or r == me]:
            self.mixed.remove(row)
            del self._shown[row]
        for row, path in peers.items():
            if row != me and self._shown.get(row) is not path:
                self.mixed.insert(row, path_segments(path, row, vs))
                self._shown[row] = path

    def _peer_conflicts(self, path: UavPath, me: int, peers: dict[int, UavPath]) -> int:
        others = {r: p for r, p in peers.items() if r != me}
        if not others:
            return 0
        scenario = self.run.scenario
        return len(np.unique(_met(scenario, _conflict_index(scenario, others), path, me).b))

    def _meets_fixed(self, path: UavPath, me: int) -> bool:
        if not self._fixed:
            return False
        scenario = self.run.scenario
        if self._fixed_index is None:
            self._fixed_index = _conflict_index(scenario, self._fixed)
        return len(_met(scenario, self._fixed_index, path, me)) > 0


def _conflict_index(scenario: Scenario, paths: dict[int, UavPath]) -> ConflictIndex:
    """The fleet conflict kernel's index of ``paths`` (by row), at the validator's threshold."""
    rows = sorted(paths)
    segments = fleet_segments([paths[r] for r in rows], rows, scenario.grid.voxel_size)
    return ConflictIndex(segments, scenario.fleet.radius, scenario.safety_buffer, SEPARATION_TOL)


def _met(scenario: Scenario, index: ConflictIndex, path: UavPath, me: int) -> ConflictPairs:
    """The indexed UAVs that UAV ``me`` flying ``path`` comes too close to."""
    segments = path_segments(path, me, scenario.grid.voxel_size)
    return index.query(segments, float(scenario.fleet.radius[me]), me)


def _requests(
    scenario: Scenario, agent: Agent, constraints: LegConstraints, vs: float
) -> list[LegRequest]:
    """The agent's leg as search requests: a return leg from the handover's end; an
    outbound leg from the ground at ``t_init``, then at each later NFZ closing (a later
    take-off can meet an endurance limit that an earlier one, hovering, cannot)."""
    fleet = scenario.fleet
    row = agent.row
    hub = _cell(fleet.hub[row])
    delivery = _cell(fleet.delivery[row])
    speed, radius = float(fleet.speed[row]), float(fleet.radius[row])
    endurance = _limit(float(fleet.endurance[row]))
    if agent.back:
        return [
            LegRequest(
                start=delivery,
                goal=hub,
                depart=agent.depart,
                speed=speed,
                exempt=(hub, delivery),
                latest_arrival_endurance=agent.takeoff + endurance,
                radius=radius,
                constraints=constraints,
            )
        ]
    outbound = bool(fleet.outbound[row])
    wait = float(fleet.wait[row])
    h_back = heuristic_time(np.array(delivery), np.array(hub), "octile", vs, speed)
    tail = 0.0 if outbound else wait + h_back
    return [
        LegRequest(
            start=hub,
            goal=delivery,
            depart=t0,
            speed=speed,
            exempt=(hub, delivery),
            latest_arrival=_limit(float(fleet.deadline[row])),
            on_ground=True,
            airborne_budget=endurance - tail,
            radius=radius,
            goal_wait=0.0 if outbound else wait,
            constraints=constraints,
        )
        for t0 in takeoff_candidates(scenario, float(fleet.t_init[row]))
    ]


def _limit(value: float) -> float:
    return math.inf if math.isnan(value) else value


def _cell(c: np.ndarray) -> tuple[int, int, int]:
    return (int(c[0]), int(c[1]), int(c[2]))
