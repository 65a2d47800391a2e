"""``dtapp import`` (CityJSON, MovingAI 2D / 3D, GeoJSON no-fly zones) and ``generate --map``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from dtapp import PlanConfig, plan, validate
from dtapp.cli import main
from dtapp.formats import load_scenario
from dtapp.geodesy import LocalFrame
from dtapp.imports.voxels import boxes_to_mask, mask_to_boxes, points_in_rings
from dtapp.model import Scenario

FIXTURES = Path(__file__).parent / "fixtures" / "imports"
DATA = Path(__file__).resolve().parents[2] / "shared" / "data"


def shared(relative: str) -> Path:
    path = DATA / relative
    if not path.exists():
        pytest.skip(f"{path} is not available")
    return path


def run_import(tmp_path: Path, *args: str) -> Scenario:
    out = tmp_path / "out.json"
    assert main(["import", *args, "-o", str(out)]) == 0
    scenario = load_scenario(out)
    assert len(scenario.fleet) == 0
    return scenario


def blocked(scenario: Scenario) -> set[tuple[int, ...]]:
    return {tuple(v) for v in np.argwhere(scenario.obstacle_mask).tolist()}


def refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], *args: str) -> str:
    """Run an import that must fail: exit 2, one line on stderr, no output file."""
    out = tmp_path / "refused.json"
    assert main(["import", *args, "-o", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    assert not out.exists()
    return err


# ----------------------------------------------------------------------------- boxes


def test_boxes_are_disjoint_and_cover_the_occupancy_exactly() -> None:
    rng = np.random.default_rng(3)
    for _ in range(200):
        shape = tuple(int(v) for v in rng.integers(1, 9, 3))
        mask = rng.random(shape) < rng.random()
        boxes = mask_to_boxes(mask)
        count = np.zeros(shape, np.int64)
        for x0, y0, z0, x1, y1, z1 in boxes.tolist():
            assert x0 < x1 and y0 < y1 and z0 < z1
            count[x0:x1, y0:y1, z0:z1] += 1
        assert np.array_equal(count > 0, mask)
        assert count.max(initial=0) <= 1


def test_boxes_merge_a_solid_block_into_one() -> None:
    mask = np.zeros((6, 5, 4), bool)
    mask[1:4, 2:5, 0:3] = True
    assert mask_to_boxes(mask).tolist() == [[1, 2, 0, 4, 5, 3]]
    assert np.array_equal(boxes_to_mask(mask_to_boxes(mask), mask.shape), mask)


def test_points_in_rings_counts_holes_out() -> None:
    outer = np.array([[0, 0], [4, 0], [4, 4], [0, 4], [0, 0]], float)
    hole = np.array([[1, 1], [3, 1], [3, 3], [1, 3], [1, 1]], float)
    px = np.array([0.5, 2.0, 3.5, 5.0])
    py = np.array([0.5, 2.0, 3.5, 2.0])
    assert points_in_rings(px, py, [outer, hole]).tolist() == [True, False, True, False]


# ----------------------------------------------------------------------------- cityjson


def test_cityjson_fixture_gives_the_exact_voxels_and_origin(tmp_path: Path) -> None:
    from pyproj import Transformer

    s = run_import(tmp_path, "cityjson", str(FIXTURES / "two_buildings.city.json"))
    # extent 12 m x 8 m at 2 m; ceiling 5 m + 10 m -> layers 0..7
    assert s.grid.shape == (6, 4, 8) and s.grid.voxel_size == 2.0 and s.grid.corner_cutting
    part = {(x, 0, z) for x in (0, 1) for z in range(3)}  # BuildingPart: 5 m high
    lod2 = {(x, y, z) for x, y in ((3, 1), (4, 1), (3, 2)) for z in range(2)}  # L, 3.5 m
    assert blocked(s) == part | lod2
    lng, lat = Transformer.from_crs("EPSG:28992", "EPSG:4326", always_xy=True).transform(
        85001.0, 447501.0
    )
    assert s.grid.geo is not None
    assert s.grid.geo.lat == pytest.approx(lat, abs=1e-9)
    assert s.grid.geo.lng == pytest.approx(lng, abs=1e-9)
    assert s.grid.geo.alt_m == pytest.approx(-0.5)
    assert s.name == "two_buildings.city"


def test_cityjson_flags_set_voxel_size_ceiling_and_name(tmp_path: Path) -> None:
    path = str(FIXTURES / "two_buildings.city.json")
    s = run_import(tmp_path, "cityjson", path, "--voxel-size", "4", "--ceiling", "3", "--name", "m")
    assert s.grid.shape == (3, 2, 1) and s.name == "m"
    assert blocked(s) == {(0, 0, 0)}


def test_delft_buildings_are_all_drawn_near_delft(tmp_path: Path) -> None:
    path = shared("cityjson/delft.json")
    s = run_import(tmp_path, "cityjson", str(path))
    data = json.loads(path.read_text())
    scale, translate = data["transform"]["scale"], data["transform"]["translate"]
    vertices = np.asarray(data["vertices"], float) * scale + translate
    buildings = [o for o in data["CityObjects"].values() if o["type"] == "Building"]
    assert len(buildings) == 160
    mask = s.obstacle_mask
    footprint = mask[:, :, 0]
    size = s.grid.voxel_size
    for building in buildings:
        ids = np.unique(np.asarray(_flatten(building["geometry"][0]["boundaries"]), np.int64))
        cx, cy = vertices[ids, :2].mean(axis=0)
        i = math.floor((cx - vertices[:, 0].min()) / size)
        j = math.floor((cy - vertices[:, 1].min()) / size)
        assert footprint[max(0, i - 1) : i + 2, max(0, j - 1) : j + 2].any(), building
    # roughly 5% of the district's ground is covered, every building 1-5 layers high
    assert 0.02 < footprint.mean() < 0.15
    assert 1000 < int(mask.sum()) < 20000
    assert not mask[:, :, -3:].any()
    assert s.grid.geo is not None
    assert s.grid.geo.lat == pytest.approx(52.0, abs=0.05)
    assert s.grid.geo.lng == pytest.approx(4.36, abs=0.05)


def _flatten(value: object) -> list[int]:
    if isinstance(value, int):
        return [value]
    assert isinstance(value, list)
    return [i for item in value for i in _flatten(item)]


def test_cityjson_bad_input_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"type": "FeatureCollection"}))
    assert "type: must be 'CityJSON'" in refused(tmp_path, capsys, "cityjson", str(bad))
    data = json.loads((FIXTURES / "two_buildings.city.json").read_text())
    data["metadata"]["referenceSystem"] = "local"
    bad.write_text(json.dumps(data))
    assert "metadata.referenceSystem" in refused(tmp_path, capsys, "cityjson", str(bad))
    data["metadata"] = {}
    data["CityObjects"]["b2"]["geometry"][1]["boundaries"] = [[[0, 1, 99999]]]
    bad.write_text(json.dumps(data))
    assert "CityObjects.b2.geometry" in refused(tmp_path, capsys, "cityjson", str(bad))
    path = str(FIXTURES / "two_buildings.city.json")
    err = refused(tmp_path, capsys, "cityjson", path, "--voxel-size", "0.001")
    assert "--voxel-size" in err


# ----------------------------------------------------------------------------- movingai 2D


def test_movingai_fixture_gives_the_exact_voxels(tmp_path: Path) -> None:
    path = str(FIXTURES / "tiny.map")
    s = run_import(
        tmp_path, "movingai", path, "--voxel-size", "2", "--height", "4", "--tree-height", "2"
    )
    assert s.grid.shape == (6, 4, 8)  # ceiling 4 + 10 m -> layers 0..7
    # rows are drawn north up: row r is y = 3 - r; '@' 3 layers, 'T' 2, 'W' free
    buildings = [(2, 3), (3, 3), (2, 2), (3, 2), (4, 0)]
    expected = {(x, y, z) for x, y in buildings for z in range(3)} | {(5, 2, 0), (5, 2, 1)}
    assert blocked(s) == expected


def test_movingai_seed_draws_one_height_per_block(tmp_path: Path) -> None:
    path = str(FIXTURES / "tiny.map")
    args = ["--seed", "5", "--min-height", "3", "--max-height", "20", "--ceiling", "40"]
    s = run_import(tmp_path, "movingai", path, *args)
    height = s.obstacle_mask.sum(axis=2)
    block = [height[2, 3], height[3, 3], height[2, 2], height[3, 2]]
    assert len(set(block)) == 1
    for h in (block[0], height[4, 0]):
        assert 4 <= h <= 21  # layers of a 3..20 m building at 1 m voxels
    again = run_import(tmp_path, "movingai", path, *args)
    assert np.array_equal(again.obstacle_mask, s.obstacle_mask)


def test_berlin_map_matches_its_blocked_cells(tmp_path: Path) -> None:
    path = shared("movingai/Berlin_1_256.map")
    s = run_import(tmp_path, "movingai", str(path), "--height", "12")
    rows = path.read_text().splitlines()[4:]
    cells = np.array([list(r) for r in rows])[::-1].T
    assert s.grid.shape[:2] == (256, 256)
    assert np.array_equal(s.obstacle_mask[:, :, 0], np.isin(cells, ["@", "O", "T"]))
    assert np.array_equal(s.obstacle_mask[:, :, 12], np.isin(cells, ["@", "O"]))
    assert not s.obstacle_mask[:, :, 13:].any()


def test_movingai_bad_terrain_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheight 2\nwidth 3\nmap\n...\n.x.\n")
    assert "line 6: unknown terrain 'x'" in refused(tmp_path, capsys, "movingai", str(bad))
    bad.write_text("type octile\nheight 3\nwidth 3\nmap\n...\n...\n")
    assert "header says height 3" in refused(tmp_path, capsys, "movingai", str(bad))


# ----------------------------------------------------------------------------- movingai 3D


def test_movingai3d_fixture_gives_the_exact_voxels(tmp_path: Path) -> None:
    s = run_import(tmp_path, "movingai3d", str(FIXTURES / "tiny.3dmap"))
    assert s.grid.shape == (4, 3, 5) and not s.grid.corner_cutting
    assert blocked(s) == {(0, 0, 0), (1, 0, 0), (3, 2, 4), (1, 1, 2)}


@pytest.mark.parametrize("name", ["Simple", "Complex"])
def test_movingai3d_shared_maps_block_exactly_the_listed_voxels(tmp_path: Path, name: str) -> None:
    path = shared(f"movingai3d/{name}.3dmap")
    s = run_import(tmp_path, "movingai3d", str(path))
    lines = path.read_text().split("\n")
    shape = tuple(int(v) for v in lines[0].split()[1:])
    listed = np.zeros(shape, bool)
    cells = np.array([line.split() for line in lines[1:] if line.strip()], np.int64)
    listed[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    assert s.grid.shape == shape
    assert np.array_equal(s.obstacle_mask, listed)


def test_movingai3d_bad_input_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.3dmap"
    bad.write_text("voxel 4 3 5\n0 0 0\n1 a 0\n")
    assert "line 3:" in refused(tmp_path, capsys, "movingai3d", str(bad))
    bad.write_text("voxel 4 3 5\n0 0 0\n1 0\n")
    assert "three integers" in refused(tmp_path, capsys, "movingai3d", str(bad))
    bad.write_text("voxel 4 3 5\n0 3 0\n")
    assert "outside the grid" in refused(tmp_path, capsys, "movingai3d", str(bad))
    bad.write_text("voxels 4 3\n")
    assert "line 1" in refused(tmp_path, capsys, "movingai3d", str(bad))


# ----------------------------------------------------------------------------- geojson NFZs


def merge_zones(tmp_path: Path, zones: Path, base: Path) -> Scenario:
    return run_import_with(tmp_path, "geojson-nfz", str(zones), "--scenario", str(base))


def run_import_with(tmp_path: Path, *args: str) -> Scenario:
    out = tmp_path / "merged.json"
    assert main(["import", *args, "-o", str(out)]) == 0
    return load_scenario(out)


def test_geojson_zones_give_the_exact_voxels_and_windows(tmp_path: Path) -> None:
    s = merge_zones(tmp_path, FIXTURES / "zones.geojson", FIXTURES / "geo_base.json")
    assert len(s.fleet) == 1 and s.obstacle_mask.sum() == 12  # the base is kept
    zones = {z.id: z for z in s.no_fly_zones}
    assert list(zones) == ["nfz-0", "ZONE-A", "ring-zone"]  # features[2] lies off the grid
    a = zones["ZONE-A"]
    # drawn over 12..38 m east, 7..33 m north, 10..30 m AGL; 5 m voxels
    expected_a = np.zeros(s.grid.shape, bool)
    expected_a[3:8, 2:7, 2:7] = True
    assert np.array_equal(a.region.mask(s.grid.shape), expected_a)
    assert (a.t_start, a.t_end) == (120.0, 600.0)
    ring = zones["ring-zone"]
    expected_ring = np.zeros(s.grid.shape, bool)
    expected_ring[11:20, 11:20, 0:4] = True  # up to 50 ft = 15.24 m
    expected_ring[14:17, 14:17, :] = False  # the hole
    assert np.array_equal(ring.region.mask(s.grid.shape), expected_ring)
    assert (ring.t_start, ring.t_end) == (30.0, 90.0)


def test_geojson_zone_columns_round_trip_through_wgs84(tmp_path: Path) -> None:
    from matplotlib.path import Path as Polygon

    s = merge_zones(tmp_path, FIXTURES / "zones.geojson", FIXTURES / "geo_base.json")
    features = json.loads((FIXTURES / "zones.geojson").read_text())["features"]
    assert s.grid.geo is not None
    frame = LocalFrame(s.grid.geo)
    nx, ny, _ = s.grid.shape
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    lat, lng = frame.to_wgs84(ii * s.grid.voxel_size, jj * s.grid.voxel_size)
    points = np.column_stack([lng.ravel(), lat.ravel()])
    for zone, feature in zip(s.no_fly_zones[1:], features, strict=False):
        geometry = feature["geometry"]
        polygons = (
            [geometry["coordinates"]] if geometry["type"] == "Polygon" else geometry["coordinates"]
        )
        inside = np.zeros(len(points), bool)
        for rings in polygons:
            inside_polygon = np.zeros(len(points), bool)
            for ring in rings:
                inside_polygon ^= Polygon(np.asarray(ring)).contains_points(points)
            inside |= inside_polygon
        columns = zone.region.mask(s.grid.shape).any(axis=2).ravel()
        assert columns.any()
        assert np.array_equal(columns, inside), zone.id


def test_geojson_bad_input_names_the_feature(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = json.loads((FIXTURES / "geo_base.json").read_text())
    zones = json.loads((FIXTURES / "zones.geojson").read_text())
    base_path, zones_path = tmp_path / "base.json", tmp_path / "zones.geojson"

    def fails(base_data: dict[str, object], zone_data: dict[str, object]) -> str:
        base_path.write_text(json.dumps(base_data))
        zones_path.write_text(json.dumps(zone_data))
        args = ("geojson-nfz", str(zones_path), "--scenario", str(base_path))
        return refused(tmp_path, capsys, *args)

    no_origin = {k: v for k, v in base.items() if k != "time_origin"}
    err = fails(no_origin, zones)
    assert "features[0].properties.startDateTime: " in err and "time_origin" in err
    broken = json.loads(json.dumps(zones))
    broken["features"][0]["properties"]["endDateTime"] = "tomorrow"
    assert "features[0].properties.endDateTime: must be an RFC 3339" in fails(base, broken)
    broken = json.loads(json.dumps(zones))
    del broken["features"][1]["properties"]["t_end"]
    assert "features[1].properties.t_end" in fails(base, broken)
    broken = json.loads(json.dumps(zones))
    broken["features"][1]["geometry"]["type"] = "LineString"
    assert "features[1].geometry.type" in fails(base, broken)
    broken = json.loads(json.dumps(zones))
    broken["features"][1]["id"] = "nfz-0"
    assert "features[1]: zone id 'nfz-0' is already used" in fails(base, broken)
    grid = {k: v for k, v in base["grid"].items() if k != "geo"}
    assert fails({**base, "grid": grid}, zones).startswith("dtapp: error: grid.geo:")


# ----------------------------------------------------------------------------- generate --map


def generate_on(tmp_path: Path, kind: str, map_path: Path, *args: str) -> Scenario:
    out = tmp_path / f"{kind}-fleet.json"
    rc = main(["generate", kind, "--map", str(map_path), *args, "-o", str(out)])
    assert rc == 0
    return load_scenario(out)


def check_on_map(s: Scenario, base: Scenario) -> None:
    from scipy import ndimage

    assert s.grid == base.grid and np.array_equal(s.obstacle_mask, base.obstacle_mask)
    labels, _ = ndimage.label(~s.obstacle_mask, np.ones((3, 3, 3)))
    cells = np.concatenate([s.fleet.hub, s.fleet.delivery])
    assert len(np.unique(labels[cells[:, 0], cells[:, 1], cells[:, 2]])) == 1
    assert labels[cells[0, 0], cells[0, 1], cells[0, 2]] > 0
    below = np.where(cells[:, 2] > 0, cells[:, 2] - 1, 0)
    on_something = (cells[:, 2] == 0) | s.obstacle_mask[cells[:, 0], cells[:, 1], below]
    assert on_something.all()


def test_generate_mcs_on_an_imported_map_plans_validly(tmp_path: Path) -> None:
    map_path = tmp_path / "blocks.json"
    main(["import", "movingai", str(FIXTURES / "blocks.map"), "--height", "3", "-o", str(map_path)])
    base = load_scenario(map_path)
    s = generate_on(tmp_path, "mcs", map_path, "--agents", "5", "--nfz", "1", "--seed", "2")
    check_on_map(s, base)
    assert len(s.fleet) == 5 and len(s.no_fly_zones) == 1
    assert s.name == "blocks-mcs-5-nfz1-seed2"
    assert np.isfinite(s.fleet.deadline).all()  # a height map: the bound exists
    solution = plan(s, PlanConfig(time_limit=30.0, max_iterations=20))
    report = validate(s, solution)
    assert report.valid, report.violations[:3]
    assert report.n_paths == 5


def test_generate_city_on_an_imported_map_keeps_the_map(tmp_path: Path) -> None:
    map_path = tmp_path / "blocks.json"
    main(["import", "movingai", str(FIXTURES / "blocks.map"), "--seed", "1", "-o", str(map_path)])
    base = load_scenario(map_path)
    s = generate_on(tmp_path, "city", map_path, "--agents", "12", "--nfz", "2")
    check_on_map(s, base)
    hubs = np.unique(s.fleet.hub, axis=0)
    assert 1 <= len(hubs) <= 3 and (hubs[:, 2] == 0).all()
    assert [z.id for z in s.no_fly_zones] == ["nfz-0", "nfz-1"]


def test_generate_on_a_voxel_map_without_a_bound_has_no_limits(tmp_path: Path) -> None:
    map_path = tmp_path / "voxels.json"
    main(["import", "movingai3d", str(FIXTURES / "tiny.3dmap"), "-o", str(map_path)])
    s = generate_on(tmp_path, "mcs", map_path, "--agents", "4")
    check_on_map(s, load_scenario(map_path))
    assert np.isnan(s.fleet.deadline).all() and np.isnan(s.fleet.endurance).all()


def test_generate_city_on_delft(tmp_path: Path) -> None:
    map_path = tmp_path / "delft.json"
    assert (
        main(["import", "cityjson", str(shared("cityjson/delft.json")), "-o", str(map_path)]) == 0
    )
    base = load_scenario(map_path)
    s = generate_on(tmp_path, "city", map_path, "--agents", "10", "--nfz", "2")
    check_on_map(s, base)
    assert s.grid.geo == base.grid.geo and len(s.fleet) == 10
    assert s.name == "delft-city-10-nfz2-seed0"
