"""Neighbour pruning rules (the paper's Sec. 4.2, Algorithm 2): leg optimality and MCS speed.

**Legs** (``--maps``): the MovingAI 3D Warframe maps (``../shared/data/movingai3d``, read by
:func:`dtapp.imports.movingai3d.import_movingai3d`: 26 neighbours, no corner cutting). Each
query of a map's ``.3dscen`` file (all 10,000 by default; ``--stride K``: every K-th, a
deterministic sample) is planned as one leg with the compiled SFIPP-ST search at a cruise
speed of 1 voxel/s under every rule, the rules in a rotating order per query, and its
cost (the flight time, i.e. the path length in voxels) is compared with the file's optimum:
*optimal* within 1e-6 of it, *within 1%*, the worst ratio; and the search's own time.

**City** (``--city``, off by default): the outbound leg of every UAV of ``dtapp generate
city --agents 200 --nfz 4 --seed 1`` as the roundtrip planner first asks for it (on the
ground at the hub, deadline and endurance as set; no traffic: ``benchmarks/bench_sfipp.py``'s
legs, all of them rather than only the street-to-roof ones), under every rule, the best of two
searches each, with the octile heuristic alone and with the hub landmarks ``dtapp plan`` uses
on a city (``--landmarks auto``); the cost is compared with ``none``'s (the optimum without
traffic).

**MCS** (``--agents``, ``--seeds``): ``dtapp generate mcs --agents N --seed S`` planned by
``dtapp.plan`` with ``PlanConfig(pruning=rule)`` (the other fields default), ``--repeat``
times per rule, the rules interleaved in a rotating order (the machine may be shared:
compare medians); every plan checked by ``dtapp.validate``. Per instance the runtime is
the median of its repeats (``stats.runtime_s``: kernels compiled before the clock), the
speed-up of a rule is ``none``'s runtime over its own; the same for the process's CPU time
in ``dtapp.plan`` (less disturbed by other jobs on a shared machine); flowtime is the
validator's.

    python benchmarks/bench_pruning.py [--stride 1] [--agents 50 100] [--seeds 10]
        [--repeat 3] [--rules directional directional-defer directional-paper none]
        [--json PATH] [--no-legs] [--no-mcs] [--city]
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import statistics
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from dtapp import PlanConfig, plan, validate
from dtapp.benchmarks.harness import machine
from dtapp.imports.movingai3d import import_movingai3d
from dtapp.plugin_manager import default_parts
from dtapp.search.landmarks import LandmarkTable, hub_landmarks
from dtapp.search.legs import LegRequest, SearchOptions, SearchSpace
from dtapp.search.planner import search_space
from dtapp.search.sfipp import plan_leg_kernel

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "movingai3d"
RULES = ["directional", "directional-defer", "directional-paper", "none"]
OPTIMAL_ABS = 1e-6
"""A leg is optimal when its cost is within this many seconds of the file's."""

Query = tuple[tuple[int, int, int], tuple[int, int, int], float]


def queries(name: str) -> list[Query]:
    """The map's scenario file: start, goal and optimal cost of each query, in file order."""
    out: list[Query] = []
    for line in (DATA / f"{name}.3dmap.3dscen").read_text().split("\n")[2:]:
        v = line.split()
        if len(v) >= 7:
            a = (int(v[0]), int(v[1]), int(v[2]))
            b = (int(v[3]), int(v[4]), int(v[5]))
            out.append((a, b, float(v[6])))
    return out


def rotated(rules: list[str], k: int) -> list[str]:
    return rules[k % len(rules) :] + rules[: k % len(rules)]


def bench_legs(name: str, rules: list[str], stride: int) -> dict[str, Any]:
    space = search_space(import_movingai3d(DATA / f"{name}.3dmap"))
    parts = default_parts()["pruning"]
    options = {rule: SearchOptions(parts.create(rule)) for rule in rules}
    sample = queries(name)[::stride]
    start, goal, _ = sample[0]
    for rule in rules:  # compile or load the kernel, allocate
        plan_leg_kernel(space, LegRequest(start, goal, 0.0, 1.0, (start, goal)), options[rule])
    cost = {rule: np.full(len(sample), np.inf) for rule in rules}
    seconds = {rule: np.zeros(len(sample)) for rule in rules}
    expanded = {rule: np.zeros(len(sample), np.int64) for rule in rules}
    generated = {rule: np.zeros(len(sample), np.int64) for rule in rules}
    for i, (start, goal, _) in enumerate(sample):
        request = LegRequest(start=start, goal=goal, depart=0.0, speed=1.0, exempt=(start, goal))
        for rule in rotated(rules, i):
            t = time.perf_counter()
            result = plan_leg_kernel(space, request, options[rule])
            seconds[rule][i] = time.perf_counter() - t
            expanded[rule][i] = result.expanded
            generated[rule][i] = result.generated
            if result.found:
                cost[rule][i] = result.arrival
    optimum = np.array([q[2] for q in sample])
    out: dict[str, Any] = {"queries": len(sample), "stride": stride, "rules": {}}
    for rule in rules:
        ratio = cost[rule] / optimum
        worst = int(np.argmax(ratio))
        out["rules"][rule] = {
            "found": int(np.isfinite(cost[rule]).sum()),
            "optimal": int((np.abs(cost[rule] - optimum) <= OPTIMAL_ABS).sum()),
            "within_1pct": int((cost[rule] <= 1.01 * optimum).sum()),
            "below_optimum": int((cost[rule] < optimum - OPTIMAL_ABS).sum()),
            "worst_ratio": float(ratio[worst]),
            "worst_query": list(sample[worst][:2]),
            "search_s_total": float(seconds[rule].sum()),
            "search_ms_median": float(np.median(seconds[rule]) * 1e3),
            "expanded_total": int(expanded[rule].sum()),
            "generated_total": int(generated[rule].sum()),
        }
    return out


def bench_city(rules: list[str]) -> dict[str, Any]:
    from dtapp.benchmarks.bench_sfipp import outbound_legs

    generator = default_parts()["generator"].create("city")
    s = generator.generate(generator.config_type(agents=200, nfz=4, seed=1))
    space = search_space(s)
    legs = outbound_legs(s, space, "all")
    table = hub_landmarks(space.free, s.fleet.hub, space.corner_cutting)
    return {
        "octile": city_legs(space, legs, rules, None),
        "octile + hub landmarks": city_legs(space, legs, rules, table),
    }


def city_legs(
    space: SearchSpace, legs: list[LegRequest], rules: list[str], table: LandmarkTable | None
) -> dict[str, Any]:
    parts = default_parts()["pruning"]
    plain = {rule: SearchOptions(parts.create(rule)) for rule in rules}

    def options_for(rule: str, request: LegRequest) -> SearchOptions:
        if table is None:
            return plain[rule]
        return replace(plain[rule], landmarks=table.towards(request.goal, request.start))

    for rule in rules:
        plan_leg_kernel(space, legs[0], options_for(rule, legs[0]))
    cost = {rule: np.full(len(legs), np.inf) for rule in rules}
    seconds = {rule: np.zeros(len(legs)) for rule in rules}
    for i, request in enumerate(legs):
        for rule in rotated(rules, i):
            best = math.inf
            options = options_for(rule, request)
            for _ in range(2):
                t = time.perf_counter()
                result = plan_leg_kernel(space, request, options)
                best = min(best, time.perf_counter() - t)
            seconds[rule][i] = best
            if result.found:
                cost[rule][i] = result.arrival - request.depart
    out: dict[str, Any] = {"legs": len(legs), "rules": {}}
    for rule in rules:
        entry: dict[str, Any] = {
            "found": int(np.isfinite(cost[rule]).sum()),
            "search_s_total": float(seconds[rule].sum()),
            "search_ms_median": float(np.median(seconds[rule]) * 1e3),
        }
        if "none" in rules:
            base = cost["none"]
            both = np.isfinite(base) & np.isfinite(cost[rule])
            entry["longer_than_none"] = int((cost[rule][both] > base[both] + OPTIMAL_ABS).sum())
            entry["worst_ratio"] = float(np.max(cost[rule][both] / base[both], initial=1.0))
            entry["speedup_total"] = float(seconds["none"].sum() / seconds[rule].sum())
            entry["speedup_median"] = float(np.median(seconds["none"] / seconds[rule]))
        out["rules"][rule] = entry
    return out


def bench_mcs(rules: list[str], agents: list[int], seeds: int, repeat: int) -> dict[str, Any]:
    generator = default_parts()["generator"].create("mcs")
    warm = generator.generate(generator.config_type(agents=10, seed=seeds + 1))
    for rule in rules:  # compile or load every kernel a plan uses
        plan(warm, PlanConfig(pruning=rule))
    out: dict[str, Any] = {}
    for n in agents:
        runs: dict[str, list[dict[str, Any]]] = {rule: [] for rule in rules}
        for seed in range(1, seeds + 1):
            scenario = generator.generate(generator.config_type(agents=n, seed=seed))
            times: dict[str, list[float]] = {rule: [] for rule in rules}
            cpu: dict[str, list[float]] = {rule: [] for rule in rules}
            figures: dict[str, set[tuple[Any, ...]]] = {rule: set() for rule in rules}
            for k in range(repeat):
                for rule in rotated(rules, seed + k):
                    t = time.process_time()
                    solution = plan(scenario, PlanConfig(pruning=rule))
                    cpu[rule].append(time.process_time() - t)
                    report = validate(scenario, solution)
                    times[rule].append(float(solution.stats["runtime_s"]))
                    stats = solution.stats
                    figures[rule].add(
                        (
                            solution.status,
                            report.valid,
                            report.flowtime,
                            stats["iterations"],
                            stats["expansions"],
                        )
                    )
            for rule in rules:
                # the same plan on every repeat
                ((status, valid, flowtime, iterations, expansions),) = figures[rule]
                runs[rule].append(
                    {
                        "seed": seed,
                        "solved": status == "solved" and valid,
                        "runtime_s": statistics.median(times[rule]),
                        "runtimes_s": times[rule],
                        "cpu_s": statistics.median(cpu[rule]),
                        "flowtime": flowtime,
                        "iterations": iterations,
                        "expansions": expansions,
                    }
                )
            print(
                f"mcs-{n} seed {seed}: "
                + ", ".join(f"{r} {runs[r][-1]['runtime_s']:.3f} s" for r in rules),
                flush=True,
            )
        out[str(n)] = summarise_mcs(runs)
    return out


def summarise_mcs(runs: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    base = runs.get("none")
    summary: dict[str, Any] = {}
    for rule, rows in runs.items():
        times = [r["runtime_s"] for r in rows]
        entry: dict[str, Any] = {
            "instances": len(rows),
            "solved": sum(r["solved"] for r in rows),
            "runtime_median_s": statistics.median(times),
            "runtime_min_s": min(times),
            "runtime_max_s": max(times),
            "flowtime_total": sum(r["flowtime"] for r in rows),
            "iterations_total": sum(r["iterations"] for r in rows),
            "expansions_total": sum(r["expansions"] for r in rows),
            "runs": rows,
        }
        if base is not None:
            speedup = [b["runtime_s"] / r["runtime_s"] for b, r in zip(base, rows, strict=True)]
            entry["speedup_median"] = statistics.median(speedup)
            entry["speedup_min"] = min(speedup)
            entry["speedup_max"] = max(speedup)
            cpu = [b["cpu_s"] / r["cpu_s"] for b, r in zip(base, rows, strict=True)]
            entry["cpu_speedup_median"] = statistics.median(cpu)
            entry["cpu_speedup_min"] = min(cpu)
            entry["cpu_speedup_max"] = max(cpu)
            entry["flowtime_vs_none"] = entry["flowtime_total"] / sum(b["flowtime"] for b in base)
        summary[rule] = entry
    return summary


def markdown(result: dict[str, Any]) -> str:
    lines = [f"{result['machine']}, {result['date']}", ""]
    if result.get("legs"):
        lines += [
            "| map | rule | legs | found | optimal | within 1% | worst ratio | search s |",
            "|---|---|---:|---:|---:|---:|---:|---:|",
        ]
        for name, m in result["legs"].items():
            for rule, r in m["rules"].items():
                lines.append(
                    f"| {name} | {rule} | {m['queries']} | {r['found']} | {r['optimal']} |"
                    f" {r['within_1pct']} | {r['worst_ratio']:.4f} | {r['search_s_total']:.1f} |"
                )
        lines.append("")
    for heuristic, city in result.get("city", {}).items():
        lines += [
            f"City-200 outbound legs ({city['legs']}, no traffic), {heuristic}:",
            "",
            "| rule | found | longer than none | worst ratio | search s | median ms |"
            " speed-up vs none, total / median leg |",
            "|---|---:|---:|---:|---:|---:|---|",
        ]
        for rule, r in city["rules"].items():
            lines.append(
                f"| {rule} | {r['found']} | {r.get('longer_than_none', '-')} |"
                f" {r.get('worst_ratio', math.nan):.4f} | {r['search_s_total']:.2f} |"
                f" {r['search_ms_median']:.2f} | {r.get('speedup_total', math.nan):.2f}x /"
                f" {r.get('speedup_median', math.nan):.2f}x |"
            )
        lines.append("")
    if result.get("mcs"):
        lines += [
            "| MCS | rule | solved | runtime median (min-max) s | speed-up vs none, median"
            " (min-max) | CPU-time speed-up, median (min-max) | flowtime vs none |"
            " LNS iterations | expansions |",
            "|---|---|---:|---|---|---|---:|---:|---:|",
        ]
        for n, m in result["mcs"].items():
            for rule, r in m.items():
                speed = cpu = flow = "-"
                if "speedup_median" in r:
                    speed = (
                        f"{r['speedup_median']:.2f}x"
                        f" ({r['speedup_min']:.2f}-{r['speedup_max']:.2f})"
                    )
                    cpu = (
                        f"{r['cpu_speedup_median']:.2f}x"
                        f" ({r['cpu_speedup_min']:.2f}-{r['cpu_speedup_max']:.2f})"
                    )
                    flow = f"{100 * (r['flowtime_vs_none'] - 1):+.2f}%"
                lines.append(
                    f"| {n} | {rule} | {r['solved']}/{r['instances']} |"
                    f" {r['runtime_median_s']:.3f} ({r['runtime_min_s']:.3f}-"
                    f"{r['runtime_max_s']:.3f}) | {speed} | {cpu} | {flow} |"
                    f" {r['iterations_total']} | {r['expansions_total']:,} |"
                )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--maps", nargs="+", default=["Simple", "Complex"])
    parser.add_argument("--stride", type=int, default=1, help="every K-th query (1: all)")
    parser.add_argument("--agents", type=int, nargs="+", default=[50, 100])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--rules", nargs="+", default=RULES)
    parser.add_argument("--no-legs", action="store_true")
    parser.add_argument("--no-mcs", action="store_true")
    parser.add_argument("--city", action="store_true", help="also the city-200 outbound legs")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    result: dict[str, Any] = {
        "machine": machine(),
        "date": dt.date.today().isoformat(),
        "rules": args.rules,
    }
    if not args.no_legs:
        result["legs"] = {}
        for name in args.maps:
            t = time.perf_counter()
            result["legs"][name] = bench_legs(name, args.rules, args.stride)
            print(f"{name}: {time.perf_counter() - t:.0f} s", flush=True)
    if args.city:
        result["city"] = bench_city(args.rules)
    if not args.no_mcs:
        result["mcs"] = bench_mcs(args.rules, args.agents, args.seeds, args.repeat)
    print(markdown(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
