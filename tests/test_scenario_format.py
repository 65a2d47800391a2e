"""dtapp-scenario/1 loading: every rule of FORMATS.md, errors naming the JSON path."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dtapp import ScenarioError, load_scenario, parse_scenario, save_scenario, scenario_to_json
from dtapp.formats.jsontext import loads
from tests import builders as b


def mutate(edit: Any) -> dict[str, Any]:
    data = b.scenario([b.uav(), b.uav("u1", hub=(2, 2, 0), delivery=(7, 7, 3))])
    data["obstacles"] = {"voxels": [[4, 4, 0]], "boxes": [[8, 8, 0, 10, 10, 2]]}
    data["no_fly_zones"] = [
        {"id": "z0", "boxes": [[3, 3, 1, 6, 6, 4]], "t_start": 5.0, "t_end": 9.0}
    ]
    edit(data)
    return data


def test_minimal_scenario_defaults() -> None:
    s = parse_scenario(
        {
            "format": "dtapp-scenario/1",
            "grid": {"shape": [3, 3, 3]},
            "uavs": [
                {
                    "id": "a",
                    "hub": [0, 0, 0],
                    "delivery": [2, 2, 2],
                    "t_init": 1,
                    "speed": 2,
                    "radius": 1,
                }
            ],
        }
    )
    assert s.name == ""
    assert s.grid.voxel_size == 1.0 and s.grid.corner_cutting is True and s.grid.geo is None
    assert s.safety_buffer == 0.0 and s.no_fly_zones == () and s.obstacles.is_empty()
    assert (
        s.fleet.wait[0] == 0.0 and np.isnan(s.fleet.deadline[0]) and np.isnan(s.fleet.endurance[0])
    )
    assert s.fleet.mission(0) == "roundtrip"
    assert not s.obstacle_mask.any()


def test_empty_fleet_is_allowed() -> None:
    s = parse_scenario(b.scenario([]))
    assert len(s.fleet) == 0


def test_model_columns() -> None:
    s = parse_scenario(mutate(lambda d: None))
    assert s.fleet.ids == ("u0", "u1")
    assert s.fleet.hub.tolist() == [[1, 1, 0], [2, 2, 0]]
    assert s.obstacle_mask.sum() == 1 + 2 * 2 * 2
    assert s.obstacle_mask[4, 4, 0] and s.obstacle_mask[9, 9, 1]
    assert s.no_fly_zones[0].region.contains(
        np.array([[3, 3, 1], [5, 5, 3], [6, 5, 3]]), s.grid.shape
    ).tolist() == [True, True, False]


@pytest.mark.parametrize(
    ("edit", "prefix"),
    [
        (lambda d: d.update(format="dtapp-scenario/2"), "format: must be 'dtapp-scenario/1'"),
        (lambda d: d.pop("format"), "format: required key is missing"),
        (lambda d: d.pop("uavs"), "uavs: required key is missing"),
        (lambda d: d.update(extra=1), "extra: unknown key"),
        (lambda d: d["grid"].update(colour="red"), "grid.colour: unknown key"),
        (lambda d: d["uavs"][1].update(color="red"), "uavs[1].color: unknown key"),
        (lambda d: d["grid"].update(shape=[10, 10]), "grid.shape: must be a list of 3 items"),
        (lambda d: d["grid"].update(shape=[10, 0, 4]), "grid.shape[1]: must be >= 1"),
        (lambda d: d["grid"].update(shape=[10, 10.0, 4]), "grid.shape[1]: must be an integer"),
        (lambda d: d["grid"].update(voxel_size=0), "grid.voxel_size: must be > 0"),
        (
            lambda d: d["grid"].update(corner_cutting=1),
            "grid.corner_cutting: must be true or false",
        ),
        (
            lambda d: d["grid"].update(geo={"lat": 95, "lng": 0, "alt_m": 0}),
            "grid.geo.lat: must be <= 90",
        ),
        (lambda d: d["grid"].update(geo={"lat": 5, "lng": 0}), "grid.geo.alt_m: required key"),
        (lambda d: d.update(time_origin="2026-01-01 10:00"), "time_origin: must be an RFC 3339"),
        (
            lambda d: d.update(time_origin="2026-01-01T10:00:00+02:00"),
            "time_origin: must be an RFC 3339 UTC",
        ),
        (lambda d: d.update(safety_buffer=-0.1), "safety_buffer: must be >= 0"),
        (lambda d: d.update(name=3), "name: must be a string"),
        (
            lambda d: d["obstacles"].update(voxels=[[10, 0, 0]]),
            "obstacles.voxels[0]: [10, 0, 0] is outside",
        ),
        (
            lambda d: d["obstacles"].update(voxels=[[1, 0]]),
            "obstacles.voxels[0]: must be a list of 3",
        ),
        (
            lambda d: d["obstacles"].update(boxes=[[0, 0, 0, 11, 1, 1]]),
            "obstacles.boxes[0]: [0, 0, 0, 11, 1, 1] is outside",
        ),
        (
            lambda d: d["obstacles"].update(boxes=[[2, 0, 0, 2, 1, 1]]),
            "obstacles.boxes[0]: [2, 0, 0, 2, 1, 1] is empty",
        ),
        (lambda d: d.update(obstacles={}), "obstacles: needs 'voxels' and/or 'boxes'"),
        (
            lambda d: d["no_fly_zones"][0].update(t_start=10.0),
            "no_fly_zones[0].t_end: must be >= 10",
        ),
        (
            lambda d: d["no_fly_zones"][0].update(t_start=-1.0),
            "no_fly_zones[0].t_start: must be >= 0",
        ),
        (
            lambda d: d["no_fly_zones"].append(dict(d["no_fly_zones"][0])),
            "no_fly_zones[1].id: duplicate id 'z0'",
        ),
        (
            lambda d: d["no_fly_zones"][0].pop("boxes"),
            "no_fly_zones[0]: needs 'voxels' and/or 'boxes'",
        ),
        (lambda d: d["uavs"][1].update(id="u0"), "uavs[1].id: duplicate id 'u0'"),
        (lambda d: d["uavs"][1].update(id=""), "uavs[1].id: must be a non-empty string"),
        (lambda d: d["uavs"][1].update(speed=-1), "uavs[1].speed: must be > 0, got -1"),
        (lambda d: d["uavs"][1].update(speed=True), "uavs[1].speed: must be a number, got true"),
        (lambda d: d["uavs"][1].update(radius=0), "uavs[1].radius: must be > 0"),
        (lambda d: d["uavs"][1].update(t_init=0), "uavs[1].t_init: must be > 0"),
        (lambda d: d["uavs"][1].update(wait=-2), "uavs[1].wait: must be >= 0"),
        (lambda d: d["uavs"][1].update(deadline=1.0), "uavs[1].deadline: must be > t_init"),
        (lambda d: d["uavs"][1].update(endurance=0), "uavs[1].endurance: must be > 0"),
        (lambda d: d["uavs"][1].update(mission="oneway"), "uavs[1].mission: must be one of"),
        (lambda d: d["uavs"][1].update(hub=[2, 2, 4]), "uavs[1].hub: [2, 2, 4] is outside"),
        (
            lambda d: d["uavs"][1].update(delivery=[2, 2, 0]),
            "uavs[1].delivery: must differ from the hub",
        ),
        (
            lambda d: d["uavs"][1].update(delivery=[4, 4, 0]),
            "uavs[1].delivery: [4, 4, 0] is inside an obstacle",
        ),
        (
            lambda d: d["uavs"][0].update(hub=[9, 9, 1]),
            "uavs[0].hub: [9, 9, 1] is inside an obstacle",
        ),
        (lambda d: d.update(uavs={}), "uavs: must be a list"),
        (lambda d: d["uavs"].append(3), "uavs[2]: must be an object"),
    ],
)
def test_each_rule_is_checked_and_named(edit: Any, prefix: str) -> None:
    with pytest.raises(ScenarioError) as err:
        parse_scenario(mutate(edit))
    assert str(err.value).startswith(prefix), str(err.value)


def test_root_must_be_an_object() -> None:
    with pytest.raises(ScenarioError, match=r"^\$: must be an object"):
        parse_scenario([1, 2])


@pytest.mark.parametrize(
    ("literal", "shown"),
    [("NaN", "NaN"), ("Infinity", "Infinity"), ("-Infinity", "-Infinity"), ("1e999", "1e999")],
)
def test_non_finite_numbers_are_named(literal: str, shown: str) -> None:
    text = json.dumps(b.scenario()).replace('"speed": 1.0', f'"speed": {literal}')
    with pytest.raises(
        ScenarioError, match=rf"^uavs\[0\]\.speed: must be a finite number, got {shown}"
    ):
        parse_scenario(loads(text))


def test_duplicate_keys_are_named() -> None:
    text = json.dumps(b.scenario()).replace('"speed": 1.0', '"speed": 1.0, "speed": 2.0')
    with pytest.raises(ScenarioError, match=r"^uavs\[0\]\.speed: key given more than once"):
        parse_scenario(loads(text))


def test_extension_keys_are_kept_on_a_round_trip(tmp_path: Path) -> None:
    data = mutate(lambda d: None)
    data["x-origin"] = {"tool": "hand"}
    data["uavs"][0]["x-colour"] = "red"
    data["grid"]["x-crs"] = "local"
    s = parse_scenario(data)
    out = tmp_path / "s.json"
    save_scenario(s, out)
    again = load_scenario(out)
    assert scenario_to_json(again) == scenario_to_json(s)
    assert scenario_to_json(again)["uavs"][0]["x-colour"] == "red"
    assert scenario_to_json(again)["x-origin"] == {"tool": "hand"}
    assert scenario_to_json(again)["grid"]["x-crs"] == "local"


def test_grid_limits_refuse_before_allocating() -> None:
    data = b.scenario(shape=(2048, 2048, 1024))
    with pytest.raises(
        ScenarioError,
        match=r"^grid\.shape: 2048x2048x1024 = 4294967296 voxels is more than the format's 2\^31",
    ):
        parse_scenario(data)
    data = b.scenario(shape=(1024, 1024, 512))
    with pytest.raises(ScenarioError, match=r"^grid\.shape: .* beyond dtapp's limit of 268435456"):
        parse_scenario(data)


def test_fifty_million_voxel_grid_loads() -> None:
    data = b.scenario(shape=(500, 500, 200))
    data["obstacles"] = {"boxes": [[100, 100, 0, 400, 400, 150]]}
    s = parse_scenario(data)
    assert s.grid.n_voxels == 50_000_000
    assert int(s.obstacle_mask.sum()) == 300 * 300 * 150


def test_file_errors_name_the_file_and_position(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "dtapp-scenario/1",\n "grid": }')
    with pytest.raises(ScenarioError, match=r"bad\.json: line 2 column 10: not valid JSON"):
        load_scenario(bad)
    with pytest.raises(ScenarioError, match=r"missing\.json: cannot read"):
        load_scenario(tmp_path / "missing.json")


def test_save_is_atomic_and_leaves_no_temp_files(tmp_path: Path) -> None:
    s = parse_scenario(mutate(lambda d: None))
    out = tmp_path / "scenario.json"
    save_scenario(s, out)
    save_scenario(s, out)
    assert [p.name for p in tmp_path.iterdir()] == ["scenario.json"]
    assert json.loads(out.read_text())["format"] == "dtapp-scenario/1"


@pytest.mark.parametrize(
    ("text", "prefix"),
    [
        (
            '"t_init": ' + "1" + "0" * 400,
            "uavs[0].t_init: must be a finite number, got an integer of 401 digits",
        ),
        ('"t_init": ' + "1" + "0" * 5000, "line 1 column 1: not valid JSON"),
    ],
)
def test_huge_numbers_are_errors_not_crashes(text: str, prefix: str, tmp_path: Path) -> None:
    raw = json.dumps(b.scenario()).replace('"t_init": 1.0', text)
    (tmp_path / "s.json").write_text(raw)
    with pytest.raises(ScenarioError) as err:
        load_scenario(tmp_path / "s.json")
    assert str(err.value).startswith(f"{tmp_path / 's.json'}: {prefix}"), str(err.value)


def test_first_offending_value_is_named_in_document_order() -> None:
    data = b.scenario([b.uav(hub=(4, 4, 0)), b.uav("u1", hub=(2, 2, 0), speed=-1)])
    data["obstacles"] = {"voxels": [[4, 4, 0]]}
    with pytest.raises(ScenarioError, match=r"^uavs\[0\]\.hub: \[4, 4, 0\] is inside an obstacle"):
        parse_scenario(data)
    data = b.scenario([b.uav(delivery=(4, 4, 0)), b.uav("u1", hub=(4, 4, 0))])
    data["obstacles"] = {"voxels": [[4, 4, 0]]}
    with pytest.raises(ScenarioError, match=r"^uavs\[0\]\.delivery"):
        parse_scenario(data)


def test_format_is_judged_first() -> None:
    with pytest.raises(ScenarioError, match=r"^format: must be 'dtapp-scenario/1'"):
        parse_scenario({"format": "dtapp-solution/1", "status": "solved", "paths": []})


def test_geo_extensions_are_kept() -> None:
    data = b.scenario()
    data["grid"]["geo"] = {"lat": 52.0, "lng": 4.36, "alt_m": 0.0, "x-datum": "NAP"}
    assert scenario_to_json(parse_scenario(data))["grid"]["geo"]["x-datum"] == "NAP"


@pytest.mark.parametrize(
    ("stamp", "ok"),
    [
        ("2026-01-01T10:00:00Z", True),
        ("2026-01-01t10:00:00.125z", True),
        ("2026-06-30T23:59:60Z", True),
        ("2026-01-01T10:00:00+00:00", True),
        ("2026-01-01T10:00:00+02:00", False),
        ("20260101T100000Z", False),
        ("2026-01-01T10Z", False),
        ("2026-W01-1T00:00:00Z", False),
        ("2026-02-30T00:00:00Z", False),
        ("2026-01-01 10:00:00Z", False),
    ],
)
def test_time_origin_is_rfc3339_utc(stamp: str, ok: bool) -> None:
    data = b.scenario(time_origin=stamp)
    if ok:
        assert parse_scenario(data).time_origin == stamp
    else:
        with pytest.raises(ScenarioError, match=r"^time_origin: must be an RFC 3339"):
            parse_scenario(data)


def test_bounds_are_shown_exactly() -> None:
    data = mutate(lambda d: d["no_fly_zones"][0].update(t_start=100.0000001, t_end=100.0))
    with pytest.raises(ScenarioError, match=r"t_end: must be >= 100.0000001, got 100$"):
        parse_scenario(data)
