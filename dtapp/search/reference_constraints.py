"""The hard constraints of one reference leg search (batch CBS's low level): the safe
intervals split by presence constraints and the departures moved on by move constraints,
answered as :mod:`dtapp.kernels.sfipp_constraints` describes, comparison for comparison
with the compiled search's."""

from __future__ import annotations

import math

from dtapp.kernels.sfipp_constraints import EMPTY_TABLE, ConstraintTable, build_table
from dtapp.kernels.sfipp_kernel import CONSTRAINT_ROUNDS

__all__ = ["CONSTRAINT_ROUNDS", "ReferenceConstraints"]
from dtapp.search.legs import LegRequest, SearchSpace

Row = tuple[float, float, float, float]


class ReferenceConstraints:
    """One request's constraints over one search space."""

    def __init__(
        self, space: SearchSpace, request: LegRequest, exempt: set[tuple[int, ...]]
    ) -> None:
        _, self.ny, self.nz = space.shape
        self.sfi = space.intervals
        self.exempt_flat = {self.flat(c) for c in exempt}
        cons = request.constraints
        self.table: ConstraintTable = (
            EMPTY_TABLE
            if cons is None or cons.empty
            else build_table(
                cons.presence_rows(space.shape), cons.move_rows(space.shape), self.safe
            )
        )

    def flat(self, c: tuple[int, ...]) -> int:
        return (c[0] * self.ny + c[1]) * self.nz + c[2]

    def safe(self, f: int) -> list[tuple[float, float]]:
        """Voxel ``f``'s safe intervals as the search sees them."""
        if f in self.exempt_flat:
            return [(0.0, math.inf)]
        lo, hi = int(self.sfi.offsets[f]), int(self.sfi.offsets[f + 1])
        starts, ends = self.sfi.starts[lo:hi].tolist(), self.sfi.ends[lo:hi].tolist()
        return list(zip(starts, ends, strict=True))

    def intervals(self, c: tuple[int, ...]) -> list[Row]:
        """``(s, e, ps, pe)``: the safe intervals, split by the presence constraints."""
        rows = self.table.override(self.flat(c))
        if rows is not None:
            t = self.table.table
            return [
                (float(t[r, 0]), float(t[r, 1]), float(t[r, 2]), float(t[r, 3]))
                for r in range(*rows)
            ]
        return [(s, e, -math.inf, math.inf) for s, e in self.safe(self.flat(c))]

    def constrained(
        self, c: tuple[int, ...], j: int, x: float, ground: tuple[int, int] | None
    ) -> float:
        """The first departure at or after ``x`` by move ``j`` from ``c`` that no move
        constraint forbids and, from the ground (``ground``: the start's interval rows),
        inside an allowed presence interval (the kernel's ``constrained_departure``)."""
        for _ in range(CONSTRAINT_ROUNDS):
            y = self.table.move_free(self.flat(c), j, x)
            if ground is not None:
                y = self.table.ground_free(ground[0], ground[1], y)
            if y == x:
                return x
            x = y
        return math.inf  # not settled: no such departure is tried
