"""``dtapp show``: the scene data, the self-contained HTML page (in headless Chromium), the PNG
report, and bad input."""

from __future__ import annotations

import io
import json
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from dtapp.boxes import mask_to_boxes as merge_boxes
from dtapp.cli import main
from dtapp.formats import parse_scenario, parse_solution
from dtapp.viewer import html as viewer_html
from dtapp.viewer.scene import build_scene, simplify_path
from tests import builders as b
from tests.browser import distinct_colours, open_browser, open_page, screenshot

IDS = ("u0", "u1", "u<2>")
NFZ = {"id": "nfz-a", "boxes": [[2, 6, 0, 5, 10, 3]], "t_start": 5.0, "t_end": 15.0}


def scenario_data() -> dict[str, Any]:
    """Two buildings (one given as voxels), an NFZ, and three UAVs; u<2> tests escaping."""
    uavs = [
        b.uav("u0", (1, 1, 0), (10, 1, 0)),
        b.uav("u1", (10, 3, 0), (1, 3, 0)),
        b.uav("u<2>", (1, 8, 0), (10, 8, 1), radius=0.3),
    ]
    return b.scenario(
        uavs,
        shape=(12, 10, 4),
        obstacles={"boxes": [[4, 4, 0, 6, 6, 3]], "voxels": [[8, 5, 0], [8, 5, 1]]},
        no_fly_zones=[NFZ],
    )


def solution_data() -> dict[str, Any]:
    """u0 and u1 take off at t=1; u<2> at t=3, flying through the NFZ while it is active."""
    return b.solution(
        [
            b.path("u0", b.roundtrip_rows((1, 1, 0), (10, 1, 0), 1.0, 2.0)),
            b.path("u1", b.roundtrip_rows((10, 3, 0), (1, 3, 0), 1.0, 2.0)),
            b.path("u<2>", b.roundtrip_rows((1, 8, 0), (10, 8, 1), 3.0, 2.0)),
        ]
    )


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("viewer")
    out = {"scenario": folder / "scenario.json", "solution": folder / "solution.json"}
    out["scenario"].write_text(json.dumps(scenario_data()))
    out["solution"].write_text(json.dumps(solution_data()))
    return out


@pytest.fixture(scope="module")
def page_file(files: dict[str, Path]) -> Path:
    target = files["scenario"].parent / "plan.html"
    assert main(["show", str(files["scenario"]), str(files["solution"]), "-o", str(target)]) == 0
    return target


def scene() -> Any:
    return build_scene(parse_scenario(scenario_data()), parse_solution(solution_data()))


# ----------------------------------------------------------------------------- scene


def test_merged_boxes_cover_every_obstacle_voxel_exactly_once() -> None:
    rng = np.random.default_rng(3)
    mask = rng.random((9, 7, 5)) < 0.45
    mask[2:6, 1:5, 0:4] = True  # a solid block among the noise
    boxes = merge_boxes(mask)
    cover = np.zeros(mask.shape, np.int64)
    for x0, y0, z0, x1, y1, z1 in boxes.tolist():
        assert x1 > x0 and y1 > y0 and z1 > z0
        cover[x0:x1, y0:y1, z0:z1] += 1
    assert np.array_equal(cover, mask.astype(np.int64))
    assert len(boxes) < mask.sum()
    solid = np.zeros((6, 6, 4), np.bool_)
    solid[1:5, 2:6, 0:3] = True
    assert merge_boxes(solid).tolist() == [[1, 2, 0, 5, 6, 3]]
    assert merge_boxes(np.zeros((3, 3, 3), np.bool_)).shape == (0, 6)


def test_simplified_track_keeps_the_motion_exactly() -> None:
    rows = b.roundtrip_rows((0, 0, 0), (6, 2, 1), 1.0, 3.0)
    cells = np.array([r[:3] for r in rows], np.int64)
    times = np.array([r[3] for r in rows], np.float64)
    # split the delivery hover into three rows: still one hover
    at = int(np.flatnonzero(np.all(cells == [6, 2, 1], axis=1))[0])
    cells = np.insert(cells, at + 1, [[6, 2, 1], [6, 2, 1]], axis=0)
    times = np.insert(times, at + 1, [times[at] + 1.0, times[at] + 2.0])
    keep = simplify_path(cells, times)
    assert len(keep) < len(times)
    assert keep[0] == 0 and keep[-1] == len(times) - 1
    for t in np.linspace(times[0], times[-1], 97):
        expected = np.array([np.interp(t, times, cells[:, a]) for a in range(3)])
        got = np.array([np.interp(t, times[keep], cells[keep, a]) for a in range(3)])
        assert np.allclose(got, expected, atol=1e-9), t


def test_scene_holds_tracks_zones_and_the_validators_marks() -> None:
    s = scene()
    assert s.uav_ids == IDS
    assert [t.uav for t in s.tracks] == list(IDS)
    assert len(s.obstacles) == 2  # the box, and the two voxels merged into one column
    assert [(z.id, z.t_start, z.t_end) for z in s.zones] == [("nfz-a", 5.0, 15.0)]
    nfz = [m for m in s.marks if m.rule == "nfz"]
    assert len(nfz) == 1 and nfz[0].uavs == ("u<2>",) and nfz[0].position is not None
    assert s.tracks[2].takeoff_delay == pytest.approx(3.0 - 1.0)
    assert s.tracks[0].position_at(0.5) is None  # before take-off
    assert s.tracks[0].position_at(float(s.tracks[0].times[-1])) is None  # landed
    assert s.tracks[0].position_at(2.0) == pytest.approx([1.0 + 1.0, 1.0, 0.0])


def test_max_uavs_keeps_the_first_uavs_only() -> None:
    s = build_scene(parse_scenario(scenario_data()), parse_solution(solution_data()), max_uavs=2)
    assert s.uav_ids == IDS[:2]
    assert [t.uav for t in s.tracks] == list(IDS[:2])
    assert not [m for m in s.marks if "u<2>" in m.uavs]
    assert "first 2 UAVs" in s.summary


# ----------------------------------------------------------------------------- HTML


def test_html_is_self_contained_and_names_every_uav(page_file: Path) -> None:
    text = page_file.read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]*\bsrc\s*=", text, re.IGNORECASE)
    assert not re.search(r"<link[^>]*\bhref\s*=\s*[\"']?https?:", text, re.IGNORECASE)
    assert re.search(r"plotly\.js v\d", text)  # the library itself is inlined
    assert "Plotly.newPlot" in text
    payload = re.search(r'<script type="application/json" id="dtapp-data">(.*?)</script>', text)
    assert payload is not None
    data = json.loads(payload.group(1))
    assert [u["id"] for u in data["uavs"]] == list(IDS)
    assert "u&lt;2&gt;" in text and "<2>" not in text.replace('"id":"u<2>"', "")


def test_html_draws_obstacles_as_one_mesh_and_each_nfz_as_its_own() -> None:
    s = scene()
    figure, roles = viewer_html.build_figure(s)
    meshes = [t for t in figure.data if t.type == "mesh3d"]
    obstacles = [t for t in meshes if t.name.startswith("obstacles")]
    assert len(obstacles) == 1
    assert len(obstacles[0].i) == 12 * len(s.obstacles)
    assert len(obstacles[0].x) == 8 * len(s.obstacles)
    assert roles["zones"] == [k for k, t in enumerate(figure.data) if "nfz-a" in (t.name or "")]
    assert figure.data[roles["spheres"]].type == "mesh3d"
    assert figure.data[roles["centres"]].type == "scatter3d"
    lines = [t for t in figure.data if t.type == "scatter3d" and t.mode == "lines"]
    assert len(lines) == len(IDS)


def test_many_paths_share_one_trace_with_gaps(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(viewer_html, "PER_UAV_TRACES_MAX", 2)
    s = scene()
    figure, _ = viewer_html.build_figure(s)
    lines = [t for t in figure.data if t.type == "scatter3d" and t.mode == "lines"]
    assert len(lines) == 1
    x = np.asarray(lines[0].x, np.float64)
    assert int(np.isnan(x).sum()) == len(IDS)
    assert len(lines[0].line.color) == len(x)
    assert set(lines[0].line.color) == {t.colour for t in s.tracks}


def test_unit_sphere_is_closed_and_round() -> None:
    x, y, z, faces = viewer_html.unit_sphere()
    assert 20 <= len(x) <= 40
    assert np.allclose(np.sqrt(x**2 + y**2 + z**2), 1.0)
    edges: dict[tuple[int, int], int] = {}
    for tri in faces.tolist():
        for a, c in ((0, 1), (1, 2), (2, 0)):
            key = (min(tri[a], tri[c]), max(tri[a], tri[c]))
            edges[key] = edges.get(key, 0) + 1
    assert set(edges.values()) == {2}  # every edge shared by two triangles: no holes


# ----------------------------------------------------------------------------- browser


@pytest.fixture(scope="module")
def browser_page(page_file: Path) -> Iterator[Any]:
    with open_browser() as browser:
        loaded = open_page(browser, page_file)
        loaded.page.wait_for_function("window.dtappViewer !== undefined", timeout=90_000)
        loaded.page.wait_for_timeout(300)
        yield loaded


def _centres(page: Any) -> list[list[float | None]]:
    return page.evaluate(
        """() => { const gd = document.getElementById('dtapp-plot');
                   const t = gd.data[window.dtappViewer.data.traces.centres];
                   return [Array.from(t.x), Array.from(t.y), Array.from(t.z)]; }"""
    )


def _sphere_vertices(page: Any) -> list[float]:
    return page.evaluate(
        """() => { const gd = document.getElementById('dtapp-plot');
                   const t = gd.data[window.dtappViewer.data.traces.spheres];
                   return Array.from(t.x).concat(Array.from(t.y), Array.from(t.z)); }"""
    )


def _slide_to(page: Any, t: float) -> None:
    page.evaluate(
        """(t) => { const s = document.getElementById('dtapp-time');
                    s.value = String(t); s.dispatchEvent(new Event('input')); }""",
        t,
    )
    page.wait_for_timeout(400)  # let WebGL draw the frame before a screenshot


def test_page_loads_without_errors_and_draws_the_3d_plot(browser_page: Any) -> None:
    pixels = screenshot(browser_page.page, "#dtapp-plot")
    assert pixels.shape[0] > 300 and pixels.shape[1] > 300
    assert distinct_colours(pixels) > 300  # shaded meshes, lines, axes: not a blank canvas
    assert browser_page.errors == []


def test_slider_moves_the_uavs_to_their_interpolated_positions(browser_page: Any) -> None:
    page, s = browser_page.page, scene()
    _slide_to(page, 4.0)
    before_vertices, before_pixels = _sphere_vertices(page), screenshot(page, "#dtapp-plot")
    _slide_to(page, 9.5)
    after_vertices, after_pixels = _sphere_vertices(page), screenshot(page, "#dtapp-plot")
    assert before_vertices != after_vertices
    assert (before_pixels != after_pixels).any(axis=2).sum() > 50
    xs, ys, zs = _centres(page)
    for k, track in enumerate(s.tracks):
        expected = track.position_at(9.5)
        assert expected is not None
        assert [xs[k], ys[k], zs[k]] == pytest.approx(expected.tolist(), abs=1e-3)
    assert page.evaluate("window.dtappViewer.time()") == pytest.approx(9.5)
    assert browser_page.errors == []


def test_uavs_not_in_the_air_are_hidden(browser_page: Any) -> None:
    page = browser_page.page
    _slide_to(page, 2.0)  # u0 and u1 are flying, u<2> takes off at t=3
    xs, _, _ = _centres(page)
    assert xs[0] is not None and xs[1] is not None and xs[2] is None
    n_vertices = len(viewer_html.unit_sphere()[0])
    assert len(_sphere_vertices(page)) == 3 * 2 * n_vertices
    radius_u0 = max(_sphere_vertices(page)[:n_vertices]) - xs[0]
    assert radius_u0 == pytest.approx(0.5, abs=1e-3)  # the UAV's real radius
    page.evaluate("window.dtappViewer.setTime(1e9)")  # clamped to the last landing: all gone
    assert _centres(page)[0] == [None, None, None]


def test_nfz_is_shaded_only_while_active(browser_page: Any) -> None:
    page = browser_page.page

    def opacity() -> float:
        return float(
            page.evaluate(
                """() => { const gd = document.getElementById('dtapp-plot');
                   return gd.data[window.dtappViewer.data.traces.zones[0]].opacity; }"""
            )
        )

    _slide_to(page, 2.0)
    assert opacity() == pytest.approx(viewer_html.ZONE_IDLE_OPACITY)
    _slide_to(page, 15.0)  # closed window: still active at t_end
    assert opacity() == pytest.approx(viewer_html.ZONE_ACTIVE_OPACITY)
    _slide_to(page, 15.5)
    assert opacity() == pytest.approx(viewer_html.ZONE_IDLE_OPACITY)
    assert browser_page.errors == []


# ----------------------------------------------------------------------------- PNG


def _png(path: Path) -> Any:
    from PIL import Image

    image = Image.open(io.BytesIO(path.read_bytes()))
    image.load()
    return image


def test_png_report_is_a_full_size_picture(files: dict[str, Path]) -> None:
    from dtapp.viewer.picture import HEIGHT_PX, WIDTH_PX

    target = files["scenario"].parent / "report.png"
    argv = ["show", str(files["scenario"]), str(files["solution"]), "-o", str(target)]
    assert main([*argv, "--title", "three UAVs"]) == 0
    image = _png(target)
    assert image.format == "PNG"
    assert image.size == (WIDTH_PX, HEIGHT_PX)
    pixels = np.asarray(image.convert("RGB"))
    assert distinct_colours(pixels) > 100
    red = (pixels[:, :, 0] > 200) & (pixels[:, :, 1] < 60) & (pixels[:, :, 2] < 60)
    assert red.sum() > 10  # the NFZ violation's cross
    assert sorted(p.name for p in target.parent.glob(".report.png.*")) == []


def test_map_alone_is_drawn_without_a_solution(files: dict[str, Path], tmp_path: Path) -> None:
    png, page = tmp_path / "map.PNG", tmp_path / "map.html"
    assert main(["show", str(files["scenario"]), "-o", str(png)]) == 0
    assert main(["show", str(files["scenario"]), "-o", str(page)]) == 0
    assert distinct_colours(np.asarray(_png(png).convert("RGB"))) > 50
    text = page.read_text(encoding="utf-8")
    assert "no plan" in text and "nfz-a" in text


# ----------------------------------------------------------------------------- bad input


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err
    return err


def test_wrong_suffix_is_one_line_and_writes_nothing(
    files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "plan.svg"
    assert main(["show", str(files["scenario"]), "-o", str(target)]) == 2
    err = _one_line_error(capsys)
    assert "-o/--output" in err and ".svg" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".html", ".png"])
def test_unreadable_solution_is_one_line_and_writes_nothing(
    files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str], suffix: str
) -> None:
    broken = tmp_path / "broken.json"
    broken.write_text('{"format": "dtapp-solution/1", "status": ')
    target = tmp_path / f"plan{suffix}"
    assert main(["show", str(files["scenario"]), str(broken), "-o", str(target)]) == 2
    assert str(broken) in _one_line_error(capsys)
    assert not target.exists()
    assert [p.name for p in tmp_path.iterdir()] == ["broken.json"]


def test_missing_output_folder_and_bad_max_uavs_are_one_line(
    files: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    target = tmp_path / "no-such-folder" / "plan.html"
    assert main(["show", str(files["scenario"]), "-o", str(target)]) == 2
    assert "cannot write" in _one_line_error(capsys)
    argv = ["show", str(files["scenario"]), "-o", str(tmp_path / "a.png"), "--max-uavs", "0"]
    assert main(argv) == 2
    assert "--max-uavs" in _one_line_error(capsys)
    assert not (tmp_path / "a.png").exists()


def test_play_rates_bracket_the_plan_length() -> None:
    rates = viewer_html._play_rates(1383.0)
    assert rates == sorted(rates)
    assert rates[0] < 1383.0 / viewer_html.PLAY_SECONDS < rates[-1]
    assert all(math.isfinite(r) and r > 0 for r in rates)


def test_show_draws_a_built_in_example_and_its_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan_file, page = tmp_path / "plan.json", tmp_path / "plan.html"
    assert main(["plan", "--example", "mcs-10", "-o", str(plan_file), "--quiet"]) == 0
    assert main(["show", "--example", "mcs-10", str(plan_file), "-o", str(page)]) == 0
    assert f"wrote {page}: 10 paths, 0 conflicts/violations" in capsys.readouterr().err
    assert page.read_text(encoding="utf-8").startswith("<!DOCTYPE html>")
    assert (
        main(["show", "--example", "mcs-10", str(plan_file), str(plan_file), "-o", str(page)]) == 2
    )
    assert main(["show", "-o", str(page)]) == 2
