"""A city day through the controller (``dtapp replay``): the controller's goals, recorded.

The day: ``dtapp generate day --requests 8000 --hours 4 --constraints 8 --cancel-share 0.02
--hubs 8 --seed S`` (the city map of the paper's Experiment 4, requests filed 1-15 minutes
ahead; eight hubs: at this rate three depots would each see a take-off or a landing every
3 s, about as many as the air above them can pass, and ``--hubs 3`` measures that
instead). It is replayed by the real command line, once per batch window (``--windows``,
default 10 s and 0 s: first come, first served, Ho et al.'s comparison), each in its own
process, and the results are judged against the goals:

- the whole replay within 600 s wall; p95 decision latency at most 0.5 s per batch;
- peak RSS at most 1.5 GiB;
- accepted at least 99% of the requests servable alone: each rejected request is planned
  again alone (the map and every NFZ of the day, no other traffic, decided at the same
  instant); those that fail alone too were never servable;
- no contingent operation.

Every airspace is checked with ``dtapp validate``. Writes ``OUT/day.json`` (every figure)
and ``OUT/README.md`` (the table), with the machine and the date.

    python benchmarks/bench_day.py --out benchmarks/results/DATE-day [--requests 8000]
        [--hours 4] [--constraints 8] [--cancel-share 0.02] [--seed 1] [--windows 10 0]
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

GOALS = {"wall_s": 600.0, "p95_s": 0.5, "rss_mb": 1536.0, "servable_share": 0.99}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--requests", type=int, default=8000)
    parser.add_argument("--hours", type=float, default=4.0)
    parser.add_argument("--constraints", type=int, default=8)
    parser.add_argument("--cancel-share", type=float, default=0.02)
    parser.add_argument("--hubs", type=int, default=8)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--windows", type=float, nargs="+", default=[10.0, 0.0])
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    events, the_map = out / "day.jsonl", out / "map.json"
    # A day left by an interrupted run is reused only if it was generated with these flags.
    day_flags = out / "day.flags.json"
    flags = {k: v for k, v in vars(args).items() if k not in ("out", "windows")}
    if not events.exists() or not _same_flags(day_flags, flags):
        day_flags.unlink(missing_ok=True)
        run_dtapp(
            "generate",
            "day",
            "--requests",
            str(args.requests),
            "--hours",
            str(args.hours),
            "--constraints",
            str(args.constraints),
            "--cancel-share",
            str(args.cancel_share),
            "--hubs",
            str(args.hubs),
            "--seed",
            str(args.seed),
            "-o",
            str(events),
            "--map-out",
            str(the_map),
        )
        day_flags.write_text(json.dumps(flags))
    record: dict[str, Any] = {
        "date": dt.date.today().isoformat(),
        "machine": machine_name(),
        "commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip(),
        "load_at_start": os.getloadavg(),
        "day": vars(args),
        "goals": GOALS,
        "runs": {},
    }
    for window in args.windows:
        folder = out / f"window-{window:g}"
        if not (folder / "summary.json").exists():
            run_dtapp(
                "replay",
                str(the_map),
                str(events),
                "--out",
                str(folder),
                "--batch-window",
                str(window),
                "--quiet",
            )
        summary = json.loads((folder / "summary.json").read_text())
        valid = dtapp_ok(
            "validate",
            str(folder / "airspace.scenario.json"),
            str(folder / "airspace.solution.json"),
        )
        summary["validated"] = valid
        if "flowtime" not in summary:
            solution = json.loads((folder / "airspace.solution.json").read_text())
            summary["flowtime"] = solution["stats"]["flowtime"]
        summary.update(_servable(folder, the_map))
        record["runs"][f"{window:g}"] = summary
        (out / "day.json").write_text(json.dumps(record, indent=2) + "\n")
    (out / "README.md").write_text(_table(record))
    for name in ("day.jsonl", "map.json", "day.flags.json"):
        (out / name).unlink(missing_ok=True)  # regenerated from the seed; too large to keep
    for window in args.windows:
        for name in ("decisions.jsonl", "airspace.scenario.json", "airspace.solution.json"):
            (out / f"window-{window:g}" / name).unlink(missing_ok=True)
    return 0


def _servable(folder: Path, the_map: Path) -> dict[str, Any]:
    """The rejected requests planned alone (see the module docstring)."""
    from dtapp import load_scenario
    from dtapp.controller.batch import plan_batch
    from dtapp.controller.config import ControllerConfig
    from dtapp.controller.context import PlanningContext
    from dtapp.controller.traffic import LiveTraffic

    scenario = load_scenario(folder / "airspace.scenario.json")
    base = load_scenario(the_map)
    decided = {}
    for line in (folder / "decisions.jsonl").read_text().splitlines():
        row = json.loads(line)
        if row["event"] == "rejected":
            decided[row["id"]] = row["t"]
    config = ControllerConfig()
    ctx = PlanningContext(base, config.plan, config.max_expansions)
    for zone in scenario.no_fly_zones[len(base.no_fly_zones) :]:
        ctx.add_zone(zone)
    fleet = scenario.fleet
    alone = 0
    for uid, d in decided.items():
        live = LiveTraffic(base.safety_buffer, base.grid.voxel_size, capacity=4)
        result = plan_batch(ctx, live, [fleet.take([fleet.index[uid]])], d)
        alone += 0 in result.paths
    accepted = sum(1 for _ in fleet.ids) - len(decided)
    servable = accepted + alone
    return {
        "rejected_servable_alone": alone,
        "servable_alone": servable,
        "accepted_of_servable": accepted / servable if servable else 1.0,
    }


def _table(record: dict[str, Any]) -> str:
    lines = [
        "# A city day through the controller",
        "",
        f"- Date: {record['date']}; machine: {record['machine']}; commit {record['commit']}; "
        f"load average at the start {record['load_at_start']}",
        f"- Day: {record['day']['requests']} requests over {record['day']['hours']} h, "
        f"{record['day']['hubs']} hubs, "
        f"{record['day']['constraints']} NFZ announcements, "
        f"{100 * record['day']['cancel_share']:g}% cancellations, seed {record['day']['seed']}",
        "",
        "| window (s) | accepted | of servable alone (goal >= 99%) | rejected | replanned | "
        "contingent (goal 0) | cancelled | p50 / p95 / max latency (s) (goal p95 <= 0.5) | "
        "wall (s) (goal <= 600) | peak RSS (MiB) (goal <= 1536) | flowtime (s) | valid |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for window, run in record["runs"].items():
        lat = run["decision_latency_s"]
        lines.append(
            f"| {window} | {run['accepted']} ({100 * run['accepted_share']:.1f}%) | "
            f"{100 * run['accepted_of_servable']:.2f}% | {run['rejected']} | {run['replanned']} | "
            f"{run['contingent']} | {run['cancelled']} | {lat['p50']:.3f} / {lat['p95']:.3f} / "
            f"{lat['max']:.2f} | {run['wall_s']:.0f} | {run['peak_rss_mb']:.0f} | "
            f"{run['flowtime']:.0f} | {run['validated']} |"
        )
    return "\n".join(lines) + "\n"


def _same_flags(path: Path, flags: dict[str, Any]) -> bool:
    return path.exists() and json.loads(path.read_text()) == flags


def run_dtapp(*argv: str) -> None:
    """A ``dtapp`` command in a child process (the benchmarks' own command lines)."""
    subprocess.run([sys.executable, "-m", "dtapp.cli", *argv], check=True)


def dtapp_ok(*argv: str) -> bool:
    done = subprocess.run([sys.executable, "-m", "dtapp.cli", *argv], capture_output=True)
    return done.returncode == 0


def machine_name() -> str:
    sys.path.insert(0, os.fspath(Path(__file__).resolve().parent.parent))
    from benchmarks.harness import machine

    return machine()


if __name__ == "__main__":
    raise SystemExit(main())
