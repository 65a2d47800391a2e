"""The service's decisions: the controller (:mod:`dtapp.controller`) behind the store of
record (:mod:`dtapp.service.store`), one call at a time (the planning worker serialises
them).

Every change is committed before it is answered. The in-memory controller is never the
record: at start-up it is rebuilt by taking again, in order, every input the store holds
(the same batches, at the same instants) with the decisions logged for it, without
planning: each accepted flight in the slot its batch gave it, each replanned one with its
logged path. ``dtapp serve --verify-db`` plans every input again instead and checks that
the decisions equal the logged ones, byte for byte but for ``latency_s`` (the controller is
deterministic, so this is a check, not a hope; it takes as long as the planning it
repeats). A constraint whose replanning a crash cut short is then applied again (it was
journaled before its replanning began). Should a commit fail, the controller is rebuilt
from the store, so memory never runs ahead of the record.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass
from typing import Any

from dtapp.config import PlanConfig
from dtapp.controller import Controller, ControllerConfig, Decision
from dtapp.controller.operations import SpoolArchive
from dtapp.errors import DtappError, EventsError
from dtapp.formats import scenario_to_json, solution_to_json
from dtapp.model import Scenario

from . import answers
from .answers import Answer, Refusal
from .faults import Faults
from .store import ConstraintRow, InputRow, OperationRow, Store, canonical


@dataclass(frozen=True)
class OperationCall:
    """A ``PUT /v1/operations/{id}``: who, its ``request_id`` and the UAV object (with
    ``id``)."""

    id: str
    operator: str
    request_id: str
    uav: dict[str, Any]

    @property
    def body(self) -> str:
        return canonical({"request_id": self.request_id, "uav": self.uav})


def settings_json(config: ControllerConfig) -> str:
    return json.dumps(asdict(config), sort_keys=True)


def settings_from_json(text: str) -> ControllerConfig:
    data = json.loads(text)
    return ControllerConfig(
        batch_window=data["batch_window"],
        plan=PlanConfig(**data["plan"]),
        max_expansions=data["max_expansions"],
        initial=data.get("initial", "sequential"),
        hubs=tuple((int(x), int(y), int(z)) for x, y, z in data.get("hubs", ())),
    )


class Engine:
    """The controller and the store, kept equal (module docstring)."""

    def __init__(
        self,
        map_scenario: Scenario,
        config: ControllerConfig,
        store: Store,
        clock_mode: str,
        faults: Faults | None = None,
        helper: bool = False,
    ) -> None:
        self.map = map_scenario
        self.helper = helper
        """Whether the controller plans with a helper process (the initial plan by hub)."""
        self.config = config
        self.store = store
        self.clock_mode = clock_mode
        self.faults = faults or Faults(None)
        self.epoch = float(store.meta("epoch") or time.time())
        self.t = float(store.meta("clock") or 0.0)
        self.batch = store.last_batch()
        self.archive: SpoolArchive | None = None
        self.controller = self._new_controller()

    def _new_controller(self) -> Controller:
        # Landed and rejected flights are spooled to an unnamed temporary file, so memory
        # follows the flights in the air, not the number served since the start.
        if self.archive is not None:
            self.archive.close()
        self.archive = SpoolArchive(self.map.grid)
        return Controller(self.map, self.config, archive=self.archive, helper=self.helper)

    # ------------------------------------------------------------------ start-up

    def rebuild(self, verify: bool = False) -> list[InputRow]:
        """The controller as the store left it (module docstring); returns the inputs still
        to apply (a journaled constraint). By default each input is taken with its logged
        decisions, without planning; ``verify`` plans every one again and checks that the
        decisions equal the log (as long as the planning it repeats)."""
        self.controller.close()  # its helper process
        self.controller = self._new_controller()
        rows = self.store.inputs()
        pending = [r for r in rows if not r.applied]
        groups: list[list[InputRow]] = []
        for row in (r for r in rows if r.applied):
            if groups and groups[-1][0].batch == row.batch:
                groups[-1].append(row)
            else:
                groups.append([row])
        logged = self.store.decisions_by_batch()
        produced: list[Decision] = []
        for group in groups:
            first = group[0]
            answers = logged.get(first.batch, [])
            if first.kind == "request" and verify:
                produced += self.controller.submit_batch([r.event for r in group])
            elif first.kind == "request":
                self.controller.restore_batch([r.event for r in group], answers)
            elif first.kind == "constraint" and not verify:
                self.controller.restore_constraint(first.event, answers)
            else:
                produced += self.controller.submit(first.event)
        if verify:
            again = [_timeless(d.to_json()) for d in produced]
            if again != [_timeless(row) for row in self.store.decisions()]:
                raise DtappError(
                    "--verify-db: the logged decisions do not replay: the database was "
                    "written by another version of dtapp or changed by hand"
                )
        if self.t > self.controller.clock:
            self.controller.advance(self.t)
        return pending

    def resume(self, pending: list[InputRow]) -> None:
        """Apply the inputs a crash left journaled but not applied."""
        for row in pending:
            self._apply_constraint(row.batch, row.id, row.event)

    # ------------------------------------------------------------------ the clock

    def now(self) -> float:
        """The map clock: seconds since the database was made (``wall``), or the last
        ``POST /v1/clock`` (``manual``); never backwards."""
        if self.clock_mode == "wall":
            self.t = max(self.t, time.time() - self.epoch)
        return self.t

    def set_clock(self, t: float) -> Answer:
        if self.clock_mode != "manual":
            raise Refusal(409, "clock: the service runs on the wall clock (--clock wall)")
        if not (math.isfinite(t) and t >= 0.0):
            raise Refusal(422, f"t: must be a finite number >= 0, got {t!r}")
        if t < self.t:
            raise Refusal(409, f"t: the clock never goes back (it is at {self.t!r}), got {t!r}")
        self.controller.advance(t)
        self.t = t
        with self.store.transaction() as db:
            Store.set_meta(db, "clock", repr(t))
        return Answer(200, {"t": t})

    # ------------------------------------------------------------------ operations

    def operations(self, calls: list[OperationCall]) -> dict[int, Answer]:
        """Decide the new operations among ``calls`` as one batch; retries and clashes of
        ids are answered by the idempotency rules. Answers by position in ``calls``."""
        out: dict[int, Answer] = {}
        t = self.now()
        fresh: list[tuple[int, OperationCall, dict[str, Any]]] = []
        first: dict[str, int] = {}
        for k, call in enumerate(calls):
            known = self.store.operation(call.id)
            if known is not None or call.id in first:
                continue  # answered once the batch is committed
            event = {"t": t, "type": "request", "uav": call.uav}
            try:
                self.controller.reader.check(event)
            except EventsError as err:
                out[k] = Answer(422, {"detail": str(err)})
                continue
            first[call.id] = k
            fresh.append((k, call, event))
        if fresh:
            decisions = self.controller.submit_batch([event for _, _, event in fresh])
            logged = [d.to_json() for d in decisions]
            by_id = {row["id"]: row for row in logged}
            self.faults.hit("before-commit")
            batch = self.batch + 1
            with self.store.transaction() as db:
                for _, call, event in fresh:
                    Store.add_input(db, batch, "request", call.id, event, True)
                for entry in logged:
                    Store.add_decision(db, batch, entry)
                for _, call, _ in fresh:
                    row = answers.decided(
                        call.id, call.operator, call.request_id, call.body, by_id[call.id]
                    )
                    Store.put_operation(db, row)
                Store.set_meta(db, "clock", repr(t))
            self.batch = batch
            self.faults.hit("after-commit")
        for k, call in enumerate(calls):
            if k not in out:
                out[k] = self._existing(call)
        return out

    def _existing(self, call: OperationCall) -> Answer:
        row = self.store.operation(call.id)
        assert row is not None
        if row.operator != call.operator:
            return Refusal(403, f"operation {call.id!r} belongs to another operator").answer()
        if row.request_id != call.request_id or row.body != call.body:
            return Refusal(
                409,
                f"operation {call.id!r} exists (ids are write-once): another request_id or body",
            ).answer()
        return Answer(200, row.answer())

    def cancel(self, uid: str) -> Answer:
        row = self.store.operation(uid)
        if row is None:
            raise Refusal(404, f"operation {uid!r}: not found")
        if row.state == "cancelled":
            return Answer(200, row.answer())
        t = self.now()
        event = {"t": t, "type": "cancel", "id": uid}
        decisions = self.controller.submit(event)
        batch = self.batch + 1
        new = row
        with self.store.transaction() as db:
            Store.add_input(db, batch, "cancel", uid, event, True)
            for d in decisions:
                Store.add_decision(db, batch, d.to_json())
                if d.id == uid:
                    new = answers.changed(row, d.to_json())
            Store.put_operation(db, new)
            Store.set_meta(db, "clock", repr(t))
        self.batch = batch
        if new.state != "cancelled":
            refused = next(d for d in decisions if d.id == uid)
            raise Refusal(409, f"operation {uid!r}: cancel refused: {refused.reason}")
        return Answer(200, new.answer())

    # ------------------------------------------------------------------ constraints

    def constraint(self, cid: str, body: dict[str, Any]) -> Answer:
        known = self.store.constraint(cid)
        if known is not None:
            if known.body != canonical(body):
                raise Refusal(409, f"constraint {cid!r} exists (ids are write-once): another body")
            return Answer(200, known.answer())
        t = self.now()
        event = {"t": t, "type": "constraint", "nfz": {"id": cid, **body}}
        try:
            self.controller.reader.check(event)
        except EventsError as err:
            raise Refusal(422, str(err)) from None
        batch = self.batch + 1
        with self.store.transaction() as db:
            Store.add_input(db, batch, "constraint", cid, event, False)
            Store.put_constraint(db, ConstraintRow(cid, canonical(body), None, None))
            Store.set_meta(db, "clock", repr(t))
        self.batch = batch
        self.faults.hit("constraint-journaled")
        return self._apply_constraint(batch, cid, event)

    def _apply_constraint(self, batch: int, cid: str, event: dict[str, Any]) -> Answer:
        decisions = [d.to_json() for d in self.controller.submit(event)]
        self.faults.hit("constraint-before-commit")
        replanned = [d["id"] for d in decisions if d["event"] == "replanned"]
        contingent = [d["id"] for d in decisions if d["event"] == "contingent"]
        known = self.store.constraint(cid)
        assert known is not None
        row = ConstraintRow(cid, known.body, replanned, contingent)
        with self.store.transaction() as db:
            for d in decisions:
                Store.add_decision(db, batch, d)
                op = self.store.operation(d["id"])
                if op is not None:
                    Store.put_operation(db, answers.changed(op, d))
            Store.put_constraint(db, row)
            Store.mark_applied(db, batch)
        return Answer(200, row.answer())

    # ------------------------------------------------------------------ reads

    def airspace(self) -> Answer:
        scenario, solution = self.controller.airspace()
        return Answer(
            200, {"scenario": scenario_to_json(scenario), "solution": solution_to_json(solution)}
        )

    def operation(self, uid: str) -> OperationRow | None:
        return self.store.operation(uid)


def _timeless(row: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in row.items() if k not in ("latency_s", "seq")}
