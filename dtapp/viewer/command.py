"""The ``dtapp show`` command: ``SCENARIO [SOLUTION] -o FILE.html|FILE.png``, or
``--example NAME [SOLUTION]`` for a built-in example scenario.

The output kind follows the file's suffix (``.html`` / ``.htm`` or ``.png``, any case); any
other suffix is refused before anything is read. ``--max-uavs N`` draws only the first ``N``
UAVs of the fleet (in scenario order), for a quick look at a huge fleet; conflicts and
violations are still those of the whole plan, but only the ones touching a drawn UAV (or no
UAV) are shown.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dtapp.cli import argtypes
from dtapp.cli.examples import EXAMPLES, example_scenario
from dtapp.errors import DtappError

HTML_SUFFIXES = (".html", ".htm")
PNG_SUFFIXES = (".png",)


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``dtapp show``."""
    parser.add_argument("scenario", nargs="?", help="dtapp-scenario/1 JSON file")
    parser.add_argument("solution", nargs="?", help="dtapp-solution/1 JSON file (optional)")
    parser.add_argument(
        "--example",
        choices=EXAMPLES,
        help="draw a built-in example scenario (then the one file given is its solution)",
    )
    parser.add_argument(
        "-o", "--output", required=True, help="FILE.html (interactive 3D) or FILE.png (report)"
    )
    parser.add_argument("--title", help="title drawn above the plot (default: scenario name)")
    parser.add_argument(
        "--max-uavs",
        type=argtypes.positive_int,
        default=None,
        help="draw only the first N UAVs of the fleet (default: all)",
    )


def output_kind(output: str) -> str:
    """``"html"`` or ``"png"`` from the output file's suffix; a one-line error otherwise."""
    suffix = Path(output).suffix.lower()
    if suffix in HTML_SUFFIXES:
        return "html"
    if suffix in PNG_SUFFIXES:
        return "png"
    raise DtappError(
        f"-o/--output: {output!r} must end in .html or .png, got suffix {suffix or '(none)'!r}"
    )


def run(args: argparse.Namespace) -> int:
    """Draw the scenario (and plan) into ``args.output``; 0 when it was written."""
    from dtapp.formats import load_scenario, load_solution
    from dtapp.viewer.scene import build_scene

    kind = output_kind(args.output)
    if args.example:
        if args.solution:
            raise DtappError("show --example: give the solution file alone")
        scenario, solution_file = example_scenario(args.example), args.scenario
    elif args.scenario is None:
        raise DtappError("show: give a scenario file, or --example NAME")
    else:
        scenario, solution_file = load_scenario(args.scenario), args.solution
    solution = load_solution(solution_file) if solution_file else None
    scene = build_scene(scenario, solution, title=args.title, max_uavs=args.max_uavs)
    try:
        if kind == "html":
            from dtapp.viewer.html import write_html

            write_html(scene, args.output)
        else:
            from dtapp.viewer.picture import write_png

            write_png(scene, args.output)
    except OSError as err:
        raise DtappError(
            f"-o/--output: cannot write {args.output!r}: {err.strerror or err}"
        ) from None
    print(
        f"wrote {args.output}: {len(scene.tracks)} paths, {len(scene.marks)} conflicts/violations",
        file=sys.stderr,
    )
    return 0
