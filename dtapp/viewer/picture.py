"""The static ``dtapp show`` report picture (PNG, matplotlib).

Two panels: a top view (obstacles as a height map of filled voxel columns, shaded by the height
of their top face; NFZs as hatched translucent rectangles labelled with id and active window;
paths in each UAV's colour; hubs, deliveries and located conflicts/violations marked) and the
altitude of every UAV over time (with each NFZ's active window as a band over its heights).

The figure is drawn on matplotlib's Agg canvas directly (``Figure`` + ``FigureCanvasAgg``),
which needs no display and leaves pyplot's global backend alone. The picture is always
:data:`WIDTH_PX` x :data:`HEIGHT_PX` pixels (no tight bounding box), and it is written to a
temp file with the ``.png`` suffix in the target's folder, then renamed onto the target.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.formats.atomic import atomic_path
from dtapp.viewer.scene import Scene

DPI = 100
WIDTH_PX = 1600
HEIGHT_PX = 800
MARK_COLOUR = "#e00000"
ZONE_COLOUR = "#e53e3e"


def write_png(scene: Scene, path: str | os.PathLike[str]) -> None:
    """Draw ``scene`` and write it as a PNG to ``path`` atomically."""
    figure = draw(scene)
    with atomic_path(path, suffix=".png") as tmp:
        figure.savefig(tmp, format="png", dpi=DPI)


def draw(scene: Scene) -> Any:
    """The report as a matplotlib ``Figure`` on an Agg canvas."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(WIDTH_PX / DPI, HEIGHT_PX / DPI), dpi=DPI)
    FigureCanvasAgg(figure)
    grid = figure.add_gridspec(1, 2, width_ratios=[1.15, 1.0], left=0.05, right=0.98, wspace=0.22)
    top = figure.add_subplot(grid[0, 0])
    altitude = figure.add_subplot(grid[0, 1])
    figure.suptitle(f"{scene.title}\n{scene.summary}", fontsize=11)
    _draw_top_view(figure, top, scene)
    _draw_altitude(altitude, scene)
    return figure


def height_map(scene: Scene) -> NDArray[np.float64]:
    """Per ``(x, y)`` column, the height in metres of the highest obstacle face (nan: none)."""
    nx, ny, _ = scene.shape
    top = np.zeros((nx, ny), np.int64)
    for x0, y0, _, x1, y1, z1 in scene.obstacles.tolist():
        np.maximum(top[x0:x1, y0:y1], z1, out=top[x0:x1, y0:y1])
    heights = (top.astype(np.float64) - 0.5) * scene.voxel_size
    heights[top == 0] = np.nan
    return heights


def _draw_top_view(figure: Any, ax: Any, scene: Scene) -> None:
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    vs = scene.voxel_size
    ext = scene.extent
    lo = -0.5 * vs
    ax.set_facecolor("#f7f7f2")
    if len(scene.obstacles):
        image = ax.imshow(
            height_map(scene).T,
            origin="lower",
            extent=(lo, float(ext[0]), lo, float(ext[1])),
            cmap="Greys",
            vmin=0.0,
            vmax=float(ext[2]),
            interpolation="nearest",
        )
        figure.colorbar(image, ax=ax, shrink=0.7, pad=0.01, label="obstacle top (m)")
    for zone in scene.zones:
        for x0, y0, _, x1, y1, _ in zone.boxes.tolist():
            ax.add_patch(
                Rectangle(
                    ((x0 - 0.5) * vs, (y0 - 0.5) * vs),
                    (x1 - x0) * vs,
                    (y1 - y0) * vs,
                    facecolor=ZONE_COLOUR,
                    alpha=0.18,
                    hatch="//",
                    edgecolor=ZONE_COLOUR,
                    linewidth=0.8,
                )
            )
        if len(zone.boxes):
            corner_lo = (zone.boxes[:, :2].min(axis=0) - 0.5) * vs
            corner_hi = (zone.boxes[:, 3:5].max(axis=0) - 0.5) * vs
            centre_x = (corner_lo[0] + corner_hi[0]) / 2
            ax.text(
                centre_x,
                corner_hi[1],
                f"{zone.id}\n{zone.t_start:g}–{zone.t_end:g} s",
                ha="center",
                va="bottom",
                fontsize=7,
                color="#9b2c2c",
                bbox={"facecolor": "white", "alpha": 0.7, "edgecolor": "none", "pad": 1},
            )
    if scene.tracks:
        ax.add_collection(
            LineCollection(
                [t.positions[:, :2] for t in scene.tracks],
                colors=[t.colour for t in scene.tracks],
                linewidths=1.2,
                alpha=0.9,
            )
        )
    if len(scene.hubs):
        ax.scatter(*scene.deliveries[:, :2].T, marker="^", s=14, c="#2b6cb0", label="deliveries")
        hubs = np.unique(scene.hubs, axis=0)
        ax.scatter(*hubs[:, :2].T, marker="s", s=40, c="#111111", label="hubs", zorder=3)
    _mark(ax, scene, lambda p, t: (p[0], p[1]))
    ax.set_xlim(lo, float(ext[0]))
    ax.set_ylim(lo, float(ext[1]))
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title("top view", fontsize=10)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)


def _draw_altitude(ax: Any, scene: Scene) -> None:
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Rectangle

    vs = scene.voxel_size
    for zone in scene.zones:
        if not len(zone.boxes):
            continue
        z0 = (zone.boxes[:, 2].min() - 0.5) * vs
        z1 = (zone.boxes[:, 5].max() - 0.5) * vs
        ax.add_patch(
            Rectangle(
                (zone.t_start, z0),
                max(zone.t_end - zone.t_start, 1e-9),
                z1 - z0,
                facecolor=ZONE_COLOUR,
                alpha=0.12,
                hatch="//",
                edgecolor=ZONE_COLOUR,
                linewidth=0.8,
            )
        )
        ax.text(zone.t_start, z1, f" {zone.id}", va="top", fontsize=7, color="#9b2c2c")
    if scene.tracks:
        ax.add_collection(
            LineCollection(
                [np.column_stack([t.times, t.positions[:, 2]]) for t in scene.tracks],
                colors=[t.colour for t in scene.tracks],
                linewidths=1.0,
                alpha=0.85,
            )
        )
    else:
        ax.text(0.5, 0.5, "no plan", transform=ax.transAxes, ha="center", color="#718096")
    _mark(ax, scene, lambda p, t: (t, p[2]))
    t0, t1 = scene.time_range
    ax.set_xlim(t0, t1)
    ax.set_ylim(-0.5 * vs, float(scene.extent[2]))
    ax.set_xlabel("t (s)")
    ax.set_ylabel("z up (m)")
    ax.set_title("altitude over time", fontsize=10)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.8)


def _mark(ax: Any, scene: Scene, where: Any) -> None:
    """Red crosses at the marks that have a position (and, where ``where`` needs it, a time)."""
    points = [
        where(m.position, m.time)
        for m in scene.marks
        if m.position is not None and m.time is not None
    ]
    if points:
        xy = np.asarray(points, np.float64)
        ax.scatter(
            xy[:, 0],
            xy[:, 1],
            marker="x",
            s=36,
            c=MARK_COLOUR,
            linewidths=1.5,
            zorder=4,
            label=f"conflicts / violations ({len(points)})",
        )
