"""``dtapp generate day`` and ``dtapp replay`` as a user runs them: real processes, real
files, a real interrupt."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests import builders as b
from tests.controller_rules import check_rules
from tests.test_cli import dtapp, write

BLOCKS = [[6, 6, 0, 10, 12, 3], [16, 4, 0, 20, 8, 5], [14, 16, 0, 22, 20, 2]]


def _map(tmp_path: Path) -> Path:
    data = b.scenario([], shape=(28, 28, 7), safety_buffer=0.3, obstacles={"boxes": BLOCKS})
    return write(tmp_path / "map.json", data)


def _day(tmp_path: Path, name: str, *flags: str) -> Path:
    out = tmp_path / name
    done = dtapp("generate", "day", "--map", str(_map(tmp_path)), "-o", str(out), *flags)
    assert done.returncode == 0, done.stderr
    return out


def test_generate_day_is_seeded_and_byte_deterministic(tmp_path: Path) -> None:
    flags = ("--requests", "30", "--hours", "0.1", "--constraints", "2", "--seed", "3")
    one, two = _day(tmp_path, "a.jsonl", *flags), _day(tmp_path, "b.jsonl", *flags)
    assert one.read_bytes() == two.read_bytes()
    other = _day(tmp_path, "c.jsonl", *flags[:-1], "4")
    assert other.read_bytes() != one.read_bytes()
    lines = one.read_text().splitlines()
    events = [json.loads(line) for line in lines[1:]]
    assert json.loads(lines[0])["format"] == "dtapp-events/1"
    assert sum(e["type"] == "request" for e in events) == 30
    assert sum(e["type"] == "constraint" for e in events) == 2
    assert [e["t"] for e in events] == sorted(e["t"] for e in events)
    city = tmp_path / "city.jsonl"
    city_map = tmp_path / "cm.json"
    done = dtapp("generate", "day", "--requests", "5", "--hours", "0.05", "--hubs", "4",
                 "--lead", "30", "60", "-o", str(city), "--map-out", str(city_map))  # fmt: skip
    assert done.returncode == 0, done.stderr
    hubs = {tuple(json.loads(x)["uav"]["hub"]) for x in city.read_text().splitlines()[1:]}
    assert 1 <= len(hubs) <= 4
    assert json.loads(city_map.read_text())["uavs"] == []


def test_replay_writes_the_decisions_the_airspace_and_a_summary(tmp_path: Path) -> None:
    events = _day(tmp_path, "day.jsonl", "--requests", "24", "--hours", "0.1", "--seed", "2")
    out = tmp_path / "out"
    done = dtapp("replay", str(_map(tmp_path)), str(events), "--out", str(out))
    assert done.returncode == 0, done.stderr
    assert "requests:" in done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["requests"] == 24
    assert summary["accepted"] + summary["rejected"] + summary["cancelled"] >= 24
    assert set(summary["decision_latency_s"]) == {"p50", "p95", "max"}
    check = dtapp(
        "validate", str(out / "airspace.scenario.json"), str(out / "airspace.solution.json")
    )
    assert check.returncode == 0, check.stdout
    shown = dtapp(
        "show",
        str(out / "airspace.scenario.json"),
        str(out / "airspace.solution.json"),
        "-o",
        str(tmp_path / "day.html"),
    )
    assert shown.returncode == 0, shown.stderr
    decisions = (out / "decisions.jsonl").read_text().splitlines()
    from dtapp import load_scenario, load_solution

    airspace = (
        load_scenario(out / "airspace.scenario.json"),
        load_solution(out / "airspace.solution.json"),
    )
    assert check_rules(events.read_text().splitlines(), decisions, airspace) == []
    fcfs = tmp_path / "fcfs"
    done = dtapp(
        "replay",
        str(_map(tmp_path)),
        str(events),
        "--out",
        str(fcfs),
        "--batch-window",
        "0",
        "--quiet",
    )
    assert done.returncode == 0 and done.stderr == ""
    assert json.loads((fcfs / "summary.json").read_text())["batch_window"] == 0.0


def test_a_bad_line_exits_2_naming_it_and_writes_nothing(tmp_path: Path) -> None:
    events = _day(tmp_path, "day.jsonl", "--requests", "6", "--hours", "0.05")
    lines = events.read_text().splitlines()
    lines.insert(3, json.dumps({"t": 1e9, "type": "cancel", "id": "op00001", "x": 1}))
    events.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    done = dtapp("replay", str(_map(tmp_path)), str(events), "--out", str(out))
    assert done.returncode == 2
    assert (
        done.stderr.strip()
        == "dtapp: error: line 4: x: unknown key (extensions must start with 'x-')"
    )
    assert not out.exists() or sorted(p.name for p in out.iterdir()) == []
    done = dtapp(
        "replay", str(_map(tmp_path)), str(events), "--out", str(out), "--batch-window", "-1"
    )
    assert done.returncode == 2 and "--batch-window" in done.stderr
    done = dtapp("replay", str(_map(tmp_path)), str(events), "--out", str(out), "--solver", "cbs")
    assert done.returncode == 2 and "--solver" in done.stderr


@pytest.mark.parametrize("initial", ["sequential", "by-hub"])
def test_an_interrupted_replay_keeps_what_it_decided(tmp_path: Path, initial: str) -> None:
    # long enough that it is still running 3 s after its first decision on a fast machine;
    # by hub, with the helper process, which goes with it
    events = _day(tmp_path, "day.jsonl", "--requests", "2000", "--hours", "1", "--seed", "5")
    out = tmp_path / "out"
    env = dict(os.environ, DTAPP_DISABLE_PLUGIN_AUTOLOAD="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "dtapp.cli", "replay", str(_map(tmp_path)), str(events),
         "--out", str(out), "--quiet", "--initial-plan", initial],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (out.exists() and list(out.glob(".decisions*"))):
        time.sleep(0.2)
    time.sleep(3.0)
    children = _children(proc.pid)
    helpers = [pid for pid in children if b"spawn_main" in _cmdline(pid)]
    assert len(helpers) == (1 if initial == "by-hub" else 0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    gone = time.monotonic() + 30
    while time.monotonic() < gone and any(_alive(pid) for pid in children):
        time.sleep(0.2)
    assert not any(_alive(pid) for pid in children)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    decisions = (out / "decisions.jsonl").read_text().splitlines()
    assert all(json.loads(line)["event"] for line in decisions)
    check = dtapp(
        "validate", str(out / "airspace.scenario.json"), str(out / "airspace.solution.json")
    )
    assert check.returncode == 0, check.stdout
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


def _children(pid: int) -> list[int]:
    """The processes ``pid`` started (Linux's ``/proc``), a helper among them."""
    found: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        found += [int(c) for c in (task / "children").read_text().split()]
    return found


def _cmdline(pid: int) -> bytes:
    return Path(f"/proc/{pid}/cmdline").read_bytes()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    return state != "Z"  # a zombie has exited; its new parent reaps it
