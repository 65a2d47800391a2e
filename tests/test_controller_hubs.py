"""Hubs known in advance (``ControllerConfig.hubs``, ``--hubs FILE``): their landmark fields
are computed when the controller is primed, the batches that follow reuse them, and a bad
cell or file is refused in one line naming the flag and the JSON path."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from dtapp import parse_scenario
from dtapp.controller import Controller, ControllerConfig
from dtapp.controller.command import hubs_from_file
from dtapp.errors import DtappError
from dtapp.service.engine import settings_from_json, settings_json
from tests import builders as b

HUBS = ((0, 0, 0), (11, 11, 0), (0, 11, 0))


def _map() -> Any:
    box = {"boxes": [[5, 5, 0, 6, 6, 1]]}
    return parse_scenario(b.scenario([], shape=(12, 12, 2), obstacles=box))


def _request(t: float, uav_id: str, hub: tuple[int, int, int]) -> dict[str, Any]:
    item = b.uav(uav_id, hub, (6, 3, 1), radius=0.4, speed=2.0, deadline=t + 200.0)
    return {"t": t, "type": "request", "uav": item}


def _cells(controller: Controller) -> list[tuple[int, ...]]:
    table = controller.ctx._landmarks
    assert table is not None
    return sorted(map(tuple, table.cells.tolist()))


def test_priming_computes_the_known_hubs_fields_before_any_request() -> None:
    controller = Controller(_map(), ControllerConfig(hubs=HUBS))
    assert controller.ctx._landmarks is None  # nothing is computed before prime
    controller.prime()
    assert _cells(controller) == sorted(HUBS)
    table = controller.ctx._landmarks
    rows = [d.to_json() for d in controller.submit_batch([_request(0.0, "a", HUBS[1])])]
    assert [r["event"] for r in rows] == ["accepted"]
    assert controller.ctx._landmarks is table  # the first batch computed nothing again
    # a hub nobody announced joins the known ones
    controller.submit_batch([_request(1.0, "b", (11, 0, 0))])
    assert _cells(controller) == sorted((*HUBS, (11, 0, 0)))


def test_primed_or_not_the_decisions_are_the_same() -> None:
    events = [_request(0.0, f"u{k}", HUBS[k % 3]) for k in range(6)]
    primed = Controller(_map(), ControllerConfig(hubs=HUBS))
    primed.prime()
    lazy = Controller(_map(), ControllerConfig(hubs=HUBS))
    first = [d.to_json() for d in primed.submit_batch(events)]
    second = [d.to_json() for d in lazy.submit_batch(events)]
    assert len(first) == 6 and [r["event"] for r in first] == ["accepted"] * 6
    strip = [{k: v for k, v in r.items() if k != "latency_s"} for r in first]
    assert strip == [{k: v for k, v in r.items() if k != "latency_s"} for r in second]


@pytest.mark.parametrize(
    ("hub", "message"),
    [
        ((12, 0, 0), "--hubs: [1]: [12, 0, 0] is outside the map [12, 12, 2]"),
        ((5, 5, 0), "--hubs: [1]: [5, 5, 0] is inside an obstacle"),
    ],
)
def test_a_hub_off_the_free_map_is_refused(hub: tuple[int, int, int], message: str) -> None:
    with pytest.raises(DtappError) as err:
        Controller(_map(), ControllerConfig(hubs=(HUBS[0], hub)))
    assert str(err.value) == message


def test_the_hubs_are_part_of_the_stored_settings() -> None:
    config = ControllerConfig(batch_window=0.0, hubs=HUBS)
    again = settings_from_json(settings_json(config))
    assert again == config and again.hubs == HUBS
    assert settings_from_json(settings_json(ControllerConfig())).hubs == ()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[[1, 2, 0], [3, 4]]", "[1]: must be 3 integers (a cell), got [3, 4]"),
        ("[[1, 2, 0.5]]", "[0]: must be 3 integers (a cell), got [1, 2, 0.5]"),
        ('{"hubs": []}', "must be a JSON list of cells [x, y, z]"),
        ("[[1, 2, 0]", "cannot read it as JSON"),
    ],
)
def test_a_bad_hubs_file_gets_one_line_naming_the_flag(
    tmp_path: Path, text: str, message: str
) -> None:
    path = tmp_path / "hubs.json"
    path.write_text(text)
    with pytest.raises(DtappError) as err:
        hubs_from_file(str(path))
    assert str(err.value).startswith(f"--hubs {path}: ") and message in str(err.value)
    assert "\n" not in str(err.value)


def test_a_hubs_file_reads_as_cells(tmp_path: Path) -> None:
    path = tmp_path / "hubs.json"
    path.write_text(json.dumps([list(h) for h in HUBS]))
    assert hubs_from_file(str(path)) == HUBS
    assert hubs_from_file(None) == ()


@pytest.mark.parametrize("command", ["replay", "serve"])
def test_a_hub_off_the_map_leaves_no_database_or_output_behind(
    tmp_path: Path, command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    from dtapp.cli import main
    from dtapp.formats import scenario_to_json

    the_map = tmp_path / "map.json"
    the_map.write_text(json.dumps(scenario_to_json(_map())))
    hubs = tmp_path / "hubs.json"
    hubs.write_text("[[0, 0, 0], [5, 5, 0]]")
    events = tmp_path / "day.jsonl"
    events.write_text('{"format": "dtapp-events/1"}\n')
    argv = {
        "replay": ["replay", str(the_map), str(events), "--out", str(tmp_path / "out")],
        "serve": ["serve", str(the_map), "--db", str(tmp_path / "db.sqlite"), "--no-auth"],
    }[command]
    assert main([*argv, "--hubs", str(hubs), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err == "dtapp: error: --hubs: [1]: [5, 5, 0] is inside an obstacle\n"
    assert not (tmp_path / "out").exists() and not (tmp_path / "db.sqlite").exists()
