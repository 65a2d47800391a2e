"""Built-in LNS neighbourhood heuristics (the paper's Sec. 4.5, after MAPF-LNS2).

- ``collision-graph``: the paper's geometric conflict-based heuristic. Sample a conflicting
  UAV and take its connected component of the collision graph. At most ``N`` UAVs: grow it
  by random walks in 26-connected space-time from random points of members' paths, adding
  any UAV whose safety envelope a walk touches, until ``N`` or no new UAV turns up; more
  than ``N``: random-walk on the component's edges, collecting distinct UAVs until ``N``.
- ``random``: one conflicting UAV and ``N - 1`` others, uniformly.
- ``conflict-site``: the UAVs nearest the first conflict of a random conflicting pair, at
  its time (congestion at hubs and deliveries is where conflicts cluster).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from dtapp.hookspecs import hookimpl
from dtapp.pruning import OFFSETS
from dtapp.registry import Registry
from dtapp.repair import Neighbourhood, RepairState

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


__all__ = ["collision_graph", "conflict_site", "random_neighbourhood"]
