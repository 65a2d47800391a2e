"""``dtapp serve`` as a real process on a real SQLite file, driven over HTTP: every call of
the service's table, every status code, two operators and an authority."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from dtapp import parse_scenario, validate
from dtapp.formats import parse_solution
from tests.service_server import AUTHORITY, USS_A, USS_B, Server, put_operation, uav


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    folder = tmp_path_factory.mktemp("serve-api")
    running = Server(folder).start()
    yield running
    running.stop()


@pytest.fixture(scope="module")
def a(server: Server) -> Iterator[httpx.Client]:
    with server.client(USS_A) as http:
        yield http


@pytest.fixture(scope="module")
def b(server: Server) -> Iterator[httpx.Client]:
    with server.client(USS_B) as http:
        yield http


@pytest.fixture(scope="module")
def caa(server: Server) -> Iterator[httpx.Client]:
    with server.client(AUTHORITY) as http:
        yield http


def _now(http: httpx.Client) -> float:
    return float(http.get("/healthz").json()["t"])


def _events(http: httpx.Client) -> list[dict[str, Any]]:
    return list(http.get("/v1/events", params={"after": 0, "limit": 10_000}).json()["events"])


def _valid_airspace(http: httpx.Client) -> dict[str, Any]:
    reply = http.get("/v1/airspace")
    assert reply.status_code == 200
    data = reply.json()
    report = validate(parse_scenario(data["scenario"]), parse_solution(data["solution"]))
    assert report.valid, report.violations[:3]
    return dict(data)


def test_health_needs_no_token(server: Server) -> None:
    with server.client(None) as anyone:
        reply = anyone.get("/healthz")
    assert reply.status_code == 200
    assert reply.json() == {"status": "ok", "clock": "manual", "t": 0.0}


def test_an_idle_connection_stays_open_between_calls_seconds_apart(server: Server) -> None:
    import socket
    import time

    ask = f"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1:{server.port}\r\n\r\n".encode()
    with socket.create_connection(("127.0.0.1", server.port), timeout=10) as conn:
        for pause in (0.0, 6.0):  # longer than uvicorn's default keep-alive of 5 s
            time.sleep(pause)
            conn.sendall(ask)
            answer = b""
            while b"\r\n\r\n" not in answer:
                chunk = conn.recv(4096)
                assert chunk, f"closed after an idle {pause} s"
                answer += chunk
            head, body = answer.split(b"\r\n\r\n", 1)
            length = int(next(line.split(b":")[1] for line in head.split(b"\r\n")
                              if line.lower().startswith(b"content-length")))  # fmt: skip
            while len(body) < length:
                body += conn.recv(4096)
            assert head.startswith(b"HTTP/1.1 200") and b'"status":"ok"' in body


@pytest.mark.parametrize(
    "header",
    [None, "Bearer not-a-known-token-000", "Basic " + USS_A, "Bearer"],
    ids=["missing", "unknown", "other-scheme", "empty"],
)
def test_calls_without_a_known_token_get_401(server: Server, header: str | None) -> None:
    headers = {"Authorization": header} if header else {}
    with httpx.Client(base_url=server.url, headers=headers) as http:
        for method, path in (
            ("GET", "/v1/airspace"),
            ("GET", "/v1/events"),
            ("GET", "/v1/operations/x"),
            ("DELETE", "/v1/operations/x"),
        ):
            reply = http.request(method, path)
            assert reply.status_code == 401, (method, path)
            assert "Authorization" in reply.json()["detail"]
        reply = put_operation(http, "x", uav((0, 0, 0), (5, 5, 0), 10.0))
        assert reply.status_code == 401
        # Before anything about the body: not JSON, or breaking the formats.
        raw = http.put(
            "/v1/operations/x", content=b"{", headers={"content-type": "application/json"}
        )
        assert raw.status_code == 401
        assert put_operation(http, "x", {"speed": "fast"}).status_code == 401


def test_an_accepted_operation_is_answered_and_read_back(a: httpx.Client) -> None:
    reply = put_operation(a, "acc-1", uav((0, 0, 0), (6, 0, 0), 5.0))
    assert reply.status_code == 200
    body = reply.json()
    assert body["id"] == "acc-1" and body["operator"] == "uss-a"
    assert body["state"] == "accepted" and body["version"] == 1 and body["reason"] is None
    assert isinstance(body["ovn"], str) and len(body["ovn"]) >= 16
    path = body["path"]
    assert path[0][:3] == [0, 0, 0] and path[-1][:3] == [0, 0, 0]
    assert path[0][3] >= 5.0
    assert [6, 0, 0] in [row[:3] for row in path]
    assert a.get("/v1/operations/acc-1").json() == body
    _valid_airspace(a)


def test_a_retry_returns_the_first_answer_without_a_new_event(a: httpx.Client) -> None:
    first = put_operation(a, "retry-1", uav((0, 2, 0), (6, 2, 0), 6.0), "req-77")
    assert first.status_code == 200
    before = len(_events(a))
    again = put_operation(a, "retry-1", uav((0, 2, 0), (6, 2, 0), 6.0), "req-77")
    assert again.status_code == 200
    assert again.json() == first.json()
    assert len(_events(a)) == before


def test_an_id_is_write_once(a: httpx.Client, b: httpx.Client) -> None:
    assert put_operation(a, "once-1", uav((0, 4, 0), (6, 4, 0), 6.0), "r1").status_code == 200
    other_request = put_operation(a, "once-1", uav((0, 4, 0), (6, 4, 0), 6.0), "r2")
    assert other_request.status_code == 409
    assert "write-once" in other_request.json()["detail"]
    other_body = put_operation(a, "once-1", uav((0, 4, 0), (7, 4, 0), 6.0), "r1")
    assert other_body.status_code == 409
    # Another operator may neither take it over nor cancel it (403 before anything else).
    assert put_operation(b, "once-1", uav((0, 4, 0), (6, 4, 0), 6.0), "r1").status_code == 403
    assert b.delete("/v1/operations/once-1").status_code == 403
    assert a.get("/v1/operations/once-1").json()["state"] == "accepted"


def test_roles_are_enforced(a: httpx.Client, caa: httpx.Client) -> None:
    zone = {"boxes": [[8, 8, 0, 9, 9, 1]], "t_start": 500.0, "t_end": 600.0}
    reply = a.put("/v1/constraints/op-zone", json=zone)
    assert reply.status_code == 403 and "authority" in reply.json()["detail"]
    reply = a.post("/v1/clock", json={"t": 1.0})
    assert reply.status_code == 403
    # The authority may file operations (it replays whole streams) and cancel anyone's.
    reply = put_operation(caa, "by-authority", uav((0, 0, 0), (3, 3, 0), 50.0))
    assert reply.status_code == 200 and reply.json()["operator"] == "caa"
    assert put_operation(a, "by-authority", uav((0, 0, 0), (3, 3, 0), 50.0)).status_code == 403
    assert caa.delete("/v1/operations/by-authority").json()["state"] == "cancelled"


def test_unknown_operations_get_404(a: httpx.Client) -> None:
    for reply in (a.get("/v1/operations/nope"), a.delete("/v1/operations/nope")):
        assert reply.status_code == 404
        assert "nope" in reply.json()["detail"]
    assert a.get("/v1/operations/nope/f3548").status_code == 404


@pytest.mark.parametrize(
    ("change", "where"),
    [
        ({"speed": -1.0}, "uav.speed"),
        ({"radius": 0}, "uav.radius"),
        ({"hub": [40, 0, 0]}, "uav.hub"),
        ({"delivery": [0, 0, 0]}, "uav.delivery"),
        ({"t_init": "soon"}, "uav.t_init"),
        ({"mission": "there-and-back"}, "uav.mission"),
        ({"x-note": 1, "colour": "red"}, "uav.colour"),
        ({"id": "someone-else"}, "uav.id"),
    ],
)
def test_a_body_breaking_the_formats_gets_422_naming_its_path(
    a: httpx.Client, change: dict[str, Any], where: str
) -> None:
    item = {**uav((0, 0, 0), (5, 5, 0), 100.0), **change}
    reply = put_operation(a, "bad-1", item)
    assert reply.status_code == 422
    assert reply.json()["detail"].startswith(where), reply.json()
    assert a.get("/v1/operations/bad-1").status_code == 404


def test_a_take_off_before_the_clock_gets_422(a: httpx.Client, caa: httpx.Client) -> None:
    t = _now(a) + 1.0
    assert caa.post("/v1/clock", json={"t": t}).status_code == 200
    reply = put_operation(a, "late-1", uav((0, 0, 0), (5, 5, 0), t - 0.5))
    assert reply.status_code == 422
    assert reply.json()["detail"].startswith("uav.t_init: must be >= t")


def test_not_json_gets_400_and_a_huge_body_413(a: httpx.Client) -> None:
    reply = a.put(
        "/v1/operations/raw-1", content=b"{not json", headers={"content-type": "application/json"}
    )
    assert reply.status_code == 400 and reply.json()["detail"].startswith("body: not JSON")
    huge = b'{"request_id": "' + b"x" * (1 << 20) + b'"}'
    reply = a.put(
        "/v1/operations/raw-1", content=huge, headers={"content-type": "application/json"}
    )
    assert reply.status_code == 413

    def streamed() -> Iterator[bytes]:  # no Content-Length: chunked
        yield b'{"request_id": "'
        for _ in range(300):
            yield b"x" * 4096
        yield b'"}'

    reply = a.put(
        "/v1/operations/raw-1", content=streamed(), headers={"content-type": "application/json"}
    )
    assert reply.status_code == 413 and reply.json()["detail"].startswith("body: over")
    assert a.get("/v1/operations/raw-1").status_code == 404


def test_the_clock_never_goes_back(caa: httpx.Client) -> None:
    t = _now(caa) + 2.0
    assert caa.post("/v1/clock", json={"t": t}).json() == {"t": t}
    reply = caa.post("/v1/clock", json={"t": t - 1.0})
    assert reply.status_code == 409 and "never goes back" in reply.json()["detail"]
    assert caa.post("/v1/clock", json={"t": -5.0}).status_code in (409, 422)


def test_cancel_before_take_off_frees_the_slot_and_after_it_is_refused(
    a: httpx.Client, caa: httpx.Client
) -> None:
    t = _now(a)
    first = put_operation(a, "slot-1", uav((0, 10, 0), (11, 10, 0), t + 20.0, radius=0.45))
    assert first.json()["state"] == "accepted"
    cancelled = a.delete("/v1/operations/slot-1")
    assert cancelled.status_code == 200
    assert cancelled.json()["state"] == "cancelled" and cancelled.json()["path"] is None
    assert cancelled.json()["ovn"] != first.json()["ovn"]
    assert a.delete("/v1/operations/slot-1").json()["state"] == "cancelled"  # idempotent
    # The same flight again, by another request: the cancelled one left no trace in the air.
    again = put_operation(a, "slot-2", uav((0, 10, 0), (11, 10, 0), t + 20.0, radius=0.45))
    assert again.json()["state"] == "accepted"
    assert again.json()["path"] == first.json()["path"]
    takeoff = again.json()["path"][0][3]
    assert caa.post("/v1/clock", json={"t": takeoff + 1.0}).status_code == 200
    refused = a.delete("/v1/operations/slot-2")
    assert refused.status_code == 409 and "airborne" in refused.json()["detail"]
    assert a.get("/v1/operations/slot-2").json()["state"] == "accepted"
    events = [e for e in _events(a) if e["id"] in ("slot-1", "slot-2")]
    assert [e["event"] for e in events] == ["accepted", "cancelled", "accepted", "cancel-refused"]


def test_a_constraint_replans_the_flights_it_cuts(a: httpx.Client, caa: httpx.Client) -> None:
    t = _now(a)
    before = put_operation(a, "nfz-1", uav((0, 6, 0), (11, 6, 0), t + 30.0)).json()
    assert before["state"] == "accepted"
    zone = {"boxes": [[5, 5, 0, 7, 8, 3]], "t_start": t + 10.0, "t_end": t + 400.0}
    reply = caa.put("/v1/constraints/wall-1", json=zone)
    assert reply.status_code == 200
    assert reply.json() == {"id": "wall-1", "replanned": ["nfz-1"], "contingent": []}
    after = a.get("/v1/operations/nfz-1").json()
    assert after["version"] == 2 and after["ovn"] != before["ovn"]
    assert after["path"] != before["path"]
    assert not any(5 <= r[0] < 7 and 5 <= r[1] < 8 for r in after["path"])
    # Write-once: the same body again is the same answer, another body a clash.
    assert caa.put("/v1/constraints/wall-1", json=zone).json() == reply.json()
    assert caa.put("/v1/constraints/wall-1", json={**zone, "t_end": t + 401.0}).status_code == 409
    bad = caa.put("/v1/constraints/wall-2", json={**zone, "t_start": t - 1.0})
    assert bad.status_code == 422 and bad.json()["detail"].startswith("nfz.t_start")
    airspace = _valid_airspace(a)
    assert "wall-1" in [z["id"] for z in airspace["scenario"]["no_fly_zones"]]


def test_the_airspace_and_the_event_log(a: httpx.Client, b: httpx.Client) -> None:
    t = _now(b)
    assert put_operation(b, "b-1", uav((11, 0, 0), (0, 11, 0), t + 15.0)).status_code == 200
    airspace = _valid_airspace(b)
    ids = {u["id"] for u in airspace["scenario"]["uavs"]}
    assert {"acc-1", "b-1", "nfz-1", "slot-2"} <= ids
    assert "slot-1" not in ids  # cancelled operations are left out
    events = _events(a)
    assert [e["seq"] for e in events] == list(range(1, len(events) + 1))
    tail = a.get("/v1/events", params={"after": len(events) - 2}).json()["events"]
    assert [e["seq"] for e in tail] == [len(events) - 1, len(events)]
    assert a.get("/v1/events", params={"after": -1}).status_code == 422


def test_f3548_intent(a: httpx.Client) -> None:
    reply = a.get("/v1/operations/acc-1/f3548")
    assert reply.status_code == 200
    doc = reply.json()
    assert doc["format"].startswith("dtapp-f3548")
    assert list(doc["operational_intents"]) == ["acc-1"]
    assert doc["state"] in ("Accepted", "Activated", "Ended")
    assert doc["ovn"] == a.get("/v1/operations/acc-1").json()["ovn"]
    assert a.get("/v1/operations/slot-1/f3548").status_code == 409  # cancelled: no intent


def test_concurrent_puts_of_one_id_give_one_operation(server: Server, a: httpx.Client) -> None:
    from concurrent.futures import ThreadPoolExecutor

    t = _now(a)
    item = uav((0, 8, 0), (9, 8, 0), t + 40.0)

    def put(request_id: str) -> httpx.Response:
        with server.client(USS_A) as http:
            return put_operation(http, "same-1", item, request_id)

    before = len(_events(a))
    with ThreadPoolExecutor(8) as pool:
        same = list(pool.map(put, ["one"] * 8))
    assert {r.status_code for r in same} == {200}
    assert len({r.text for r in same}) == 1
    with ThreadPoolExecutor(8) as pool:
        others = list(pool.map(put, [f"other-{k}" for k in range(8)]))
    assert {r.status_code for r in others} == {409}
    assert [e["id"] for e in _events(a)[before:]] == ["same-1"]


def test_restart_rebuilds_the_same_airspace(server: Server, a: httpx.Client) -> None:
    before = _valid_airspace(a)
    events = _events(a)
    server.kill()
    server.start()  # the controller restored from the log, without planning
    with server.client(USS_A) as again:
        assert _valid_airspace(again) == before
        assert _events(again) == events
        t = float(again.get("/healthz").json()["t"])
        late = put_operation(again, "after-restart", uav((11, 11, 0), (0, 0, 0), t + 25.0))
        assert late.status_code == 200
    # Planning every logged input again gives the logged decisions, the one taken by the
    # restored controller included: restoring left the controller as planning would have.
    server.kill()
    server.start(extra=("--verify-db",))
    with server.client(USS_A) as again:
        assert _events(again)[-1]["id"] == "after-restart"
        assert again.get("/v1/operations/after-restart").json() == late.json()


def test_the_server_refuses_to_start_without_tokens(tmp_path: Path) -> None:
    import subprocess
    import sys

    server = Server(tmp_path)
    done = subprocess.run(
        [sys.executable, "-m", "dtapp.cli", "serve", str(server.map_file), "--db",
         str(tmp_path / "x.sqlite")],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 2
    assert done.stderr.startswith("dtapp: error: --tokens: required")
    assert not (tmp_path / "x.sqlite").exists()


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--max-expansions", "777"], "made with other planner settings (max_expansions: 100000"),
        (["--initial-plan", "sequential"], "other planner settings (initial: 'by-hub' then"),
        (["--clock", "wall"], "made with --clock manual"),
    ],
)
def test_a_database_refuses_other_settings(tmp_path: Path, flags: list[str], message: str) -> None:
    import subprocess
    import sys

    from dtapp import parse_scenario
    from dtapp.controller import ControllerConfig
    from dtapp.service.setup import prepare
    from dtapp.service.store import Store
    from tests.service_server import tiny_map

    server = Server(tmp_path)
    store = Store(server.db)
    config = ControllerConfig(batch_window=0.0, initial="by-hub")  # the service's plan
    prepare(store, server.db, parse_scenario(tiny_map()), config, "manual")
    store.close()
    argv = [sys.executable, "-m", "dtapp.cli", "serve", str(server.map_file), "--db",
            str(server.db), "--no-auth", "--clock", "manual", *flags]  # fmt: skip
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert message in done.stderr and done.stderr.count("\n") == 1, done.stderr


def test_a_database_refuses_other_hubs(tmp_path: Path) -> None:
    import subprocess
    import sys

    from dtapp import parse_scenario
    from dtapp.controller import ControllerConfig
    from dtapp.service.setup import prepare
    from dtapp.service.store import Store
    from tests.service_server import tiny_map

    server = Server(tmp_path)
    store = Store(server.db)
    config = ControllerConfig(batch_window=0.0, initial="by-hub", hubs=((0, 3, 0),))
    prepare(store, server.db, parse_scenario(tiny_map()), config, "manual")
    store.close()
    hubs = tmp_path / "hubs.json"
    hubs.write_text("[[0, 3, 0], [11, 7, 0]]")
    argv = [sys.executable, "-m", "dtapp.cli", "serve", str(server.map_file), "--db",
            str(server.db), "--no-auth", "--clock", "manual", "--hubs", str(hubs),
            "--max-expansions", "100000"]  # fmt: skip
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert "made with other planner settings (hubs: [[0, 3, 0]] then" in done.stderr, done.stderr


def test_the_wall_clock(tmp_path: Path) -> None:
    server = Server(tmp_path, clock="wall").start()
    try:
        with server.client(AUTHORITY) as caa, server.client(USS_A) as a:
            first = caa.get("/healthz").json()
            assert first["clock"] == "wall" and first["t"] > 0.0
            refused = caa.post("/v1/clock", json={"t": first["t"] + 100.0})
            assert refused.status_code == 409 and "wall clock" in refused.json()["detail"]
            now = float(a.get("/healthz").json()["t"])
            assert now >= first["t"]
            late = put_operation(a, "w-late", uav((0, 0, 0), (5, 5, 0), now - 1.0))
            assert late.status_code == 422 and "uav.t_init" in late.json()["detail"]
            reply = put_operation(a, "w-1", uav((0, 0, 0), (5, 5, 0), now + 30.0))
            assert reply.status_code == 200 and reply.json()["state"] == "accepted"
            assert reply.json()["path"][0][3] >= now + 30.0
            assert caa.get("/v1/events").json()["events"][0]["t"] >= now
    finally:
        server.stop()


def test_no_auth_listens_on_the_loopback_only(tmp_path: Path) -> None:
    import subprocess
    import sys

    server = Server(tmp_path)
    argv = [sys.executable, "-m", "dtapp.cli", "serve", str(server.map_file), "--db",
            str(server.db), "--no-auth", "--host", "0.0.0.0"]  # fmt: skip
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2
    assert done.stderr.startswith("dtapp: error: --host: --no-auth listens on 127.0.0.1 only")
    assert not server.db.exists()
