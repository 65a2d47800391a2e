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
- contingent operations (the ``x-contingent`` record of a controller's airspace,
  :mod:`dtapp.check.contingent`): a listed UAV's rule-4 breach of the zone its reason names
  is a warning, not a violation; any other breach still counts.
- ``claims``: one path per known UAV, ``status`` / ``rejected`` / ``reasons`` consistent with
  the plan, and ``stats.conflicts`` / ``stats.flowtime`` true when present.

A path's problems are reported once per kind (with the first offending row), so that a
broken rule never floods the report; a status claim is only a ``claims`` violation where no
other rule already shows the plan invalid.
"""

from __future__ import annotations

import numpy as np

from dtapp.check.contingent import CONTINGENT_KEY, contingent_map, contingent_zones
from dtapp.check.path_rules import path_violations
from dtapp.check.report import RULES, ConflictChecker, ValidationReport, Violation, claim, summary
from dtapp.formats.tolerances import SEPARATION_TOL, TIME_TOL
from dtapp.model import Scenario, Solution, UavPath, lower_bound_times
from dtapp.segments import fleet_segments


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
            violations.append(claim(f"paths[{k}] is for unknown UAV {path.uav!r}", path.uav))
        elif row in chosen:
            violations.append(claim(f"paths[{k}] is a second path for {path.uav!r}", path.uav))
        else:
            chosen[row] = path
    rows = sorted(chosen)
    contingent, malformed = contingent_map(solution.extensions)
    if malformed:
        violations.append(claim(malformed))
    warnings = []
    for row in rows:
        for violation in path_violations(scenario, row, chosen[row]):
            reason = contingent.get(fleet.ids[row])
            if violation.rule == "nfz" and reason and violation.zone in contingent_zones(reason):
                warnings.append(f"contingent {fleet.ids[row]!r}: {violation.message}")
            else:
                violations.append(violation)
    for uav in contingent:
        if uav not in fleet.index or fleet.index[uav] not in chosen:
            violations.append(claim(f"{CONTINGENT_KEY} names {uav!r}, which has no path", uav))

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
        takeoff_delay=summary(delays),
        conflicting_pairs=tuple(conflicting),
        warnings=tuple(warnings),
    )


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
            out.append(claim(f"rejected[{k}] is unknown UAV {uav!r}", uav))
        elif uav in rejected:
            out.append(claim(f"rejected[{k}] lists {uav!r} twice", uav))
        elif fleet.index[uav] in chosen:
            out.append(claim(f"rejected[{k}] {uav!r} also has a path", uav))
        rejected.setdefault(uav, k)
    for uav in solution.reasons:
        if uav not in rejected:
            out.append(claim(f"reasons names {uav!r}, which is not rejected", uav))
    for uav in rejected:
        if uav not in solution.reasons:
            out.append(claim(f"rejected {uav!r} has no reason", uav))
    missing = [fleet.ids[i] for i in range(len(fleet)) if i not in chosen]
    status = solution.status
    if status == "solved":
        for uav in missing:
            out.append(claim(f"status 'solved' but {uav!r} has no path", uav))
        if rejected:
            out.append(claim("status 'solved' but some UAVs are rejected", *rejected))
    else:
        for uav in missing:
            if uav not in rejected:
                out.append(
                    claim(f"status {status!r} but {uav!r} has no path and is not rejected", uav)
                )
    if status == "partial" and not missing:
        out.append(claim("status 'partial' but every UAV has a path"))
    if status == "failed" and n_conflicts == 0:
        out.append(claim("status 'failed' but the plan has no conflicts left"))
    if status == "failed" and "conflicts" not in solution.stats:
        out.append(claim("status 'failed' must state stats.conflicts"))
    stats = solution.stats
    if "conflicts" in stats and stats["conflicts"] != n_conflicts:
        out.append(claim(f"stats.conflicts is {stats['conflicts']}, the plan has {n_conflicts}"))
    if "flowtime" in stats:
        claimed = float(stats["flowtime"])
        if abs(claimed - flowtime) > TIME_TOL * max(1, len(chosen)):
            out.append(claim(f"stats.flowtime is {claimed!r}, the plan's is {flowtime!r}"))
    return out
