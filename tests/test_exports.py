"""``dtapp export``: F3548 volumes contain the UAVs and keep planned separation, CSV and QGC
missions reproduce the paths, bad input is refused in one line."""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from implicitdict import ImplicitDict
from uas_standards.astm.f3548.v21.api import (
    ConstraintDetails,
    LatLngPoint,
    OperationalIntentDetails,
)

from dtapp import parse_scenario, validate
from dtapp.cli import main
from dtapp.config import PlanConfig
from dtapp.exports.f3548 import deconflicting_buffer, f3548_document
from dtapp.exports.sampling import positions_at, sample_times, wait_time
from dtapp.formats import parse_solution
from dtapp.geodesy import LocalFrame, parse_time_origin, relative_time
from dtapp.model import Scenario, Solution
from dtapp.solve.planning import plan
from tests import builders as b

GEO = {"lat": 47.3769, "lng": 8.5417, "alt_m": 420.0}
ORIGIN = "2024-05-01T08:00:00Z"
EPS = 1e-6


def _geo_scenario(uavs: list[dict[str, Any]], **top: Any) -> dict[str, Any]:
    data = b.scenario(uavs, shape=(16, 16, 4), time_origin=ORIGIN, **top)
    data["grid"]["geo"] = dict(GEO)
    return data


def _mixed_plan() -> tuple[dict[str, Any], dict[str, Any]]:
    """Two UAVs with diagonal, vertical and straight moves, hovers and a ground delay."""
    a = b.uav("a", hub=(1, 1, 0), delivery=(7, 4, 2), speed=1.5, radius=0.5, wait=2.0)
    c = b.uav("c", hub=(12, 12, 0), delivery=(12, 3, 3), speed=0.8, radius=0.9, wait=1.0)
    rows_a = b.roundtrip_rows((1, 1, 0), (7, 4, 2), 1.0, 2.0, speed=1.5)
    rows_a.insert(3, [*rows_a[3][:3], rows_a[3][3]])  # a zero-duration repeated row
    up = b.straight_rows((12, 12, 0), (12, 12, 3), 2.5, speed=0.8)
    hover_t = up[-1][3] + 1.5  # hovers 1.5 s before leaving
    out = b.straight_rows((12, 12, 3), (12, 3, 3), hover_t, speed=0.8)
    back = b.straight_rows((12, 3, 3), (12, 12, 0), out[-1][3] + 1.0, speed=0.8)
    rows_c = [*up, *out, *back]
    scenario = _geo_scenario([a, c], safety_buffer=0.3)
    return scenario, b.solution([b.path("a", rows_a), b.path("c", rows_c)])


def _write(tmp_path: Path, scenario: dict[str, Any], solution: dict[str, Any]) -> list[str]:
    s, p = tmp_path / "scenario.json", tmp_path / "solution.json"
    s.write_text(json.dumps(scenario))
    p.write_text(json.dumps(solution))
    return [str(s), str(p)]


@dataclasses.dataclass
class Box4D:
    """A volume read back into the local frame: convex outline, height band, time window."""

    outline: np.ndarray
    low: float
    high: float
    start: float
    end: float


def _read_volumes(volumes: list[dict[str, Any]], frame: LocalFrame) -> list[Box4D]:
    origin = parse_time_origin(ORIGIN)
    out = []
    for v in volumes:
        shape = v["volume"]
        lat = [p["lat"] for p in shape["outline_polygon"]["vertices"]]
        lng = [p["lng"] for p in shape["outline_polygon"]["vertices"]]
        east, north = frame.from_wgs84(lat, lng)
        assert shape["altitude_lower"]["reference"] == "W84"
        assert shape["altitude_upper"]["units"] == "M"
        assert v["time_start"]["format"] == "RFC3339"

        def seconds(stamp: dict[str, str]) -> float:
            return relative_time(origin, parse_time_origin(stamp["value"]))

        out.append(
            Box4D(
                outline=np.stack([east, north], axis=1),
                low=shape["altitude_lower"]["value"] - GEO["alt_m"],
                high=shape["altitude_upper"]["value"] - GEO["alt_m"],
                start=seconds(v["time_start"]),
                end=seconds(v["time_end"]),
            )
        )
    return out


def _inward_distance(outline: np.ndarray, point: np.ndarray) -> float:
    """Signed distance from ``point`` to the nearest edge of a CCW convex polygon (> 0 inside)."""
    edge = np.roll(outline, -1, axis=0) - outline
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1) / np.linalg.norm(edge, axis=1)[:, None]
    return float(np.min(-np.sum((point - outline) * normal, axis=1)))


def _polygons_overlap(p: np.ndarray, q: np.ndarray) -> bool:
    """Separating-axis test of two convex polygons; touching counts as separate."""
    for poly in (p, q):
        edge = np.roll(poly, -1, axis=0) - poly
        axes = np.stack([-edge[:, 1], edge[:, 0]], axis=1)
        pp, qq = p @ axes.T, q @ axes.T
        if np.any(
            (pp.max(axis=0) <= qq.min(axis=0) + 1e-9) | (qq.max(axis=0) <= pp.min(axis=0) + 1e-9)
        ):
            return False
    return True


def _intersecting_pairs(intents: dict[str, list[Box4D]]) -> set[tuple[str, str]]:
    ids = sorted(intents)
    found = set()
    for i, u in enumerate(ids):
        for w in ids[i + 1 :]:
            for va in intents[u]:
                for vb in intents[w]:
                    if (
                        max(va.start, vb.start) < min(va.end, vb.end)
                        and max(va.low, vb.low) < min(va.high, vb.high)
                        and _polygons_overlap(va.outline, vb.outline)
                    ):
                        found.add((u, w))
                        break
                if (u, w) in found:
                    break
    return found


def _intents(scenario: Scenario, solution: Solution, **options: Any) -> dict[str, list[Box4D]]:
    assert scenario.grid.geo is not None
    frame = LocalFrame(scenario.grid.geo)
    doc = json.loads(json.dumps(f3548_document(scenario, frame, solution.paths, **options)))
    for details in doc["operational_intents"].values():
        parsed = ImplicitDict.parse(details, OperationalIntentDetails)
        assert parsed.priority == 0 and parsed.volumes
        assert isinstance(parsed.volumes[0].volume.outline_polygon.vertices[0], LatLngPoint)
    return {u: _read_volumes(d["volumes"], frame) for u, d in doc["operational_intents"].items()}


@pytest.mark.parametrize("max_slice", [1.0, 0.3])
def test_f3548_volumes_contain_the_padded_sphere(max_slice: float) -> None:
    data, sol = _mixed_plan()
    scenario, solution = parse_scenario(data), parse_solution(sol)
    assert validate(scenario, solution).valid
    intents = _intents(scenario, solution, max_slice=max_slice)
    for path in solution.paths:
        row = scenario.fleet.index[path.uav]
        reach = scenario.fleet.radius[row] + scenario.safety_buffer / 2
        volumes = intents[path.uav]
        assert all(
            v.end - v.start <= max_slice + 2e-6
            for v in volumes
            if v.high - v.low > 2 * reach + 1e-9
        )
        times = np.arange(path.times[0], path.times[-1], 0.01)
        for t, pos in zip(times, positions_at(path, 1.0, times), strict=True):
            inside = [
                v
                for v in volumes
                if v.start <= t <= v.end
                and v.low <= pos[2] - reach + EPS
                and pos[2] + reach <= v.high + EPS
                and _inward_distance(v.outline, pos[:2]) >= reach - EPS
            ]
            assert inside, f"{path.uav} at t={t}: sphere at {pos} outside every volume"


def test_f3548_volumes_of_a_plan_with_the_deconflicting_buffer_are_disjoint() -> None:
    uavs = [
        b.uav("w", hub=(0, 7, 1), delivery=(15, 8, 1), t_init=1.0, radius=0.4, wait=1.0),
        b.uav("e", hub=(15, 6, 1), delivery=(0, 7, 1), t_init=1.0, radius=0.4, wait=1.0),
        b.uav("s", hub=(7, 0, 1), delivery=(8, 15, 2), t_init=2.0, radius=0.4, wait=1.0),
        b.uav("n", hub=(9, 15, 1), delivery=(6, 0, 1), t_init=1.5, radius=0.4, wait=1.0),
    ]
    scenario = parse_scenario(_geo_scenario(uavs, safety_buffer=0.2))
    max_slice = 0.5
    wide = deconflicting_buffer(scenario, max_slice)
    assert wide > 1.0
    config = PlanConfig(planner="sfipp-st-reference", max_traffic_wait=40.0, time_limit=30.0)
    solution = plan(dataclasses.replace(scenario, safety_buffer=wide), config)
    assert solution.status == "solved"
    assert validate(scenario, solution).valid
    intents = _intents(scenario, solution, max_slice=max_slice)
    assert _intersecting_pairs(intents) == set()
    # the UAVs do meet: with volumes a little coarser than the buffer allows, some pair touches
    assert _intersecting_pairs(_intents(scenario, solution, max_slice=8.0))


def test_f3548_volumes_of_a_conflict_intersect(tmp_path: Path, capsys: Any) -> None:
    a = b.uav("a", hub=(0, 5, 1), delivery=(10, 5, 1), radius=0.5)
    c = b.uav("c", hub=(5, 0, 1), delivery=(5, 10, 1), radius=0.5)
    data = _geo_scenario([a, c])
    sol = b.solution(
        [
            b.path("a", b.roundtrip_rows((0, 5, 1), (10, 5, 1), 1.0, 2.0)),
            b.path("c", b.roundtrip_rows((5, 0, 1), (5, 10, 1), 1.0, 2.0)),
        ],
        status="failed",
    )
    scenario, solution = parse_scenario(data), parse_solution(sol)
    assert _intersecting_pairs(_intents(scenario, solution)) == {("a", "c")}

    args = _write(tmp_path, data, sol)
    out = tmp_path / "intents.json"
    assert main(["export", "f3548", *args, "-o", str(out)]) == 0
    assert "warning" in capsys.readouterr().err
    doc = json.loads(out.read_text())
    assert doc["format"] == "dtapp-f3548/1" and sorted(doc["operational_intents"]) == ["a", "c"]
    assert all(d["priority"] == 0 for d in doc["operational_intents"].values())
    strict = tmp_path / "strict.json"
    assert main(["export", "f3548", *args, "-o", str(strict), "--strict"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "invalid" in err and "separation" in err
    assert not strict.exists()


def test_f3548_no_fly_zones_become_constraints(tmp_path: Path) -> None:
    data, sol = _mixed_plan()
    data["no_fly_zones"] = [
        {
            "id": "z",
            "voxels": [[9, 9, 0]],
            "boxes": [[4, 8, 0, 6, 11, 2]],
            "t_start": 3.0,
            "t_end": 9.5,
        }
    ]
    out = tmp_path / "intents.json"
    assert main(["export", "f3548", *_write(tmp_path, data, sol), "-o", str(out)]) == 0
    zone = ImplicitDict.parse(json.loads(out.read_text())["constraints"]["z"], ConstraintDetails)
    assert len(zone.volumes) == 2
    boxes = _read_volumes(
        json.loads(json.dumps(zone.volumes)), LocalFrame(parse_scenario(data).grid.geo)
    )  # type: ignore[arg-type]
    box = boxes[0]
    assert box.outline.min(axis=0) == pytest.approx([3.5, 7.5], abs=1e-6)
    assert box.outline.max(axis=0) == pytest.approx([5.5, 10.5], abs=1e-6)
    assert (box.low, box.high) == pytest.approx((-0.5, 1.5))
    assert (box.start, box.end) == pytest.approx((3.0, 9.5))


def test_csv_round_trip(tmp_path: Path) -> None:
    data, sol = _mixed_plan()
    out = tmp_path / "traj.csv"
    assert main(["export", "csv", *_write(tmp_path, data, sol), "-o", str(out), "--rate", "4"]) == 0
    rows = list(csv.DictReader(io.StringIO(out.read_text())))
    assert list(rows[0]) == ["uav", "t", "x", "y", "z", "lat", "lng", "alt", "time"]
    keys = [(r["uav"], float(r["t"])) for r in rows]
    assert keys == sorted(keys) and len(set(keys)) == len(keys)
    origin = parse_time_origin(ORIGIN)
    frame = LocalFrame(parse_scenario(data).grid.geo)  # type: ignore[arg-type]
    for path in parse_solution(sol).paths:
        mine = [r for r in rows if r["uav"] == path.uav]
        t = np.array([float(r["t"]) for r in mine])
        xyz = np.array([[float(r[k]) for k in "xyz"] for r in mine])
        on_rate = np.isclose(
            (t - path.times[0]) * 4.0, np.rint((t - path.times[0]) * 4.0), atol=1e-6
        )
        duration = path.times[-1] - path.times[0]
        assert on_rate.sum() == math.floor(duration * 4.0 + 1e-9) + 1
        assert set(path.times.tolist()) <= set(t.tolist())
        for k, when in enumerate(path.times.tolist()):
            assert xyz[t.tolist().index(when)].tolist() == path.cells[k].astype(float).tolist()
        lat, _ = frame.to_wgs84(xyz[:, 0], xyz[:, 1])
        assert np.allclose([float(r["lat"]) for r in mine], lat, atol=1e-8)
        assert np.allclose([float(r["alt"]) for r in mine], GEO["alt_m"] + xyz[:, 2], atol=1e-3)
        stamp = relative_time(origin, parse_time_origin(mine[-1]["time"]))
        assert stamp == pytest.approx(t[-1], abs=1e-6)


def test_csv_without_geo_has_grid_columns_only(tmp_path: Path) -> None:
    data, sol = _mixed_plan()
    del data["grid"]["geo"], data["time_origin"]
    out = tmp_path / "traj.csv"
    assert main(["export", "csv", *_write(tmp_path, data, sol), "-o", str(out)]) == 0
    assert out.read_text().splitlines()[0] == "uav,t,x,y,z"


def test_sample_times_keep_every_row_and_the_fixed_rate() -> None:
    path = parse_solution(_mixed_plan()[1]).paths[0]
    times = sample_times(path, 10.0)
    assert np.all(np.diff(times) > 0) and times[0] == path.times[0] and times[-1] == path.times[-1]
    assert np.array_equal(positions_at(path, 1.0, path.times), path.cells.astype(float))


def test_qgc_missions_fly_the_turn_points_and_waits(tmp_path: Path) -> None:
    data, sol = _mixed_plan()
    data["uavs"][1]["mission"] = "outbound"
    sol["paths"][1]["waypoints"] = b.straight_rows((12, 12, 0), (12, 3, 3), 4.0, speed=0.8)
    folder = tmp_path / "missions"
    assert main(["export", "qgc", *_write(tmp_path, data, sol), "-o", str(folder)]) == 0
    scenario, solution = parse_scenario(data), parse_solution(sol)
    frame = LocalFrame(scenario.grid.geo)  # type: ignore[arg-type]
    for path in solution.paths:
        mission = json.loads((folder / f"{path.uav}.plan").read_text())
        assert mission["fileType"] == "Plan" and mission["groundStation"] == "QGroundControl"
        items = mission["mission"]["items"]
        assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))
        row = scenario.fleet.index[path.uav]
        delay = path.times[0] - scenario.fleet.t_init[row]
        if delay > 0:
            assert items[0]["command"] == 93 and items[0]["params"][0] == pytest.approx(delay)
            items = items[1:]
        assert items[0]["command"] == 22 and items[1]["command"] == 178
        assert items[1]["params"][1] == scenario.fleet.speed[row]
        assert items[-1]["command"] == 21
        home_alt = mission["mission"]["plannedHomePosition"][2]

        def cell(item: dict[str, Any], home_alt: float = home_alt) -> list[float]:
            lat, lng, rel = item["params"][4:7]
            east, north = frame.from_wgs84(lat, lng)
            return [float(east), float(north), home_alt + rel - GEO["alt_m"]]

        assert cell(items[0]) == pytest.approx(path.cells[0].tolist(), abs=1e-6)
        end = (
            scenario.fleet.delivery[row]
            if scenario.fleet.outbound[row]
            else scenario.fleet.hub[row]
        )
        assert cell(items[-1]) == pytest.approx(end.tolist(), abs=1e-6)
        points = [i for i in items if i["command"] == 16]
        holds = sum(i["params"][0] for i in points)
        assert holds == pytest.approx(wait_time(path))
        # every waypoint is a path voxel, in path order, and every turn has one
        visited = [tuple(c) for c in path.cells.tolist()]
        at = 0
        for item in points:
            at = visited.index(tuple(np.rint(cell(item)).astype(int).tolist()), at)
        steps = np.diff(path.cells, axis=0)
        moves = steps[np.any(steps != 0, axis=1)]
        turns = int(np.sum(np.any(moves[1:] != moves[:-1], axis=1)))
        assert len(points) >= turns + 1
    assert mission["mission"]["items"][-1]["command"] == 21


def test_qgc_straight_run_is_one_leg(tmp_path: Path) -> None:
    data = _geo_scenario([b.uav("u", hub=(1, 1, 0), delivery=(9, 1, 0), mission="outbound")])
    sol = b.solution([b.path("u", b.straight_rows((1, 1, 0), (9, 1, 0), 1.0))])
    folder = tmp_path / "m"
    assert main(["export", "qgc", *_write(tmp_path, data, sol), "-o", str(folder)]) == 0
    items = json.loads((folder / "u.plan").read_text())["mission"]["items"]
    assert [i["command"] for i in items] == [22, 178, 16, 21]


@pytest.mark.parametrize("kind", ["f3548", "qgc"])
def test_export_without_geo_names_grid_geo(tmp_path: Path, capsys: Any, kind: str) -> None:
    data, sol = _mixed_plan()
    del data["grid"]["geo"]
    out = tmp_path / "out"
    assert main(["export", kind, *_write(tmp_path, data, sol), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "grid.geo" in err and "Traceback" not in err
    assert not out.exists()


def test_f3548_without_time_origin_names_it(tmp_path: Path, capsys: Any) -> None:
    data, sol = _mixed_plan()
    del data["time_origin"]
    out = tmp_path / "out.json"
    assert main(["export", "f3548", *_write(tmp_path, data, sol), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("dtapp: error: time_origin")
    assert not out.exists()


def test_unknown_kind_and_bad_flags_are_usage_errors(tmp_path: Path, capsys: Any) -> None:
    args = _write(tmp_path, *_mixed_plan())
    assert main(["export", "kml", *args, "-o", str(tmp_path / "x")]) == 2
    assert "invalid choice" in capsys.readouterr().err
    assert main(["export", "csv", *args, "-o", str(tmp_path / "x"), "--rate", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--rate" in err
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert main(["export", "qgc", *args, "-o", str(afile)]) == 2
    assert "not a folder" in capsys.readouterr().err and afile.read_text() == "x"


def test_path_with_time_going_backwards_is_refused(tmp_path: Path, capsys: Any) -> None:
    data, sol = _mixed_plan()
    sol["paths"][0]["waypoints"][2][3] = 0.5
    out = tmp_path / "traj.csv"
    assert main(["export", "csv", *_write(tmp_path, data, sol), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "paths[0].waypoints[2]" in err and err.count("\n") == 1
    assert not out.exists()
