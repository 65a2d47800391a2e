"""``dtapp serve`` under load: a headless locust run of concurrent operators on the city map,
judged against the service's goals.

The map and the request pool come from ``dtapp generate day`` (the city of the paper's
Experiment 4, 8 hubs, requests filed 1-15 minutes ahead). The service runs as its own
process on a fresh SQLite file, with the wall clock, its default batch window and cap, and
the pool's hubs known in advance (``--no-hubs``: found as their first requests come);
``--users`` locust users (default 32) file operations for ``--seconds``, with no pause
between calls or, with ``--rate R``, offering R calls/s together, each user on a Poisson
schedule of its own (``benchmarks/locustfile_serve.py``). Then the final airspace is
checked with ``dtapp validate``. Goals on the 2-core machine: at least 20 decisions/s
sustained, p95 latency at most 1 s, every answer valid. ``--keep DIR`` copies the server's
database (for an in-process replay of its batches), map, pool and log.

Writes ``OUT/serve.json`` (every figure, the machine, the date, the load) and
``OUT/README.md``; needs ``pip install -e .[bench]`` (locust).

    python benchmarks/bench_serve.py --out benchmarks/results/DATE-serve [--users 32]
        [--seconds 120] [--batch-window 0.2] [--rate R] [--max-expansions N] [--keep DIR]
"""

from __future__ import annotations

import argparse
import csv
import datetime as dt
import json
import os
import secrets
import shutil
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
from contextlib import closing
from pathlib import Path
from typing import Any

import httpx

sys.path.insert(0, os.fspath(Path(__file__).resolve().parent.parent))
from benchmarks.bench_day import dtapp_ok, machine_name, run_dtapp
from dtapp.service.command import MAX_EXPANSIONS

GOALS = {"decisions_per_s": 20.0, "p95_s": 1.0}
ROOT = Path(__file__).resolve().parent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", required=True)
    parser.add_argument(
        "--render", action="store_true", help="only write OUT/README.md again from OUT/serve.json"
    )
    parser.add_argument("--users", type=int, default=32)
    parser.add_argument("--seconds", type=int, default=120)
    parser.add_argument("--batch-window", type=float, default=0.2)
    parser.add_argument("--operators", type=int, default=4, help="tokens the users share")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument(
        "--max-expansions", type=int, help="the service's leg-search cap (default its own)"
    )
    parser.add_argument(
        "--rate",
        type=float,
        default=0.0,
        help="offered decisions/s of all users together, each user filing on a Poisson "
        "schedule of its own (default 0: no pause between calls)",
    )
    parser.add_argument(
        "--hubs",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="start the service with the pool's hubs known in advance (serve --hubs), so "
        "their fields are computed before it is ready (default); --no-hubs: in the batch "
        "of each hub's first request",
    )
    parser.add_argument(
        "--keep", help="copy the server's database, map, request pool and log to this folder"
    )
    args = parser.parse_args()
    out = Path(args.out)
    if args.render:
        (out / "README.md").write_text(_table(json.loads((out / "serve.json").read_text())))
        return 0
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        pool, the_map = work / "pool.jsonl", work / "map.json"
        run_dtapp("generate", "day", "--requests", "20000", "--hours", "1", "--hubs", "8",
               "--constraints", "0", "--cancel-share", "0", "--seed", str(args.seed),
               "-o", str(pool), "--map-out", str(the_map))  # fmt: skip
        hubs = sorted({tuple(json.loads(line)["uav"]["hub"]) for line in
                       pool.read_text().splitlines() if '"request"' in line})  # fmt: skip
        (work / "hubs.json").write_text(json.dumps([list(h) for h in hubs]))
        tokens = {secrets.token_hex(16): {"name": f"uss-{k}", "role": "operator"}
                  for k in range(args.operators)}  # fmt: skip
        authority = secrets.token_hex(16)
        tokens[authority] = {"name": "authority", "role": "authority"}
        (work / "tokens.json").write_text(json.dumps(tokens))
        operators = [t for t, e in tokens.items() if e["role"] == "operator"]
        (work / "operators.json").write_text(json.dumps(operators))
        port = _free_port()
        url = f"http://127.0.0.1:{port}"
        log = open(work / "server.log", "wb")  # noqa: SIM115 - closed below
        server = subprocess.Popen(
            [sys.executable, "-m", "dtapp.cli", "serve", str(the_map), "--db",
             str(work / "db.sqlite"), "--tokens", str(work / "tokens.json"), "--port",
             str(port), "--batch-window", str(args.batch_window), "--quiet",
             *(["--max-expansions", str(args.max_expansions)] if args.max_expansions else []),
             *(["--hubs", str(work / "hubs.json")] if args.hubs else [])],
            stdout=log, stderr=log,
        )  # fmt: skip
        try:
            launched = time.monotonic()
            _wait(url, server)
            startup = time.monotonic() - launched
            load_before = os.getloadavg()
            env = {**os.environ, "DTAPP_POOL": str(pool),
                   "DTAPP_TOKENS": str(work / "operators.json"),
                   "DTAPP_USER_RATE": str(args.rate / args.users)}  # fmt: skip
            subprocess.run(
                ["locust", "-f", str(ROOT / "locustfile_serve.py"), "--headless",
                 "-u", str(args.users), "-r", str(args.users), "-t", f"{args.seconds}s",
                 "--host", url, "--csv", str(work / "locust"), "--only-summary",
                 "--stop-timeout", "30"],
                env=env, check=False, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
            stats = _stats(work / "locust_stats.csv")
            failures = work / "locust_failures.csv"
            if failures.exists():
                (out / "failures.csv").write_text(failures.read_text())
            with httpx.Client(
                base_url=url, headers={"Authorization": f"Bearer {authority}"}, timeout=600
            ) as http:
                airspace = http.get("/v1/airspace").json()
        finally:
            server.terminate()
            server.wait(timeout=60)
            log.close()
        (work / "a.scenario.json").write_text(json.dumps(airspace["scenario"]))
        (work / "a.solution.json").write_text(json.dumps(airspace["solution"]))
        valid = dtapp_ok("validate", str(work / "a.scenario.json"), str(work / "a.solution.json"))
        if args.keep:
            keep = Path(args.keep)
            keep.mkdir(parents=True, exist_ok=True)
            # through SQLite, so that the copy holds what the write-ahead log still has
            (keep / "db.sqlite").unlink(missing_ok=True)
            with (
                closing(sqlite3.connect(work / "db.sqlite")) as db,
                closing(sqlite3.connect(keep / "db.sqlite")) as copy,
            ):
                db.backup(copy)
            for name in ("map.json", "pool.jsonl", "hubs.json", "server.log"):
                shutil.copy2(work / name, keep / name)
    solution = airspace["solution"]
    record: dict[str, Any] = {
        "date": dt.date.today().isoformat(),
        "machine": machine_name(),
        "commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=False
        ).stdout.strip(),
        "load_before": load_before,
        "startup_s": startup,
        "cap": args.max_expansions or MAX_EXPANSIONS,
        "load_after": os.getloadavg(),
        "settings": vars(args),
        "goals": GOALS,
        "decisions": stats["count"] - stats["failures"],
        "failures": stats["failures"],
        "decisions_per_s": (stats["count"] - stats["failures"]) / args.seconds,
        "latency_s": {"p50": stats["p50"], "p95": stats["p95"], "max": stats["max"]},
        "accepted": len(solution["paths"]),
        "rejected": len(solution.get("rejected", [])),
        "valid": valid,
    }
    (out / "serve.json").write_text(json.dumps(record, indent=2) + "\n")
    (out / "README.md").write_text(_table(record))
    print(_table(record))
    return 0


def _stats(path: Path) -> dict[str, float]:
    with open(path, encoding="utf-8") as handle:
        rows = [r for r in csv.DictReader(handle) if r["Name"] == "PUT /v1/operations/{id}"]
    if not rows:
        return {"count": 0, "failures": 0, "p50": 0.0, "p95": 0.0, "max": 0.0}
    row = rows[0]
    return {
        "count": int(row["Request Count"]),
        "failures": int(row["Failure Count"]),
        "p50": float(row["50%"]) / 1000.0,
        "p95": float(row["95%"]) / 1000.0,
        "max": float(row["Max Response Time"]) / 1000.0,
    }


def _table(r: dict[str, Any]) -> str:
    lat = r["latency_s"]
    # runs recorded before "cap" was stored ran the service's default of the time, 30,000
    cap = r.get("cap") or r["settings"]["max_expansions"] or 30000
    return (
        "# dtapp serve under load\n\n"
        f"- Date: {r['date']}; machine: {r['machine']}; commit {r['commit']}; load average "
        f"before {tuple(round(x, 2) for x in r['load_before'])}, after "
        f"{tuple(round(x, 2) for x in r['load_after'])}\n"
        f"- {r['settings']['users']} locust users with {r['settings']['operators']} operator "
        f"tokens, {_load(r['settings'])}, {r['settings']['seconds']} s, batch window "
        f"{r['settings']['batch_window']} s, leg-search cap "
        f"{cap}, wall clock, "
        f"the city map with 8 hubs{' known in advance' if r['settings'].get('hubs') else ''}"
        f"; the service was ready {r['startup_s']:.1f} s after it was launched\n\n"
        "| decisions | decisions/s (goal >= 20) | p50 / p95 / max latency (s) (goal p95 <= 1) "
        "| failed calls | accepted | rejected | airspace valid |\n"
        "|---|---|---|---|---|---|---|\n"
        f"| {r['decisions']} | {r['decisions_per_s']:.1f} | {lat['p50']:.2f} / {lat['p95']:.2f}"
        f" / {lat['max']:.2f} | {r['failures']} | {r['accepted']} | {r['rejected']} | "
        f"{r['valid']} |\n"
    )


def _load(settings: dict[str, Any]) -> str:
    if settings.get("rate"):
        return f"offering {settings['rate']:g} calls/s together (each on a Poisson schedule)"
    return "no pause between calls"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait(url: str, server: subprocess.Popen[bytes]) -> None:
    give_up = time.monotonic() + 300
    while time.monotonic() < give_up:
        if server.poll() is not None:
            raise SystemExit("dtapp serve exited before it was ready")
        try:
            if httpx.get(url + "/healthz", timeout=2).status_code == 200:
                return
        except httpx.TransportError:
            pass
        time.sleep(0.2)
    raise SystemExit("dtapp serve did not start")


if __name__ == "__main__":
    sys.exit(main())
