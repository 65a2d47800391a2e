"""Crash tests: ``dtapp serve`` killed with SIGKILL at injected points (the fault switch of
:mod:`dtapp.service.faults`) and at a random instant under concurrent load, then restarted
on the same database. Every acknowledged operation is there with the version acknowledged
or a later one, nothing is half-applied, a cut-short replanning resumes, and the rebuilt
airspace is the one before the kill."""

from __future__ import annotations

import random
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import pytest

from dtapp import parse_scenario, validate
from dtapp.formats import parse_solution
from tests.service_server import AUTHORITY, USS_A, USS_B, Server, put_operation, uav


def _airspace(server: Server) -> dict[str, Any]:
    with server.client(USS_A) as http:
        data = http.get("/v1/airspace").json()
    report = validate(parse_scenario(data["scenario"]), parse_solution(data["solution"]))
    assert report.valid, report.violations[:3]
    return dict(data)


def _events(server: Server) -> list[dict[str, Any]]:
    with server.client(USS_A) as http:
        rows = http.get("/v1/events", params={"limit": 10_000}).json()["events"]
    assert [r["seq"] for r in rows] == list(range(1, len(rows) + 1))
    return list(rows)


def _killed(server: Server, call: Any) -> None:
    """``call`` makes the server kill itself: no answer comes, and it exits on SIGKILL."""
    with pytest.raises(httpx.TransportError):
        call()
    assert server.wait() == -9


@pytest.mark.parametrize("point", ["before-commit", "after-commit"])
def test_a_kill_around_a_batch_commit(tmp_path: Path, point: str) -> None:
    server = Server(tmp_path).start(fault=f"{point}@2")
    with server.client(USS_A) as http:
        first = put_operation(http, "one", uav((0, 0, 0), (8, 0, 0), 5.0)).json()
        assert first["state"] == "accepted"
        before = _airspace(server)
        _killed(server, lambda: put_operation(http, "two", uav((0, 3, 0), (8, 3, 0), 5.0)))
    server.start(fault="")
    try:
        with server.client(USS_A) as http:
            assert http.get("/v1/operations/one").json() == first
            two = http.get("/v1/operations/two")
            if point == "before-commit":
                assert two.status_code == 404  # never acknowledged, never written
                assert _airspace(server) == before
            else:
                assert two.json()["state"] == "accepted"  # committed, then the kill
            logged = len(_events(server))
            retry = put_operation(http, "two", uav((0, 3, 0), (8, 3, 0), 5.0))
            assert retry.status_code == 200 and retry.json()["state"] == "accepted"
            assert len(_events(server)) == logged + (point == "before-commit")
        _airspace(server)
    finally:
        server.stop()


@pytest.mark.parametrize("point", ["constraint-journaled", "constraint-before-commit"])
def test_a_replanning_cut_short_resumes_at_start_up(tmp_path: Path, point: str) -> None:
    server = Server(tmp_path).start(fault=point)
    zone = {"boxes": [[4, 0, 0, 6, 8, 3]], "t_start": 2.0, "t_end": 300.0}
    with server.client(USS_A) as a, server.client(USS_B) as b, server.client(AUTHORITY) as caa:
        acked = {
            "w-1": put_operation(a, "w-1", uav((0, 2, 0), (10, 2, 0), 10.0)).json(),
            "w-2": put_operation(b, "w-2", uav((0, 5, 0), (10, 5, 0), 12.0)).json(),
        }
        assert all(op["state"] == "accepted" for op in acked.values())
        logged = len(_events(server))
        _killed(server, lambda: caa.put("/v1/constraints/wall", json=zone))
    server.start(fault="")
    try:
        with server.client(AUTHORITY) as caa:
            # The journaled constraint was applied at start-up: both flights moved once.
            answer = caa.put("/v1/constraints/wall", json=zone)
            assert answer.status_code == 200
            assert answer.json() == {"id": "wall", "replanned": ["w-1", "w-2"], "contingent": []}
            for uid, op in acked.items():
                now = caa.get(f"/v1/operations/{uid}").json()
                assert now["version"] == op["version"] + 1
                assert not any(4 <= r[0] < 6 and r[1] < 8 for r in now["path"])
        events = _events(server)
        assert [e["event"] for e in events[logged:]] == ["replanned", "replanned"]
        first = _airspace(server)
        server.kill()
        server.start()
        assert _airspace(server) == first
    finally:
        server.stop()


def test_a_kill_at_a_random_instant_under_concurrent_load(tmp_path: Path) -> None:
    rng = random.Random(7)
    server = Server(tmp_path, window=0.05).start()
    acked: dict[str, dict[str, Any]] = {}
    bodies: dict[str, dict[str, Any]] = {}
    lock = threading.Lock()
    for k in range(48):
        hub = (0, k % 12, 0) if k % 2 else (11, k % 12, 0)
        delivery = (rng.randrange(2, 10), rng.randrange(12), 0)
        bodies[f"load-{k}"] = uav(hub, delivery, 20.0 + 3.0 * k)

    def operator(names: list[str], token: str) -> None:
        with server.client(token) as http:
            for uid in names:
                try:
                    reply = put_operation(http, uid, bodies[uid])
                except httpx.TransportError:
                    return
                with lock:
                    acked[uid] = reply.json()

    names = sorted(bodies)
    threads = [
        threading.Thread(target=operator, args=(names[j::8], (USS_A, USS_B)[j % 2]))
        for j in range(8)
    ]
    for thread in threads:
        thread.start()
    give_up = time.monotonic() + 300.0
    while len(acked) < 6 and any(t.is_alive() for t in threads):
        assert time.monotonic() < give_up, "no answers under load"
        time.sleep(0.01)
    time.sleep(rng.uniform(0.0, 0.5))
    server.kill()
    for thread in threads:
        thread.join()
    assert len(acked) >= 6
    server.start()
    try:
        with server.client(USS_A) as a, server.client(USS_B) as b:
            for uid, answer in acked.items():
                now = a.get(f"/v1/operations/{uid}").json()
                assert now["state"] == answer["state"] and now["version"] >= answer["version"]
                assert now["path"] == answer["path"]
            # Every operation filed again: acknowledged ones answer as before, the others
            # are decided now (or were committed just before the kill): one operation each.
            for k, uid in enumerate(names):
                http = (a, b)[names.index(uid) % 8 % 2]
                reply = put_operation(http, uid, bodies[uid])
                assert reply.status_code == 200, (k, reply.json())
        rebuilt = _airspace(server)
        assert len(rebuilt["scenario"]["uavs"]) == len(bodies)
        _events(server)
        server.kill()
        # Planning every input again agrees with the log, the decisions taken after the
        # restored start included.
        server.start(extra=("--verify-db",))
        assert _airspace(server) == rebuilt
    finally:
        server.stop()
