"""One LNS repair (the paper's Sec. 4.5): the chosen UAVs leave the soft obstacles, are
replanned one by one in priority order, each new path a soft obstacle for the next, and the
repair is kept or rolled back by ``config.acceptance`` (:class:`~dtapp.config.PlanConfig`).

A neighbourhood may lead with rows to be replanned first (:class:`~dtapp.solve.neighbourhood.
Led`); when it leads with neighbouring handovers (the ``handovers`` heuristic), each is
interleaved with the one before it (``config.interleave_handovers``, not in the paper): it is
planned, with late entries, while that one shows only its outbound flight and handover, and
that one's return is planned after it (:func:`handover_neighbours`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

from dtapp.kernels.conflicts import ConflictIndex, ConflictPairs
from dtapp.segments import path_segments
from dtapp.solve.bookkeeping import recount
from dtapp.solve.handover_clashes import neighbouring_handovers
from dtapp.solve.neighbourhood import Led
from dtapp.solve.run import CAPPED, Run


@dataclass(frozen=True)
class Delayed:
    """A repair of the improvement phase (:mod:`dtapp.solve.improve`): ``row`` is replanned
    first, each search capped at ``cap`` expansions, and the new paths are kept only if all
    are conflict-free and save more than ``min_gain`` seconds of flowtime."""

    row: int
    cap: int
    min_gain: float


def repair(
    run: Run,
    index: ConflictIndex,
    pairs: ConflictPairs,
    chosen: list[int],
    order: list[int],
    delayed: Delayed | None = None,
) -> tuple[ConflictPairs, bool]:
    """Replan ``chosen``; keep the new paths (True) or restore the old ones (False).

    With ``delayed`` (the improvement phase), its row is replanned first, under its cap and
    its acceptance (:class:`Delayed`)."""
    improving = delayed is not None
    interleaved = {} if improving else handover_neighbours(run, chosen)
    rank = {row: k for k, row in enumerate(order)}
    lead = [r for r in chosen[: chosen.lead] if r in run.paths] if isinstance(chosen, Led) else []
    chosen = sorted((set(chosen) & set(run.paths)) - set(lead), key=rank.__getitem__)
    if run.config.repair_order == "random":
        chosen = [chosen[int(k)] for k in run.rng.permutation(len(chosen))]
    chosen = lead + chosen
    if delayed is not None:
        chosen = [delayed.row, *(r for r in chosen if r != delayed.row)]
    cap = delayed.cap if delayed is not None else run.config.repair_expansions or None
    returns_after = {second: first for first, second in interleaved.items()}
    old = {r: run.paths[r] for r in chosen}
    old_conflicts = {r: (run.conflicts[r], run.return_conflicts[r]) for r in chosen}
    for r in chosen:
        run.soft.remove(r)
        del run.paths[r]
    strict = improving or run.config.acceptance == "conflict-free"

    def replanned(r: int) -> bool:
        """Plan ``r`` (out of the store): whether the repair may go on."""
        path = run.plan_one(r, cap=cap, late_entries=r in returns_after)
        if path is None and run.rejected.get(r) == CAPPED and not improving:
            del run.rejected[r]  # kept as it was: its search ran out of expansions
            path = run.paths[r] = old[r]
            run.conflicts[r], run.return_conflicts[r] = old_conflicts[r]
            run.soft.insert(r, path_segments(old[r], r, run.scenario.grid.voxel_size))
        if path is None:
            run.rejected.pop(r, None)  # it was served before: this is a failed repair only
            return False
        if r in interleaved:
            run.show_until_handover_end(r, interleaved[r])
        return not (strict and run.conflicts[r] > 0)

    ok = True
    for r in chosen:
        ok = replanned(r)
        if ok and r in returns_after:
            first = returns_after[r]
            run.replan_return(first)
            if strict:
                ok = run.conflicts[first] == 0
            elif run.return_conflicts[first] > 0:
                # no return keeps clear of r: plan r again, seeing the whole of first's (the
                # recount settles the pair; first's count may still hold it)
                run.soft.remove(r)
                del run.paths[r]
                ok = replanned(r)
        if not ok:
            break
    new_pairs = pairs
    if ok:
        new_pairs = recount(run, index, pairs, chosen)
        if delayed is not None:
            gain = sum(old[r].times[-1] - run.paths[r].times[-1] for r in chosen)
            ok = not len(new_pairs) and gain > delayed.min_gain
        elif run.config.acceptance == "fewer-pairs" and len(new_pairs) > len(pairs):
            ok = False
    if not ok:
        for r in chosen:
            run.soft.remove(r)
            run.paths.pop(r, None)
        for r in chosen:
            run.paths[r] = old[r]
            run.conflicts[r], run.return_conflicts[r] = old_conflicts[r]
            run.soft.insert(r, path_segments(old[r], r, run.scenario.grid.voxel_size))
        return pairs, False
    return new_pairs, True


def handover_neighbours(run: Run, chosen: list[int]) -> dict[int, int]:
    """``{first: second}`` for each two consecutive rows ``chosen`` leads with (the
    ``handovers`` heuristic's pick, :class:`~dtapp.solve.neighbourhood.Led`) that are neighbouring
    handovers, when ``config.interleave_handovers`` is on: the second is planned between the
    first's handover and its return, with late entries (a chain of them in turn).

    One of two such UAVs must leave before the other arrives; when the second's deadline
    leaves little room, it must come in on the side away from the first as the first leaves
    away from it. Planned one after the other, the first's return (planned with its outbound,
    before the second exists) takes any of its equally short routes, often one that closes
    that window; planned after the second, it keeps clear of it. The second must hover out
    of the first's reach until the handover ends, which the search tries only with late
    entries (:attr:`~dtapp.search.legs.SearchOptions.late_entries`)."""
    if not run.config.interleave_handovers or not isinstance(chosen, Led):
        return {}
    lead = [r for r in chosen[: chosen.lead] if r in run.paths]
    return {
        first: second
        for first, second in itertools.pairwise(lead)
        if neighbouring_handovers(run.scenario, first, second)
    }
