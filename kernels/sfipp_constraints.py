"""Hard per-UAV constraints of one leg search, as a table the search reads (the low level of
batch CBS/ECBS, Ho et al. 2019 as the paper's Sec. 5 uses them).

Two kinds, both about the searching UAV's own actions (what makes CBS's branching sound, see
:mod:`dtapp.solve.cbs_constraints`):

- **presence**: the UAV's centre may not be at voxel ``v``'s centre at any instant of the
  *open* interval ``(t1, t2)`` (hovering there, arriving or leaving then; the take-off
  instant of a UAV waiting on the ground counts, its wait before does not, and neither does
  the final arrival of a leg without a hold: the UAV is gone at the instant it lands);
- **move**: the UAV may not depart ``v`` by move ``j`` (``OFFSETS[j]``) at an instant of the
  *half-open* ``[t1, t2)``.

Presence constraints split a voxel's safe intervals: each safe interval ``(s, e)`` (midpoint
occupancy, the NFZs) of a constrained voxel is paired with each allowed presence interval
``[ps, pe]`` (the complement of the union of its forbidden windows), and every pair is a
search state of its own. A node of such a state arrives no earlier than ``ps`` and departs no
later than ``pe``; hovering within one state never crosses a forbidden window, so the
search's dominance stays exact. Move constraints push a departure that falls in a window to
the window's end.

The table, ``(R, 4)`` float64 (voxel ids and move numbers are exact in float64):

- rows ``[0, n_dir)``: the directory, ``(voxel, first row, end row, 0)`` per constrained
  voxel, sorted by voxel;
- the interval rows of the directory's voxels: ``(s, e, ps, pe)``;
- rows ``[mc_lo, mc_lo + n_mc)``: move constraints ``(voxel, j, t1, t2)``, sorted.

A state of an interval row ``r`` is ``base + r`` (:attr:`ConstraintTable.rows` is the state
count to reserve).
"""

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.runtime import F64_2, compile_kernel, taichi

Window = tuple[float, float]


@dataclass(frozen=True, eq=False)
class ConstraintTable:
    """The constraints of one search as the kernel reads them (see the module notes)."""

    table: NDArray[np.float64]
    n_dir: int
    mc_lo: int
    n_mc: int

    @property
    def rows(self) -> int:
        return int(self.table.shape[0])

    def override(self, flat: int) -> tuple[int, int] | None:
        """The interval rows ``[lo, hi)`` of voxel ``flat``, or ``None`` (not constrained)."""
        for r in range(self.n_dir):
            if int(self.table[r, 0]) == flat:
                return int(self.table[r, 1]), int(self.table[r, 2])
        return None

    def move_free(self, flat: int, j: int, x: float) -> float:
        """The first departure at or after ``x`` by move ``j`` from ``flat`` outside every
        move window (the kernel's ``move_free``, comparison for comparison)."""
        t = self.table
        for r in range(self.mc_lo, self.mc_lo + self.n_mc):
            if t[r, 0] == float(flat) and t[r, 1] == float(j) and t[r, 2] <= x and x < t[r, 3]:
                x = float(t[r, 3])
        return x

    def ground_free(self, lo: int, hi: int, x: float) -> float:
        """The first instant at or after ``x`` inside an allowed presence interval among
        rows ``[lo, hi)`` (``inf`` if none): a take-off from a constrained voxel."""
        best = math.inf
        for r in range(lo, hi):
            y = max(x, float(self.table[r, 2]))
            if y <= self.table[r, 3] and y < best:
                best = y
        return best


EMPTY_TABLE = ConstraintTable(np.zeros((1, 4), np.float64), 0, 0, 0)
"""No constraints (one unused row: Taichi needs a non-empty array)."""


def allowed_presence(windows: Sequence[Window]) -> list[Window]:
    """The closed intervals outside the union of the open ``windows`` (a touching pair of
    windows leaves the single instant between them)."""
    out: list[Window] = []
    lo = -math.inf
    for a, b in sorted(windows):
        if not a < b:
            continue
        if a >= lo:
            out.append((lo, a))
        lo = max(lo, b)
    out.append((lo, math.inf))
    return out


def build_table(
    presence: Sequence[tuple[int, float, float]],
    moves: Sequence[tuple[int, int, float, float]],
    safe_intervals: Callable[[int], list[Window]],
) -> ConstraintTable:
    """The table of ``presence`` constraints ``(voxel, t1, t2)`` and ``moves`` ``(voxel, j,
    t1, t2)``; ``safe_intervals(voxel)`` gives a voxel's safe intervals ``(s, e)`` as the
    search sees them (``[(0, inf)]`` for an exempt voxel)."""
    if not presence and not moves:
        return EMPTY_TABLE
    by_voxel: dict[int, list[Window]] = {}
    for voxel, t1, t2 in presence:
        by_voxel.setdefault(int(voxel), []).append((float(t1), float(t2)))
    voxels = sorted(by_voxel)
    directory: list[list[float]] = []
    intervals: list[list[float]] = []
    first = len(voxels)
    for voxel in voxels:
        lo = first + len(intervals)
        allowed = allowed_presence(by_voxel[voxel])
        for s, e in safe_intervals(voxel):
            for ps, pe in allowed:
                intervals.append([s, e, ps, pe])
        directory.append([float(voxel), float(lo), float(first + len(intervals)), 0.0])
    move_rows = sorted(
        [float(v), float(j), float(t1), float(t2)] for v, j, t1, t2 in moves if t1 < t2
    )
    rows = directory + intervals + move_rows
    table = np.array(rows if rows else [[0.0] * 4], np.float64).reshape(-1, 4)
    return ConstraintTable(table, len(directory), len(directory) + len(intervals), len(move_rows))


@dataclass(frozen=True)
class ConstraintFuncs:
    override: Any
    """``override(cons, n_dir, f) -> (lo, hi)``: voxel ``f``'s interval rows, ``(-1, -1)``
    when it has none."""
    move_free: Any
    """``move_free(cons, mc_lo, n_mc, f, j, x)``: :meth:`ConstraintTable.move_free`."""
    ground_free: Any
    """``ground_free(cons, lo, hi, x)``: :meth:`ConstraintTable.ground_free`."""


@functools.cache
def constraint_funcs() -> ConstraintFuncs:
    ti = taichi()

    def override(cons: F64_2, n_dir: int, f: int) -> Any:
        lo = -1
        hi = -1
        ff = ti.cast(f, ti.f64)
        for r in range(n_dir):
            if lo < 0 and cons[r, 0] == ff:
                lo = ti.cast(cons[r, 1], ti.i32)
                hi = ti.cast(cons[r, 2], ti.i32)
        return ti.Vector([lo, hi])

    def move_free(cons: F64_2, mc_lo: int, n_mc: int, f: int, j: int, x: float) -> Any:
        ff = ti.cast(f, ti.f64)
        fj = ti.cast(j, ti.f64)
        y = x
        for r in range(mc_lo, mc_lo + n_mc):
            if cons[r, 0] == ff and cons[r, 1] == fj:  # noqa: SIM102
                if cons[r, 2] <= y and y < cons[r, 3]:
                    y = cons[r, 3]
        return y

    def ground_free(cons: F64_2, lo: int, hi: int, x: float) -> Any:
        best = ti.math.inf
        for r in range(lo, hi):
            y = ti.max(x, cons[r, 2])
            if y <= cons[r, 3] and y < best:
                best = y
        return best

    return ConstraintFuncs(
        override=compile_kernel(override, "func"),
        move_free=compile_kernel(move_free, "func"),
        ground_free=compile_kernel(ground_free, "func"),
    )
