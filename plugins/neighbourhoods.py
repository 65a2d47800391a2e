"""Built-in LNS neighbourhood heuristics (the paper's Sec. 4.5, after MAPF-LNS2).

- ``collision-graph``: the paper's geometric conflict-based heuristic. Sample a conflicting
  UAV and take its connected component of the collision graph. At most ``N`` UAVs: grow it
  by random walks in 26-connected space-time from random points of members' paths, adding
  any UAV whose safety envelope a walk touches, until ``N`` or no new UAV turns up; more
  than ``N``: random-walk on the component's edges, collecting distinct UAVs until ``N``.
- ``random``: one conflicting UAV and ``N - 1`` others, uniformly.
- ``conflict-site``: the UAVs nearest the first conflict of a random conflicting pair, at
  its time (congestion at hubs and deliveries is where conflicts cluster).
- ``adaptive``: each iteration one of ``collision-graph``, ``blockers`` and ``conflict-site``,
  drawn with probability proportional to its weight; after the iteration, the weight of the
  one drawn moves towards the number of conflicting pairs its repair removed (MAPF-LNS2's
  adaptive LNS, the paper's suggested future work, Sec. 6).
- ``handovers`` (default): ``collision-graph``, except that once the number of conflicting
  pairs has not fallen for ``STALL`` iterations, while some conflicting pair are neighbouring
  handovers (deliveries closer than their separation, one must leave before the other
  arrives), every other iteration takes such a pair instead, with every UAV
  linked to it by neighbouring handovers that may overlap in time
  (:func:`~dtapp.solve.handover_clashes.neighbouring_group`), in the order that leaves the most
  slack (:func:`~dtapp.solve.handover_clashes.handover_order`); each is planned between the
  handover and the return of the one before it, with late entries
  (:func:`dtapp.solve.repair.handover_neighbours`). Then come the UAVs in the way of their free
  flights (as ``blockers``), then those that pass nearest their deliveries from the first
  take-off to the last deadline and handover, up to ``N``. Such UAVs can usually all be
  served only if each arrives about as early as it can, comes in on the side away from
  the one before just as that one leaves away from it, and finds its waiting place and way
  in free of the others: the repair has to replan all of them, the group first in the
  right order, which random walks and a random order hardly ever do.
  Until then, and with no such pair in conflict, it is ``collision-graph`` exactly (the
  same random draws).
- ``blockers``: a conflicting UAV, the UAVs it conflicts with, and the UAVs in the way of its
  free flight (its roundtrip planned as if alone), then of theirs, up to ``N``. A UAV whose
  deadline leaves no room for waiting is served only if what blocks its best path moves;
  the collision graph does not see those UAVs (they conflict with nobody), and random walks
  find them by chance only (after MAPF-LNS's agent-based neighbourhood, which random-walks
  along the agent's shortest path for the same purpose).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dtapp.hookspecs import hookimpl
from dtapp.registry import Registry
from dtapp.search.pruning import OFFSETS
from dtapp.solve.handover_clashes import handover_order, neighbouring_group, neighbouring_handovers
from dtapp.solve.neighbourhood import Led, Neighbourhood, RepairState
from dtapp.solve.roundtrip import handover_end

WALKS = 20
"""Random walks tried per missing UAV before the growth stops."""
WALK_STEPS = 30
"""Steps of one space-time random walk (each a 26-connected move or a wait)."""


def collision_graph(state: RepairState, size: int, rng: np.random.Generator) -> list[int]:
    conflicting = state.conflicting()
    seed = int(rng.choice(conflicting))
    component = state.component(seed)
    if len(component) > size:
        return _walk_on_graph(state, seed, size, rng)
    chosen = set(component)
    fleet, vs = state.scenario.fleet, state.scenario.grid.voxel_size
    buffer = state.scenario.safety_buffer
    failures = 0
    while len(chosen) < size and failures < WALKS:
        member = int(rng.choice(sorted(chosen)))
        path = state.paths[member]
        k = int(rng.integers(0, len(path)))
        cell, t = path.cells[k].astype(np.int64), float(path.times[k])
        speed, radius = float(fleet.speed[member]), float(fleet.radius[member])
        found = False
        for _ in range(WALK_STEPS):
            j = int(rng.integers(0, 27))
            if j < 26:
                nxt = cell + OFFSETS[j]
                if np.all(nxt >= 0) and np.all(nxt < state.scenario.grid.shape):
                    t += float(np.linalg.norm(OFFSETS[j])) * vs / speed
                    cell = nxt
            else:
                t += vs / speed  # wait
            rows, points = state.positions_at(t)
            if len(rows) == 0:
                continue
            reach = radius + fleet.radius[rows] + buffer
            near = np.linalg.norm(points - cell * vs, axis=1) <= reach
            new = [int(r) for r in rows[near] if int(r) not in chosen]
            if new:
                chosen.add(new[int(rng.integers(0, len(new)))])
                found = True
                break
        failures = 0 if found else failures + 1
    return sorted(chosen)


def _walk_on_graph(
    state: RepairState, start: int, size: int, rng: np.random.Generator
) -> list[int]:
    chosen, here = {start}, start
    steps = 0
    while len(chosen) < size and steps < 100 * size:
        others = sorted(state.graph[here])
        here = int(others[int(rng.integers(0, len(others)))])
        chosen.add(here)
        steps += 1
    return sorted(chosen)


def random_neighbourhood(state: RepairState, size: int, rng: np.random.Generator) -> list[int]:
    seed = int(rng.choice(state.conflicting()))
    rest = sorted(r for r in state.paths if r != seed)
    if not rest:
        return [seed]
    extra = rng.choice(len(rest), size=min(size - 1, len(rest)), replace=False)
    return sorted({seed, *(rest[int(i)] for i in extra)})


def conflict_site(state: RepairState, size: int, rng: np.random.Generator) -> list[int]:
    pairs = sorted(state.first_conflict)
    a, b = pairs[int(rng.integers(0, len(pairs)))]
    t, place = state.first_conflict[(a, b)]
    rows, points = state.positions_at(t)
    chosen = {a, b}
    if len(rows):
        order = np.argsort(np.linalg.norm(points - place, axis=1), kind="stable")
        for r in rows[order]:
            if len(chosen) >= size:
                break
            chosen.add(int(r))
    return sorted(chosen)


def blockers(state: RepairState, size: int, rng: np.random.Generator) -> list[int]:
    seed = int(rng.choice(state.conflicting()))
    chosen = [seed, *sorted(state.graph[seed])][:size]
    for row in list(chosen):
        for other in state.blockers(row):
            if len(chosen) >= size:
                return sorted(chosen)
            if other not in chosen:
                chosen.append(other)
    return sorted(chosen)


HANDOVER_REACH = 2
"""Voxel diagonals beyond the separation within which ``handovers`` takes the UAVs passing
a pair's deliveries: the second's waiting places and its way in lie within two moves."""


STALL = 10
"""Iterations without fewer conflicting pairs after which ``handovers`` starts taking
groups of neighbouring handovers (before, and for most plans throughout, the collision
graph removes such conflicts as well as any, and the groups' repairs cost more)."""


class Handovers:
    """The ``handovers`` heuristic's state over one run (see the module docstring)."""

    def __init__(self) -> None:
        self.fewest: int | None = None
        self.stalled = 0
        """Iterations since the number of conflicting pairs last fell."""

    def __call__(self, state: RepairState, size: int, rng: np.random.Generator) -> list[int]:
        pairs = len(state.first_conflict)
        if self.fewest is None or pairs < self.fewest:
            self.fewest, self.stalled = pairs, 0
        else:
            self.stalled += 1
        s = state.scenario
        neighbours = [p for p in sorted(state.first_conflict) if neighbouring_handovers(s, *p)]
        if self.stalled < STALL or not neighbours or rng.random() < 0.5:
            return collision_graph(state, size, rng)
        return handover_group(state, neighbours[int(rng.integers(0, len(neighbours)))][0], size)


def handover_group(state: RepairState, seed: int, size: int) -> list[int]:
    """``seed``'s group of neighbouring handovers in order, then their blockers and the
    traffic at their deliveries, up to ``size`` (see the module docstring)."""
    s = state.scenario
    fleet, vs = s.fleet, s.grid.voxel_size
    lead = handover_order(s, neighbouring_group(s, seed, sorted(state.paths)))[:size]
    t_lo = float(min(state.paths[r].times[0] for r in lead))
    t_hi = max(_handover_end(state, r) for r in lead)
    gaps: dict[int, float] = {}
    for r in lead:
        rows, least = state.closest_approach(fleet.delivery[r] * vs, t_lo, t_hi)
        sep = fleet.radius[rows] + fleet.radius[r] + s.safety_buffer
        for row, gap in zip(rows.tolist(), (least - sep).tolist(), strict=True):
            gaps[row] = min(gap, gaps.get(row, np.inf))
    reach = HANDOVER_REACH * float(np.sqrt(2.0)) * vs
    near = [row for g, row in sorted((g, row) for row, g in gaps.items() if g <= reach)]
    rest: list[int] = []
    for row in [*(b for r in lead for b in state.blockers(r)), *near]:
        if row not in lead and row not in rest:
            rest.append(row)
    return Led(lead + rest[: size - len(lead)], len(lead))


def _handover_end(state: RepairState, row: int) -> float:
    """The latest end of ``row``'s handover: its deadline (else its planned arrival) plus
    the wait."""
    fleet = state.scenario.fleet
    arrive = float(fleet.deadline[row])
    if not np.isfinite(arrive):
        path = state.paths[row]
        arrive = float(path.times[handover_end(state.scenario, row, path)])
    return arrive + float(fleet.wait[row])


ADAPTIVE_ARMS = ("collision-graph", "blockers", "conflict-site")
REACTION = 0.1
"""How far an arm's weight moves towards its last reward (MAPF-LNS2's reaction factor)."""
MIN_WEIGHT = 0.05
"""No arm's weight falls below this, so that each is still drawn now and then."""


class Adaptive:
    """The ``adaptive`` heuristic's state over one run (see the module docstring)."""

    def __init__(self) -> None:
        self.weights = np.ones(len(ADAPTIVE_ARMS))
        self._last: tuple[int, int] | None = None  # (arm, conflicting pairs before it)

    def __call__(self, state: RepairState, size: int, rng: np.random.Generator) -> list[int]:
        pairs = len(state.first_conflict)
        if self._last is not None:
            arm, before = self._last
            reward = max(0, before - pairs)
            w = (1.0 - REACTION) * self.weights[arm] + REACTION * reward
            self.weights[arm] = max(MIN_WEIGHT, w)
        arm = int(rng.choice(len(ADAPTIVE_ARMS), p=self.weights / self.weights.sum()))
        self._last = (arm, pairs)
        return _ARMS[ADAPTIVE_ARMS[arm]](state, size, rng)


def _factory(fn: Neighbourhood) -> Callable[[], Neighbourhood]:
    return lambda: fn


@hookimpl
def dtapp_register_neighbourhoods(registry: Registry) -> None:
    registry.add(
        "collision-graph",
        _factory(collision_graph),
        "paper Sec. 4.5: component + space-time random walks",
    )
    registry.add(
        "random", _factory(random_neighbourhood), "one conflicting UAV and N-1 others, uniformly"
    )
    registry.add(
        "conflict-site", _factory(conflict_site), "the UAVs nearest a conflict, at its time"
    )
    registry.add(
        "adaptive",
        Adaptive,
        "MAPF-LNS2's adaptive choice among collision-graph, blockers and conflict-site",
    )
    registry.add(
        "handovers",
        Handovers,
        "collision-graph, and once it stalls, every other time a conflicting group of "
        "neighbouring handovers, in order, with the UAVs in their way",
    )
    registry.add(
        "blockers",
        _factory(blockers),
        "a conflicting UAV, its partners and the UAVs in the way of their free flights",
    )


_ARMS: dict[str, Neighbourhood] = {
    "collision-graph": collision_graph,
    "blockers": blockers,
    "conflict-site": conflict_site,
}

__all__ = [
    "Adaptive",
    "Handovers",
    "blockers",
    "collision_graph",
    "conflict_site",
    "handover_group",
    "random_neighbourhood",
]
