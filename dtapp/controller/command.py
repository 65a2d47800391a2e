"""``dtapp replay MAP EVENTS --out DIR``: a request stream through the controller
(:mod:`dtapp.controller.replay`), with its progress on stderr; ``dtapp replay EVENTS
--server URL --token T --out DIR``: the same stream through a running ``dtapp serve``
(:mod:`dtapp.service.remote`)."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from typing import Any

from dtapp.cli import argtypes
from dtapp.cli.exits import EXIT_INTERRUPTED, EXIT_OK
from dtapp.cli.planflags import add_plan_flags, plan_config

BATCH_DEFAULTS = ("max_iterations", "neighbourhood_size", "repair_expansions", "heuristic_weight")
"""The planner flags whose defaults are the controller's (:mod:`dtapp.controller.config`)."""


def configure(parser: argparse.ArgumentParser) -> None:
    from dtapp.controller.config import DEFAULT_BATCH_WINDOW

    parser.add_argument(
        "files",
        nargs="+",
        metavar="[MAP] EVENTS",
        help="the map (a dtapp-scenario/1 file with no UAVs; not with --server) and the "
        "request stream (a dtapp-events/1 file)",
    )
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument(
        "--server", help="URL of a running dtapp serve to send the stream to, one event a call"
    )
    parser.add_argument("--token", help="bearer token for --server (an authority's)")
    parser.add_argument(
        "--batch-window",
        type=argtypes.non_negative,
        default=DEFAULT_BATCH_WINDOW,
        help=f"seconds per batch of requests (default {DEFAULT_BATCH_WINDOW:g}; 0: each "
        "request decided alone as it arrives)",
    )
    add_controller_flags(
        parser,
        "wall-clock seconds per batch (default none: decisions then depend on the stream and "
        "seed alone)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def add_controller_flags(
    parser: argparse.ArgumentParser,
    time_limit_help: str,
    max_expansions: int | None = None,
    initial_plan: str | None = None,
) -> None:
    """The batch planner's flags, with the controller's defaults (``dtapp replay`` and
    ``dtapp serve``); ``max_expansions`` and ``initial_plan``: other defaults."""
    from dtapp.controller.config import INITIAL_PLANS, ControllerConfig

    initial = ControllerConfig.initial if initial_plan is None else initial_plan
    parser.add_argument(
        "--initial-plan",
        choices=INITIAL_PLANS,
        default=initial,
        help="a batch's initial plan: sequential (the paper's order) or by-hub (each hub's "
        "requests apart, then merged; a second process plans some hubs) "
        f"(default {initial})",
    )

    planner = ControllerConfig().plan
    cap = ControllerConfig.max_expansions if max_expansions is None else max_expansions
    parser.add_argument(
        "--max-expansions",
        type=argtypes.positive_int,
        default=cap,
        help=f"expansions one leg search may take before its request is rejected (default {cap})",
    )
    parser.add_argument(
        "--hubs",
        metavar="FILE",
        help="JSON list of the hub cells known in advance ([[x, y, z], ...]): their landmark "
        "fields are computed at the start, not in the batch of each one's first request",
    )
    add_plan_flags(
        parser,
        batch_solvers=False,
        time_limit=(math.inf, time_limit_help),
        defaults={name: getattr(planner, name) for name in BATCH_DEFAULTS},
    )


def hubs_from_file(path: str | None) -> tuple[tuple[int, int, int], ...]:
    """The cells of ``--hubs FILE`` (none without it); a one-line error naming the flag and
    the JSON path of what is wrong."""
    import json

    from dtapp.errors import DtappError

    if path is None:
        return ()
    try:
        with open(path, encoding="utf-8") as handle:
            data = json.load(handle)
    except (OSError, ValueError) as err:
        raise DtappError(f"--hubs {path}: cannot read it as JSON: {err}") from None
    if not isinstance(data, list):
        raise DtappError(f"--hubs {path}: must be a JSON list of cells [x, y, z]")
    cells = []
    for k, cell in enumerate(data):
        if not (isinstance(cell, list) and len(cell) == 3 and all(type(v) is int for v in cell)):
            raise DtappError(f"--hubs {path}: [{k}]: must be 3 integers (a cell), got {cell!r}")
        cells.append((cell[0], cell[1], cell[2]))
    return tuple(cells)


def run(args: argparse.Namespace) -> int:
    from dtapp.controller.config import ControllerConfig
    from dtapp.controller.controller import check_hubs
    from dtapp.controller.replay import replay
    from dtapp.errors import DtappError
    from dtapp.formats import load_scenario
    from dtapp.formats.events import open_events

    if args.server:
        return _run_remote(args)
    if len(args.files) != 2:
        raise DtappError("replay: give MAP and EVENTS (or EVENTS alone with --server)")
    if args.token:
        raise DtappError("--token: only with --server")
    map_file, events_file = args.files
    map_scenario = load_scenario(map_file)
    try:
        config = ControllerConfig(
            batch_window=args.batch_window,
            plan=plan_config(args),
            max_expansions=args.max_expansions,
            initial=args.initial_plan,
            hubs=hubs_from_file(args.hubs),
        )
    except ValueError as err:
        raise DtappError(str(err)) from None
    check_hubs(map_scenario, config.hubs)  # before the output folder is made
    return _report(
        args,
        lambda progress: replay(map_scenario, open_events(events_file), args.out, config, progress),
    )


def _run_remote(args: argparse.Namespace) -> int:
    from dtapp.errors import DtappError
    from dtapp.formats.events import open_events
    from dtapp.service.remote import replay_remote

    if len(args.files) != 1:
        raise DtappError("--server: give EVENTS alone (the service has its map)")
    return _report(
        args,
        lambda progress: replay_remote(
            open_events(args.files[0]), args.server, args.token, args.out, progress
        ),
    )


def _report(args: argparse.Namespace, run_replay: Callable[[Any], dict[str, Any]]) -> int:
    """Run a replay with its progress on stderr, then print its one-line summary."""
    from rich.progress import TextColumn, TimeElapsedColumn

    from dtapp.cli.progress import StderrBars
    from dtapp.errors import DtappError

    with StderrBars(
        TextColumn("{task.description}"), TimeElapsedColumn(), quiet=args.quiet
    ) as bars:
        task = bars.bar.add_task("replay", total=None)

        def progress(clock: float, decided: int, accepted: int, received: int) -> None:
            share = f"{100.0 * accepted / decided:.1f}%" if decided else "-"
            bars.bar.update(
                task,
                description=f"t={_clock(clock)}  {decided}/{received} requests decided, "
                f"{share} accepted",
            )

        try:
            summary = run_replay(progress)
        except DtappError:
            bars.bar.update(task, visible=False)  # the error alone on stderr
            raise
    if not args.quiet:
        latency = summary["decision_latency_s"]
        print(
            f"{summary['requests']} requests: {summary['accepted']} accepted, "
            f"{summary['rejected']} rejected, {summary['cancelled']} cancelled; "
            f"{summary['replanned']} replanned, {summary['contingent']} contingent; "
            f"decision latency p50 {latency['p50']:.3f} s, p95 {latency['p95']:.3f} s; "
            f"{summary['wall_s']:.1f} s; wrote {args.out}",
            file=sys.stderr,
        )
    return EXIT_INTERRUPTED if summary["interrupted"] else EXIT_OK


def _clock(seconds: float) -> str:
    s = int(seconds)
    return f"{s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d}"
