"""``dtapp bench``: an experiment or ablation of the benchmark harness, run into a folder."""

from __future__ import annotations

import argparse
import sys

from dtapp.cli.exits import EXIT_INTERRUPTED, EXIT_OK, EXIT_UNAVAILABLE, EXIT_USAGE


def cmd_bench(args: argparse.Namespace) -> int:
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
                stop_unsolved=args.stop_unsolved,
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
