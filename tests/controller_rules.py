"""A second reading of FORMATS.md's controller rules (C1-C4 and "every event is answered"),
checked on a stream, the decisions a controller wrote for it and the airspace it ended with.

Written from the format's text, not from the controller's code: it parses the stream and
the decision lines itself and judges them with the validator.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any

import numpy as np

from dtapp import validate
from dtapp.model import Scenario, Solution

TIME_TOL = 1e-9


def check_rules(
    stream: list[str],
    decisions: Iterable[str | dict[str, Any]],
    airspace: tuple[Scenario, Solution],
) -> list[str]:
    """Every rule the decisions or the airspace break, one message each (empty: all kept)."""
    events = [json.loads(line) for line in stream[1:] if line.strip()]
    rows = [json.loads(d) if isinstance(d, str) else d for d in decisions]
    problems: list[str] = []
    requests = {e["uav"]["id"]: e for e in events if e["type"] == "request"}
    by_id: dict[str, list[dict[str, Any]]] = {}
    for row in rows:
        by_id.setdefault(row["id"], []).append(row)
    times = [row["t"] for row in rows]
    if times != sorted(times):
        problems.append("decisions are not in time order")
    cancels = [e for e in events if e["type"] == "cancel"]
    cancelled_pending = set()
    for uid, request in requests.items():
        answers = [r for r in by_id.get(uid, []) if r["event"] in ("accepted", "rejected")]
        cancelled = [r for r in by_id.get(uid, []) if r["event"] == "cancelled"]
        if len(answers) > 1:
            problems.append(f"{uid}: answered {len(answers)} times")
        if not answers:
            if not cancelled:
                problems.append(f"{uid}: request never answered")
            else:
                cancelled_pending.add(uid)
        for answer in answers:
            if answer["t"] < request["t"]:
                problems.append(f"{uid}: decided at {answer['t']} before its request")
            if answer["event"] == "accepted":
                t0 = answer["path"][0][3]
                floor = max(request["uav"]["t_init"], answer["t"])
                if t0 < floor - 1e-6:
                    problems.append(f"{uid}: C2: takes off at {t0} before {floor}")
            elif not answer.get("reason"):
                problems.append(f"{uid}: rejected without a reason")
    for cancel in cancels:
        answers = [
            r
            for r in by_id.get(cancel["id"], [])
            if r["event"] in ("cancelled", "cancel-refused")
            and abs(r["t"] - cancel["t"]) <= TIME_TOL
        ]
        if len(answers) != 1:
            problems.append(f"cancel of {cancel['id']} at {cancel['t']}: {len(answers)} answers")
    # C3: a path changes only by a replanning, never before the constraint's announcement
    current: dict[str, list[list[float]]] = {}
    for row in rows:
        uid = row["id"]
        if row["event"] == "accepted":
            current[uid] = row["path"]
        elif row["event"] == "replanned":
            old = current.get(uid)
            if old is None:
                problems.append(f"{uid}: replanned before it was accepted")
                continue
            problem = _same_until(old, row["path"], row["t"])
            if problem:
                problems.append(f"{uid}: C3: {problem}")
            current[uid] = row["path"]
        elif row["event"] == "cancelled":
            current.pop(uid, None)
    scenario, solution = airspace
    final = {p.uav: p for p in solution.paths}
    for uid, path in current.items():
        got = final.get(uid)
        if got is None:
            problems.append(f"{uid}: approved but missing from the airspace")
            continue
        rows_got = np.column_stack([got.cells, got.times])
        if not np.array_equal(rows_got, np.asarray(path, np.float64)):
            problems.append(f"{uid}: the airspace's path is not its last decided one")
    for uid in final:
        if uid not in current:
            problems.append(f"{uid}: in the airspace without an approved path")
    contingent = {r["id"] for r in rows if r["event"] == "contingent"}
    listed = set(solution.extensions.get("x-contingent", {}))
    if not listed <= contingent:
        problems.append(f"x-contingent lists {sorted(listed - contingent)} never marked")
    report = validate(scenario, solution)
    problems += [f"C4: {v}" for v in report.violations]
    return problems


def _same_until(old: list[list[float]], new: list[list[float]], t: float) -> str | None:
    """Whether two paths place the UAV alike at every instant up to ``t``."""
    a, b = np.asarray(old, np.float64), np.asarray(new, np.float64)
    if a[0, 3] > t and b[0, 3] >= t - 1e-9:
        return None  # not airborne at t: nothing of it had happened yet
    for when in np.unique(np.concatenate([a[:, 3], b[:, 3], [t]])):
        if when > t:
            break
        if not np.allclose(_at(a, when), _at(b, when), atol=1e-9):
            return f"moved at t={when} before the announcement at {t}"
    return None


def _at(rows: np.ndarray, t: float) -> np.ndarray:
    times = rows[:, 3]
    if t <= times[0]:
        return rows[0, :3]
    if t >= times[-1]:
        return rows[-1, :3]
    k = int(np.searchsorted(times, t, side="right")) - 1
    span = times[k + 1] - times[k]
    w = 0.0 if span <= 0 else (t - times[k]) / span
    return rows[k, :3] + w * (rows[k + 1, :3] - rows[k, :3])
