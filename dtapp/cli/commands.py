"""What each ``dtapp`` command does once its flags are parsed; heavy imports stay inside
the commands, so that ``dtapp --help`` stays fast."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from typing import Any

from dtapp.cli.bench import cmd_bench
from dtapp.cli.examples import example_scenario
from dtapp.cli.exits import EXIT_INTERRUPTED, EXIT_INVALID, EXIT_OK
from dtapp.cli.parser import DELEGATED, command_module
from dtapp.errors import DtappError
from dtapp.formats import jsontext


def _delegate(args: argparse.Namespace) -> int:
    module = next(m for n, m, _ in DELEGATED if n == args.command)
    return int(command_module(module).run(args))


def _cmd_validate(args: argparse.Namespace) -> int:
    from dtapp.formats import load_scenario, load_solution

    if args.example:
        if len(args.files) != 1:
            raise DtappError("validate --example: give the solution file alone")
        scenario = example_scenario(args.example)
    elif len(args.files) != 2:
        raise DtappError("validate: give a scenario file and a solution file")
    else:
        scenario = load_scenario(args.files[0])
    solution = load_solution(args.files[-1])
    return _report(scenario, solution, args.checker, as_json=args.json)


def _report(scenario: Any, solution: Any, checker_name: str, as_json: bool = False) -> int:
    """Validate ``solution`` and print the report: JSON on stdout, or each violation and a
    one-line verdict; the exit code says whether the plan is valid."""
    from dtapp.check import validate
    from dtapp.plugin_manager import default_parts

    checker = default_parts()["conflict-checker"].create(checker_name)
    report = validate(scenario, solution, checker)
    if as_json:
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
    from dtapp.formats import load_scenario, scenario_to_json
    from dtapp.formats.atomic import write_text_atomic
    from dtapp.plugin_manager import default_parts

    generator = default_parts()["generator"].create(args.generator)
    fields = {f.name: getattr(args, f.name) for f in dataclasses.fields(generator.config_type)}
    base = load_scenario(args.map) if getattr(args, "map", None) else None
    if hasattr(generator, "generate_day"):
        return _generate_day(args, generator, fields, base)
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


def _generate_day(
    args: argparse.Namespace, generator: Any, fields: dict[str, Any], base: Any
) -> int:
    """``dtapp generate day``: a request stream, and with ``--map-out`` its map."""
    from dtapp.formats import scenario_to_json
    from dtapp.formats.atomic import write_text_atomic
    from dtapp.formats.events import events_text

    if isinstance(fields.get("lead"), list):
        fields["lead"] = tuple(fields["lead"])
    try:
        config = generator.config_type(**fields)
        the_map, events = generator.generate_day(config, base)
    except ValueError as err:
        raise DtappError(str(err)) from None
    text = events_text(the_map.name, events)
    if args.map_out:
        write_text_atomic(args.map_out, jsontext.dumps(scenario_to_json(the_map)))
    if args.output == "-":
        sys.stdout.write(text)
    else:
        write_text_atomic(args.output, text)
        print(f"wrote {args.output}: {len(events)} events on {the_map.name}", file=sys.stderr)
    return EXIT_OK


def _cmd_plan(args: argparse.Namespace) -> int:
    from dtapp.cli.planflags import plan_config
    from dtapp.cli.progress import RichProgress
    from dtapp.formats import load_scenario, load_solution, solution_to_json
    from dtapp.formats.atomic import write_text_atomic
    from dtapp.solve.planning import plan

    scenario = example_scenario(args.example) if args.example else load_scenario(args.scenario)
    config = plan_config(args)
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
    if stats.get("interrupted"):
        return EXIT_INTERRUPTED
    if args.check:
        return _report(scenario, load_solution(args.output), "taichi")
    return EXIT_OK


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
    "bench": cmd_bench,
    "show": _delegate,
    "import": _delegate,
    "export": _delegate,
    "replay": _delegate,
    "serve": _delegate,
    "plugins": _cmd_plugins,
}
