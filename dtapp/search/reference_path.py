"""The path of a reference leg search (the paper's Alg. 1, ``BacktrackPath``): the rows from
the root to a node, with a hover row wherever a departure waited."""

from __future__ import annotations

import itertools

import numpy as np

Cell = tuple[int, int, int]


def backtrack(
    n: int,
    cells: list[Cell],
    arrival: list[float],
    departed: list[float],
    parent: list[int],
    on_ground: bool,
) -> tuple[np.ndarray, np.ndarray]:
    """The rows from the root to node ``n``, with a hover row wherever a departure waited.

    On the ground at the start the path simply begins at the take-off time."""
    chain = []
    while n >= 0:
        chain.append(n)
        n = parent[n]
    chain.reverse()
    root = chain[0]
    first = departed[chain[1]] if on_ground and len(chain) > 1 else arrival[root]
    rows: list[tuple[Cell, float]] = [(cells[root], first)]
    for p, m in itertools.pairwise(chain):
        if departed[m] > rows[-1][1]:
            rows.append((cells[p], departed[m]))
        rows.append((cells[m], arrival[m]))
    out_cells = np.array([r[0] for r in rows], dtype=np.int64).reshape(-1, 3)
    out_times = np.array([r[1] for r in rows], dtype=np.float64)
    return out_cells, out_times
