"""The ``dtapp`` command line: ``validate``, ``generate``, ``plan``, ``bench``, ``show``,
``import``, ``export`` and ``plugins``.

Bad input gets one line on stderr naming the offending JSON path or flag and exit code 2,
never a traceback; output files are written atomically. Machine-readable output (``--json``,
``-o -``) goes to stdout, everything else to stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import typing
from collections.abc import Sequence
from typing import Any, NoReturn

from dtapp import argtypes, jsontext
from dtapp.errors import DtappError

EXIT_OK = 0
EXIT_INVALID = 1
EXIT_USAGE = 2
EXIT_UNAVAILABLE = 3
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line: ``dtapp plan: error: ...``."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    from dtapp.config import PlanConfig
    from dtapp.plugin_manager import default_parts

    parts = default_parts()
    parser = _Parser(
        prog="dtapp",
        description="Preflight 4D planning for fleets of delivery UAVs (DTAPP-IICR).",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    val = sub.add_parser("validate", help="check a plan against its scenario (FORMATS.md)")
    val.add_argument("scenario", help="dtapp-scenario/1 JSON file")
    val.add_argument("solution", help="dtapp-solution/1 JSON file")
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
        g.add_argument("-o", "--output", required=True, help="output file ('-' for stdout)")

    plan = sub.add_parser("plan", help="plan every UAV's 4D roundtrip")
    source = plan.add_mutually_exclusive_group(required=True)
    source.add_argument("scenario", nargs="?", help="dtapp-scenario/1 JSON file")
    source.add_argument("--example", choices=EXAMPLES, help="plan a built-in example scenario")
    plan.add_argument("-o", "--output", required=True, help="solution file to write")
    plan.add_argument("--solver", default="dtapp-iicr", help="multi-agent solver")
    plan.add_argument("--planner", default="sfipp-st", help="single-agent planner")
    plan.add_argument("--pruning", default="directional", help="neighbour pruning rule")
    plan.add_argument(
        "--neighbourhood", default=PlanConfig.neighbourhood, help="LNS neighbourhood heuristic"
    )
    plan.add_argument("--neighbourhood-size", type=argtypes.positive_int, default=10, help="LNS N")
    plan.add_argument(
        "--time-limit", type=argtypes.positive, default=300.0, help="seconds (default 300)"
    )
    plan.add_argument(
        "--improve",
        type=argtypes.non_negative,
        default=PlanConfig.improve,
        help="seconds of flowtime improvement after the first conflict-free plan "
        "(default 0: stop there, as the paper)",
    )
    plan.add_argument("--seed", type=argtypes.non_negative_int, default=0, help="random seed")
    plan.add_argument(
        "--max-iterations", type=argtypes.non_negative_int, default=None, help="LNS cap"
    )
    plan.add_argument(
        "--repair-expansions",
        type=argtypes.non_negative_int,
        default=PlanConfig.repair_expansions,
        help="expansions a UAV's search may take in an LNS repair before the UAV keeps its "
        "old path (0: no cap)",
    )
    plan.add_argument(
        "--heuristic", choices=["octile", "euclidean"], default="octile", help="leg heuristic"
    )
    plan.add_argument(
        "--landmarks",
        choices=["auto", "off"],
        default=PlanConfig.landmarks,
        help="hub distance fields as ALT landmarks: auto (when <= 7 distinct hubs) or off",
    )
    plan.add_argument(
        "--heuristic-weight",
        type=float,
        default=PlanConfig.heuristic_weight,
        help="w >= 1 in the leg search's order (c, g + w h); 1: the paper's order",
    )
    plan.add_argument(
        "--max-traffic-wait",
        type=float,
        default=PlanConfig.max_traffic_wait,
        help="longest wait for traffic before one move, s (0: the paper's waits only)",
    )
    plan.add_argument(
        "--acceptance",
        choices=["fewer-pairs", "all-planned", "conflict-free"],
        default="fewer-pairs",
        help="when an LNS repair is kept (default fewer-pairs)",
    )
    plan.add_argument(
        "--priority",
        choices=["auto", "deadline", "t-init"],
        default=PlanConfig.priority,
        help="planning order: earliest deadline first, by start time (the paper), or auto "
        "(default: by start time where hubs are shared, else by deadline)",
    )
    plan.add_argument(
        "--window-takeoff",
        choices=["on", "off"],
        default="on",
        help="delay a take-off to the delivery's first clear window when traffic there "
        "blocks the earliest arrival, or to the hub's next clear window when it would take "
        "off into traffic (default on; off: the paper)",
    )
    plan.add_argument(
        "--interleave-handovers",
        choices=["on", "off"],
        default="on",
        help="in a repair led by two neighbouring handovers (--neighbourhood handovers), "
        "plan the second between the first's handover and its return (default on; off: "
        "each roundtrip whole)",
    )
    plan.add_argument(
        "--handover-clashes",
        choices=["reject", "plan"],
        default=PlanConfig.handover_clashes,
        help="pairs of UAVs whose handovers provably cannot both be served: reject the later "
        "one (default) or plan both anyway (the paper)",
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
    bench.add_argument("--out", required=True, help="output folder")
    bench.add_argument("--quiet", action="store_true", help="no progress on stderr")

    for name, module, text in _DELEGATED:
        command_module(module).configure(sub.add_parser(name, help=text, description=text))

    sub.add_parser("plugins", help="list every registered part by kind")
    return parser


_DELEGATED = (
    ("show", "dtapp.viewer.command", "draw a scenario and its plan: interactive HTML or a PNG"),
    ("import", "dtapp.imports.command", "turn a real map into a scenario with no UAVs"),
    ("export", "dtapp.exports.command", "write a plan for UTM services and simulators"),
)


def command_module(name: str) -> Any:
    """The module behind a delegated command: ``configure(parser)`` and ``run(args) -> int``.

    Each keeps its heavy imports (plotly, pyproj, ...) inside ``run``, so that building the
    parser stays cheap.
    """
    import importlib

    return importlib.import_module(name)


def _delegate(args: argparse.Namespace) -> int:
    module = next(m for n, m, _ in _DELEGATED if n == args.command)
    return int(command_module(module).run(args))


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


EXAMPLES: dict[str, tuple[str, dict[str, Any]]] = {
    "mcs-100": ("mcs", {"agents": 100, "seed": 1}),
    "mcs-10": ("mcs", {"agents": 10, "seed": 1}),
    "city-50": ("city", {"agents": 50, "seed": 1}),
}
"""Built-in examples: name -> (generator, config fields)."""


def _add_config_flags(parser: argparse.ArgumentParser, config_type: type[Any]) -> None:
    hints = typing.get_type_hints(config_type)
    for f in dataclasses.fields(config_type):
        flag = "--" + f.name.replace("_", "-")
        kind = hints[f.name]
        default = f.default
        help_text = f.metadata.get("help", "")
        if typing.get_origin(kind) is typing.Literal:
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


def _cmd_validate(args: argparse.Namespace) -> int:
    from dtapp.io import load_scenario, load_solution
    from dtapp.plugin_manager import default_parts
    from dtapp.validate import validate

    scenario = load_scenario(args.scenario)
    solution = load_solution(args.solution)
    checker = default_parts()["conflict-checker"].create(args.checker)
    report = validate(scenario, solution, checker)
    if args.json:
        sys.stdout.write(json.dumps(report.to_json(), indent=2) + "\n")
    else:
        for warning in report.warnings:
            print(f"warning: {warning}", file=sys.stderr)
        for violation in report.violations:
            print(violation)
        ratio = report.flowtime_ratio
        verdict = "valid" if report.valid else f"INVALID ({len(report.violations)} violations)"
        print(
            f"{verdict}: {report.n_paths}/{report.n_uavs} UAVs planned, "
            f"{len(report.conflicting_pairs)} conflicting pairs, flowtime {report.flowtime:.3f} s "
            f"({ratio:.4f} x lower bound {report.lower_bound:.3f} s), "
            f"makespan {report.makespan:.3f} s, "
            f"take-off delay median {report.takeoff_delay['median']:.3f} s "
            f"max {report.takeoff_delay['max']:.3f} s"
        )
    return EXIT_OK if report.valid else EXIT_INVALID


def _cmd_generate(args: argparse.Namespace) -> int:
    from dtapp.atomic import write_text_atomic
    from dtapp.io import load_scenario, scenario_to_json
    from dtapp.plugin_manager import default_parts

    generator = default_parts()["generator"].create(args.generator)
    fields = {f.name: getattr(args, f.name) for f in dataclasses.fields(generator.config_type)}
    base = load_scenario(args.map) if getattr(args, "map", None) else None
    try:
        config = generator.config_type(**fields)
        scenario = (
            generator.generate(config) if base is None else generator.generate_on(config, base)
        )
    except ValueError as err:
        raise DtappError(str(err)) from None
    text = jsontext.dumps(scenario_to_json(scenario))
    if args.output == "-":
        sys.stdout.write(text)
    else:
        write_text_atomic(args.output, text)
        print(f"wrote {args.output}: {scenario.name}, {len(scenario.fleet)} UAVs", file=sys.stderr)
    return EXIT_OK


def example_scenario(name: str) -> Any:
    """The built-in example scenario ``name`` (see :data:`EXAMPLES`)."""
    from dtapp.plugin_manager import default_parts

    generator_name, fields = EXAMPLES[name]
    generator = default_parts()["generator"].create(generator_name)
    return generator.generate(generator.config_type(**fields))


def _cmd_plan(args: argparse.Namespace) -> int:
    from dtapp.atomic import write_text_atomic
    from dtapp.config import PlanConfig
    from dtapp.io import load_scenario, solution_to_json
    from dtapp.plugin_manager import default_parts
    from dtapp.progress import RichProgress
    from dtapp.solver import plan

    scenario = example_scenario(args.example) if args.example else load_scenario(args.scenario)
    parts = default_parts()
    for flag, kind in (
        ("solver", "solver"),
        ("planner", "planner"),
        ("pruning", "pruning"),
        ("neighbourhood", "neighbourhood"),
    ):
        name = getattr(args, flag)
        if name not in parts[kind]:
            known = ", ".join(parts[kind].names())
            raise DtappError(f"--{flag}: unknown {kind} {name!r} (known: {known})")
    try:
        config = PlanConfig(
            solver=args.solver,
            planner=args.planner,
            pruning=args.pruning,
            heuristic=args.heuristic,
            landmarks=args.landmarks,
            neighbourhood=args.neighbourhood,
            neighbourhood_size=args.neighbourhood_size,
            acceptance=args.acceptance,
            handover_clashes=args.handover_clashes,
            priority=args.priority,
            repair_expansions=args.repair_expansions,
            window_takeoff=args.window_takeoff == "on",
            interleave_handovers=args.interleave_handovers == "on",
            time_limit=args.time_limit,
            improve=args.improve,
            seed=args.seed,
            max_iterations=args.max_iterations,
            heuristic_weight=args.heuristic_weight,
            max_traffic_wait=args.max_traffic_wait,
        )
    except ValueError as err:
        raise DtappError(str(err)) from None
    with RichProgress(len(scenario.fleet), quiet=args.quiet) as progress:
        solution = plan(scenario, config, progress)
    write_text_atomic(args.output, jsontext.dumps(solution_to_json(solution)))
    stats = solution.stats
    if not args.quiet:
        print(
            f"{solution.status}: {len(solution.paths)}/{len(scenario.fleet)} UAVs planned, "
            f"{stats['conflicts']} conflicting pairs, {stats['iterations']} repair iterations, "
            f"flowtime {stats['flowtime']:.3f} s ({_ratio(stats)} x lower bound), "
            f"{stats['runtime_s']:.2f} s planning (+{stats['compile_s']:.2f} s start-up)"
            f"{_improved(stats)}; "
            f"wrote {args.output}",
            file=sys.stderr,
        )
    return EXIT_INTERRUPTED if stats.get("interrupted") else EXIT_OK


def _improved(stats: Any) -> str:
    if not stats.get("improve_iterations"):
        return ""
    return (
        f", conflict-free after {stats['solved_s']:.2f} s with flowtime "
        f"{stats['flowtime_solved']:.3f} s, then {stats['improvements']} of "
        f"{stats['improve_iterations']} improvement iterations kept"
    )


def _ratio(stats: Any) -> str:
    lower = float(stats["lower_bound"])
    return f"{float(stats['flowtime']) / lower:.4f}" if lower > 0 else "n/a"


def _cmd_bench(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dtapp.benchmarks.harness import run_experiment
    from dtapp.benchmarks.progress import BenchProgress
    from dtapp.benchmarks.report import summarize
    from dtapp.benchmarks.spec import SpecError, load

    try:
        experiment = load(args.experiment).narrowed(
            agents=args.agents,
            seeds=args.seeds,
            nfz=args.nfz,
            variants=args.variants,
            time_limit=args.time_limit,
        )
    except SpecError as err:
        print(f"dtapp bench: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        print(f"dtapp bench: error: --out: {out} is not a folder", file=sys.stderr)
        return EXIT_USAGE
    with BenchProgress(quiet=args.quiet) as progress:
        try:
            rows = run_experiment(
                experiment,
                out,
                workers=args.workers,
                scheduler=args.scheduler,
                on_row=progress.finished,
                on_start=progress.start,
            )
        except ConnectionError as err:
            print(f"dtapp bench: error: {err}", file=sys.stderr)
            return EXIT_UNAVAILABLE
        except KeyboardInterrupt:
            from dtapp.benchmarks.harness import read_results

            summarize(experiment, read_results(out / "results.csv"), out)
            print(f"dtapp bench: interrupted; finished runs are in {out}", file=sys.stderr)
            return EXIT_INTERRUPTED
    summarize(experiment, rows, out)
    solved = sum(r["solved"] == "true" for r in rows)
    print(
        f"dtapp bench: {experiment.name}: {len(rows)} runs, {solved} solved; "
        f"{out / 'results.csv'}, {out / 'summary.md'}",
        file=sys.stderr,
    )
    return EXIT_OK


def _cmd_plugins(args: argparse.Namespace) -> int:
    from dtapp.plugin_manager import KINDS, default_parts

    parts = default_parts()
    for kind in KINDS:
        registry = parts[kind]
        print(f"{kind}:")
        if len(registry) == 0:
            print("  (none registered)")
        for part in registry:
            print(f"  {part.name:<20} {part.description}  [{part.plugin}]")
    return EXIT_OK


COMMANDS = {
    "validate": _cmd_validate,
    "generate": _cmd_generate,
    "plan": _cmd_plan,
    "bench": _cmd_bench,
    "show": _delegate,
    "import": _delegate,
    "export": _delegate,
    "plugins": _cmd_plugins,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``dtapp`` console script; returns the exit code."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        return COMMANDS[args.command](args)
    except SystemExit as done:
        return done.code if isinstance(done.code, int) else EXIT_USAGE
    except DtappError as err:
        print(f"dtapp: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("dtapp: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        return EXIT_OK


if __name__ == "__main__":
    raise SystemExit(main())
