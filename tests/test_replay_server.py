"""``dtapp replay EVENTS --server URL``: a stream sent to a real ``dtapp serve`` (manual
clock) gives the same decisions and airspace as the in-process replay that decides each
request alone as it arrives (``--batch-window 0``)."""

from __future__ import annotations

import json
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from dtapp.cli import main
from dtapp.controller.decisions import without_timing
from dtapp.formats import jsontext
from tests.service_server import AUTHORITY, Server, tiny_map, uav


def _stream(seed: int, n: int = 24) -> list[dict[str, Any]]:
    rng = random.Random(seed)
    events: list[dict[str, Any]] = [{"format": "dtapp-events/1", "map": "service-map"}]
    t = 0.0
    for k in range(n):
        t += rng.uniform(0.0, 4.0)
        hub = (rng.choice((0, 11)), rng.randrange(12), 0)
        delivery = (rng.randrange(3, 9), rng.randrange(12), 0)
        item = {"id": f"d{k}", **uav(hub, delivery, t + rng.uniform(2.0, 20.0))}
        events.append({"t": t, "type": "request", "uav": item})
        if k == 6:
            events.append({"t": t, "type": "cancel", "id": "d2"})
        if k == 12:
            zone = {"id": "z", "boxes": [[4, 3, 0, 7, 9, 3]], "t_start": t + 5, "t_end": t + 90}
            events.append({"t": t, "type": "constraint", "nfz": zone})
        if k == 20:
            events.append({"t": t, "type": "cancel", "id": "d0"})
    return events


def _decisions(folder: Path) -> list[str]:
    lines = (folder / "decisions.jsonl").read_text().splitlines()
    return [without_timing(jsontext.dumps_line(json.loads(line))) for line in lines]


def test_a_stream_through_the_server_decides_as_the_replay_in_process(
    tmp_path: Path,
) -> None:
    events = tmp_path / "day.jsonl"
    events.write_text("".join(json.dumps(e) + "\n" for e in _stream(3)))
    the_map = tmp_path / "map.json"
    the_map.write_text(json.dumps(tiny_map()))
    # two of the hubs known in advance, on both sides: part of the settings decided with
    hubs = tmp_path / "hubs.json"
    hubs.write_text("[[0, 3, 0], [11, 7, 0]]")
    local = tmp_path / "local"
    # the service's own cap and initial plan, as its docs tell a replay to take
    assert main(["replay", str(the_map), str(events), "--out", str(local),
                 "--batch-window", "0", "--hubs", str(hubs), "--max-expansions", "2500",
                 "--initial-plan", "by-hub", "--quiet"]) == 0  # fmt: skip
    server = Server(tmp_path, extra=("--hubs", str(hubs))).start()
    try:
        remote = tmp_path / "remote"
        argv = ["replay", str(events), "--server", server.url, "--token", AUTHORITY,
                "--out", str(remote), "--quiet"]  # fmt: skip
        assert main(argv) == 0
    finally:
        server.stop()
    mine, theirs = _decisions(local), _decisions(remote)
    assert len(mine) >= 24 and mine == theirs
    kinds = {json.loads(line)["event"] for line in mine}
    assert {"accepted", "cancelled"} <= kinds
    for name in ("airspace.scenario.json", "airspace.solution.json"):
        a = json.loads((local / name).read_text())
        b = json.loads((remote / name).read_text())
        assert a == b, name
    summary = json.loads((remote / "summary.json").read_text())
    assert summary["requests"] == 24
    assert summary["accepted"] + summary["rejected"] == 24


def test_ctrl_c_writes_what_the_service_decided(tmp_path: Path) -> None:
    events = tmp_path / "day.jsonl"
    n = 2000  # far more than are decided before the interrupt, however fast the service
    events.write_text("".join(json.dumps(e) + "\n" for e in _stream(5, n=n)))
    server = Server(tmp_path).start()
    try:
        out = tmp_path / "remote"
        argv = [sys.executable, "-m", "dtapp.cli", "replay", str(events), "--server",
                server.url, "--token", AUTHORITY, "--out", str(out), "--quiet"]  # fmt: skip
        proc = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True)
        give_up = time.monotonic() + 300.0
        with server.client(AUTHORITY) as http:
            while len(http.get("/v1/events").json()["events"]) < 5:
                assert proc.poll() is None and time.monotonic() < give_up
                time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == 130, err
        summary = json.loads((out / "summary.json").read_text())
        assert summary["interrupted"] is True
        assert 5 <= summary["requests"] < n
        with server.client(AUTHORITY) as http:
            logged = http.get("/v1/events", params={"limit": 10_000}).json()["events"]
        rows = [json.loads(line) for line in (out / "decisions.jsonl").read_text().splitlines()]
        assert rows == [{k: v for k, v in e.items() if k != "seq"} for e in logged]
    finally:
        server.stop()


def test_replay_flags_are_checked(tmp_path: Path, capsys: Any) -> None:
    assert main(["replay", "only-events.jsonl", "--out", str(tmp_path / "x")]) == 2
    assert "give MAP and EVENTS" in capsys.readouterr().err
    argv = ["replay", "a.json", "b.jsonl", "--server", "http://127.0.0.1:1", "--out", "x"]
    assert main(argv) == 2
    assert "--server: give EVENTS alone" in capsys.readouterr().err


def test_the_service_caps_its_searches_lower_than_the_replay() -> None:
    from dtapp.cli.parser import build_parser
    from dtapp.service.command import MAX_EXPANSIONS

    parser = build_parser()
    serve = parser.parse_args(["serve", "map.json", "--db", "x.sqlite"])
    replay = parser.parse_args(["replay", "map.json", "day.jsonl", "--out", "out"])
    assert serve.max_expansions == MAX_EXPANSIONS == 2_500
    assert replay.max_expansions == 100_000
