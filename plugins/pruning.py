"""Built-in neighbour pruning rules (the paper's Sec. 4.2, Algorithm 2).

``directional`` (the default): the alignment test of Algorithm 2 — a neighbour is
promising when its direction sector matches the goal's in the XY plane (same quadrant, or
the same cardinal axis), or when it climbs or descends towards the goal's level — with the
pruned neighbours deferred to the least ``f`` they can reach (policy ``partial``, see
:mod:`dtapp.search.pruning`): complete, and its legs are as short as without pruning.
``directional-defer`` is the same table with the pruned neighbours deferred behind every
other node of as few conflicts (policy ``defer``; complete, not optimal: legs up to 2.1
times the optimum on the MovingAI 3D maps); kept for ablations. ``directional-paper`` is the
same table with Algorithm 2's literal fallback (all 26 neighbours only when no free
neighbour is aligned), which can fail behind a U-shaped wall although a path exists; kept
for ablations. ``none`` expands all 26 neighbours.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dtapp.hookspecs import hookimpl
from dtapp.registry import Registry
from dtapp.search.pruning import OFFSETS, SECTORS, PruningTable


def directional_keep() -> NDArray[np.bool_]:
    """Algorithm 2's alignment conditions as a (sector x offset) table."""
    g = SECTORS[:, None, :]  # goal sector, broadcast over offsets
    n = OFFSETS[None, :, :]  # neighbour sector = the offset itself
    gx, gy, gz = g[..., 0], g[..., 1], g[..., 2]
    nx, ny, nz = n[..., 0], n[..., 1], n[..., 2]
    quadrant = (nx == gx) & (ny == gy)
    along_x = (nx == gx) & (nx != 0) & (ny == 0)
    along_y = (ny == gy) & (ny != 0) & (nx == 0)
    vertical = (nz == gz) & (nz != 0)
    return np.asarray(quadrant | along_x | along_y | vertical, dtype=np.bool_)


def directional() -> PruningTable:
    return PruningTable(directional_keep(), "partial")


def directional_defer() -> PruningTable:
    return PruningTable(directional_keep(), "defer")


def directional_paper() -> PruningTable:
    return PruningTable(directional_keep(), "fallback")


def no_pruning() -> PruningTable:
    return PruningTable(np.ones((27, 26), dtype=np.bool_), "defer")


@hookimpl
def dtapp_register_pruning_rules(registry: Registry) -> None:
    registry.add(
        "directional",
        directional,
        "Alg. 2 alignment, pruned neighbours deferred to their least f (optimal)",
    )
    registry.add(
        "directional-defer",
        directional_defer,
        "Alg. 2 alignment, pruned neighbours deferred behind every other node",
    )
    registry.add(
        "directional-paper",
        directional_paper,
        "Alg. 2 exactly: fall back to all 26 if none aligned",
    )
    registry.add("none", no_pruning, "expand all 26 neighbours")
