"""Headless Chromium for the viewer's page tests: Debian's ``/usr/bin/chromium`` driven by
Playwright, with WebGL on the SwiftShader software rasteriser (no GPU, no network).

:func:`open_browser` yields a browser, or skips the test when Chromium or Playwright is
missing; :func:`open_page` loads a file and records console errors and page errors.
"""

from __future__ import annotations

import io
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


@contextmanager
def open_browser() -> Iterator[Any]:
    """A headless Chromium, closed on exit; skips when it or Playwright is not installed."""
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} is not installed")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("playwright is not installed")
    with sync_playwright() as driver:
        browser = driver.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


@dataclass
class LoadedPage:
    """A page and every error it reported."""

    page: Any
    errors: list[str] = field(default_factory=list)


def open_page(browser: Any, path: Path, width: int = 1200, height: int = 800) -> LoadedPage:
    """Open ``path`` as ``file://`` and wait until the page's scripts have run."""
    page = browser.new_page(viewport={"width": width, "height": height})
    loaded = LoadedPage(page)
    page.on(
        "console",
        lambda msg: loaded.errors.append(f"console: {msg.text}") if msg.type == "error" else None,
    )
    page.on("pageerror", lambda err: loaded.errors.append(f"page error: {err}"))
    page.goto(path.resolve().as_uri(), wait_until="load")
    return loaded


def screenshot(page: Any, selector: str) -> np.ndarray:
    """The element's pixels as an ``(h, w, 3)`` array."""
    from PIL import Image

    png = page.locator(selector).screenshot()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def distinct_colours(pixels: np.ndarray) -> int:
    """How many different RGB colours an image holds."""
    flat = pixels.reshape(-1, 3).astype(np.int64)
    return len(np.unique((flat[:, 0] << 16) | (flat[:, 1] << 8) | flat[:, 2]))
