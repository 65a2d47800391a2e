"""Benchmark of the compiled SFIPP-ST leg search (kernels/sfipp.py) against the reference.

Without traffic. Legs: the outbound leg of each UAV exactly as
:func:`dtapp.solve.roundtrip.plan_roundtrip` asks for it at the first take-off candidate
(``t_init``; on the ground at the hub, deadline and endurance limits as the roundtrip sets
them), captured by a planner that records the request and stops the roundtrip; no soft
obstacles.

- ``mcs``: ``dtapp generate mcs --agents 100 --seed 1`` (100 x 100 x 10, 5% obstacles),
  every UAV's outbound leg;
- ``city``: ``dtapp generate city --agents 200 --nfz 4 --seed 1`` (400 x 400 x 25, four
  NFZs), the street-to-roof legs (hub on the ground, delivery on a rooftop).

Each leg is searched under four settings: pruning ``directional`` (Alg. 2, deferred) or
``none``, heuristic ``octile`` or ``euclidean`` (the paper's straight line). "Warm" is the
best of ``--repeat`` searches of the same leg in a process that has searched before (kernels
compiled, scratch allocated); the median, p95 and max are over legs. The reference
(:mod:`dtapp.search.sfipp_reference`, pure Python) runs on the first ``--ref-legs`` legs whose
kernel search expands at most ``--ref-max-expansions`` nodes, once, and must return the same
cells, times and counters. Cold numbers come from fresh processes (``--cold-child``): with an
empty kernel cache ("compile") and again with the cache warm ("warm start"); the scenario and
its SFI table are built before the clock starts, Taichi's start-up (``ti.init``, before
anything else) is reported apart.

With traffic (``traffic``, the headline case): on ``mcs``, the 100 UAVs' whole roundtrips
planned one after another in ``t_init`` order with the kernel, each against the paths of
those before it (soft obstacles in a :class:`~dtapp.kernels.traffic.TrafficIndex`, each
path inserted in place once planned), pruning ``directional``, octile heuristic, the default
``max_traffic_wait`` (120 s). "Warm": the sequence is planned once first (kernels compiled
or loaded), then ``--repeat`` times more; per UAV the best of those, median/p95/max over the
UAVs. The same roundtrips planned alone (empty index) give the no-traffic comparison. The
reference checks the roundtrips of the last ``--ref-legs`` UAVs whose roundtrip expands at
most ``--ref-max-expansions`` nodes (reference planner, numpy store with the same paths):
same cells, times, conflicts and counters.

    python benchmarks/bench_sfipp.py [--repeat 2] [--ref-legs 6] [--json PATH]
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
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from dtapp.benchmarks.harness import cpu_model
from dtapp.kernels.conflicts import Segments
from dtapp.kernels.occupancy import SoftObstacles
from dtapp.kernels.runtime import taichi
from dtapp.kernels.traffic import TrafficIndex
from dtapp.model import Scenario
from dtapp.plugin_manager import default_parts
from dtapp.plugins.pruning import directional, no_pruning
from dtapp.search.legs import LegRequest, LegResult, SearchOptions, SearchSpace
from dtapp.search.planner import search_space
from dtapp.search.sfipp import compiled_search, plan_leg_kernel
from dtapp.search.sfipp_reference import plan_leg_reference
from dtapp.segments import path_segments
from dtapp.solve.roundtrip import RoundtripResult, plan_roundtrip

MAPS: dict[str, tuple[str, dict[str, int]]] = {
    "mcs": ("mcs", {"agents": 100, "seed": 1}),
    "city": ("city", {"agents": 200, "nfz": 4, "seed": 1}),
}
SETTINGS = [
    ("directional", "octile"),
    ("none", "octile"),
    ("directional", "euclidean"),
    ("none", "euclidean"),
]
RULES = {"directional": directional, "none": no_pruning}


class _Captured(Exception):
    """Raised by the capturing planner to stop a roundtrip after its first leg request."""


def _capture(space: SearchSpace, request: LegRequest, *_: Any) -> LegResult:
    raise _Captured(request)


def scenario(name: str) -> Scenario:
    kind, fields = MAPS[name]
    generator = default_parts()["generator"].create(kind)
    result: Scenario = generator.generate(generator.config_type(**fields))
    return result


def outbound_legs(s: Scenario, space: SearchSpace, name: str) -> list[LegRequest]:
    """The first leg request of each UAV's roundtrip (street-to-roof ones only on ``city``)."""
    legs = []
    options = SearchOptions(no_pruning())
    for row in range(len(s.fleet)):
        if name == "city" and not (s.fleet.hub[row][2] == 0 and s.fleet.delivery[row][2] > 0):
            continue
        try:
            plan_roundtrip(s, space, row, options, _capture)
        except _Captured as captured:
            legs.append(captured.args[0])
    return legs


def percentile(values: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(values), q))


def same(a: LegResult, b: LegResult) -> bool:
    return (
        a.status == b.status
        and a.conflicts == b.conflicts
        and (a.expanded, a.generated) == (b.expanded, b.generated)
        and np.array_equal(a.cells, b.cells)
        and np.array_equal(a.times, b.times)
    )


def bench_setting(
    space: SearchSpace,
    legs: list[LegRequest],
    options: SearchOptions,
    repeat: int,
    ref_legs: int,
    ref_max_expansions: int,
) -> dict[str, Any]:
    times, expanded, costs, statuses = [], [], [], []
    results = []
    for request in legs:
        best = float("inf")
        for _ in range(repeat):
            t = time.perf_counter()
            result = plan_leg_kernel(space, request, options)
            best = min(best, time.perf_counter() - t)
        times.append(best)
        expanded.append(result.expanded)
        statuses.append(result.status)
        if result.found:
            costs.append(float(result.times[-1] - result.times[0]))
        results.append(result)
    ref_times, kernel_times, agree = [], [], True
    for request, result, kernel_time in zip(legs, results, times, strict=True):
        if len(ref_times) >= ref_legs:
            break
        if result.expanded > ref_max_expansions:
            continue
        t = time.perf_counter()
        reference = plan_leg_reference(space, request, options)
        ref_times.append(time.perf_counter() - t)
        kernel_times.append(kernel_time)
        agree &= same(result, reference)
    return {
        "legs": len(legs),
        "found": statuses.count("found"),
        "median_ms": statistics.median(times) * 1e3,
        "p95_ms": percentile(times, 95) * 1e3,
        "min_ms": min(times) * 1e3,
        "max_ms": max(times) * 1e3,
        "expanded_median": statistics.median(expanded),
        "expanded_p95": percentile([float(e) for e in expanded], 95),
        "expanded_max": max(expanded),
        "expanded_total": sum(expanded),
        "us_per_expansion": sum(times) / max(1, sum(expanded)) * 1e6,
        "cost_mean_s": statistics.fmean(costs) if costs else float("nan"),
        "cost_total_s": sum(costs),
        "reference": {
            "legs": len(ref_times),
            "median_ms": statistics.median(ref_times) * 1e3 if ref_times else float("nan"),
            "kernel_median_ms_same_legs": (
                statistics.median(kernel_times) * 1e3 if kernel_times else float("nan")
            ),
            "speedup_median": (
                statistics.median(r / k for r, k in zip(ref_times, kernel_times, strict=True))
                if ref_times
                else float("nan")
            ),
            "identical": agree,
        },
    }


def bench_map(name: str, repeat: int, ref_legs: int, ref_max_expansions: int) -> dict[str, Any]:
    s = scenario(name)
    t = time.perf_counter()
    space = search_space(s)
    sfi_s = time.perf_counter() - t
    legs = outbound_legs(s, space, name)
    t = time.perf_counter()
    compiled_search(space)
    setup_s = time.perf_counter() - t
    plan_leg_kernel(space, legs[0], SearchOptions(directional()))  # compile or load, allocate
    out: dict[str, Any] = {
        "shape": list(s.grid.shape),
        "obstacle_fraction": float(s.obstacle_mask.mean()),
        "nfz": len(s.no_fly_zones),
        "intervals": len(space.intervals),
        "legs": len(legs),
        "sfi_table_s": sfi_s,
        "compiled_search_setup_s": setup_s,
        "settings": {},
    }
    for rule, heuristic in SETTINGS:
        options = SearchOptions(RULES[rule](), heuristic)  # type: ignore[arg-type]
        r = bench_setting(space, legs, options, repeat, ref_legs, ref_max_expansions)
        out["settings"][f"{rule}/{heuristic}"] = r
        ref = r["reference"]
        print(
            f"{name} {rule:>11}/{heuristic:<9} {r['found']}/{r['legs']} found;"
            f" median {r['median_ms']:.2f} ms, p95 {r['p95_ms']:.1f}, max {r['max_ms']:.1f};"
            f" expanded median {r['expanded_median']:.0f}, p95 {r['expanded_p95']:.0f};"
            f" {r['us_per_expansion']:.2f} us/exp; mean cost {r['cost_mean_s']:.3f} s;"
            f" reference {ref['median_ms']:.0f} ms on {ref['legs']} legs"
            f" (x{ref['speedup_median']:.0f}, identical: {ref['identical']})",
            flush=True,
        )
    out["capacity"] = compiled_search(space).capacity
    return out


def plan_sequence(
    s: Scenario, space: SearchSpace, options: SearchOptions, alone: bool = False
) -> tuple[list[float], list[float], list[RoundtripResult], TrafficIndex]:
    """Every UAV's roundtrip in ``t_init`` order against the paths before it (``alone``:
    against none); seconds per roundtrip and per index insertion, the results, the index."""
    index = TrafficIndex(s.fleet.radius, s.safety_buffer)
    times, inserts, results = [], [], []
    for row in np.argsort(s.fleet.t_init, kind="stable").tolist():
        t = time.perf_counter()
        result = plan_roundtrip(s, space, row, options, plan_leg_kernel, index)  # type: ignore[arg-type]
        times.append(time.perf_counter() - t)
        results.append(result)
        if result.path is None or alone:
            continue
        segments = path_segments(result.path, row, s.grid.voxel_size)
        t = time.perf_counter()
        index.insert(row, segments)
        inserts.append(time.perf_counter() - t)
    return times, inserts, results, index


def spread(values: list[float]) -> dict[str, float]:
    return {
        "median_ms": statistics.median(values) * 1e3,
        "p95_ms": percentile(values, 95) * 1e3,
        "min_ms": min(values) * 1e3,
        "max_ms": max(values) * 1e3,
        "total_ms": sum(values) * 1e3,
    }


def bench_traffic(repeat: int, ref_legs: int, ref_max_expansions: int) -> dict[str, Any]:
    s = scenario("mcs")
    space = search_space(s)
    options = SearchOptions(directional())
    t = time.perf_counter()
    plan_sequence(s, space, options)  # compile or load the kernels, allocate
    first_s = time.perf_counter() - t
    runs = [plan_sequence(s, space, options) for _ in range(max(1, repeat))]
    best = np.min(np.array([r[0] for r in runs]), axis=0).tolist()
    inserts = np.min(np.array([r[1] for r in runs]), axis=0).tolist()
    results, index = runs[0][2], runs[0][3]
    for other in runs[1:]:  # deterministic: every run plans the same paths
        assert all(
            (a.path is None) == (b.path is None)
            and (a.path is None or np.array_equal(a.path.times, b.path.times))  # type: ignore[union-attr]
            for a, b in zip(results, other[2], strict=True)
        )
    alone = [plan_sequence(s, space, options, alone=True) for _ in range(max(1, repeat))]
    alone_best = np.min(np.array([r[0] for r in alone]), axis=0).tolist()
    conflicts = [r.conflicts for r in results]
    expanded = [float(r.expanded) for r in results]
    order = np.argsort(s.fleet.t_init, kind="stable").tolist()
    delayed = sum(
        int(r.path is not None and float(r.path.times[0]) > float(s.fleet.t_init[row]))
        for row, r in zip(order, results, strict=True)
    )
    reference = traffic_reference(s, space, options, index, results, ref_legs, ref_max_expansions)
    out = {
        "uavs": len(results),
        "planned": sum(r.path is not None for r in results),
        "segments": index.n_seg - index.n_dead,
        "roundtrip": spread(best),
        "roundtrip_alone": spread(alone_best),
        "insert": spread(inserts),
        "first_sequence_s": first_s,
        "expanded_median": statistics.median(expanded),
        "expanded_p95": percentile(expanded, 95),
        "expanded_total": sum(expanded),
        "expanded_alone_total": sum(float(r.expanded) for r in alone[0][2]),
        "conflicts_total": sum(conflicts),
        "uavs_with_conflicts": sum(c > 0 for c in conflicts),
        "ground_delayed_takeoffs": delayed,
        "reference": reference,
    }
    r, a = out["roundtrip"], out["roundtrip_alone"]
    print(
        f"traffic mcs: {out['planned']}/{out['uavs']} roundtrips in t_init order against the"
        f" paths before them: median {r['median_ms']:.2f} ms, p95 {r['p95_ms']:.1f}, max"
        f" {r['max_ms']:.0f} (alone: median {a['median_ms']:.2f} ms); expanded median"
        f" {out['expanded_median']:.0f}; conflicts {out['conflicts_total']} on"
        f" {out['uavs_with_conflicts']} UAVs; {delayed} take-offs delayed; insert median"
        f" {out['insert']['median_ms'] * 1e3:.0f} us; reference: {reference['legs']} legs,"
        f" identical: {reference['identical']}",
        flush=True,
    )
    return out


def traffic_reference(
    s: Scenario,
    space: SearchSpace,
    options: SearchOptions,
    index: TrafficIndex,
    results: list[RoundtripResult],
    ref_legs: int,
    ref_max_expansions: int,
) -> dict[str, Any]:
    """Re-plan the roundtrips of the last ``ref_legs`` UAVs (in ``t_init`` order) that expand
    at most ``ref_max_expansions`` nodes, kernel and reference leg by leg, against the same
    paths before them."""
    order = np.argsort(s.fleet.t_init, kind="stable").tolist()
    position = {row: i for i, row in enumerate(order)}
    chosen = [
        row
        for row, r in zip(order, results, strict=True)
        if r.path is not None and r.expanded <= ref_max_expansions
    ][-ref_legs:]
    legs, agree, ref_times, kernel_times = 0, True, [], []
    for row in chosen:
        before = [r for r in order[: position[row]] if r in index.rows()]
        soft = SoftObstacles(radius=s.fleet.radius, safety_buffer=s.safety_buffer)
        mine = TrafficIndex(s.fleet.radius, s.safety_buffer)
        for other in before:
            segments: Segments = index._segments_of(other)
            soft.insert(other, segments)
            mine.insert(other, segments)

        def both(
            space: SearchSpace,
            request: LegRequest,
            options: SearchOptions,
            _: Any,
            row: int,
            soft: SoftObstacles = soft,
            mine: TrafficIndex = mine,
        ) -> LegResult:
            nonlocal legs, agree
            t = time.perf_counter()
            kernel = plan_leg_kernel(space, request, options, mine, row)
            kernel_times.append(time.perf_counter() - t)
            t = time.perf_counter()
            reference = plan_leg_reference(space, request, options, soft, row)
            ref_times.append(time.perf_counter() - t)
            legs += 1
            agree &= same(kernel, reference)
            return kernel

        plan_roundtrip(s, space, row, options, both)
    return {
        "uavs": len(chosen),
        "legs": legs,
        "median_ms": statistics.median(ref_times) * 1e3 if ref_times else float("nan"),
        "kernel_median_ms_same_legs": (
            statistics.median(kernel_times) * 1e3 if kernel_times else float("nan")
        ),
        "speedup_median": (
            statistics.median(r / k for r, k in zip(ref_times, kernel_times, strict=True))
            if ref_times
            else float("nan")
        ),
        "identical": agree,
    }


def cold_child() -> None:
    """One fresh process: Taichi start-up, then the first leg (compile or cache load)."""
    t = time.perf_counter()
    taichi()
    start_s = time.perf_counter() - t
    s = scenario("mcs")
    space = search_space(s)  # builds the SFI table (its kernels load or compile too)
    legs = outbound_legs(s, space, "mcs")
    t = time.perf_counter()
    plan_leg_kernel(space, legs[0], SearchOptions(directional()))
    first_s = time.perf_counter() - t
    t = time.perf_counter()
    plan_leg_kernel(space, legs[0], SearchOptions(directional()))
    second_s = time.perf_counter() - t
    # the first leg with traffic: another UAV's path in an index (its kernel compiles or loads)
    index = TrafficIndex(s.fleet.radius, s.safety_buffer)
    other = plan_roundtrip(s, space, 1, SearchOptions(directional()), plan_leg_kernel).path
    assert other is not None
    index.insert(1, path_segments(other, 1, s.grid.voxel_size))
    t = time.perf_counter()
    plan_leg_kernel(space, legs[0], SearchOptions(directional()), index, 0)
    traffic_s = time.perf_counter() - t
    t = time.perf_counter()
    plan_leg_kernel(space, legs[0], SearchOptions(directional()), index, 0)
    traffic_warm_s = time.perf_counter() - t
    print(
        json.dumps(
            {
                "taichi_start_s": start_s,
                "first_leg_s": first_s,
                "warm_leg_s": second_s,
                "first_traffic_leg_s": traffic_s,
                "warm_traffic_leg_s": traffic_warm_s,
            }
        )
    )


def run_cold(cache: str) -> dict[str, Any]:
    env = dict(os.environ, DTAPP_KERNEL_CACHE=cache)
    out = subprocess.run(
        [sys.executable, __file__, "--cold-child"],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    ).stdout
    result: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2, help="searches per leg (best kept)")
    parser.add_argument("--ref-legs", type=int, default=6, help="legs the reference runs")
    parser.add_argument("--ref-max-expansions", type=int, default=20_000)
    parser.add_argument("--cold-repeat", type=int, default=2)
    parser.add_argument(
        "--traffic-ref-expansions",
        type=int,
        default=1_000,
        help="largest roundtrip (expansions) the reference re-plans in the traffic case",
    )
    parser.add_argument("--map", choices=[*MAPS, "traffic", "all"], default="all")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument("--cold-child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.cold_child:
        cold_child()
        return
    report: dict[str, Any] = {
        "date": dt.date.today().isoformat(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "taichi": metadata.version("taichi"),
    }
    with tempfile.TemporaryDirectory() as cache:
        compile_runs = [run_cold(cache)]
        warm_runs = [run_cold(cache) for _ in range(args.cold_repeat)]
    report["cold"] = {"compile": compile_runs[0], "warm_start": warm_runs}
    c = compile_runs[0]
    firsts = ", ".join(f"{w['first_leg_s']:.2f}" for w in warm_runs)
    starts = ", ".join(f"{w['taichi_start_s']:.2f}" for w in warm_runs)
    traffic_firsts = ", ".join(f"{w['first_traffic_leg_s']:.2f}" for w in warm_runs)
    print(
        f"cold: empty kernel cache: first leg {c['first_leg_s']:.2f} s, first traffic leg"
        f" {c['first_traffic_leg_s']:.2f} s (Taichi start-up {c['taichi_start_s']:.2f} s,"
        f" apart); cache warm: first leg {firsts} s, first traffic leg {traffic_firsts} s"
        f" (start-up {starts} s)",
        flush=True,
    )
    if args.map in ("all", "traffic"):
        report["traffic"] = bench_traffic(args.repeat, args.ref_legs, args.traffic_ref_expansions)
    for name in MAPS if args.map == "all" else (args.map,) if args.map in MAPS else ():
        report[name] = bench_map(name, args.repeat, args.ref_legs, args.ref_max_expansions)
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
