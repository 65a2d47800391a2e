"""One benchmark run in its own process: generate the instance, plan it, validate the plan.

``python -m dtapp.benchmarks.worker`` reads one task (JSON) on stdin and prints one result row
(JSON) as its last line of stdout. Running every run in a fresh interpreter isolates its
memory (``peak_rss_mb`` is this process's peak) and its timing; the plan is never trusted:
``solved`` needs the solver's status *and* :func:`dtapp.validate`'s verdict.
"""

from __future__ import annotations

import json
import resource
import sys
import time
from collections.abc import Collection
from typing import Any

from dtapp.check import validate
from dtapp.config import PlanConfig
from dtapp.plugin_manager import default_parts
from dtapp.solve.planning import plan


def run(task: dict[str, Any]) -> dict[str, Any]:
    """The result row of ``task`` (see :mod:`dtapp.benchmarks.harness` for the fields)."""
    started = time.perf_counter()
    generator = default_parts()["generator"].create(task["generator"])
    scenario = generator.generate(generator.config_type(**task["generator_options"]))
    config = PlanConfig(**task["config"])
    solution = plan(scenario, config)
    report = validate(scenario, solution)
    # a failed plan (time limit with conflicts left) breaks separation by definition; it is
    # validated when nothing else is wrong (its claimed conflict count included)
    broken = report.rules_broken()
    validated = report.valid or (solution.status == "failed" and broken == {"separation"})
    stats = solution.stats
    delays = stats["takeoff_delay"]
    history = list(stats.get("conflicts_history", []))
    return {
        "status": solution.status,
        "solved": bool(solution.status == "solved" and report.valid),
        "validated": bool(validated),
        "runtime_s": float(stats["runtime_s"]),
        "compile_s": float(stats.get("compile_s", 0.0)),
        "flowtime": float(stats["flowtime"]),
        "solved_s": _optional(stats.get("solved_s")),
        "flowtime_solved": _optional(stats.get("flowtime_solved")),
        "lower_bound": float(stats["lower_bound"]),
        "delay_p50": float(delays["median"]),
        "delay_p95": float(delays["p95"]),
        "rejected": len(solution.rejected),
        "iterations": int(stats["iterations"]),
        "conflicts_initial": int(stats.get("conflicts_initial", history[0] if history else 0)),
        "conflicts_final": int(stats["conflicts"]),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "wall_s": time.perf_counter() - started,
        "reason": _reason(solution.status, validated, broken, stats, len(solution.rejected)),
    }


def _optional(value: Any) -> float | None:
    return None if value is None else float(value)


def _reason(
    status: str, validated: bool, broken: Collection[str], stats: Any, rejected: int
) -> str:
    if not validated:
        return f"invalid plan: {sorted(broken)}"
    if status == "solved":
        return ""
    return f"{status}: {stats['conflicts']} conflicting pairs left, {rejected} UAVs rejected"


def main() -> None:
    task = json.loads(sys.stdin.read())
    row = run(task)
    sys.stdout.write("\n" + json.dumps(row) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
