"""What a neighbour pruning rule hands the search: a table, not a callback (paper Sec. 4.2).

The search expands the 26 neighbour offsets of :data:`OFFSETS` in that fixed order. A rule
is a ``27 x 26`` boolean table: row = the goal's direction sector ``sign(goal - here)``
(index :func:`sector_index`), column = a neighbour offset, ``True`` = the neighbour is
"promising" and expanded at once. The search itself applies the state-dependent parts of
Algorithm 2 — the goal is always kept, waiting is always kept — and one of three policies
for the rest:

- ``"fallback"`` (Algorithm 2 exactly): only if no free neighbour is promising are all 26
  expanded; the search can fail behind a U-shaped wall although a path exists.
- ``"defer"``: the pruned neighbours are expanded later, by one deferred entry of the node
  in OPEN that comes after every other node of as few conflicts. Complete, but not optimal:
  the first arrival at the goal closes the search, and behind an obstacle that arrival can
  come over promising moves only, around the long way (up to 2.1 times the optimum on the
  MovingAI 3D Warframe maps).
- ``"partial"``: the deferred entry is ordered by the least ``f`` any of the pruned
  neighbours can get (``g + d + w h``: no node departs before ``g``), after the nodes of
  equal ``f`` — partial expansion A* (Yoshizumi et al., 2000). OPEN then holds, for every
  node the full expansion would push, an entry ordered no later, so that without traffic
  and with a consistent heuristic the first arrival at the goal is the earliest, as without
  pruning, while the pruned neighbours are generated only where the order reaches them:
  in open air, never.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

OFFSETS: NDArray[np.int64] = np.array(
    [d for d in itertools.product((-1, 0, 1), repeat=3) if d != (0, 0, 0)], dtype=np.int64
)
"""The 26 neighbour offsets, in the order every search expands them."""

SECTORS: NDArray[np.int64] = np.array(list(itertools.product((-1, 0, 1), repeat=3)), np.int64)
"""The 27 direction sectors ``(sx, sy, sz)``, row ``k`` of a table is sector ``SECTORS[k]``."""

Policy = Literal["fallback", "defer", "partial"]


def sector_index(direction: NDArray[np.int64]) -> NDArray[np.int64]:
    """Row of the table for each (..., 3) displacement (its sign is the sector)."""
    s = np.sign(np.asarray(direction, np.int64)) + 1
    return s[..., 0] * 9 + s[..., 1] * 3 + s[..., 2]


@dataclass(frozen=True, eq=False)
class PruningTable:
    """A pruning rule as data for the search kernel."""

    keep: NDArray[np.bool_]
    """``(27, 26)``: whether neighbour ``OFFSETS[j]`` is promising in sector ``SECTORS[i]``."""
    policy: Policy
    """What happens to neighbours that are not promising (see the module docstring)."""

    def __post_init__(self) -> None:
        if self.keep.shape != (27, 26) or self.keep.dtype != np.bool_:
            raise ValueError(f"a pruning table is a (27, 26) bool array, got {self.keep.shape}")
