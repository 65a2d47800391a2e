"""The one configuration object of a planning run; the CLI and the benchmark harness build it.

Parts are chosen by their registered names (see ``dtapp plugins``), so an ablation is a
different config, not a different code path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Acceptance = Literal["fewer-pairs", "all-planned", "conflict-free"]
Priority = Literal["auto", "deadline", "t-init"]


@dataclass(frozen=True)
class PlanConfig:
    """How to plan a scenario (DTAPP-IICR, the paper's Sec. 4.4-4.5)."""

    solver: str = "dtapp-iicr"
    """Multi-agent solver: ``dtapp-iicr`` (prioritised planning + LNS repair) or ``pp``."""
    planner: str = "sfipp-st"
    """Single-agent leg planner (``sfipp-st`` compiled, ``sfipp-st-reference`` Python)."""
    pruning: str = "directional"
    """Neighbour pruning rule of the leg search (:mod:`dtapp.plugins.pruning`):
    ``directional`` (default: Algorithm 2's alignment, the pruned neighbours deferred to the
    least ``f`` they can reach, so legs are as short as without pruning),
    ``directional-defer`` (deferred behind every other node: faster on some maps, detours
    behind walls), ``directional-paper`` (Algorithm 2 literally) or ``none``."""
    heuristic: Literal["octile", "euclidean"] = "octile"
    """Leg search heuristic: octile distance (default) or the paper's straight line."""
    landmarks: Literal["auto", "off"] = "auto"
    """Hub distance fields as ALT landmarks (:mod:`dtapp.search.landmarks`): ``auto`` uses them
    when the scenario has at most 7 distinct hubs (a city's depots), ``off`` never."""
    priority: Priority = "auto"
    """Order of the initial plan (and of each repair with ``repair_order="priority"``):
    ``deadline`` (earliest deadline first; UAVs without one after those with one, by
    ``t_init``), ``t-init`` (the paper's urgency, the start time) or ``auto`` (default:
    ``t-init`` where hubs are shared, by at least ``SHARED_HUB_LOAD`` UAVs per hub on
    average, else ``deadline``; see :func:`dtapp.solve.priority.priority_order`). Ties in a seeded
    random order."""
    neighbourhood: str = "handovers"
    """LNS neighbourhood heuristic (``dtapp plugins``): ``handovers`` (default:
    ``collision-graph``, the paper's, and once the repair stalls, every other time while
    some conflict, a group of neighbouring handovers with the traffic at their
    deliveries), ``collision-graph``, ``random``, ``conflict-site``, ``blockers``,
    ``adaptive``."""
    neighbourhood_size: int = 10
    """UAVs replanned per LNS iteration (the paper's N)."""
    acceptance: Acceptance = "fewer-pairs"
    """When a repair is kept: ``fewer-pairs`` (MAPF-LNS2: every replanned UAV found a path
    and the number of conflicting pairs did not grow), ``all-planned`` (the paper, literally:
    every replanned UAV found a path) or ``conflict-free`` (the paper's other reading: every
    replanned path is free of conflicts with the paths kept so far)."""
    repair_order: Literal["random", "priority"] = "random"
    """Order in which a neighbourhood's UAVs are replanned: a seeded random order each
    iteration (default, as MAPF-LNS2: the same order would keep rebuilding the same plan) or
    the priority order (the paper)."""
    blocked_arrivals: bool = True
    """Order conflict-free states of the leg search no earlier than the goal's first instant
    at which a conflict-free arrival is possible (:mod:`dtapp.search.goal_windows`; the order
    only, never a prune); ``False``: the paper's order ``(c, f)`` alone."""
    window_takeoff: bool = True
    """Delay the take-off of an outbound leg whose delivery is busy to the delivery's first
    clear window, and one that takes off into traffic to the hub's next clear window
    (:mod:`dtapp.solve.roundtrip`); ``False``: the paper's take-off."""
    interleave_handovers: bool = True
    """In a repair led by two neighbouring handovers (the ``handovers`` heuristic), plan the
    second between the first's handover and its return, with late entries
    (:func:`dtapp.solve.repair.handover_neighbours`); ``False``: each roundtrip whole."""
    repair_expansions: int = 0
    """Expansions a replanned UAV's search may take in a repair before the UAV keeps its
    old path (0: no cap)."""
    handover_clashes: Literal["reject", "plan"] = "reject"
    """Pairs of UAVs whose handovers provably cannot both be served
    (:mod:`dtapp.solve.handover_clashes`): ``reject`` the one later in the priority order before
    planning (default), or ``plan`` both and leave their conflict to the repair (the
    paper)."""
    improve: float = 0.0
    """Seconds of flowtime improvement after the first conflict-free plan (within the time
    limit; :mod:`dtapp.solve.improve`; ``dtapp-iicr`` only): MAPF-LNS's anytime phase, not in the
    paper. 0 (default): stop at the first conflict-free plan, as the paper does, so that a
    run's time is its time to a solution. With ``max_iterations``, the phase also stops
    after that many iterations."""
    time_limit: float = 300.0
    """Seconds of planning (interpreter start and kernel compilation excluded)."""
    seed: int = 0
    """Seeds the tie-break of equal start times and the LNS's random choices."""
    max_iterations: int | None = None
    """Cap on LNS iterations (with a seed, makes a run reproducible whatever the machine)."""
    max_traffic_wait: float = 120.0
    """Longest wait for traffic the leg search considers before one move (seconds)."""
    heuristic_weight: float = 1.0
    """Weight ``w >= 1`` of the heuristic in the leg search's order ``(c, g + w h)`` (1: the
    paper's order; see :class:`~dtapp.search.legs.SearchOptions`)."""
    batch_window: float | None = None
    """Batch CBS/ECBS (``cbs``, ``ecbs``): seconds of ``t_init`` grouped into one batch
    (``None``: :data:`dtapp.solve.cbs.DEFAULT_BATCH_WINDOW`, a minute; ``inf``: one batch)."""
    focal_weight: float = 1.2
    """ECBS's suboptimality bound ``W >= 1`` (both levels; Barer et al.'s usual 1.2)."""
    max_nodes: int = 200_000
    """Batch CBS/ECBS: constraint-tree nodes expanded per batch before it ends ``failed``."""

    def __post_init__(self) -> None:
        if self.neighbourhood_size < 1:
            raise ValueError(f"--neighbourhood-size: must be >= 1, got {self.neighbourhood_size}")
        if not self.time_limit > 0:
            raise ValueError(f"--time-limit: must be > 0, got {self.time_limit}")
        if self.max_iterations is not None and self.max_iterations < 0:
            raise ValueError(f"--max-iterations: must be >= 0, got {self.max_iterations}")
        if not self.heuristic_weight >= 1.0:
            raise ValueError(f"--heuristic-weight: must be >= 1, got {self.heuristic_weight}")
        if not self.max_traffic_wait >= 0.0:
            raise ValueError(f"--max-traffic-wait: must be >= 0, got {self.max_traffic_wait}")
        if self.repair_expansions < 0:
            raise ValueError(f"--repair-expansions: must be >= 0, got {self.repair_expansions}")
        if not self.improve >= 0.0:
            raise ValueError(f"--improve: must be >= 0, got {self.improve}")
        if self.batch_window is not None and not self.batch_window > 0:
            raise ValueError(f"--batch-window: must be > 0, got {self.batch_window}")
        if not self.focal_weight >= 1.0:
            raise ValueError(f"--focal-weight: must be >= 1, got {self.focal_weight}")
        if self.max_nodes < 1:
            raise ValueError(f"--max-nodes: must be >= 1, got {self.max_nodes}")
        if self.seed < 0:
            raise ValueError(f"--seed: must be >= 0, got {self.seed}")
