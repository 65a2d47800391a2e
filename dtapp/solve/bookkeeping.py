"""The conflict bookkeeping of the LNS repair (the paper's Sec. 4.5): the plan's conflicting
pairs (rule 5) from the fleet conflict kernel, the collision graph they make, and the index of
the other UAVs' paths that a replanned UAV's new path is queried against, so that after a
repair only the replanned UAVs' conflicts are counted again (:func:`recount`).
"""

from __future__ import annotations

import numpy as np

from dtapp.formats.tolerances import SEPARATION_TOL
from dtapp.kernels.conflicts import ConflictIndex, ConflictPairs, find_conflicts
from dtapp.model import Scenario, UavPath
from dtapp.segments import fleet_segments, path_segments
from dtapp.solve.run import Run


def conflict_pairs(scenario: Scenario, paths: dict[int, UavPath], rows: list[int]) -> ConflictPairs:
    """Conflicting pairs (rule 5) among the paths of ``rows``."""
    segments = fleet_segments([paths[r] for r in rows], rows, scenario.grid.voxel_size)
    return find_conflicts(segments, scenario.fleet.radius, scenario.safety_buffer, SEPARATION_TOL)


def all_pairs(run: Run) -> ConflictPairs:
    return conflict_pairs(run.scenario, run.paths, sorted(run.paths))


def conflict_index(run: Run) -> ConflictIndex:
    rows = sorted(run.paths)
    segments = fleet_segments([run.paths[r] for r in rows], rows, run.scenario.grid.voxel_size)
    return ConflictIndex(
        segments, run.scenario.fleet.radius, run.scenario.safety_buffer, SEPARATION_TOL
    )


def collision_graph(
    pairs: ConflictPairs,
) -> tuple[dict[int, set[int]], dict[tuple[int, int], tuple[float, np.ndarray]]]:
    graph: dict[int, set[int]] = {}
    first: dict[tuple[int, int], tuple[float, np.ndarray]] = {}
    for a, b, t, pa in zip(
        pairs.a.tolist(), pairs.b.tolist(), pairs.time.tolist(), pairs.pos_a, strict=True
    ):
        graph.setdefault(a, set()).add(b)
        graph.setdefault(b, set()).add(a)
        first[(a, b)] = (t, pa)
    return graph, first


def recount(
    run: Run, index: ConflictIndex, pairs: ConflictPairs, chosen: list[int]
) -> ConflictPairs:
    """The plan's conflicting pairs after replanning ``chosen``, checking only their paths."""
    vs = run.scenario.grid.voxel_size
    fleet = run.scenario.fleet
    involved = set(chosen)
    keep = np.array(
        [
            a not in involved and b not in involved
            for a, b in zip(pairs.a.tolist(), pairs.b.tolist(), strict=True)
        ],
        bool,
    )
    parts_a, parts_b, parts_t = [pairs.a[keep]], [pairs.b[keep]], [pairs.time[keep]]
    parts_pa, parts_pb = [pairs.pos_a[keep]], [pairs.pos_b[keep]]
    for r in chosen:
        index.set_active(r, False)
    try:
        for r in chosen:
            hits = index.query(
                path_segments(run.paths[r], r, vs), float(fleet.radius[r]), exclude=r
            )
            a = np.minimum(hits.a, hits.b).astype(np.int32)
            b = np.maximum(hits.a, hits.b).astype(np.int32)
            swap = hits.a > hits.b
            parts_a.append(a)
            parts_b.append(b)
            parts_t.append(hits.time)
            parts_pa.append(np.where(swap[:, None], hits.pos_b, hits.pos_a))
            parts_pb.append(np.where(swap[:, None], hits.pos_a, hits.pos_b))
    finally:
        for r in chosen:
            index.set_active(r, True)
    among = conflict_pairs(run.scenario, run.paths, chosen)
    parts_a.append(among.a)
    parts_b.append(among.b)
    parts_t.append(among.time)
    parts_pa.append(among.pos_a)
    parts_pb.append(among.pos_b)
    a, b = np.concatenate(parts_a), np.concatenate(parts_b)
    order = np.lexsort((b, a))
    return ConflictPairs(
        a=a[order],
        b=b[order],
        time=np.concatenate(parts_t)[order],
        pos_a=np.concatenate(parts_pa)[order],
        pos_b=np.concatenate(parts_pb)[order],
    )
