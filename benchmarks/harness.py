"""Run an experiment's matrix: every (variant, size, NFZ count, density, seed) in its own process.

Runs go to a local pool (``workers`` at once, default 1 so that timings do not compete for
cores) or, given a scheduler address, to a Dask distributed cluster; either way each run is
a fresh ``python -m dtapp.benchmarks.worker`` process. ``DIR/results.csv`` is rewritten
(temp file, then rename) after every finished run, so an interrupted sweep loses nothing and
a rerun skips the rows it already has. A run that crashes or outlives its hard limit (the
plan time limit plus :data:`GRACE_S`) is recorded as unsolved with the reason.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from pathlib import Path
from typing import Any

from dtapp.formats.atomic import write_text_atomic

from .spec import Experiment, Task

COLUMNS = (
    "experiment",
    "variant",
    "agents",
    "nfz",
    "density",
    "seed",
    "solved",
    "runtime_s",
    "solved_s",
    "compile_s",
    "flowtime",
    "flowtime_solved",
    "lower_bound",
    "delay_p50",
    "delay_p95",
    "rejected",
    "iterations",
    "conflicts_initial",
    "conflicts_final",
    "peak_rss_mb",
    "validated",
    "machine",
    "status",
    "time_limit",
    "wall_s",
    "reason",
)
"""``results.csv``'s columns: one row per run."""

GRACE_S = 120.0
"""Seconds a run may take beyond its plan time limit (start-up, generation, compilation and
validation) before it is killed and recorded as timed out."""

Row = dict[str, Any]


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), else what :mod:`platform` knows."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def machine() -> str:
    """CPU model and core count, e.g. ``Intel(R) Xeon(R) Processor, 2 cores``."""
    return f"{cpu_model()}, {os.cpu_count()} cores"


def task_payload(task: Task) -> dict[str, Any]:
    """What the worker process needs (plain JSON)."""
    return {
        "generator": task.generator,
        "generator_options": task.generator_options(),
        "config": dict(task.variant.values, time_limit=task.time_limit, seed=task.seed),
        "hard_limit_s": task.time_limit + GRACE_S,
    }


def run_in_subprocess(payload: dict[str, Any]) -> Row:
    """Run one task in a fresh interpreter; a crash or a time-out becomes an unsolved row."""
    limit = float(payload.get("hard_limit_s", GRACE_S))
    env = dict(os.environ)
    try:
        done = subprocess.run(
            [sys.executable, "-m", "dtapp.benchmarks.worker"],
            input=json.dumps(payload),
            capture_output=True,
            text=True,
            timeout=limit,
            env=env,
        )
    except subprocess.TimeoutExpired:
        return {"status": "timeout", "reason": f"killed after {limit:g} s (hard limit)"}
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    if done.returncode == 0 and lines:
        try:
            row: Row = json.loads(lines[-1])
            return row
        except json.JSONDecodeError:
            pass
    err = [line for line in done.stderr.splitlines() if line.strip()]
    last = err[-1] if err else f"exit status {done.returncode}"
    return {"status": "crashed", "reason": f"exit {done.returncode}: {last}"[:300]}


def _row(task: Task, result: Row, where: str) -> Row:
    row: Row = {c: "" for c in COLUMNS}
    row.update(
        experiment=task.experiment,
        variant=task.variant.name,
        agents=task.agents,
        nfz=task.nfz,
        density="" if task.density is None else f"{task.density:g}",
        seed=task.seed,
        machine=where,
        time_limit=task.time_limit,
        solved=False,
        validated=False,
    )
    row.update({k: v for k, v in result.items() if k in COLUMNS})
    row["solved"] = "true" if row["solved"] is True else "false"
    row["validated"] = "true" if row["validated"] is True else "false"
    return row


def read_results(path: Path) -> list[Row]:
    """The rows of a ``results.csv`` (empty when there is none)."""
    if not path.is_file():
        return []
    with path.open(newline="", encoding="utf-8") as handle:
        return list(csv.DictReader(handle))


def row_key(row: Row) -> tuple[str, str, int, int, str, int]:
    return (
        str(row["experiment"]),
        str(row["variant"]),
        int(row["agents"]),
        int(row["nfz"]),
        str(row["density"]),
        int(row["seed"]),
    )


def write_results(path: Path, rows: list[Row]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for row in sorted(rows, key=row_key):
        writer.writerow(row)
    write_text_atomic(path, buffer.getvalue())


Listener = Callable[[Row], None]


def run_experiment(
    experiment: Experiment,
    out: Path,
    *,
    workers: int = 1,
    scheduler: str | None = None,
    on_row: Listener | None = None,
    on_start: Callable[[int, int], None] | None = None,
    stop_unsolved: bool = False,
) -> list[Row]:
    """Run every task of ``experiment`` not yet in ``out/results.csv``; returns all rows.

    :param workers: local runs at once (ignored with a scheduler).
    :param stop_unsolved: skip a variant's larger fleets (same NFZs and density) once every
        run of a smaller size has finished and none solved it; a skipped run is recorded as
        unsolved with status ``skipped`` (local runs only: with a scheduler every run goes
        out at once).
    :param scheduler: a Dask scheduler address (``tcp://host:8786``): runs go to its workers.
    :param on_row: called with each finished row (progress display).
    :param on_start: called once with (runs to do, runs already done).
    """
    if workers < 1:
        raise ValueError(f"--workers: must be >= 1, got {workers}")
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.csv"
    rows = read_results(path)
    done = {row_key(r) for r in rows}
    todo = [t for t in experiment.tasks() if t.key not in done]
    if on_start is not None:
        on_start(len(todo), len(rows))
    where = machine()

    def skip(task: Task) -> str | None:
        return unsolved_smaller_size(task, rows, experiment.seeds) if stop_unsolved else None

    results = _dask_results(todo, scheduler) if scheduler else _local_results(todo, workers, skip)
    for task, result, host in results:
        row = _row(task, result, host or where)
        rows.append(row)
        write_results(path, rows)
        if on_row is not None:
            on_row(row)
    return rows


def unsolved_smaller_size(task: Task, rows: list[Row], seeds: int) -> str | None:
    """Why ``task`` need not run: a smaller fleet of its variant (same NFZs and density) whose
    ``seeds`` runs have all finished unsolved; ``None`` when there is none."""
    density = "" if task.density is None else f"{task.density:g}"
    finished: dict[int, list[bool]] = {}
    for row in rows:
        if (
            row["variant"] == task.variant.name
            and int(row["nfz"]) == task.nfz
            and str(row["density"]) == density
            and int(row["agents"]) < task.agents
        ):
            finished.setdefault(int(row["agents"]), []).append(row["solved"] == "true")
    for size in sorted(finished):
        outcomes = finished[size]
        if len(outcomes) >= seeds and not any(outcomes):
            return f"skipped: no run of {size} UAVs solved (--stop-unsolved)"
    return None


def _local_results(
    todo: list[Task], workers: int, skip: Callable[[Task], str | None] = lambda _: None
) -> Iterator[tuple[Task, Row, str]]:
    with ThreadPoolExecutor(max_workers=workers) as pool:
        pending: dict[Future[Row], Task] = {}
        queue = list(reversed(todo))
        try:
            while queue or pending:
                while queue and len(pending) < workers:
                    task = queue.pop()
                    reason = skip(task)
                    if reason is not None:
                        yield task, {"status": "skipped", "reason": reason}, ""
                        continue
                    pending[pool.submit(run_in_subprocess, task_payload(task))] = task
                if not pending:
                    continue
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for future in sorted(finished, key=lambda f: pending[f].key):
                    yield pending.pop(future), future.result(), ""
        finally:
            for future in pending:
                future.cancel()


def _remote_run(payload: dict[str, Any]) -> tuple[Row, str]:
    """Runs on a Dask worker: the task in a subprocess there, and that machine's name."""
    return run_in_subprocess(payload), machine()


def _dask_results(todo: list[Task], scheduler: str) -> Iterator[tuple[Task, Row, str]]:
    from distributed import Client, as_completed

    started = time.monotonic()
    try:
        client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError) as exc:
        raise ConnectionError(f"--scheduler: cannot reach {scheduler}: {exc}") from None
    try:
        futures = {
            client.submit(
                _remote_run, task_payload(t), key=f"dtapp-bench-{i}-{started}", pure=False
            ): t
            for i, t in enumerate(todo)
        }
        for future in as_completed(futures):
            task = futures[future]
            try:
                result, host = future.result()
            except Exception as exc:  # a lost worker: the run is unsolved, not lost
                result, host = {"status": "crashed", "reason": f"dask: {exc}"[:300]}, ""
            yield task, result, host
    finally:
        client.close()
