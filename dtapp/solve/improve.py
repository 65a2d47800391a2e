"""Flowtime improvement after the first conflict-free plan (MAPF-LNS's anytime phase).

Not in the paper, whose Algorithm 3 stops at the first conflict-free plan: there, the delay a
UAV takes for traffic is fixed by where prioritised planning put it. Once the plan is
conflict-free, the time left (``PlanConfig.improve`` seconds at most) goes to large
neighbourhood search on flowtime, as in MAPF-LNS (Li et al., IJCAI 2021):

1. a *delayed* UAV is drawn, with weight its flowtime above its lower bound, less for each
   earlier failed try (``1 / (1 + failures)^2``, and not at all after ``IMPROVE_TRIES``);
   once its *free flight* (its roundtrip planned as if it flew alone) is known, the weight
   is its flowtime above that instead, and a UAV as fast as it would be alone is not drawn
   again;
2. the neighbourhood is that UAV and the UAVs whose paths conflict with its free flight
   (those in its way), up to ``IMPROVE_SIZE`` (:func:`delay_neighbourhood`; adding the UAVs
   in *their* way too made the iterations slower and rarer to succeed: MCS-1000, 45 s,
   1.0623 against 1.0547 x the bound);
3. the delayed UAV is replanned first, so that it takes its free flight where the rest of
   the plan allows, then the others in a seeded random order;
4. the new paths are kept only if every one is conflict-free and the neighbourhood's
   flowtime went down; otherwise the old paths are restored.

So every plan the phase passes through is conflict-free, and the flowtime never grows.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.conflicts import ConflictIndex, ConflictPairs
from dtapp.model import lower_bound_times
from dtapp.solve.bookkeeping import conflict_index
from dtapp.solve.free_flights import FreeFlights
from dtapp.solve.repair import Delayed, repair
from dtapp.solve.report import flowtime
from dtapp.solve.run import Run

IMPROVE_EXPANSIONS = 5_000
"""Expansions a replanned UAV's search may take in the improvement phase; a search that
needs more (one that has to exhaust every conflict-free state) ends the try. MCS-1000: a
conflict-free search there takes about 1,000; over 200 iterations, caps of 2,000, 5,000 and
10,000 took 37, 49 and 93 s to reach 1.0570, 1.0527 and 1.0490 x the bound, and at equal
time 5,000 was ahead (``benchmarks/results/solver.md``)."""
IMPROVE_SIZE = 20
"""UAVs replanned per improvement iteration at most: the delayed one and those in its way
(rarely more than 20; 10 reached 1.0583 where 20 reached 1.0570, over 200 iterations)."""
IMPROVE_TRIES = 3
"""Failed tries after which a delayed UAV is no longer drawn (so the phase ends, before its
time is up, once nothing is left to try)."""
GAIN_TOL = 1e-6
"""Seconds of flowtime a neighbourhood must save for its new paths to be kept."""


def pick_delayed(
    excess: NDArray[np.float64], failures: NDArray[np.int64], rng: np.random.Generator
) -> int | None:
    """A row drawn with weight ``excess / (1 + failures)^2`` (excess: seconds of flowtime
    above the UAV's bound; 0 for UAVs not to be drawn), none after ``IMPROVE_TRIES``
    failures; None when no weight is left."""
    weight = np.where(
        failures < IMPROVE_TRIES, np.maximum(excess, 0.0) / (1.0 + failures) ** 2, 0.0
    )
    total = float(weight.sum())
    if not total > GAIN_TOL:
        return None
    return int(rng.choice(len(weight), p=weight / total))


def delay_neighbourhood(seed: int, in_the_way: list[int]) -> list[int]:
    """``seed`` and the first ``IMPROVE_SIZE - 1`` UAVs in its way."""
    return [seed, *(row for row in in_the_way if row != seed)][:IMPROVE_SIZE]


class Improvement:
    """The flowtime phase on a conflict-free plan."""

    def __init__(
        self,
        run: Run,
        index: ConflictIndex,
        free: FreeFlights,
        no_pairs: ConflictPairs,
        order: list[int],
        flowtime: float,
    ) -> None:
        self.run = run
        self.index = index
        self.free = free
        self.no_pairs = no_pairs
        self.order = order
        self.flowtime = flowtime
        """The current plan's flowtime."""
        fleet = run.scenario.fleet
        self.bound = lower_bound_times(fleet, run.scenario.grid.voxel_size)
        self.excess = np.zeros(len(fleet))
        for row in run.paths:
            self._update(row)
        self.failures = np.zeros(len(fleet), np.int64)
        self.iterations = 0
        self.accepted = 0
        self.history: list[tuple[float, float]] = []
        """Planning seconds and flowtime after each kept improvement."""

    def _update(self, row: int) -> None:
        # the flowtime above the free flight's once that is known, else above the bound
        alone = self.free.known(row)
        end = self.run.paths[row].times[-1]
        if alone is not None:
            self.excess[row] = max(end - alone.times[-1], 0.0)
        else:
            self.excess[row] = end - self.run.scenario.fleet.t_init[row] - self.bound[row]

    def steps(self, until: float) -> Iterator[bool]:
        """Improvement iterations until ``until`` (planning seconds), the iteration cap, or
        no UAV left to draw; yields whether each iteration's new paths were kept."""
        run = self.run
        cap = run.config.max_iterations
        while run.elapsed() < until and (cap is None or self.iterations < cap):
            seed = pick_delayed(self.excess, self.failures, run.rng)
            if seed is None:
                return
            alone = self.free.path(seed)
            if alone is None or alone.times[-1] >= run.paths[seed].times[-1] - GAIN_TOL:
                self.excess[seed] = 0.0  # as fast as it would be alone: nothing to gain
                continue
            self._update(seed)
            self.iterations += 1
            chosen = delay_neighbourhood(seed, self.free.blockers(self.index, seed))
            _, accepted = repair(
                run,
                self.index,
                self.no_pairs,
                chosen,
                self.order,
                Delayed(seed, IMPROVE_EXPANSIONS, GAIN_TOL),
            )
            if accepted:
                self.accepted += 1
                self.index = conflict_index(run)
                for row in chosen:
                    self._update(row)
                self.flowtime = flowtime(run.scenario, run.paths)
                self.history.append((run.elapsed(), self.flowtime))
            else:
                self.failures[seed] += 1
            yield accepted
