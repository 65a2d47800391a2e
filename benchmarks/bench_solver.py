"""DTAPP-IICR on the paper's MCS settings (Sec. 5, Experiment 1): success, runtime, flowtime.

``python benchmarks/bench_solver.py [--agents 10 50 100] [--seeds 5] [--nfz 0] [--time-limit 300]
[--solver dtapp-iicr] [--pruning directional] [--json PATH]``

Each instance is ``dtapp generate mcs --agents N --nfz K --seed S``; every plan is checked
with ``dtapp.validate`` (a run counts as solved only if the validator agrees). Runtime is the
solver's ``stats.runtime_s`` (kernels compiled before the clock starts).
"""

from __future__ import annotations

import argparse
import json
import statistics

from dtapp import PlanConfig, plan, validate
from dtapp.plugin_manager import default_parts

PAPER_IICR_S = {10: 1.31, 50: 7.23, 100: 13.09}
"""The paper's Table 1, DTAPP-IICR with pruning, mean runtime (s), 10-core i9."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, nargs="+", default=[10, 50, 100])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--nfz", type=int, default=0)
    parser.add_argument("--time-limit", type=float, default=300.0)
    parser.add_argument("--solver", default="dtapp-iicr")
    parser.add_argument("--pruning", default="directional")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    generator = default_parts()["generator"].create("mcs")
    rows = []
    for n in args.agents:
        times, ratios, solved = [], [], 0
        for seed in range(1, args.seeds + 1):
            scenario = generator.generate(generator.config_type(agents=n, nfz=args.nfz, seed=seed))
            config = PlanConfig(
                solver=args.solver, pruning=args.pruning, time_limit=args.time_limit
            )
            solution = plan(scenario, config)
            report = validate(scenario, solution)
            ok = report.valid and solution.status == "solved"
            solved += ok
            times.append(float(solution.stats["runtime_s"]))
            ratios.append(report.flowtime_ratio)
        row = {
            "agents": n,
            "nfz": args.nfz,
            "instances": args.seeds,
            "solved": solved,
            "runtime_median_s": statistics.median(times),
            "runtime_min_s": min(times),
            "runtime_max_s": max(times),
            "flowtime_ratio_median": statistics.median(ratios),
            "paper_runtime_s": PAPER_IICR_S.get(n) if args.nfz == 0 else None,
        }
        rows.append(row)
        print(json.dumps(row))
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(rows, handle, indent=2)


if __name__ == "__main__":
    main()
