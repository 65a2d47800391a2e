"""The order of the reference leg search's OPEN list and its small move helpers
(:mod:`dtapp.search.sfipp_reference` states the order: fewest conflicts first, then
``behind``, the rounded ``f``, ``at_f``, the rank and insertion order)."""

from __future__ import annotations

import math

from dtapp.kernels.sfipp import ORDER_QUANTUM
from dtapp.search.pruning import OFFSETS

Cell = tuple[int, int, int]

_ORDER_SCALE = 1.0 / ORDER_QUANTUM


def order_key(f: float) -> float:
    """``f`` rounded down to a multiple of ``ORDER_QUANTUM`` (exact: a power of two)."""
    return math.floor(f * _ORDER_SCALE) / _ORDER_SCALE if math.isfinite(f) else f


def order_entry(
    c: int, deferred: bool, policy: str, f: float, rank: float, seq: int, n: int
) -> tuple[int, int, float, int, float, int, int]:
    """OPEN's entry for node ``n``, ordered ``(c, behind, f, at_f, rank, seq)``: a deferred
    expansion (``deferred``) is *behind* every node of as few conflicts under ``defer`` and
    at its own ``f`` (*at_f*: after the nodes of equal ``f``) under ``partial``."""
    behind = deferred and policy == "defer"
    return (c, int(behind), f, int(deferred and not behind), rank, seq, n)


def departure_at(x: float, d: float, s: float) -> float:
    """``x``, nudged up by ulps until the move's midpoint is not before ``s``."""
    while 0.5 * (x + (x + d)) < s:
        x = math.nextafter(x, math.inf)
    return x


def step(c: Cell, j: int) -> Cell:
    o = OFFSETS[j]
    return (c[0] + int(o[0]), c[1] + int(o[1]), c[2] + int(o[2]))


def moves_to(c: Cell, j: int, target: Cell) -> bool:
    return step(c, j) == target
