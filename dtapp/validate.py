"""The plan validator: FORMATS.md's five validity rules, exactly, and the solution's claims.

It never trusts the planner: every rule is recomputed from the scenario and the rows.

- ``motion``: rows inside the grid; consecutive rows are a wait (same voxel, time not
  decreasing) or a move to a 26-adjacent voxel taking ``|delta| * voxel_size / speed``.
- ``roundtrip`` (rule 1): starts at the hub no earlier than ``t_init``; ends at the hub (at the
  delivery for outbound missions).
- ``delivery`` (rule 2): the first arrival at the delivery is followed by ``wait`` seconds
  there (roundtrips), meets the deadline; the airborne time meets the endurance.
- ``obstacles`` (rule 3): no row in an obstacle; without corner cutting no move squeezes past
  an obstacle's edge or corner.
- ``nfz`` (rule 4): the midpoint occupancy rule against every NFZ's closed active interval,
  the UAV's own hub and delivery exempt.
- ``separation`` (rule 5): continuous-time closest approach over the half-open airborne
  intervals, by the fleet conflict kernel (:mod:`dtapp.kernels.conflicts`).
- ``claims``: one path per known UAV, ``status`` / ``rejected`` / ``reasons`` consistent with
  the plan, and ``stats.conflicts`` / ``stats.flowtime`` true when present.

A path's problems are reported once per kind (with the first offending row), so that a
broken rule never floods the report; a status claim is only a ``claims`` violation where no
other rule already shows the plan invalid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.conflicts import ConflictPairs, Segments
from dtapp.model import Scenario, Solution, UavPath, lower_bound_times
from dtapp.segments import fleet_segments
from dtapp.tolerances import (
    NFZ_OVERLAP_TOL,
    SEPARATION_TOL,
    TIME_TOL,
    duration_tolerance,
)

Rule = Literal["motion", "roundtrip", "delivery", "obstacles", "nfz", "separation", "claims"]
RULES: tuple[Rule, ...] = (
    "motion",
    "roundtrip",
    "delivery",
    "obstacles",
    "nfz",
    "separation",
    "claims",
)

ConflictChecker = Callable[[Segments, NDArray[np.float64], float, float], ConflictPairs]


@dataclass(frozen=True)
class Violation:
    """One broken rule: which rule, which UAVs, and where and when it first shows."""

    rule: Rule
    uavs: tuple[str, ...]
    message: str
    time: float | None = None
    voxel: tuple[int, int, int] | None = None

    def to_json(self) -> dict[str, Any]:
        return {
            "rule": self.rule,
            "uavs": list(self.uavs),
            "time": self.time,
            "voxel": list(self.voxel) if self.voxel is not None else None,
            "message": self.message,
        }

    def __str__(self) -> str:
        where = [] if self.time is None else [f"t={self.time:.6f}"]
        if self.voxel is not None:
            where.append(f"voxel={list(self.voxel)}")
        return f"{self.rule}: {','.join(self.uavs) or '-'}: {' '.join([*where, self.message])}"


@dataclass(frozen=True)
class ValidationReport:
    """What the validator found, and the plan's figures."""

    violations: tuple[Violation, ...]
    n_uavs: int
    n_paths: int
    flowtime: float
    lower_bound: float
    makespan: float
    takeoff_delay: dict[str, float]
    conflicting_pairs: tuple[tuple[str, str, float], ...]
    warnings: tuple[str, ...] = field(default=())

    @property
    def valid(self) -> bool:
        return not self.violations

    @property
    def flowtime_ratio(self) -> float:
        return self.flowtime / self.lower_bound if self.lower_bound > 0 else float("nan")

    def rules_broken(self) -> set[Rule]:
        return {v.rule for v in self.violations}

    def to_json(self) -> dict[str, Any]:
        ratio = self.flowtime_ratio
        return {
            "valid": self.valid,
            "uavs": self.n_uavs,
            "paths": self.n_paths,
            "flowtime": self.flowtime,
            "lower_bound": self.lower_bound,
            "flowtime_ratio": None if np.isnan(ratio) else ratio,
            "makespan": self.makespan,
            "takeoff_delay": self.takeoff_delay,
            "conflicts": len(self.conflicting_pairs),
            "conflicting_pairs": [
                {"uavs": [a, b], "time": t} for a, b, t in self.conflicting_pairs
            ],
            "violations": [v.to_json() for v in self.violations],
            "warnings": list(self.warnings),
        }


def validate(
    scenario: Scenario, solution: Solution, checker: ConflictChecker | None = None
) -> ValidationReport:
    """Check ``solution`` against ``scenario`` (FORMATS.md, "What a valid plan is")."""
    if checker is None:
        from dtapp.kernels.conflicts import find_conflicts

        checker = find_conflicts
    violations: list[Violation] = []
    fleet = scenario.fleet
    chosen: dict[int, UavPath] = {}
    for k, path in enumerate(solution.paths):
        row = fleet.index.get(path.uav)
        if row is None:
            violations.append(_claim(f"paths[{k}] is for unknown UAV {path.uav!r}", path.uav))
        elif row in chosen:
            violations.append(_claim(f"paths[{k}] is a second path for {path.uav!r}", path.uav))
        else:
            chosen[row] = path
    rows = sorted(chosen)
    for row in rows:
        violations.extend(_path_violations(scenario, row, chosen[row]))

    segments = fleet_segments([chosen[r] for r in rows], rows, scenario.grid.voxel_size)
    pairs = checker(segments, fleet.radius, scenario.safety_buffer, SEPARATION_TOL)
    vs = scenario.grid.voxel_size
    conflicting = []
    for a, b, t, pa in zip(
        pairs.a.tolist(), pairs.b.tolist(), pairs.time.tolist(), pairs.pos_a, strict=True
    ):
        ids = (fleet.ids[a], fleet.ids[b])
        conflicting.append((*ids, t))
        voxel = tuple(int(c) for c in np.rint(pa / vs))
        violations.append(
            Violation("separation", ids, "closer than r_i + r_j + safety_buffer", t, voxel)  # type: ignore[arg-type]
        )

    times = {r: chosen[r].times for r in rows if len(chosen[r])}
    flowtime = float(sum(t[-1] - fleet.t_init[r] for r, t in times.items()))
    lower = float(lower_bound_times(fleet, vs)[list(times)].sum()) if times else 0.0
    violations.extend(_claim_violations(scenario, solution, chosen, len(pairs), flowtime))
    delays = np.array([t[0] - fleet.t_init[r] for r, t in times.items()], dtype=np.float64)
    warnings = []
    if solution.scenario and scenario.name and solution.scenario != scenario.name:
        warnings.append(f"solution is for scenario {solution.scenario!r}, not {scenario.name!r}")
    order = {rule: k for k, rule in enumerate(RULES)}
    violations.sort(key=lambda v: (order[v.rule], v.uavs, -1.0 if v.time is None else v.time))
    return ValidationReport(
        violations=tuple(violations),
        n_uavs=len(fleet),
        n_paths=len(chosen),
        flowtime=flowtime,
        lower_bound=lower,
        makespan=max((float(t[-1]) for t in times.values()), default=0.0),
        takeoff_delay=_summary(delays),
        conflicting_pairs=tuple(conflicting),
        warnings=tuple(warnings),
    )


def _summary(values: NDArray[np.float64]) -> dict[str, float]:
    if len(values) == 0:
        return {"median": 0.0, "p95": 0.0, "max": 0.0}
    return {
        "median": float(np.median(values)),
        "p95": float(np.percentile(values, 95)),
        "max": float(values.max()),
    }


def _claim(message: str, *uavs: str) -> Violation:
    return Violation("claims", tuple(uavs), message)


def _first(mask: NDArray[np.bool_]) -> int:
    return int(np.flatnonzero(mask)[0])


def _voxel(cell: NDArray[np.int64]) -> tuple[int, int, int]:
    return (int(cell[0]), int(cell[1]), int(cell[2]))


def _path_violations(scenario: Scenario, row: int, path: UavPath) -> list[Violation]:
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
                )
            )
    return out


def _claim_violations(
    scenario: Scenario,
    solution: Solution,
    chosen: dict[int, UavPath],
    n_conflicts: int,
    flowtime: float,
) -> list[Violation]:
    fleet = scenario.fleet
    out: list[Violation] = []
    rejected: dict[str, int] = {}
    for k, uav in enumerate(solution.rejected):
        if uav not in fleet.index:
            out.append(_claim(f"rejected[{k}] is unknown UAV {uav!r}", uav))
        elif uav in rejected:
            out.append(_claim(f"rejected[{k}] lists {uav!r} twice", uav))
        elif fleet.index[uav] in chosen:
            out.append(_claim(f"rejected[{k}] {uav!r} also has a path", uav))
        rejected.setdefault(uav, k)
    for uav in solution.reasons:
        if uav not in rejected:
            out.append(_claim(f"reasons names {uav!r}, which is not rejected", uav))
    for uav in rejected:
        if uav not in solution.reasons:
            out.append(_claim(f"rejected {uav!r} has no reason", uav))
    missing = [fleet.ids[i] for i in range(len(fleet)) if i not in chosen]
    status = solution.status
    if status == "solved":
        for uav in missing:
            out.append(_claim(f"status 'solved' but {uav!r} has no path", uav))
        if rejected:
            out.append(_claim("status 'solved' but some UAVs are rejected", *rejected))
    else:
        for uav in missing:
            if uav not in rejected:
                out.append(
                    _claim(f"status {status!r} but {uav!r} has no path and is not rejected", uav)
                )
    if status == "partial" and not missing:
        out.append(_claim("status 'partial' but every UAV has a path"))
    if status == "failed" and n_conflicts == 0:
        out.append(_claim("status 'failed' but the plan has no conflicts left"))
    if status == "failed" and "conflicts" not in solution.stats:
        out.append(_claim("status 'failed' must state stats.conflicts"))
    stats = solution.stats
    if "conflicts" in stats and stats["conflicts"] != n_conflicts:
        out.append(_claim(f"stats.conflicts is {stats['conflicts']}, the plan has {n_conflicts}"))
    if "flowtime" in stats:
        claimed = float(stats["flowtime"])
        if abs(claimed - flowtime) > TIME_TOL * max(1, len(chosen)):
            out.append(_claim(f"stats.flowtime is {claimed!r}, the plan's is {flowtime!r}"))
    return out
