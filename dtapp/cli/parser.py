"""The ``dtapp`` argument parser: every command's flags, parsed into plain values (the
commands build :class:`~dtapp.config.PlanConfig` and the rest from them)."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import typing
from typing import Any, NoReturn

from dtapp.cli import argtypes
from dtapp.cli.examples import EXAMPLES
from dtapp.cli.exits import EXIT_USAGE
from dtapp.cli.planflags import add_plan_flags


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line: ``dtapp plan: error: ...``."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    from dtapp.plugin_manager import default_parts

    parts = default_parts()
    parser = _Parser(
        prog="dtapp",
        description="Preflight 4D planning for fleets of delivery UAVs (DTAPP-IICR).",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    val = sub.add_parser("validate", help="check a plan against its scenario (FORMATS.md)")
    val.add_argument(
        "files",
        nargs="+",
        metavar="[SCENARIO] SOLUTION",
        help="dtapp-scenario/1 and dtapp-solution/1 JSON files (the solution alone with --example)",
    )
    val.add_argument(
        "--example", choices=EXAMPLES, help="check a plan of a built-in example scenario"
    )
    val.add_argument("--json", action="store_true", help="print the report as JSON on stdout")
    val.add_argument(
        "--checker",
        default="taichi",
        choices=parts["conflict-checker"].names(),
        help="fleet conflict checker (default: taichi)",
    )

    gen = sub.add_parser("generate", help="write a scenario of the paper's Section 5")
    gens = gen.add_subparsers(dest="generator", required=True, parser_class=_Parser)
    for part in parts["generator"]:
        generator = part.factory()
        g = gens.add_parser(part.name, help=part.description, description=part.description)
        _add_config_flags(g, generator.config_type)
        if hasattr(generator, "generate_on"):
            g.add_argument(
                "--map",
                help="fill this scenario's map (grid, obstacles, no-fly zones) with the fleet",
            )
        if hasattr(generator, "generate_day"):
            g.add_argument("--map", help="the day's map (a scenario; its UAVs are ignored)")
            g.add_argument("--map-out", help="also write the day's map (a scenario with no UAVs)")
        g.add_argument("-o", "--output", required=True, help="output file ('-' for stdout)")

    plan = sub.add_parser("plan", help="plan every UAV's 4D roundtrip")
    source = plan.add_mutually_exclusive_group(required=True)
    source.add_argument("scenario", nargs="?", help="dtapp-scenario/1 JSON file")
    source.add_argument("--example", choices=EXAMPLES, help="plan a built-in example scenario")
    plan.add_argument("-o", "--output", required=True, help="solution file to write")
    add_plan_flags(plan)
    plan.add_argument(
        "--check",
        action="store_true",
        help="validate the written plan against its scenario and print the report "
        "(exit 1 when invalid)",
    )
    plan.add_argument("--quiet", action="store_true", help="no progress on stderr")

    bench = sub.add_parser(
        "bench",
        help="run a benchmark experiment or ablation (the paper's Sec. 5) into a folder",
        description="Run every (variant, size, NFZ count, density, seed) of an experiment, each "
        "in its own process; resumable (rows already in OUT/results.csv are skipped). Writes "
        "OUT/results.csv, OUT/summary.md and OUT/*.png.",
    )
    bench.add_argument("experiment", help="exp1..exp4, an ablation name, or a TOML file")
    bench.add_argument("--agents", type=_int_list, help="fleet sizes, e.g. 10,50")
    bench.add_argument(
        "--seeds", type=argtypes.positive_int, help="instances per cell (seeds 1..N)"
    )
    bench.add_argument("--nfz", type=_int_list, help="NFZ counts, e.g. 0,2,4")
    bench.add_argument("--variants", type=_name_list, help="variants to run, e.g. pp,dtapp-iicr")
    bench.add_argument("--time-limit", type=argtypes.positive, help="plan time limit per run (s)")
    bench.add_argument(
        "--workers", type=argtypes.positive_int, default=1, help="local runs at once"
    )
    bench.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786)")
    bench.add_argument(
        "--stop-unsolved",
        action="store_true",
        help="skip a variant's larger fleets once it solved no run of a smaller one "
        "(recorded as unsolved, status skipped)",
    )
    bench.add_argument("--out", required=True, help="output folder")
    bench.add_argument("--quiet", action="store_true", help="no progress on stderr")

    for name, module, text in DELEGATED:
        command_module(module).configure(sub.add_parser(name, help=text, description=text))

    sub.add_parser("plugins", help="list every registered part by kind")
    return parser


DELEGATED = (
    ("show", "dtapp.viewer.command", "draw a scenario and its plan: interactive HTML or a PNG"),
    ("import", "dtapp.imports.command", "turn a real map into a scenario with no UAVs"),
    ("export", "dtapp.exports.command", "write a plan for UTM services and simulators"),
    (
        "replay",
        "dtapp.controller.command",
        "replay a request stream (dtapp-events/1) through the controller, deciding each "
        "request against the flights approved before it",
    ),
    (
        "serve",
        "dtapp.service.command",
        "run the controller as an HTTP service over a SQLite database",
    ),
)


def command_module(name: str) -> Any:
    """The module behind a delegated command: ``configure(parser)`` and ``run(args) -> int``.

    Each keeps its heavy imports (plotly, pyproj, ...) inside ``run``, so that building the
    parser stays cheap.
    """
    return importlib.import_module(name)


def _int_list(text: str) -> list[int]:
    try:
        values = [int(v) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be integers separated by commas, got {text!r}"
        ) from None
    if not values:
        raise argparse.ArgumentTypeError("must name at least one value")
    return values


def _name_list(text: str) -> list[str]:
    values = [v for v in text.replace(" ", "").split(",") if v]
    if not values:
        raise argparse.ArgumentTypeError("must name at least one variant")
    return values


def _add_config_flags(parser: argparse.ArgumentParser, config_type: type[Any]) -> None:
    hints = typing.get_type_hints(config_type)
    for f in dataclasses.fields(config_type):
        flag = "--" + f.name.replace("_", "-")
        kind = hints[f.name]
        default = f.default
        help_text = f.metadata.get("help", "")
        if typing.get_origin(kind) is tuple:
            items = typing.get_args(kind)
            parser.add_argument(
                flag,
                dest=f.name,
                type=items[0],
                nargs=len(items),
                metavar=tuple(f.metadata.get("metavar", "").split()) or None,
                default=default,
                help=f"{help_text} (default {' '.join(str(v) for v in default)})",  # type: ignore[union-attr]
            )
        elif typing.get_origin(kind) is typing.Literal:
            choices = list(typing.get_args(kind))
            parser.add_argument(flag, dest=f.name, choices=choices, default=default, help=help_text)
        elif kind is bool:
            parser.add_argument(
                flag,
                dest=f.name,
                action=argparse.BooleanOptionalAction,
                default=default,
                help=help_text,
            )
        else:
            parser.add_argument(
                flag,
                dest=f.name,
                type=kind,
                default=default,
                help=f"{help_text} (default {default})",
            )
