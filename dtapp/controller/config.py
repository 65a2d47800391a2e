"""How the controller decides (FORMATS.md, "Request streams"): the batch window, the planner
each batch runs, and its limits, counted in iterations and expansions so that the same
stream and seed give the same decisions."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from dtapp.config import PlanConfig

DEFAULT_BATCH_WINDOW = 10.0
"""Seconds of the map's clock per batch: requests that arrive within one window are
decided together at its end (windows aligned to multiples of it). Ten seconds keeps a
request's wait for its decision short against the minutes of lead an operator gives, and
gathers the few requests of a busy minute so that the repair can settle them together."""


INITIAL_PLANS = ("sequential", "by-hub")


def _batch_planner() -> PlanConfig:
    # No wall-clock limit (decisions must not depend on the machine's speed): the repair is
    # capped in iterations and each repair search in expansions instead. A batch holds a
    # few UAVs, so the neighbourhood is small. The leg search's order weighs its heuristic
    # by 1.5: with hundreds of approved flights in the air, the paper's order (1.0) spends
    # hundreds of thousands of expansions proving the earliest arrival among the
    # conflict-free legs, where the weighted order finds a conflict-free one in a few
    # hundred, arriving at most 1.5 times the remaining flight time later.
    return PlanConfig(
        time_limit=math.inf,
        max_iterations=10,
        neighbourhood_size=4,
        repair_expansions=25_000,
        heuristic_weight=1.5,
    )


@dataclass(frozen=True)
class ControllerConfig:
    """The controller's settings; ``plan`` is the batch planner's (solver, heuristics)."""

    batch_window: float = DEFAULT_BATCH_WINDOW
    """Seconds per batch; 0: every request decided alone when it arrives (first come, first
    served, Ho et al.'s comparison)."""
    plan: PlanConfig = field(default_factory=_batch_planner)
    """The batch's planner: ``solver`` (``dtapp-iicr`` or ``pp``), its heuristics, and
    ``max_iterations`` / ``repair_expansions`` as the batch's limits. ``time_limit`` is a
    wall-clock cap per batch for live use: with a finite one the decisions depend on the
    machine's speed."""
    max_expansions: int = 100_000
    """Expansions one leg search may take before the request is rejected (its search is then
    inconclusive; a deterministic bound on a decision's time)."""
    initial: str = "sequential"
    """The batch's initial plan: ``sequential``, the paper's (every new UAV in the batch's
    order, against the ones before it), or ``by-hub`` (:mod:`dtapp.controller.initial`: each
    hub's UAVs apart from the others', then merged), which a second process can share."""
    hubs: tuple[tuple[int, int, int], ...] = ()
    """Hub cells known in advance (``--hubs``): their landmark fields are computed when the
    controller starts (:meth:`~dtapp.controller.Controller.prime`), not in the batch of
    their first request. They take part in every search's heuristic from the first batch on,
    so they are part of the settings the decisions depend on."""

    def __post_init__(self) -> None:
        if not (self.batch_window >= 0 and math.isfinite(self.batch_window)):
            raise ValueError(f"--batch-window: must be >= 0 and finite, got {self.batch_window}")
        if self.plan.solver not in ("dtapp-iicr", "pp"):
            raise ValueError(
                f"--solver: the controller plans batches with dtapp-iicr or pp, got "
                f"{self.plan.solver!r}"
            )
        if self.initial not in INITIAL_PLANS:
            raise ValueError(
                f"--initial-plan: one of {', '.join(INITIAL_PLANS)}, got {self.initial!r}"
            )
        if self.max_expansions < 1:
            raise ValueError(f"--max-expansions: must be >= 1, got {self.max_expansions}")
        for k, hub in enumerate(self.hubs):
            if len(hub) != 3 or not all(type(v) is int for v in hub):
                raise ValueError(f"--hubs: [{k}]: must be 3 integers (a cell), got {hub!r}")

    def window_end(self, t: float) -> float:
        """The decision time of a request received at ``t``: the end of its window."""
        if self.batch_window == 0:
            return t
        k = math.ceil(t / self.batch_window)
        while k * self.batch_window < t:  # a window length no binary float holds exactly
            k += 1
        return k * self.batch_window
