"""Start-up benchmark: what a user waits for besides the planning itself.

Runs fresh processes and takes the median of ``--repeat`` of each case:

- ``plan warm``: ``dtapp plan --example mcs-100 -o FILE --quiet`` with a kernel cache that
  already holds every kernel; its start-up is the process's wall time less the solution's
  ``stats.runtime_s`` (interpreter, imports, the example, loading and warming up the kernels,
  writing the plan). ``stats.compile_s`` (the kernel warm-up) is shown beside it.
- ``plan cold``: the same with a new, empty kernel cache for every process.
- ``--help``: ``dtapp --help``, wall time.
- ``import``: ``import dtapp`` timed inside ``python -c`` (the process's wall time beside it).

Several trees can be compared on the same machine at the same time: give each as
``--python LABEL=PATH`` (the interpreter of its virtual environment, with dtapp installed);
their runs are interleaved, so that other load on the machine falls on all of them alike.

    python benchmarks/bench_startup.py [--python before=../base/.venv/bin/python
        --python after=.venv/bin/python] [--repeat 5] [--cases warm,cold,help,import]
        [--markdown PATH]
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from dtapp.benchmarks.harness import machine

CASES = ("warm", "cold", "help", "import")
IMPORT_CODE = "import time; t = time.perf_counter(); import dtapp; print(time.perf_counter() - t)"


@dataclass
class Samples:
    """One case of one tree: the measured seconds of each process."""

    startup: list[float] = field(default_factory=list)
    """The figure of the case: start-up, wall time or import time."""
    wall: list[float] = field(default_factory=list)
    warmup: list[float] = field(default_factory=list)
    """``stats.compile_s`` of the plan cases."""
    rss_mb: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)
    """User plus system CPU seconds of the process: less sensitive than wall time to other
    load on the machine (Taichi compiles on several threads, so cold it exceeds the wall)."""


def _run(argv: list[str], env: dict[str, str]) -> tuple[float, float, float, str]:
    """Run ``argv``; (wall seconds, CPU seconds, peak RSS in MB, stdout). Raises on a failed
    process."""
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        started = time.perf_counter()
        proc = subprocess.Popen(argv, env=env, stdout=out, stderr=err, text=True)
        _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - started
        proc.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        if proc.returncode:
            raise RuntimeError(f"{' '.join(argv)} exited {proc.returncode}:\n{err.read()[-2000:]}")
        return wall, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024, out.read()


def _dtapp(python: str) -> list[str]:
    """The ``dtapp`` command of the environment of ``python``."""
    script = Path(python).parent / "dtapp"
    return [str(script)] if script.exists() else [python, "-m", "dtapp.cli"]


def _plan(python: str, cache: Path, out: Path) -> tuple[float, float, float, float, float]:
    """One ``dtapp plan`` process: (start-up, wall, CPU, warm-up, peak RSS MB)."""
    env = dict(os.environ, DTAPP_KERNEL_CACHE=str(cache))
    argv = [*_dtapp(python), "plan", "--example", "mcs-100", "-o", str(out), "--quiet"]
    wall, cpu, rss, _ = _run(argv, env)
    stats = json.loads(out.read_text())["stats"]
    return wall - float(stats["runtime_s"]), wall, cpu, float(stats["compile_s"]), rss


def measure(
    pythons: dict[str, str], cases: list[str], repeat: int, scratch: Path
) -> dict[tuple[str, str], Samples]:
    """Every case of every tree, ``repeat`` times, interleaved tree by tree."""
    results = {(case, label): Samples() for case in cases for label in pythons}
    warm = {label: scratch / f"warm-{label}" for label in pythons}
    if "warm" in cases:
        for label, python in pythons.items():  # fill each tree's own cache once
            _plan(python, warm[label], scratch / "plan.json")
    for i in range(repeat):
        for case in cases:
            for label, python in pythons.items():
                s = results[case, label]
                if case in ("warm", "cold"):
                    cache = warm[label] if case == "warm" else scratch / f"cold-{label}-{i}"
                    startup, wall, cpu, warmup, rss = _plan(python, cache, scratch / "plan.json")
                    s.warmup.append(warmup)
                elif case == "help":
                    wall, cpu, rss, _ = _run([*_dtapp(python), "--help"], dict(os.environ))
                    startup = wall
                else:
                    wall, cpu, rss, out = _run([python, "-c", IMPORT_CODE], dict(os.environ))
                    startup = float(out.split()[-1])
                s.startup.append(startup)
                s.wall.append(wall)
                s.cpu.append(cpu)
                s.rss_mb.append(rss)
                print(f"  {case:6s} {label:10s} run {i + 1}: {startup:7.3f} s", file=sys.stderr)
    return results


def _spread(values: list[float]) -> str:
    if not values:
        return ""
    return f"{statistics.median(values):.2f} ({min(values):.2f}-{max(values):.2f})"


TITLES = {
    "warm": "`dtapp plan --example mcs-100`, warm cache: start-up",
    "cold": "`dtapp plan --example mcs-100`, empty cache: start-up",
    "help": "`dtapp --help`: wall",
    "import": "`import dtapp` (in-process)",
}


def table(results: dict[tuple[str, str], Samples]) -> str:
    """The markdown table: median (min-max) seconds of each case and tree."""
    lines = [
        "| case | tree | median (min-max), s | process wall, s | process CPU, s"
        " | kernel warm-up (`compile_s`), s | peak RSS, MB |",
        "|---|---|---|---|---|---|---|",
    ]
    for (case, label), s in results.items():
        lines.append(
            f"| {TITLES[case]} | {label} | **{_spread(s.startup)}** | {_spread(s.wall)} | "
            f"{_spread(s.cpu)} | {_spread(s.warmup)} | {statistics.median(s.rss_mb):.0f} |"
        )
    return "\n".join(lines)


def record(results: dict[tuple[str, str], Samples], pythons: dict[str, str], repeat: int) -> str:
    """A markdown section of one run: when, where, how, and the table."""
    load = os.getloadavg()
    trees = ", ".join(f"{label}: `{path}`" for label, path in pythons.items())
    return (
        f"## {dt.date.today().isoformat()}: {', '.join(pythons)}\n\n"
        f"- Machine: {machine()} (`{platform.python_implementation()} "
        f"{platform.python_version()}`); load average at the end {load[0]:.1f} / {load[1]:.1f}"
        f" / {load[2]:.1f} (1/5/15 min)\n"
        f"- Trees: {trees}\n"
        f"- Median of {repeat} processes per case and tree, runs interleaved between trees\n\n"
        f"{table(results)}\n"
    )


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--python",
        action="append",
        metavar="LABEL=PATH",
        help="a tree's interpreter (repeatable); default: this interpreter, labelled 'this'",
    )
    parser.add_argument("--repeat", type=int, default=5, help="processes per case (default 5)")
    parser.add_argument("--cases", default=",".join(CASES), help="comma-separated cases")
    parser.add_argument("--markdown", type=Path, help="append the record to this file")
    args = parser.parse_args(argv)
    pythons = dict(p.split("=", 1) for p in (args.python or [f"this={sys.executable}"]))
    cases = [c for c in args.cases.split(",") if c]
    unknown = set(cases) - set(CASES)
    if unknown:
        parser.error(f"unknown cases: {', '.join(sorted(unknown))}")
    with tempfile.TemporaryDirectory(prefix="dtapp-startup-") as scratch:
        results = measure(pythons, cases, args.repeat, Path(scratch))
    text = record(results, pythons, args.repeat)
    print(text)
    if args.markdown:
        with args.markdown.open("a") as f:
            f.write("\n" + text)


if __name__ == "__main__":
    main()
