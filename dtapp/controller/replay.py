"""A whole request stream through the controller, into a folder (``dtapp replay``):
``decisions.jsonl``, the final airspace as ``airspace.scenario.json`` and
``airspace.solution.json``, and ``summary.json``.

The decision log is written as the stream is decided (into a temporary file beside it,
renamed when the replay ends), so memory holds only the live airspace. Every output is
complete or absent: a malformed line stops the replay with its line number and JSON path
and writes nothing; an interrupt (Ctrl-C) ends it with the decisions taken so far, the
airspace at that point and ``"interrupted": true`` in the summary.
"""

from __future__ import annotations

import os
import resource
import sys
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from dtapp.errors import EventsError
from dtapp.formats import jsontext, save_solution, scenario_to_json
from dtapp.formats.atomic import atomic_path, write_text_atomic
from dtapp.formats.events import parse_line
from dtapp.model import Scenario

from .config import ControllerConfig
from .controller import Controller
from .operations import SpoolArchive

Progress = Callable[[float, int, int, int], None]
"""``(simulated time, requests decided, accepted, requests received)``, after each event."""

DECISIONS = "decisions.jsonl"
AIRSPACE_SCENARIO = "airspace.scenario.json"
AIRSPACE_SOLUTION = "airspace.solution.json"
SUMMARY = "summary.json"


def replay(
    map_scenario: Scenario,
    lines: Iterable[str],
    out: str | os.PathLike[str],
    config: ControllerConfig | None = None,
    progress: Progress | None = None,
) -> dict[str, Any]:
    """Replay the stream ``lines`` (its header first) on ``map_scenario`` into ``out``;
    returns the summary."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    archive = SpoolArchive(map_scenario.grid, folder)
    controller = Controller(map_scenario, config, archive=archive, helper=True)
    started = time.perf_counter()
    controller.prime()  # in the wall time, not in the first batch's latency
    interrupted = False
    try:
        with (
            atomic_path(folder / DECISIONS) as tmp,
            open(tmp, "w", encoding="utf-8", newline="\n") as log,
        ):
            try:
                header = False
                for number, text in enumerate(lines, start=1):
                    if not text.strip():
                        continue
                    if not header:
                        controller.reader.header(parse_line(text, number), number)
                        header = True
                        continue
                    for decision in controller.submit(text, number):
                        log.write(decision.line() + "\n")
                    if progress is not None:
                        _report(controller, progress)
                if not header:
                    raise EventsError("line 1: the stream is empty (expected its header)")
                for decision in controller.finish():
                    log.write(decision.line() + "\n")
            except KeyboardInterrupt:
                interrupted = True
            log.flush()
            os.fsync(log.fileno())
        decided_rss = _peak_rss_mb()
        controller.close()
        controller.ctx.release()
        scenario, solution = controller.airspace()
        write_text_atomic(folder / AIRSPACE_SCENARIO, jsontext.dumps(scenario_to_json(scenario)))
        save_solution(solution, folder / AIRSPACE_SOLUTION)
        summary = _summary(controller, time.perf_counter() - started, interrupted)
        summary["flowtime"] = solution.stats["flowtime"]
        summary["peak_rss_before_airspace_mb"] = decided_rss
        write_text_atomic(folder / SUMMARY, jsontext.dumps(summary))
    finally:
        controller.close()
        archive.close()
    return summary


def _report(controller: Controller, progress: Progress) -> None:
    counts = controller.counts
    decided = counts["accepted"] + counts["rejected"]
    progress(controller.clock, decided, counts["accepted"], counts["requests"])


def _summary(controller: Controller, wall: float, interrupted: bool) -> dict[str, Any]:
    counts = controller.counts
    latency = np.asarray(controller.batch_latency, np.float64)

    def pct(q: float) -> float:
        return float(np.percentile(latency, q)) if len(latency) else 0.0

    decided = counts["accepted"] + counts["rejected"]
    return {
        "requests": counts["requests"],
        "accepted": counts["accepted"],
        "rejected": counts["rejected"],
        "rejected_by_reason": dict(sorted(controller.rejections.items())),
        "accepted_share": counts["accepted"] / decided if decided else 0.0,
        "replanned": counts["replanned"],
        "contingent": counts["contingent"],
        "cancelled": counts["cancelled"],
        "cancel_refused": counts["cancel_refused"],
        "constraints": counts["constraints"],
        "batches": controller.batches,
        "batch_window": controller.config.batch_window,
        "repair_iterations": counts["iterations"],
        "decision_latency_s": {
            "p50": pct(50),
            "p95": pct(95),
            "max": float(latency.max()) if len(latency) else 0.0,
        },
        "wall_s": wall,
        "peak_rss_mb": _peak_rss_mb(),
        "simulated_until": controller.clock,
        "interrupted": interrupted,
    }


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0) if sys.platform == "darwin" else peak / 1024.0
