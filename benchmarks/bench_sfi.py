"""Benchmark of the safe flight interval table (kernels/sfi.py): build time, warm and cold.

Two grids:

- ``city``: the 400 x 400 x 25 city map of ``dtapp generate city --agents 500 --nfz 4
  --seed 1`` (4M voxels, about 21% in buildings, four temporal NFZs), through the generator
  plugin;
- ``movingai``: a 70M-voxel grid (700 x 1000 x 100) with no NFZ, as a MovingAI 3D map would
  be: random building columns, about 20% of the voxels.

"Warm" is a build in a process that has built before (median of ``--repeat``); "cold" is the
first build in a fresh process, kernels loaded from Taichi's offline cache (Taichi's start-up
included, and also reported alone); "compile" is the same with an empty kernel cache. The
scenario and mask are made before the clock starts. Each cold run also reports the process's
peak-RSS growth.

    python benchmarks/bench_sfi.py [--repeat 7] [--cold-repeat 3] [--json PATH]
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.benchmarks.harness import cpu_model
from dtapp.kernels.sfi import NfzSpec, build_safe_intervals

MOVINGAI_SHAPE = (700, 1000, 100)
CASES = ("city", "movingai")


def city_case() -> tuple[tuple[int, int, int], NDArray[np.bool_], list[NfzSpec]]:
    from dtapp.plugin_manager import default_parts

    generator = default_parts()["generator"].create("city")
    scenario = generator.generate(generator.config_type(agents=500, nfz=4, seed=1))
    nfz: list[NfzSpec] = [
        (z.region.boxes, z.region.voxels, z.t_start, z.t_end) for z in scenario.no_fly_zones
    ]
    return scenario.grid.shape, scenario.obstacle_mask, nfz


def movingai_case() -> tuple[tuple[int, int, int], NDArray[np.bool_], list[NfzSpec]]:
    rng = np.random.default_rng(0)
    nx, ny, nz = MOVINGAI_SHAPE
    heights = np.where(rng.random((nx, ny)) < 0.3, rng.integers(20, 100, (nx, ny)), 0)
    mask = np.arange(nz, dtype=np.int16)[None, None, :] < heights[:, :, None].astype(np.int16)
    return MOVINGAI_SHAPE, mask, []


def make_case(name: str) -> tuple[tuple[int, int, int], NDArray[np.bool_], list[NfzSpec]]:
    return city_case() if name == "city" else movingai_case()


def rss_mib() -> float:
    """Peak resident memory of this process so far, MiB (``VmHWM``: ``ru_maxrss`` would
    include the parent's peak, as it survives ``execve``)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def cold_child(name: str) -> None:
    """One first build in this fresh process; prints a JSON line."""
    from dtapp.kernels.runtime import taichi

    shape, mask, nfz = make_case(name)
    before = rss_mib()
    t = time.perf_counter()
    taichi()  # would happen inside the build; timed apart
    start_up = time.perf_counter() - t
    table = build_safe_intervals(shape, mask, nfz)
    elapsed = time.perf_counter() - t
    print(
        json.dumps(
            {
                "seconds": elapsed,
                "taichi_start_s": start_up,
                "peak_rss_growth_mib": rss_mib() - before,
                "intervals": len(table),
                "table_mib": table.nbytes / 2**20,
            }
        )
    )


def run_cold(name: str, cache: str | None) -> dict[str, Any]:
    env = dict(os.environ)
    if cache is not None:
        env["DTAPP_KERNEL_CACHE"] = cache
    out = subprocess.run(
        [sys.executable, __file__, "--cold-child", name],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    ).stdout
    result: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return result


def summary(runs: list[float]) -> dict[str, Any]:
    return {
        "median_s": statistics.median(runs),
        "min_s": min(runs),
        "max_s": max(runs),
        "runs_s": runs,
    }


def bench(name: str, repeat: int, cold_repeat: int) -> dict[str, Any]:
    shape, mask, nfz = make_case(name)
    table = build_safe_intervals(shape, mask, nfz)  # warm-up (compiles or loads kernels)
    warm = []
    for _ in range(repeat):
        t = time.perf_counter()
        again = build_safe_intervals(shape, mask, nfz)
        warm.append(time.perf_counter() - t)
        assert np.array_equal(again.offsets, table.offsets)
        del again
    cold = [run_cold(name, None) for _ in range(cold_repeat)]
    with tempfile.TemporaryDirectory() as empty:
        compile_run = run_cold(name, empty)
    counts = table.counts()
    return {
        "shape": list(shape),
        "voxels": int(mask.size),
        "obstacle_fraction": float(mask.mean()),
        "nfz": len(nfz),
        "nfz_voxels": int(
            sum((np.prod(b[:, 3:] - b[:, :3], axis=1).sum() + len(v)) for b, v, _, _ in nfz)
        ),
        "intervals": len(table),
        "voxels_with_2plus_intervals": int((counts >= 2).sum()),
        "table_mib": table.nbytes / 2**20,
        "warm": summary(warm),
        "cold": summary([c["seconds"] for c in cold]),
        "cold_taichi_start_median_s": statistics.median(c["taichi_start_s"] for c in cold),
        "cold_peak_rss_growth_mib": statistics.median(c["peak_rss_growth_mib"] for c in cold),
        "compile_s": compile_run["seconds"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--cold-repeat", type=int, default=3)
    parser.add_argument("--case", choices=[*CASES, "all"], default="all")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    parser.add_argument("--cold-child", choices=CASES, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.cold_child is not None:
        cold_child(args.cold_child)
        return

    report: dict[str, Any] = {
        "date": dt.date.today().isoformat(),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    for name in CASES if args.case == "all" else (args.case,):
        r = bench(name, args.repeat, args.cold_repeat)
        report[name] = r
        w, c = r["warm"], r["cold"]
        print(
            f"{name}: {r['shape']} = {r['voxels']:,} voxels,"
            f" {r['obstacle_fraction']:.1%} obstacles, {r['nfz']} NFZs"
            f" ({r['nfz_voxels']:,} voxels) -> {r['intervals']:,} intervals,"
            f" {r['table_mib']:.0f} MiB\n"
            f"  warm: median {w['median_s'] * 1e3:.1f} ms [min {w['min_s'] * 1e3:.1f},"
            f" max {w['max_s'] * 1e3:.1f}] over {args.repeat}\n"
            f"  cold: median {c['median_s']:.2f} s [min {c['min_s']:.2f}, max {c['max_s']:.2f}]"
            f" over {args.cold_repeat} (Taichi start-up {r['cold_taichi_start_median_s']:.2f} s),"
            f" peak RSS +{r['cold_peak_rss_growth_mib']:.0f} MiB;"
            f" empty kernel cache: {r['compile_s']:.2f} s"
        )
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
