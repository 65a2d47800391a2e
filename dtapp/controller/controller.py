"""The controller: a UTM service's decisions over a day of requests, constraints and
cancels (FORMATS.md, "Request streams: ``dtapp-events/1``", rules C1-C4).

Events come in time order. Requests are decided in batches at the ends of windows of
``batch_window`` seconds of the map's clock (:mod:`dtapp.controller.batch`); a window's batch
is decided as soon as an event after its end arrives (or :meth:`Controller.advance` passes
it), so a decision at ``d`` depends on the events with ``t <= d`` only (C1). A constraint is
applied when it is announced: the approved flights it cuts are replanned from where they
are (:mod:`dtapp.controller.continuation`) or marked contingent. A cancel is answered when
it arrives. Flights that have landed leave the live state for the :class:`Archive`, so the
state and each batch's work follow the traffic in the air, not the day's length.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Sequence
from typing import Any

import numpy as np

from dtapp.check.contingent import CONTINGENT_KEY, contingent_reason
from dtapp.check.path_rules import path_violations
from dtapp.errors import DtappError, EventsError
from dtapp.formats.events import (
    CancelEvent,
    ConstraintEvent,
    Event,
    EventReader,
    RequestEvent,
    parse_line,
)
from dtapp.formats.tolerances import SEPARATION_TOL
from dtapp.kernels.conflicts import find_conflicts
from dtapp.model import Fleet, NoFlyZone, Scenario, Solution, UavPath
from dtapp.plugin_manager import Parts
from dtapp.segments import fleet_segments

from .batch import plan_batch
from .config import ControllerConfig
from .context import PlanningContext
from .continuation import replan
from .decisions import Decision
from .helper import PlanningHelper
from .operations import Archive, MemoryArchive, Operation, Record
from .traffic import LiveTraffic


class Controller:
    """Decides a stream of events against the airspace it has approved (module docstring)."""

    def __init__(
        self,
        map_scenario: Scenario,
        config: ControllerConfig | None = None,
        *,
        archive: Archive | None = None,
        parts: Parts | None = None,
        helper: bool = False,
    ) -> None:
        if len(map_scenario.fleet):
            raise EventsError("map: uavs must be empty (the requests come in the stream)")
        self.config = config or ControllerConfig()
        self.map = map_scenario
        check_hubs(map_scenario, self.config.hubs)
        self.ctx = PlanningContext(
            map_scenario, self.config.plan, self.config.max_expansions, parts, self.config.hubs
        )
        self.reader = EventReader(map_scenario)
        self.traffic = LiveTraffic(map_scenario.safety_buffer, map_scenario.grid.voxel_size)
        self.helper: PlanningHelper | None = None
        """With ``helper`` and the initial plan by hub (and the entry points' parts: the
        helper loads its own), a second process plans some of each batch's hub groups
        (:mod:`dtapp.controller.helper`); the decisions are the same without it."""
        if helper and self.config.initial == "by-hub" and parts is None:
            self.helper = PlanningHelper(map_scenario, self.config, self.traffic)
        self.archive: Archive = archive if archive is not None else MemoryArchive()
        self.clock = 0.0
        self.live: dict[str, Operation] = {}
        self.pending: list[RequestEvent] = []
        self.state: dict[str, tuple[str, float]] = {}
        """Each request's standing: pending, accepted, rejected, cancelled or landed (with
        the instant it landed)."""
        self.counts: Counter[str] = Counter()
        self.rejections: Counter[str] = Counter()
        self.batch_latency: list[float] = []
        self.batches = 0

    def close(self) -> None:
        """Stop the helper process, if any (the controller plans alone from then on)."""
        if self.helper is not None:
            self.helper.close()
            self.helper = None

    def prime(self) -> None:
        """Compute the landmark fields of the hubs known in advance (``config.hubs``) now,
        before the first request, rather than in its batch (which would compute them
        anyway: the decisions are the same either way)."""
        if self.config.hubs:
            self.ctx.options(np.empty((0, 3), np.int64))

    # ------------------------------------------------------------------ intake

    def submit(self, event: Any, line: int | None = None) -> list[Decision]:
        """Take one event (a parsed JSON object or a line of text), checked against the
        stream's rules (:class:`~dtapp.errors.EventsError` naming the line and JSON path
        otherwise), after deciding every batch due before it."""
        data = parse_line(event, line) if isinstance(event, str) else event
        checked = self.reader.event(data, line)
        out = self._advance(checked.t, inclusive=False)
        return out + self._apply(checked)

    def submit_batch(self, events: Sequence[Any]) -> list[Decision]:
        """Take requests received together (parsed JSON objects, each checked as by
        :meth:`submit`) and decide them as one batch at once, at the latest one's ``t``: a
        live service's batch, whose window is wall time rather than the map's clock. The
        batch also takes any request still pending."""
        checked = [self.reader.check(data) for data in events]
        if not checked:
            return []
        if not all(isinstance(e, RequestEvent) for e in checked):
            raise EventsError("type: a batch holds request events only")
        if len({e.id for e in checked}) < len(checked):
            raise EventsError("uav.id: a batch holds each request once")
        checked = [self.reader.event(data) for data in events]  # every one passed: keep them
        t = checked[-1].t
        out = self._advance(t, inclusive=False)
        for event in checked:
            assert isinstance(event, RequestEvent)
            self.counts["requests"] += 1
            self.state[event.id] = ("pending", event.t)
            self.pending.append(event)
        return out + self._decide(t)

    def advance(self, t: float) -> list[Decision]:
        """Move the clock to ``t``, deciding every batch due at or before it; events before
        ``t`` are refused from now on."""
        out = self._advance(t, inclusive=True)
        self.reader.last_t = max(self.reader.last_t, t)
        return out

    def finish(self) -> list[Decision]:
        """Decide the batch still open (at its window's end): the stream has ended."""
        if not self.pending:
            return []
        return self._decide(self.config.window_end(self.pending[0].t))

    # ------------------------------------------------------------------ restore

    def restore_batch(self, events: Sequence[Any], logged: Sequence[dict[str, Any]]) -> None:
        """Take requests decided together before, with the decisions then logged for them
        (``decisions.jsonl`` rows), without planning: each accepted one gets its logged path
        in the slot its batch gave it, each rejected one its reason (a service's restart)."""
        checked = [self.reader.event(data) for data in events]
        if not checked:
            return
        by_id = {row["id"]: row for row in logged}
        d = float(by_id[checked[0].id]["t"])
        self._advance(checked[-1].t, inclusive=False)
        slots = []
        for event in checked:
            assert isinstance(event, RequestEvent)
            slots.append(self.traffic.take(event.uav, max(float(event.uav.t_init[0]), d)))
        for event, slot in zip(checked, slots, strict=True):
            assert isinstance(event, RequestEvent)
            row = by_id[event.id]
            self.counts["requests"] += 1
            self.state[event.id] = (row["event"], d)
            self.counts[row["event"]] += 1
            if row["event"] == "accepted":
                path = _logged_path(event.id, row["path"])
                self.traffic.set_t_init(slot, float(event.uav.t_init[0]))
                self.traffic.put(slot, path)
                self.live[event.id] = Operation(event.uav, path, 1, slot)
            else:
                self.traffic.free(slot)
                reason = str(row.get("reason") or "not planned")
                self.rejections[reason] += 1
                self.archive.keep(Record(event.uav, None, reason=reason))
        self.batches += 1

    def restore_constraint(self, data: Any, logged: Sequence[dict[str, Any]]) -> None:
        """Take a constraint announced before, with the decisions then logged for it, without
        replanning: the flights it cut get their logged paths or contingent reasons."""
        event = self.reader.event(data)
        assert isinstance(event, ConstraintEvent)
        self._advance(event.t, inclusive=False)
        self.counts["constraints"] += 1
        self.ctx.add_zone(event.nfz)
        for row in logged:
            op = self.live[row["id"]]
            self.counts[row["event"]] += 1
            if row["event"] == "replanned":
                new = _logged_path(op.id, row["path"])
                self.traffic.clear(op.slot)
                op.replace_path(new)
                self.traffic.put(op.slot, new)
                op.contingent = None
            else:
                op.contingent = str(row.get("reason"))

    # ------------------------------------------------------------------ events

    def _advance(self, t: float, inclusive: bool) -> list[Decision]:
        out: list[Decision] = []
        if self.pending:
            due = self.config.window_end(self.pending[0].t)
            if due < t or (inclusive and due <= t):
                out = self._decide(due)
        self.clock = max(self.clock, t)
        self._release(self.clock)
        return out

    def _apply(self, event: Event) -> list[Decision]:
        if isinstance(event, RequestEvent):
            self.counts["requests"] += 1
            self.state[event.id] = ("pending", event.t)
            self.pending.append(event)
            if self.config.batch_window == 0:
                return self._decide(event.t)
            return []
        if isinstance(event, ConstraintEvent):
            self.counts["constraints"] += 1
            return self._constrain(event.t, event.nfz)
        return self._cancel(event)

    def _decide(self, d: float) -> list[Decision]:
        """Plan the pending batch at ``d`` and answer each of its requests."""
        requests = self.pending
        started = time.perf_counter()
        result = plan_batch(
            self.ctx,
            self.traffic,
            [r.uav for r in requests],
            d,
            self.config.initial,
            self.helper,
        )
        latency = time.perf_counter() - started
        self.pending = []
        self.batches += 1
        self.batch_latency.append(latency)
        self.counts["iterations"] += result.iterations
        self.counts["expanded"] += result.expanded
        out = []
        for k, request in enumerate(requests):
            uav = request.uav
            path = result.paths.get(k)
            if path is not None:
                self.live[request.id] = Operation(uav, path, 1, result.slots[k])
                self.state[request.id] = ("accepted", d)
                self.counts["accepted"] += 1
                out.append(Decision(d, request.id, "accepted", latency, 1, path))
            else:
                reason = result.reasons.get(k, "not planned")
                self.state[request.id] = ("rejected", d)
                self.counts["rejected"] += 1
                self.rejections[reason] += 1
                self.archive.keep(Record(uav, None, reason=reason))
                out.append(Decision(d, request.id, "rejected", latency, reason=reason))
        return out

    def _constrain(self, t: float, zone: NoFlyZone) -> list[Decision]:
        """Announce ``zone`` at ``t``: replan each approved flight it cuts, in order of
        approval, against all the others (each new path hard for the next)."""
        self.ctx.add_zone(zone)
        out = []
        for op in [op for op in self.live.values() if op.landing > t]:
            breach = _breach(self.ctx.scenario(op.uav), op.path, zone)
            if breach is None:
                continue
            started = time.perf_counter()
            new = replan(self.ctx, self.traffic, op.slot, op.path, t)
            latency = time.perf_counter() - started
            if new is not None:
                op.replace_path(new)
                self.traffic.put(op.slot, new)
                op.contingent = None
                self.counts["replanned"] += 1
                out.append(Decision(t, op.id, "replanned", latency, op.version, new))
            else:
                op.contingent = contingent_reason(zone.id, breach, op.contingent)
                self.counts["contingent"] += 1
                out.append(Decision(t, op.id, "contingent", latency, reason=op.contingent))
        return out

    def _cancel(self, event: CancelEvent) -> list[Decision]:
        self.counts["cancels"] += 1
        uid, t = event.id, event.t
        standing, since = self.state[uid]
        refused = None
        if standing == "pending":
            self.pending = [r for r in self.pending if r.id != uid]
        elif standing == "accepted":
            op = self.live[uid]
            if t >= op.takeoff:
                refused = f"airborne since t={op.takeoff!r}: an airborne flight is not cancelled"
            else:
                del self.live[uid]
                self.traffic.free(op.slot)
        elif standing == "landed":
            refused = f"landed at t={since!r}"
        elif standing == "rejected":
            refused = "the request was rejected: nothing to cancel"
        else:
            refused = "already cancelled"
        if refused is not None:
            self.counts["cancel_refused"] += 1
            return [Decision(t, uid, "cancel-refused", 0.0, reason=refused)]
        self.state[uid] = ("cancelled", t)
        self.counts["cancelled"] += 1
        return [Decision(t, uid, "cancelled", 0.0)]

    def _release(self, t: float) -> None:
        """Archive the flights that landed by ``t``."""
        done = [op for op in self.live.values() if op.landing <= t]
        for op in done:
            del self.live[op.id]
            self.traffic.free(op.slot)
            self.state[op.id] = ("landed", op.landing)
            self.archive.keep(Record(op.uav, op.path, contingent=op.contingent))

    # ------------------------------------------------------------------ export

    def airspace(self) -> tuple[Scenario, Solution]:
        """The airspace as a scenario/solution pair (C4): the map, every zone announced,
        every decided request (rejected ones listed with their reasons) and every approved
        flight's current path; requests not yet decided are left out."""
        records = [*self.archive.records()]
        records += [Record(op.uav, op.path, contingent=op.contingent) for op in self.live.values()]
        fleet = Fleet.concat([r.uav for r in records])
        scenario = self.ctx.scenario(fleet)
        paths = [r.path for r in records if r.path is not None]
        rows = [k for k, r in enumerate(records) if r.path is not None]
        rejected = tuple(r.uav.ids[0] for r in records if r.path is None)
        reasons = {r.uav.ids[0]: r.reason or "" for r in records if r.path is None}
        segments = fleet_segments(paths, rows, self.map.grid.voxel_size)
        pairs = find_conflicts(segments, fleet.radius, scenario.safety_buffer, SEPARATION_TOL)
        flowtime = float(
            sum(p.times[-1] - fleet.t_init[k] for p, k in zip(paths, rows, strict=True))
        )
        contingent = {r.uav.ids[0]: r.contingent for r in records if r.contingent}
        solution = Solution(
            scenario=scenario.name,
            status="partial" if rejected else "solved",
            paths=tuple(paths),
            rejected=rejected,
            reasons=reasons,
            stats={"flowtime": flowtime, "conflicts": len(pairs), "decided_until": self.clock},
            extensions={CONTINGENT_KEY: contingent} if contingent else {},
        )
        return scenario, solution


def _logged_path(uid: str, rows: list[list[float]]) -> UavPath:
    table = np.asarray(rows, np.float64).reshape(-1, 4)
    return UavPath(uid, table[:, :3].astype(np.int64), table[:, 3].copy())


def _breach(scenario: Scenario, path: UavPath, zone: NoFlyZone) -> str | None:
    """How ``path`` (of the scenario's only UAV) breaks rule 4 for ``zone``, or ``None``."""
    for violation in path_violations(scenario, 0, path):
        if violation.rule == "nfz" and violation.zone == zone.id:
            return f"is active on its path: {violation.message}"
    return None


def check_hubs(map_scenario: Scenario, hubs: tuple[tuple[int, int, int], ...]) -> None:
    """Each hub known in advance is a free cell of the map (as a request's ``uav.hub``)."""
    shape = map_scenario.grid.shape
    mask = map_scenario.obstacle_mask
    for k, cell in enumerate(hubs):
        if not all(0 <= v < n for v, n in zip(cell, shape, strict=True)):
            raise DtappError(f"--hubs: [{k}]: {list(cell)} is outside the map {list(shape)}")
        if mask[cell]:
            raise DtappError(f"--hubs: [{k}]: {list(cell)} is inside an obstacle")


__all__ = ["Controller"]
