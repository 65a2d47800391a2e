"""The viewer and the exports on a real plan: time to write, file sizes, and in headless
Chromium the time to first render and per-frame slider updates (``setTime`` until the next
animation frame is drawn).

``python benchmarks/bench_viewer.py SCENARIO SOLUTION [--out DIR] [--frames 40]``

Every output goes through the CLI (``dtapp show`` / ``dtapp export``); the page is loaded
from disk in Debian's Chromium (SwiftShader WebGL, as in ``tests/browser.py``) and the
slider is moved to ``--frames`` evenly spaced times through ``window.dtappViewer.setTime``.
F3548 needs ``grid.geo`` and ``time_origin`` and the CSV adds WGS84 with ``grid.geo``: the
scenario is given a made-up origin (Delft, 2026-01-01) when it has none.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

from dtapp.cli import main as dtapp


def _timed(argv: list[str]) -> float:
    started = time.perf_counter()
    code = dtapp(argv)
    if code != 0:
        raise SystemExit(f"dtapp {' '.join(argv)}: exit {code}")
    return time.perf_counter() - started


def _size_mb(path: Path) -> float:
    files = [path] if path.is_file() else list(path.iterdir())
    return sum(f.stat().st_size for f in files) / 1e6


def _frames(page_path: Path, frames: int) -> dict[str, float]:
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from playwright.sync_api import sync_playwright

    from tests.browser import CHROMIUM, CHROMIUM_ARGS

    with sync_playwright() as driver:
        browser = driver.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        started = time.perf_counter()
        page.goto(page_path.as_uri())
        page.wait_for_function("window.dtappViewer !== undefined", timeout=120_000)
        loaded = time.perf_counter() - started
        t0, t1 = page.evaluate("[window.dtappViewer.data.t0, window.dtappViewer.data.t1]")
        times = []
        for k in range(frames):
            t = t0 + (t1 - t0) * (k + 0.5) / frames
            times.append(
                page.evaluate(
                    "async (t) => { const a = performance.now();"
                    " await window.dtappViewer.setTime(t);"
                    " await new Promise((r) => requestAnimationFrame(() => r()));"
                    " return performance.now() - a; }",
                    t,
                )
            )
        browser.close()
    return {
        "load_s": loaded,
        "frame_ms_median": statistics.median(times),
        "frame_ms_max": max(times),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario")
    parser.add_argument("solution")
    parser.add_argument("--out", default=None, help="folder for the outputs (default: temp)")
    parser.add_argument("--frames", type=int, default=40)
    args = parser.parse_args()
    out = Path(args.out or tempfile.mkdtemp(prefix="dtapp-bench-viewer-"))
    out.mkdir(parents=True, exist_ok=True)
    scenario = json.loads(Path(args.scenario).read_text())
    scenario["grid"].setdefault("geo", {"lat": 52.0116, "lng": 4.3571, "alt_m": 0.0})
    scenario.setdefault("time_origin", "2026-01-01T08:00:00Z")
    geo_scenario = out / "scenario-geo.json"
    geo_scenario.write_text(json.dumps(scenario))
    s, p = str(geo_scenario), args.solution
    result: dict[str, float] = {}
    for name, argv, target in (
        ("html", ["show", s, p, "-o", str(out / "plan.html")], out / "plan.html"),
        ("png", ["show", s, p, "-o", str(out / "plan.png")], out / "plan.png"),
        ("f3548", ["export", "f3548", s, p, "-o", str(out / "intents.json")], out / "intents.json"),
        ("csv", ["export", "csv", s, p, "-o", str(out / "traj.csv")], out / "traj.csv"),
        ("qgc", ["export", "qgc", s, p, "-o", str(out / "missions")], out / "missions"),
    ):
        result[f"{name}_s"] = _timed(argv)
        result[f"{name}_mb"] = _size_mb(target)
    result.update(_frames(out / "plan.html", args.frames))
    print(json.dumps({k: round(v, 3) for k, v in result.items()}, indent=1))


if __name__ == "__main__":
    main()
