"""Hypothesis stateful tests against a real ``dtapp serve``: random sequences of puts,
retries, clashing puts, cancels, constraints and clock moves. After every step: ids are
write-once, no two live paths conflict (the airspace validates), the event log is gap-free,
and each operation reads back as it was last answered. After each sequence: the controller's
rules C1-C4, judged by the second reading of FORMATS.md on the events sent and the log."""

from __future__ import annotations

import itertools
import json
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import (
    Bundle,
    RuleBasedStateMachine,
    invariant,
    rule,
    run_state_machine_as_test,
)

from dtapp import parse_scenario, validate
from dtapp.formats import parse_solution
from tests.controller_rules import check_rules
from tests.service_server import AUTHORITY, USS_A, USS_B, Server, put_operation, uav

RUNS = itertools.count()
STREAM = [json.dumps({"format": "dtapp-events/1", "map": "service-map"})]
"""Every event the service's controller took, as this test sent them (the server and its
log are shared by all the examples), for the C1-C4 check at the end of each one."""
CELLS = st.tuples(st.integers(0, 11), st.integers(0, 11), st.just(0))


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    running = Server(tmp_path_factory.mktemp("serve-stateful")).start()
    yield running
    running.stop()


class ServiceMachine(RuleBasedStateMachine):
    ops = Bundle("ops")

    def __init__(self, server: Server) -> None:
        super().__init__()
        self.http = [server.client(USS_A), server.client(USS_B)]
        self.caa = server.client(AUTHORITY)
        self.run = next(RUNS)
        self.owner: dict[str, int] = {}
        self.bodies: dict[str, dict[str, Any]] = {}
        self.answers: dict[str, dict[str, Any]] = {}
        self.zones = itertools.count()

    def teardown(self) -> None:
        data = self.http[0].get("/v1/airspace").json()
        airspace = (parse_scenario(data["scenario"]), parse_solution(data["solution"]))
        events = self.http[0].get("/v1/events", params={"limit": 10_000}).json()["events"]
        rows = [{k: v for k, v in e.items() if k != "seq"} for e in events]
        for http in (*self.http, self.caa):
            http.close()
        assert check_rules(STREAM, rows, airspace) == []

    def _now(self) -> float:
        return float(self.caa.get("/healthz").json()["t"])

    @rule(
        target=ops,
        who=st.integers(0, 1),
        hub=CELLS,
        delivery=CELLS,
        lead=st.floats(0.5, 60.0),
        radius=st.sampled_from([0.3, 0.45]),
    )
    def put(
        self,
        who: int,
        hub: tuple[int, int, int],
        delivery: tuple[int, int, int],
        lead: float,
        radius: float,
    ) -> str:
        if hub == delivery:
            delivery = ((hub[0] + 5) % 12, hub[1], 0)
        uid = f"r{self.run}-{len(self.owner)}"
        body = {
            "request_id": f"q-{uid}",
            "uav": uav(hub, delivery, self._now() + lead, radius=radius),
        }
        t = self._now()
        reply = put_operation(self.http[who], uid, body["uav"], body["request_id"])
        assert reply.status_code == 200, reply.json()
        STREAM.append(json.dumps({"t": t, "type": "request", "uav": {"id": uid, **body["uav"]}}))
        answer = reply.json()
        assert answer["state"] in ("accepted", "rejected")
        assert (answer["path"] is None) == (answer["state"] == "rejected")
        self.owner[uid], self.bodies[uid], self.answers[uid] = who, body, answer
        return uid

    @rule(uid=ops)
    def retry(self, uid: str) -> None:
        body = self.bodies[uid]
        reply = put_operation(self.http[self.owner[uid]], uid, body["uav"], body["request_id"])
        assert reply.status_code == 200
        assert reply.json() == self.http[0].get(f"/v1/operations/{uid}").json()

    @rule(uid=ops, other_body=st.booleans())
    def clash(self, uid: str, other_body: bool) -> None:
        body = self.bodies[uid]
        item = {**body["uav"], "speed": 2.0} if other_body else body["uav"]
        request_id = body["request_id"] if other_body else body["request_id"] + "-again"
        reply = put_operation(self.http[self.owner[uid]], uid, item, request_id)
        assert reply.status_code == 409
        stranger = put_operation(self.http[1 - self.owner[uid]], uid, body["uav"])
        assert stranger.status_code == 403

    @rule(uid=ops, by_owner=st.booleans())
    def cancel(self, uid: str, by_owner: bool) -> None:
        who = self.owner[uid] if by_owner else 1 - self.owner[uid]
        before = self.http[0].get(f"/v1/operations/{uid}").json()
        reply = self.http[who].delete(f"/v1/operations/{uid}")
        if not by_owner:
            assert reply.status_code == 403
            return
        if before["state"] != "cancelled":
            STREAM.append(json.dumps({"t": self._now(), "type": "cancel", "id": uid}))
        if before["state"] == "cancelled":
            assert reply.status_code == 200
        elif before["state"] == "rejected":
            assert reply.status_code == 409
        elif before["path"][0][3] <= self._now():
            assert reply.status_code == 409 and "cancel refused" in reply.json()["detail"]
        else:
            assert reply.status_code == 200 and reply.json()["state"] == "cancelled"
        if reply.status_code == 200:
            self.answers[uid] = reply.json()

    @rule(
        corner=st.tuples(st.integers(0, 9), st.integers(0, 9)),
        size=st.integers(1, 3),
        lead=st.floats(0.0, 30.0),
        length=st.floats(1.0, 120.0),
    )
    def constraint(self, corner: tuple[int, int], size: int, lead: float, length: float) -> None:
        start = self._now() + lead
        zone = {
            "boxes": [[corner[0], corner[1], 0, corner[0] + size, corner[1] + size, 3]],
            "t_start": start,
            "t_end": start + length,
        }
        cid = f"z{self.run}-{next(self.zones)}"
        reply = self.caa.put(f"/v1/constraints/{cid}", json=zone)
        assert reply.status_code == 200, reply.json()
        event = {"t": start - lead, "type": "constraint", "nfz": {"id": cid, **zone}}
        STREAM.append(json.dumps(event))
        touched = reply.json()["replanned"] + reply.json()["contingent"]
        for uid in touched:
            if uid in self.answers:
                now = self.http[0].get(f"/v1/operations/{uid}").json()
                assert now["ovn"] != self.answers[uid]["ovn"]
                self.answers[uid] = now

    @rule(step=st.floats(0.0, 40.0))
    def clock(self, step: float) -> None:
        t = self._now() + step
        assert self.caa.post("/v1/clock", json={"t": t}).json() == {"t": t}

    @invariant()
    def the_record_holds(self) -> None:
        data = self.http[0].get("/v1/airspace").json()
        report = validate(parse_scenario(data["scenario"]), parse_solution(data["solution"]))
        assert report.valid, report.violations[:3]
        events = self.http[0].get("/v1/events", params={"limit": 10_000}).json()["events"]
        assert [e["seq"] for e in events] == list(range(1, len(events) + 1))
        for uid, answer in self.answers.items():
            now = self.http[0].get(f"/v1/operations/{uid}").json()
            assert now["operator"] == ("uss-a", "uss-b")[self.owner[uid]]
            assert now == answer, uid


def test_random_sequences_keep_the_rules(server: Server) -> None:
    run_state_machine_as_test(
        lambda: ServiceMachine(server),
        settings=settings(
            max_examples=8,
            stateful_step_count=12,
            deadline=None,
            derandomize=True,
            database=None,
            suppress_health_check=list(HealthCheck),
        ),
    )


def test_the_machine_can_see_a_broken_rule(server: Server) -> None:
    """The invariant is not vacuous: an answer that no longer matches is caught."""
    machine = ServiceMachine(server)
    uid = machine.put(0, (0, 0, 0), (6, 6, 0), 5.0, 0.3)
    machine.answers[uid] = {**machine.answers[uid], "version": 99}
    with pytest.raises(AssertionError):
        machine.the_record_holds()
    machine.teardown()
