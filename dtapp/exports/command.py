"""The ``dtapp export`` command: a plan for UTM services and simulators.

``dtapp export KIND SCENARIO SOLUTION -o OUT`` with KIND ``f3548`` (ASTM F3548-21
operational intents, one JSON file), ``csv`` (sampled trajectories, one CSV file) or ``qgc``
(one QGroundControl ``.plan`` per UAV into the folder OUT). ``-o -`` writes a file kind to
stdout.

Decisions:

- The plan is validated first (FORMATS.md). An invalid plan is still exported, with a
  one-line warning on stderr naming its first violation (a failed plan is worth replaying in
  a simulator); ``--strict`` refuses it instead. A path that cannot be read as motion at
  all (no rows, time going backwards, an unknown or repeated UAV) is an error either way.
- What an export needs from the scenario (``grid.geo``, ``time_origin``) is checked before
  anything else; every file is computed before the first is written, and each is written
  atomically, so a refused export leaves nothing behind.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from dtapp.cli import argtypes

if TYPE_CHECKING:
    from dtapp.model import Scenario, UavPath

_SAFE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9._-]*")


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the export kinds and their flags."""
    kinds = parser.add_subparsers(dest="kind", required=True, parser_class=type(parser))
    f3548 = kinds.add_parser(
        "f3548",
        help="ASTM F3548-21 operational intents per UAV and NFZ constraints (JSON)",
        description="Operational-intent volumes containing each UAV's sphere of radius "
        "r + safety_buffer/2; needs grid.geo and time_origin.",
    )
    f3548.add_argument(
        "--max-slice",
        type=argtypes.positive,
        default=1.0,
        help="longest volume of a UAV in motion, s (default 1)",
    )
    f3548.add_argument(
        "--time-pad",
        type=argtypes.non_negative,
        default=0.0,
        help="widen each time window, s (default 0)",
    )
    csv = kinds.add_parser(
        "csv",
        help="trajectories sampled at a fixed rate (uav,t,x,y,z[,lat,lng,alt][,time])",
        description="Every UAV's centre at t_0 + k/rate and at every row time.",
    )
    csv.add_argument(
        "--rate", type=argtypes.positive, default=10.0, help="samples per second (default 10)"
    )
    qgc = kinds.add_parser(
        "qgc",
        help="one QGroundControl .plan mission per UAV into a folder",
        description="Waypoints where a path turns or waits; needs grid.geo.",
    )
    for kind, output in ((f3548, "JSON file ('-' for stdout)"), (csv, "CSV file ('-' for stdout)")):
        _common(kind, output)
    _common(qgc, "folder for the <uav>.plan files")


def _common(parser: argparse.ArgumentParser, output: str) -> None:
    parser.add_argument("scenario", help="dtapp-scenario/1 JSON file")
    parser.add_argument("solution", help="dtapp-solution/1 JSON file")
    parser.add_argument("-o", "--output", required=True, help=output)
    parser.add_argument("--strict", action="store_true", help="refuse an invalid plan")


def run(args: argparse.Namespace) -> int:
    """Run the chosen export; 0 when its files were written."""
    from dtapp.errors import DtappError
    from dtapp.formats.atomic import write_text_atomic
    from dtapp.geodesy import local_frame

    scenario, paths = _load(args)
    what = f"export {args.kind}"
    if args.kind == "f3548":
        from dtapp.exports.f3548 import deconflicting_buffer, f3548_document, f3548_text

        document = f3548_document(
            scenario, local_frame(scenario.grid, what), paths, args.max_slice, args.time_pad
        )
        _write_one(args.output, f3548_text(document))
        volumes = sum(len(d.volumes) for d in document["operational_intents"].values())
        buffer = deconflicting_buffer(scenario, args.max_slice, args.time_pad)
        _done(
            args,
            f"{len(paths)} operational intents ({volumes} volumes), "
            f"{len(document['constraints'])} constraints; volumes are pairwise disjoint for a "
            f"plan made with safety_buffer >= {buffer:.3f}",
        )
    elif args.kind == "csv":
        from dtapp.exports.trajectory_csv import trajectory_csv

        text = trajectory_csv(scenario, paths, args.rate)
        _write_one(args.output, text)
        _done(args, f"{len(paths)} trajectories, {text.count(chr(10)) - 1} samples")
    else:
        from dtapp.exports.qgc import qgc_mission
        from dtapp.formats.jsontext import dumps

        frame = local_frame(scenario.grid, what)
        folder = Path(args.output)
        if folder.exists() and not folder.is_dir():
            raise DtappError(f"-o: {folder} exists and is not a folder")
        for path in paths:
            if not _SAFE_NAME.fullmatch(path.uav):
                raise DtappError(f"uavs: id {path.uav!r} cannot name a file <id>.plan")
        texts = {path.uav: dumps(qgc_mission(scenario, frame, path)) for path in paths}
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise DtappError(f"-o: cannot create {folder}: {err.strerror or err}") from None
        for uav, text in texts.items():
            try:
                write_text_atomic(folder / f"{uav}.plan", text)
            except OSError as err:
                raise DtappError(f"-o: cannot write {folder}: {err.strerror or err}") from None
        _done(args, f"{len(texts)} missions")
    return 0


def _load(args: argparse.Namespace) -> tuple[Scenario, list[UavPath]]:
    """The scenario and the solution's paths, checked for what the export needs."""
    from dtapp.check import validate
    from dtapp.errors import DtappError
    from dtapp.exports.sampling import check_motion
    from dtapp.formats import load_scenario, load_solution
    from dtapp.geodesy import local_frame

    scenario = load_scenario(args.scenario)
    if args.kind in ("f3548", "qgc"):
        local_frame(scenario.grid, f"export {args.kind}")
    if args.kind == "f3548" and scenario.time_origin is None:
        raise DtappError(
            "time_origin: export f3548 needs the RFC 3339 time of t = 0, and the scenario has none"
        )
    solution = load_solution(args.solution)
    seen: set[str] = set()
    for k, path in enumerate(solution.paths):
        if path.uav not in scenario.fleet.index:
            raise DtappError(f"{args.solution}: paths[{k}].uav: unknown UAV {path.uav!r}")
        if path.uav in seen:
            raise DtappError(f"{args.solution}: paths[{k}].uav: a second path for {path.uav!r}")
        seen.add(path.uav)
        check_motion(path, f"{args.solution}: paths[{k}]")
    report = validate(scenario, solution)
    if not report.valid:
        first = report.violations[0]
        count = len(report.violations)
        if args.strict:
            raise DtappError(
                f"{args.solution}: the plan is invalid ({count} violations; first: {first});"
                " --strict refuses to export it"
            )
        print(
            f"dtapp export: warning: {args.solution}: the plan is invalid ({count} violations;"
            f" first: {first}); exporting it anyway",
            file=sys.stderr,
        )
    return scenario, list(solution.paths)


def _write_one(output: str, text: str) -> None:
    from dtapp.errors import DtappError
    from dtapp.formats.atomic import write_text_atomic

    if output == "-":
        sys.stdout.write(text)
        return
    try:
        write_text_atomic(output, text)
    except OSError as err:
        raise DtappError(f"-o: cannot write {output}: {err.strerror or err}") from None


def _done(args: argparse.Namespace, summary: str) -> None:
    where = "stdout" if args.output == "-" else args.output
    print(f"dtapp export {args.kind}: wrote {where}: {summary}", file=sys.stderr)
