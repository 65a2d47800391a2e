"""A second planning process for the initial plan by hub (:mod:`dtapp.controller.initial`):
while the controller plans a batch's hub groups from the first on, the helper plans them
from the last on, against its own copy of the approved flights, until the two meet.

The copy is kept by the journal of the controller's table
(:attr:`~dtapp.controller.traffic.LiveTraffic.journal`): each batch's message carries the
table's changes since the last one, the no-fly zones announced since, and the hubs whose
landmark fields the batch's searches use, so that the helper's searches see what the
controller's would. A group's plan depends on the approved flights and its own UAVs alone,
so the decisions are the same whichever process planned a group; they are the same without
a helper too, or with one that has not started yet or has stopped (the controller then
plans every group itself).

The helper is spawned, not forked (Taichi's runtime does not survive a fork), compiles its
kernels on a throwaway controller first (:mod:`dtapp.controller.warm_up`), and says it is
ready; until then the controller plans alone. It exits when the controller closes it or
its pipe breaks (the controller's process is gone). Which group each process takes is
decided by two counters in shared memory, taken under their lock: the controller takes the
front one, the helper the back one.
"""

from __future__ import annotations

import contextlib
import multiprocessing
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

import numpy as np

from dtapp.model import Scenario

from .config import ControllerConfig
from .initial import GroupPlan
from .traffic import LiveTraffic

if TYPE_CHECKING:
    from .context import PlanningContext

GONE = (EOFError, OSError, ValueError, BrokenPipeError)
"""What a pipe raises once the process at its other end has exited."""


class PlanningHelper:
    """The controller's side of the helper process (see the module docstring)."""

    def __init__(self, map_scenario: Scenario, config: ControllerConfig, traffic: LiveTraffic):
        self._traffic = traffic
        traffic.journal = []
        spawn = multiprocessing.get_context("spawn")
        self._counters: Any = spawn.Array("i", 2)
        self._conn, child = spawn.Pipe()
        self._proc = spawn.Process(
            target=serve,
            args=(child, map_scenario, config, self._counters),
            name="dtapp-planning-helper",
            daemon=True,
        )
        self._proc.start()
        child.close()
        self._ready = False
        self._alive = True
        self._zones = len(map_scenario.no_fly_zones)
        """How many of the context's zones the helper has."""
        self.groups = 0
        """How many groups the helper has planned so far."""

    @property
    def alive(self) -> bool:
        return self._alive

    def ready(self) -> bool:
        """Whether the helper has started and takes groups (without waiting for it)."""
        if self._alive and not self._ready:
            try:
                if self._conn.poll():
                    self._ready = self._conn.recv() == ("ready",)
            except GONE:
                self._stopped()
        return self._alive and self._ready

    def begin(
        self, ctx: PlanningContext, slots: list[int], groups: list[list[int]], hard: bool
    ) -> bool:
        """Hand the helper a batch's groups (``False``: it is not ready, plan alone)."""
        if not self.ready():
            return False
        changes = self._traffic.journal or []
        self._traffic.journal = []
        zones = ctx.zones[self._zones :]
        with self._counters.get_lock():
            self._counters[0], self._counters[1] = 0, len(groups) - 1
        try:
            self._conn.send(("plan", changes, zones, ctx.hub_cells(), slots, groups, hard))
        except GONE:
            self._stopped()
            return False
        self._zones = len(ctx.zones)
        return True

    def claim(self) -> int | None:
        """The next group from the front for the controller, or ``None`` when none is left."""
        return _take(self._counters, front=True)

    def finish(self) -> dict[int, GroupPlan]:
        """The plans of the groups the helper took (none if it has stopped meanwhile: the
        controller then plans them itself)."""
        try:
            message = self._conn.recv()
        except GONE:
            self._stopped()
            return {}
        plans: dict[int, GroupPlan] = message[1]
        self.groups += len(plans)
        return plans

    def close(self) -> None:
        """Stop the helper: it finishes its message, if it has started; one that is still
        compiling holds nothing, and is killed at once."""
        if self.ready():
            with contextlib.suppress(*GONE):
                self._conn.send(("stop",))
            self._proc.join(timeout=10)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=10)
        self._stopped()

    def kill(self) -> None:
        """Stop the process at once (as a crash would)."""
        self._proc.kill()
        self._proc.join(timeout=10)

    def _stopped(self) -> None:
        self._alive = False
        self._traffic.journal = None
        self._conn.close()


def _take(counters: Any, front: bool) -> int | None:
    with counters.get_lock():
        lo, hi = counters[0], counters[1]
        if lo > hi:
            return None
        if front:
            counters[0] = lo + 1
            return int(lo)
        counters[1] = hi - 1
        return int(hi)


def serve(
    conn: Connection, map_scenario: Scenario, config: ControllerConfig, counters: Any
) -> None:
    """The helper process: a copy of the table, the batches' groups from the back."""
    import signal
    from dataclasses import replace

    # Ctrl-C reaches the terminal's whole process group: the controller handles it (a replay
    # writes what it decided) and closes the helper
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    from .batch import batch_run
    from .context import PlanningContext
    from .initial import plan_group
    from .warm_up import warm_up

    warm_up(map_scenario, replace(config, initial="by-hub"))
    ctx = PlanningContext(map_scenario, config.plan, config.max_expansions, None, config.hubs)
    live = LiveTraffic(map_scenario.safety_buffer, map_scenario.grid.voxel_size)
    ctx.options(np.empty((0, 3), np.int64))  # the fields of the hubs known in advance
    try:
        conn.send(("ready",))
        while True:
            message = conn.recv()
            if message[0] != "plan":
                return
            _, changes, zones, hubs, slots, groups, hard = message
            for zone in zones:
                ctx.add_zone(zone)
            for change in changes:
                live.apply(change)
            run = batch_run(ctx, live, slots, hubs)
            plans = {}
            while (k := _take(counters, front=False)) is not None:
                plans[k] = plan_group(run, groups[k], hard)
            conn.send(("done", plans))
    except GONE:
        return
