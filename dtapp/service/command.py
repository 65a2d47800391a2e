"""``dtapp serve MAP --db FILE``: the controller as an HTTP service (:mod:`dtapp.service`).

Start-up opens (or makes) the database, rebuilds the controller from it, applies whatever a
crash left journaled, and only then listens: ``GET /healthz`` answers once the service is
ready. A database remembers the map, the planner settings and the clock mode it was made
with; a restart must give the same (a one-line error names the flag otherwise).
"""

from __future__ import annotations

import argparse
import sys

from dtapp.cli import argtypes
from dtapp.cli.exits import EXIT_OK
from dtapp.cli.planflags import plan_config
from dtapp.controller.command import add_controller_flags, hubs_from_file

DEFAULT_WINDOW = 0.2
"""Wall seconds: operation requests that arrive this close to the first one waiting are
decided as one batch."""


MAX_EXPANSIONS = 2_500
"""The service's default cap of a leg search (``dtapp replay``'s is 100,000). A call has a
latency goal of 1 s, and a batch of calls shares it. On the load benchmark's city
(docs/service.md, "Under load"; 2-core AMD EPYC), the searches that went on past a few
thousand expansions were mostly those of requests rejected in the end, and in the densest
traffic an expansion costs ten times its mean: replaying a saturated run's requests in
process, a cap of 2,500 accepted 2,353 of 3,264 in 141 s, 5,000 2,312 in 168 s (and earlier,
5,000 accepted more than 30,000, in two thirds of the time). A rejected request's tries
cost their caps, and a path that needs a long search is likely a long detour or wait that
crowds the airspace of the requests after it."""
INITIAL_PLAN = "by-hub"
"""The service's default initial plan (``dtapp replay``'s is the paper's, ``sequential``):
each hub's requests planned apart, a second process planning some hubs
(:mod:`dtapp.controller.initial`), so that the service plans on two cores. Replaying a
saturated load run's 1,760 requests in process, in its batches (2-core AMD EPYC), it took
46.4 s with its helper against 57.1 s in order, and accepted 1,444 instead of 1,435."""
KEEP_ALIVE_S = 75
"""Seconds an idle keep-alive connection stays open. uvicorn's default, 5 s, closes it while
an operator that files every few seconds is about to send its next call on it: the call then
fails on a closed connection (a race no server-side error records)."""


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("map", help="the map: a dtapp-scenario/1 file with no UAVs")
    parser.add_argument("--db", required=True, help="the SQLite database (made if absent)")
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on")
    parser.add_argument("--port", type=argtypes.positive_int, default=8765, help="TCP port")
    parser.add_argument(
        "--tokens", help="JSON file of bearer tokens: {token: {name, role}} (docs/service.md)"
    )
    parser.add_argument(
        "--no-auth",
        action="store_true",
        help="no tokens: every caller may do everything (listens on 127.0.0.1 only)",
    )
    parser.add_argument(
        "--clock",
        choices=("wall", "manual"),
        default="wall",
        help="the map clock: wall seconds since the database was made, or set by the "
        "authority with POST /v1/clock (starts at 0)",
    )
    parser.add_argument(
        "--batch-window",
        type=argtypes.non_negative,
        default=DEFAULT_WINDOW,
        help=f"wall seconds that gather requests into one batch (default {DEFAULT_WINDOW:g})",
    )
    # A wall-clock cap would make the decisions depend on the machine, and --verify-db
    # could then refuse a database its own server wrote.
    add_controller_flags(
        parser,
        "wall-clock seconds per batch (default none)",
        max_expansions=MAX_EXPANSIONS,
        initial_plan=INITIAL_PLAN,
    )
    parser.add_argument(
        "--verify-db",
        action="store_true",
        help="at start-up, plan every logged input again and check the decisions equal the "
        "log (slow: as long as the planning it repeats)",
    )
    parser.add_argument("--quiet", action="store_true", help="no start-up line on stderr")


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from dtapp.controller.config import ControllerConfig
    from dtapp.controller.controller import check_hubs
    from dtapp.controller.warm_up import warm_up
    from dtapp.errors import DtappError
    from dtapp.formats import load_scenario

    from .app import create_app
    from .auth import load_tokens
    from .engine import Engine
    from .faults import Faults
    from .setup import prepare
    from .store import Store
    from .worker import PlanningWorker

    if args.tokens and args.no_auth:
        raise DtappError("--no-auth: not with --tokens")
    if not args.tokens and not args.no_auth:
        raise DtappError("--tokens: required (or --no-auth, which listens on 127.0.0.1 only)")
    if args.no_auth and args.host not in ("127.0.0.1", "localhost"):
        raise DtappError(f"--host: --no-auth listens on 127.0.0.1 only, got {args.host!r}")
    tokens = load_tokens(args.tokens) if args.tokens else None
    map_scenario = load_scenario(args.map)
    if len(map_scenario.fleet):
        raise DtappError(f"{args.map}: uavs: must be empty (operations come over HTTP)")
    try:
        config = ControllerConfig(
            batch_window=0.0,
            plan=plan_config(args),
            max_expansions=args.max_expansions,
            initial=args.initial_plan,
            hubs=hubs_from_file(args.hubs),
        )
    except ValueError as err:
        raise DtappError(str(err)) from None
    check_hubs(map_scenario, config.hubs)  # before the database is made with them
    store = Store(args.db)
    prepare(store, args.db, map_scenario, config, args.clock)
    engine = Engine(map_scenario, config, store, args.clock, Faults.from_env(), helper=True)
    engine.resume(engine.rebuild(verify=args.verify_db))
    engine.controller.prime()
    warm_up(map_scenario, config)
    worker = PlanningWorker(engine, args.batch_window)
    worker.start()
    app = create_app(engine, worker, tokens)
    if not args.quiet:
        print(
            f"dtapp serve: {args.db}: {store.last_decision()} decisions, clock {args.clock} "
            f"at t={engine.t:g}; listening on http://{args.host}:{args.port}",
            file=sys.stderr,
        )
    try:
        uvicorn.run(
            app,
            host=args.host,
            port=args.port,
            log_level="warning",
            access_log=False,
            timeout_keep_alive=KEEP_ALIVE_S,
        )
    finally:
        worker.stop()
        engine.controller.close()
        store.close()
    return EXIT_OK
