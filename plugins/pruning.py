"""Built-in neighbour pruning rules (the paper's Sec. 4.2, Algorithm 2).

``directional``: the alignment test of Algorithm 2 — a neighbour is promising when its
direction sector matches the goal's in the XY plane (same quadrant, or the same cardinal
axis), or when it climbs or descends towards the goal's level — with pruned neighbours
*deferred* (complete: expanded when nothing better is left). ``directional-paper`` is the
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
    return PruningTable(directional_keep(), "defer")


def directional_paper() -> PruningTable:
    return PruningTable(directional_keep(), "fallback")


def no_pruning() -> PruningTable:
    return PruningTable(np.ones((27, 26), dtype=np.bool_), "defer")


@hookimpl
def dtapp_register_pruning_rules(registry: Registry) -> None:
    registry.add("directional", directional, "Alg. 2 alignment, pruned neighbours deferred")
    registry.add(
        "directional-paper",
        directional_paper,
        "Alg. 2 exactly: fall back to all 26 if none aligned",
    )
    registry.add("none", no_pruning, "expand all 26 neighbours")
