"""The rules a single path must keep (FORMATS.md rules 1-4 and the motion rule): motion,
roundtrip, delivery, obstacles (with corner cutting where the grid forbids it), and the
midpoint occupancy rule against each NFZ's closed active interval."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dtapp.check.report import Rule, Violation
from dtapp.formats.tolerances import NFZ_OVERLAP_TOL, TIME_TOL, duration_tolerance
from dtapp.model import Scenario, UavPath


def _first(mask: NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask)[0])


def _voxel(cell: NDArray[np.int64]) -> tuple[int, int, int]:
    return (int(cell[0]), int(cell[1]), int(cell[2]))


def path_violations(scenario: Scenario, row: int, path: UavPath) -> list[Violation]:
    fleet, grid = scenario.fleet, scenario.grid
    uav = (fleet.ids[row],)
    out: list[Violation] = []

    def flag(rule: Rule, message: str, k: int | None = None) -> None:
        if k is None:
            out.append(Violation(rule, uav, message))
        else:
            out.append(Violation(rule, uav, message, float(path.times[k]), _voxel(path.cells[k])))

    cells, times = path.cells, path.times
    n = len(times)
    if n == 0:
        flag("roundtrip", "the path has no waypoints")
        return out
    hub, delivery = fleet.hub[row], fleet.delivery[row]
    outbound = bool(fleet.outbound[row])

    # motion
    inside = grid.contains(cells)
    if not inside.all():
        k = _first(~inside)
        flag("motion", f"row {k} is outside the grid {list(grid.shape)}", k)
    delta = np.abs(np.diff(cells, axis=0))
    cheb = delta.max(axis=1) if n > 1 else np.zeros(0, np.int64)
    dt = np.diff(times)
    far = cheb > 1
    if far.any():
        k = _first(far)
        flag("motion", f"rows {k} and {k + 1} are not 26-adjacent ({int(far.sum())} such moves)", k)
    wait = cheb == 0
    backwards = wait & (dt < 0.0)
    if backwards.any():
        k = _first(backwards)
        flag("motion", f"time goes backwards between rows {k} and {k + 1}", k)
    move = cheb == 1
    expected = np.linalg.norm(delta, axis=1) * grid.voxel_size / fleet.speed[row]
    wrong = move & (np.abs(dt - expected) > duration_tolerance(expected))
    if wrong.any():
        k = _first(wrong)
        flag(
            "motion",
            f"move {k}->{k + 1} takes {float(dt[k])!r} s, not {float(expected[k])!r} s at the"
            " UAV's speed"
            f" ({int(wrong.sum())} such moves)",
            k,
        )

    # roundtrip (rule 1)
    end = delivery if outbound else hub
    if not np.array_equal(cells[0], hub):
        flag("roundtrip", f"starts at {cells[0].tolist()}, not at the hub {hub.tolist()}", 0)
    if not np.array_equal(cells[-1], end):
        what = "delivery" if outbound else "hub"
        flag("roundtrip", f"ends at {cells[-1].tolist()}, not at the {what} {end.tolist()}", n - 1)
    if times[0] < fleet.t_init[row] - TIME_TOL:
        t_init = float(fleet.t_init[row])
        flag("roundtrip", f"takes off at {float(times[0])!r}, before t_init {t_init!r}", 0)

    # delivery (rule 2)
    at_delivery = np.all(cells == delivery, axis=1)
    if not at_delivery.any():
        flag("delivery", f"never reaches the delivery {delivery.tolist()}")
    else:
        tau = _first(at_delivery)
        arrival = float(times[tau])
        if not outbound:
            leave = tau
            while leave + 1 < n and at_delivery[leave + 1]:
                leave += 1
            stay, wait_s = float(times[leave]) - arrival, float(fleet.wait[row])
            if stay < wait_s - TIME_TOL:
                flag(
                    "delivery",
                    f"stays {stay!r} s at the delivery, less than wait {wait_s!r} s",
                    tau,
                )
        deadline = float(fleet.deadline[row])
        if not np.isnan(deadline) and arrival > deadline + TIME_TOL:
            flag(
                "delivery", f"reaches the delivery at {arrival!r}, after deadline {deadline!r}", tau
            )
    endurance = float(fleet.endurance[row])
    airborne = float(times[-1] - times[0])
    if not np.isnan(endurance) and airborne > endurance + TIME_TOL:
        flag("delivery", f"airborne {airborne!r} s, longer than endurance {endurance!r} s", n - 1)

    if not inside.all():
        return out  # cells outside the grid cannot be looked up for rules 3 and 4

    # obstacles (rule 3)
    mask = scenario.obstacle_mask
    blocked = mask[cells[:, 0], cells[:, 1], cells[:, 2]]
    if blocked.any():
        k = _first(blocked)
        flag("obstacles", f"row {k} is inside an obstacle", k)
    if not grid.corner_cutting and move.any():
        squeezed = _corner_violations(mask, cells[:-1], cells[1:] - cells[:-1]) & move
        if squeezed.any():
            k = _first(squeezed)
            flag("obstacles", f"move {k}->{k + 1} cuts the corner of an obstacle", k)

    # temporal no-fly zones (rule 4)
    out.extend(_nfz_violations(scenario, row, path, move))
    return out


def _corner_violations(
    mask: NDArray[np.bool_], start: NDArray[np.int64], step: NDArray[np.int64]
) -> NDArray[np.bool_]:
    """Per move, whether some voxel ``start + (a*dx, b*dy, c*dz)`` is an obstacle."""
    hit = np.zeros(len(start), np.bool_)
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                probe = start + step * np.array([a, b, c])
                hit |= mask[probe[:, 0], probe[:, 1], probe[:, 2]]
    return hit


def occupancy_intervals(
    path: UavPath, move: NDArray[np.bool_]
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """FORMATS.md rule 4: which voxel the UAV's centre is in, and when (cells, starts, ends).

    A move from ``v_k`` to ``v_{k+1}`` occupies ``v_k`` on ``[t_k, t_mid)`` and ``v_{k+1}`` on
    ``[t_mid, t_{k+1}]``; a wait occupies ``v_k`` on ``[t_k, t_{k+1}]``. Consecutive pieces in
    the same voxel are one stay, so splitting a hover (or a pass) into many short rows cannot
    slip an NFZ overlap under the tolerance piece by piece.
    """
    cells, times = path.cells, path.times
    t0, t1 = times[:-1], times[1:]
    n = len(t0)
    mid = np.where(move, 0.5 * (t0 + t1), t1)
    # pieces in time order: segment k's piece in v_k, then (moves only) its piece in v_{k+1}
    piece_cells = np.stack([cells[:-1], cells[1:]], axis=1).reshape(2 * n, 3)
    piece_start = np.stack([t0, mid], axis=1).reshape(2 * n)
    piece_end = np.stack([mid, t1], axis=1).reshape(2 * n)
    keep = np.stack([np.ones(n, np.bool_), move], axis=1).reshape(2 * n)
    piece_cells, piece_start, piece_end = piece_cells[keep], piece_start[keep], piece_end[keep]
    new_stay = np.ones(len(piece_cells), np.bool_)
    new_stay[1:] = np.any(piece_cells[1:] != piece_cells[:-1], axis=1)
    first = np.flatnonzero(new_stay)
    last = np.append(first[1:] - 1, len(piece_cells) - 1)
    return piece_cells[first], piece_start[first], piece_end[last]


def _nfz_violations(
    scenario: Scenario, row: int, path: UavPath, move: NDArray[np.bool_]
) -> list[Violation]:
    if not scenario.no_fly_zones or len(path) < 2:
        return []
    fleet, grid = scenario.fleet, scenario.grid
    cells, starts, ends = occupancy_intervals(path, move)
    exempt = np.all(cells == fleet.hub[row], axis=1) | np.all(cells == fleet.delivery[row], axis=1)
    out = []
    for zone in scenario.no_fly_zones:
        inside = zone.region.contains(cells, grid.shape) & ~exempt
        overlap = np.minimum(ends, zone.t_end) - np.maximum(starts, zone.t_start)
        bad = inside & (overlap > NFZ_OVERLAP_TOL)
        if bad.any():
            k = _first(bad)
            out.append(
                Violation(
                    "nfz",
                    (fleet.ids[row],),
                    f"inside NFZ {zone.id!r} (active {zone.t_start!r}..{zone.t_end!r}) on "
                    f"[{float(starts[k])!r}, {float(ends[k])!r}]",
                    float(max(starts[k], zone.t_start)),
                    _voxel(cells[k]),
                    zone=zone.id,
                )
            )
    return out
