"""The planning order of prioritised planning (the paper's Alg. 3, lines 1-3): urgency by
start time, or earliest deadline first where the UAVs do not share hubs."""

from __future__ import annotations

import numpy as np

from dtapp.config import PlanConfig, Priority
from dtapp.model import Scenario

SHARED_HUB_LOAD = 10
"""UAVs per distinct hub, on average, from which ``priority="auto"`` orders by ``t_init``."""


def priority_order(scenario: Scenario, seed: int, by: Priority = PlanConfig.priority) -> list[int]:
    """The planning order (Alg. 3, lines 1-3): by ``t_init`` (the paper's urgency) or
    earliest deadline first with ``t_init`` breaking ties (no deadline sorts last); the
    remaining ties in a seeded random order. ``auto``: by ``t_init`` where hubs are shared
    (``SHARED_HUB_LOAD``), else by deadline.

    A UAV planned early keeps its shortest flight; one planned late waits for the traffic
    where it meets it, which works when the traffic it meets was planned before it and is
    over by then. Where many UAVs share a hub (a city's depots), they meet at take-off, and
    the start-time order lets each wait on the ground for those before it. Where each UAV
    has its own hub (MCS), they meet at the deliveries, and the deadline (``t_init`` plus
    a multiple of the flight time) orders them much as their handovers are ordered: a
    short mission's deadline leaves it seconds of slack, and planned after a long mission
    that started earlier but hands over later, it often cannot wait. MCS-1000: 13-17
    conflicting pairs after the initial plan by deadline, 46-60 by ``t_init``; city-500
    (whose deadlines include the wait for every NFZ to close, so say little about
    urgency): 4 by ``t_init``, 10 by deadline (``benchmarks/results/solver.md``)."""
    fleet = scenario.fleet
    rng = np.random.default_rng(seed)
    tie = rng.permutation(len(fleet))
    if by == "auto":
        hubs = len(np.unique(fleet.hub, axis=0)) if len(fleet) else 1
        by = "t-init" if len(fleet) >= SHARED_HUB_LOAD * hubs else "deadline"
    if by == "t-init":
        return [int(r) for r in np.lexsort((tie, fleet.t_init))]
    deadline = np.where(np.isnan(fleet.deadline), np.inf, fleet.deadline)
    return [int(r) for r in np.lexsort((tie, fleet.t_init, deadline))]
