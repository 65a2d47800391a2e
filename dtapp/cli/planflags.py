"""The planner's flags, shared by ``dtapp plan`` and ``dtapp replay``, and the
:class:`~dtapp.config.PlanConfig` they make."""

from __future__ import annotations

import argparse
from typing import Any

from dtapp.cli import argtypes
from dtapp.errors import DtappError


def add_plan_flags(
    parser: argparse.ArgumentParser,
    *,
    batch_solvers: bool = True,
    time_limit: tuple[float, str] = (300.0, "seconds (default 300)"),
    defaults: dict[str, Any] | None = None,
) -> None:
    """The planner's flags; ``batch_solvers``: also batch CBS/ECBS's; ``defaults``
    overrides some defaults (their help says so)."""
    from dtapp.config import PlanConfig

    parser.add_argument(
        "--solver", default="dtapp-iicr", help="multi-agent solver: dtapp-iicr, pp, cbs, ecbs"
    )
    parser.add_argument("--planner", default="sfipp-st", help="single-agent planner")
    parser.add_argument("--pruning", default=PlanConfig.pruning, help="neighbour pruning rule")
    parser.add_argument(
        "--neighbourhood", default=PlanConfig.neighbourhood, help="LNS neighbourhood heuristic"
    )
    parser.add_argument(
        "--neighbourhood-size", type=argtypes.positive_int, default=10, help="LNS N"
    )
    parser.add_argument(
        "--time-limit", type=argtypes.positive, default=time_limit[0], help=time_limit[1]
    )
    parser.add_argument(
        "--improve",
        type=argtypes.non_negative,
        default=PlanConfig.improve,
        help="seconds of flowtime improvement after the first conflict-free plan "
        "(default 0: stop there, as the paper)",
    )
    parser.add_argument("--seed", type=argtypes.non_negative_int, default=0, help="random seed")
    parser.add_argument(
        "--max-iterations", type=argtypes.non_negative_int, default=None, help="LNS cap"
    )
    parser.add_argument(
        "--repair-expansions",
        type=argtypes.non_negative_int,
        default=PlanConfig.repair_expansions,
        help="expansions a UAV's search may take in an LNS repair before the UAV keeps its "
        "old path (0: no cap)",
    )
    parser.add_argument(
        "--heuristic", choices=["octile", "euclidean"], default="octile", help="leg heuristic"
    )
    parser.add_argument(
        "--landmarks",
        choices=["auto", "off"],
        default=PlanConfig.landmarks,
        help="hub distance fields as ALT landmarks: auto (when <= 7 distinct hubs) or off",
    )
    parser.add_argument(
        "--heuristic-weight",
        type=float,
        default=PlanConfig.heuristic_weight,
        help="w >= 1 in the leg search's order (c, g + w h); 1: the paper's order",
    )
    parser.add_argument(
        "--max-traffic-wait",
        type=float,
        default=PlanConfig.max_traffic_wait,
        help="longest wait for traffic before one move, s (0: the paper's waits only)",
    )
    parser.add_argument(
        "--acceptance",
        choices=["fewer-pairs", "all-planned", "conflict-free"],
        default="fewer-pairs",
        help="when an LNS repair is kept (default fewer-pairs)",
    )
    parser.add_argument(
        "--priority",
        choices=["auto", "deadline", "t-init"],
        default=PlanConfig.priority,
        help="planning order: earliest deadline first, by start time (the paper), or auto "
        "(default: by start time where hubs are shared, else by deadline)",
    )
    parser.add_argument(
        "--window-takeoff",
        choices=["on", "off"],
        default="on",
        help="delay a take-off to the delivery's first clear window when traffic there "
        "blocks the earliest arrival, or to the hub's next clear window when it would take "
        "off into traffic (default on; off: the paper)",
    )
    parser.add_argument(
        "--blocked-arrivals",
        choices=["on", "off"],
        default="on",
        help="order conflict-free states no earlier than the goal's first instant at which "
        "a conflict-free arrival is possible (default on; off: the paper's order)",
    )
    parser.add_argument(
        "--interleave-handovers",
        choices=["on", "off"],
        default="on",
        help="in a repair led by two neighbouring handovers (--neighbourhood handovers), "
        "plan the second between the first's handover and its return (default on; off: "
        "each roundtrip whole)",
    )
    parser.add_argument(
        "--handover-clashes",
        choices=["reject", "plan"],
        default=PlanConfig.handover_clashes,
        help="pairs of UAVs whose handovers provably cannot both be served: reject the later "
        "one (default) or plan both anyway (the paper)",
    )
    if batch_solvers:
        parser.add_argument(
            "--batch-window",
            type=argtypes.positive_or_inf,
            default=None,
            help="cbs/ecbs: seconds of t_init per batch (default 60; inf: one batch)",
        )
        parser.add_argument(
            "--focal-weight",
            type=float,
            default=PlanConfig.focal_weight,
            help="ecbs: suboptimality bound W >= 1 of both levels (default 1.2)",
        )
        parser.add_argument(
            "--max-nodes",
            type=argtypes.positive_int,
            default=PlanConfig.max_nodes,
            help="cbs/ecbs: constraint-tree nodes expanded per batch before it fails",
        )
    if defaults:
        parser.set_defaults(**defaults)


def plan_config(args: argparse.Namespace, **fixed: Any) -> Any:
    """The :class:`~dtapp.config.PlanConfig` of parsed planner flags (a bad value or an
    unknown part is one line naming its flag); ``fixed`` sets fields the flags do not."""
    from dtapp.config import PlanConfig
    from dtapp.plugin_manager import default_parts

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
    values: dict[str, Any] = dict(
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
        blocked_arrivals=args.blocked_arrivals == "on",
        interleave_handovers=args.interleave_handovers == "on",
        time_limit=args.time_limit,
        improve=args.improve,
        seed=args.seed,
        max_iterations=args.max_iterations,
        heuristic_weight=args.heuristic_weight,
        max_traffic_wait=args.max_traffic_wait,
    )
    if hasattr(args, "focal_weight"):
        values.update(
            batch_window=args.batch_window, focal_weight=args.focal_weight, max_nodes=args.max_nodes
        )
    values.update(fixed)
    try:
        return PlanConfig(**values)
    except ValueError as err:
        raise DtappError(str(err)) from None
