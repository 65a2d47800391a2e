"""The interactive ``dtapp show`` page: one self-contained HTML file (plotly, offline).

plotly.js is inlined (``include_plotlyjs=True``), so the page works from disk with no network.
The figure holds, in this order: the obstacles as one ``Mesh3d`` of merged boxes shaded by
height; hubs and deliveries; one translucent ``Mesh3d`` per NFZ; the paths (one ``Scatter3d``
per UAV up to :data:`PER_UAV_TRACES_MAX` UAVs, else one trace with gaps between UAVs and a
colour per point, which keeps a 500-UAV page light); conflicts and violations as red crosses;
the UAVs as low-poly spheres of their real radius (one ``Mesh3d``); and one marker per UAV
centre carrying the hover details.

Motion is not baked into plotly frames: the page embeds each UAV's path rows (times rounded to
the millisecond, positions to the millimetre) and a small script interpolates linearly between
rows at the slider's time, as the motion model says (straight segments at constant velocity),
then moves the spheres and centre markers with ``Plotly.restyle``. A UAV is drawn only while in
the airspace, ``[t_0, t_L)``: each frame the sphere mesh holds the spheres of the UAVs in the
air only (a prefix of one precomputed triangle list), which keeps a frame's cost to the
traffic of the moment rather than the fleet. An NFZ is shaded while active (closed window)
and nearly clear otherwise. The script is exposed as ``window.dtappViewer`` (``setTime``,
``time``, ``play``, ``pause``).

The axes are true to scale (one metre is as long on every axis), so spheres are round even
though a city map looks flat; zoom in to see heights.
"""

from __future__ import annotations

import html
import json
import math
import os
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dtapp.formats.atomic import write_text_atomic
from dtapp.viewer.scene import Boxes, Scene

PER_UAV_TRACES_MAX = 50
"""Up to this many drawn paths, each UAV gets its own trace (and legend entry)."""

PLOT_ID = "dtapp-plot"
ZONE_ACTIVE_OPACITY = 0.45
ZONE_IDLE_OPACITY = 0.07
PLAY_SECONDS = 40.0
"""A play from the first take-off to the last landing lasts about this long at the default rate."""

_BOX_FACES = np.array(
    [
        [0, 1, 2], [0, 2, 3],  # bottom
        [4, 5, 6], [4, 6, 7],  # top
        [0, 1, 5], [0, 5, 4],  # south
        [3, 2, 6], [3, 6, 7],  # north
        [0, 3, 7], [0, 7, 4],  # west
        [1, 2, 6], [1, 6, 5],  # east
    ],
    np.int64,
)  # fmt: skip
_BOX_CORNERS = np.array(
    [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
    np.int64,
)


def write_html(scene: Scene, path: str | os.PathLike[str]) -> None:
    """Write the page for ``scene`` to ``path`` atomically."""
    write_text_atomic(path, render_html(scene))


def render_html(scene: Scene) -> str:
    """The whole page as text."""
    import plotly.io as pio

    figure, roles = build_figure(scene)
    plot = pio.to_html(
        figure,
        full_html=False,
        include_plotlyjs=True,
        div_id=PLOT_ID,
        post_script="window.dtappViewerStart('{plot_id}');",
        config={"displaylogo": False, "responsive": True},
        default_height="100%",
        default_width="100%",
    )
    payload = _script_json(player_data(scene, roles))
    t0, t1 = scene.time_range
    rates = _play_rates(t1 - t0)
    options = "".join(
        f'<option value="{r:g}"{" selected" if k == 1 else ""}>{r:g} s/s</option>'
        for k, r in enumerate(rates)
    )
    return _asset("page.html").format(
        title=html.escape(scene.title),
        summary=html.escape(scene.summary),
        warnings="".join(f'<p class="warn">{html.escape(w)}</p>' for w in scene.warnings),
        marks=_marks_panel(scene),
        t0=f"{t0:.3f}",
        t1=f"{t1:.3f}",
        rates=options,
        payload=payload,
        script=_asset("player.js"),
        plot=plot,
    )


def _box_trace(go: Any, boxes: Boxes, voxel_size: float, **style: Any) -> Any:
    """One ``Mesh3d`` of merged boxes (:func:`box_mesh`) with the given plotly style."""
    x, y, z, i, j, k = box_mesh(boxes, voxel_size)
    return go.Mesh3d(x=x, y=y, z=z, i=i, j=j, k=k, **style)


def build_figure(scene: Scene) -> tuple[Any, dict[str, Any]]:
    """The plotly figure, and the index of each trace the player moves."""
    import plotly.graph_objects as go

    fig = go.Figure()
    vs = scene.voxel_size
    if len(scene.obstacles):
        top = np.repeat((scene.obstacles[:, 5] - 0.5) * vs, 8)
        fig.add_trace(
            _box_trace(
                go,
                scene.obstacles,
                vs,
                intensity=top,
                colorscale=[[0.0, "#c9ced6"], [1.0, "#4a5568"]],
                showscale=False,
                flatshading=True,
                name=f"obstacles ({len(scene.obstacles)} boxes)",
                showlegend=True,
                hoverinfo="skip",
            )
        )
    if len(scene.hubs):
        hubs = np.unique(scene.hubs, axis=0)
        fig.add_trace(_points(go, hubs, "hubs", "square", "#111111", 5))
        fig.add_trace(_points(go, scene.deliveries, "deliveries", "diamond", "#2b6cb0", 4))
    zone_traces = []
    for zone in scene.zones:
        text = html.escape(f"NFZ {zone.id}: active {zone.t_start:g} s .. {zone.t_end:g} s")
        zone_traces.append(len(fig.data))
        fig.add_trace(
            _box_trace(
                go,
                zone.boxes,
                vs,
                color="#e53e3e",
                opacity=ZONE_IDLE_OPACITY,
                flatshading=True,
                name=text,
                showlegend=True,
                hovertext=text,
                hoverinfo="text",
            )
        )
    _add_paths(go, fig, scene)
    located = [m for m in scene.marks if m.position is not None]
    if located:
        where = np.array([m.position for m in located], np.float64)
        fig.add_trace(
            go.Scatter3d(
                x=where[:, 0],
                y=where[:, 1],
                z=where[:, 2],
                mode="markers",
                marker={"symbol": "x", "size": 7, "color": "#e00000"},
                name=f"conflicts / violations ({len(located)})",
                hovertext=[html.escape(_mark_text(m)) for m in located],
                hoverinfo="text",
            )
        )
    roles: dict[str, Any] = {"zones": zone_traces, "spheres": None, "centres": None}
    if scene.tracks:
        n = len(scene.tracks)
        first = scene.tracks[0].positions[0]
        roles["spheres"] = len(fig.data)
        fig.add_trace(
            go.Mesh3d(
                x=[first[0]] * 3,
                y=[first[1]] * 3,
                z=[first[2]] * 3,
                i=[0],
                j=[1],
                k=[2],
                color=scene.tracks[0].colour,
                name="UAVs (real radius)",
                showlegend=True,
                hoverinfo="skip",
            )
        )
        roles["centres"] = len(fig.data)
        fig.add_trace(
            go.Scatter3d(
                x=[None] * n,
                y=[None] * n,
                z=[None] * n,
                mode="markers",
                marker={"size": 3, "color": [t.colour for t in scene.tracks]},
                name="UAV centres",
                hovertext=[""] * n,
                hoverinfo="text",
            )
        )
    fig.update_layout(_layout(scene))
    return fig, roles


def _points(
    go: Any, where: NDArray[np.float64], name: str, symbol: str, colour: str, size: int
) -> Any:
    return go.Scatter3d(
        x=where[:, 0],
        y=where[:, 1],
        z=where[:, 2],
        mode="markers",
        marker={"symbol": symbol, "size": size, "color": colour},
        name=name,
        hoverinfo="x+y+z+name",
    )


def _add_paths(go: Any, fig: Any, scene: Scene) -> None:
    if len(scene.tracks) <= PER_UAV_TRACES_MAX:
        for track in scene.tracks:
            p = track.positions
            fig.add_trace(
                go.Scatter3d(
                    x=p[:, 0],
                    y=p[:, 1],
                    z=p[:, 2],
                    mode="lines",
                    line={"color": track.colour, "width": 3},
                    name=html.escape(track.uav),
                    hoverinfo="name+x+y+z",
                )
            )
        return
    gap = np.full((1, 3), np.nan)
    parts, colours, names = [], [], []
    for track in scene.tracks:
        parts += [track.positions, gap]
        count = len(track.positions) + 1
        colours += [track.colour] * count
        names += [html.escape(track.uav)] * count
    p = np.concatenate(parts)
    fig.add_trace(
        go.Scatter3d(
            x=p[:, 0],
            y=p[:, 1],
            z=p[:, 2],
            mode="lines",
            line={"color": colours, "width": 3},
            name=f"paths ({len(scene.tracks)} UAVs)",
            hovertext=names,
            hoverinfo="text+x+y+z",
            connectgaps=False,
        )
    )


def _layout(scene: Scene) -> dict[str, Any]:
    lo = -0.5 * scene.voxel_size
    ext = scene.extent
    ratio = ext / ext.max()
    axis = {"backgroundcolor": "#f7f7f2", "showbackground": True}
    return {
        "margin": {"l": 0, "r": 0, "t": 0, "b": 0},
        "legend": {"itemsizing": "constant", "bgcolor": "rgba(255,255,255,0.7)"},
        "uirevision": "keep",
        "scene": {
            "xaxis": {**axis, "title": {"text": "x east (m)"}, "range": [lo, float(ext[0])]},
            "yaxis": {**axis, "title": {"text": "y north (m)"}, "range": [lo, float(ext[1])]},
            "zaxis": {**axis, "title": {"text": "z up (m)"}, "range": [lo, float(ext[2])]},
            "aspectmode": "manual",
            "aspectratio": {"x": float(ratio[0]), "y": float(ratio[1]), "z": float(ratio[2])},
            "camera": {"eye": {"x": 0.9, "y": -1.3, "z": 0.9}},
        },
    }


def box_mesh(boxes: Boxes, voxel_size: float) -> tuple[NDArray[Any], ...]:
    """``x, y, z, i, j, k`` of a triangle mesh of the half-open voxel ``boxes``: 8 vertices
    and 12 triangles per box, corners on the voxels' faces (centre of voxel v is v * size)."""
    lo = (boxes[:, :3].astype(np.float64) - 0.5) * voxel_size
    hi = (boxes[:, 3:].astype(np.float64) - 0.5) * voxel_size
    corners = np.where(_BOX_CORNERS[None, :, :] == 1, hi[:, None, :], lo[:, None, :])
    verts = corners.reshape(-1, 3).astype(np.float32)
    faces = (_BOX_FACES[None, :, :] + 8 * np.arange(len(boxes))[:, None, None]).reshape(-1, 3)
    faces = faces.astype(np.int32)
    return verts[:, 0], verts[:, 1], verts[:, 2], faces[:, 0], faces[:, 1], faces[:, 2]


def unit_sphere(rings: int = 3, sectors: int = 8) -> tuple[NDArray[np.float64], ...]:
    """A low-poly unit sphere: ``rings`` latitude rings of ``sectors`` vertices plus two poles
    (26 vertices, 48 triangles by default); returns ``x, y, z, faces``."""
    lat = np.pi * np.arange(1, rings + 1) / (rings + 1) - np.pi / 2
    lon = 2 * np.pi * np.arange(sectors) / sectors
    ring_x = np.outer(np.cos(lat), np.cos(lon)).ravel()
    ring_y = np.outer(np.cos(lat), np.sin(lon)).ravel()
    ring_z = np.repeat(np.sin(lat), sectors)
    x = np.concatenate([[0.0], ring_x, [0.0]])
    y = np.concatenate([[0.0], ring_y, [0.0]])
    z = np.concatenate([[-1.0], ring_z, [1.0]])
    south, north = 0, 1 + rings * sectors
    faces = []
    s = np.arange(sectors)
    s_next = (s + 1) % sectors
    faces.append(np.stack([np.full(sectors, south), 1 + s_next, 1 + s], axis=1))
    for r in range(rings - 1):
        a, b = 1 + r * sectors, 1 + (r + 1) * sectors
        faces.append(np.stack([a + s, a + s_next, b + s_next], axis=1))
        faces.append(np.stack([a + s, b + s_next, b + s], axis=1))
    top = 1 + (rings - 1) * sectors
    faces.append(np.stack([top + s, top + s_next, np.full(sectors, north)], axis=1))
    return x, y, z, np.concatenate(faces).astype(np.int64)


def player_data(scene: Scene, roles: dict[str, Any]) -> dict[str, Any]:
    """What the page's script needs: rounded tracks, the sphere, NFZ windows, trace indices."""
    ux, uy, uz, sphere_faces = unit_sphere()
    t0, t1 = scene.time_range
    return {
        "t0": t0,
        "t1": t1,
        "traces": roles,
        "sphere": {
            "x": _rounded(ux, 4),
            "y": _rounded(uy, 4),
            "z": _rounded(uz, 4),
            "f": sphere_faces.ravel().tolist(),
        },
        "zones": [{"t0": z.t_start, "t1": z.t_end} for z in scene.zones],
        "zoneOpacity": [ZONE_IDLE_OPACITY, ZONE_ACTIVE_OPACITY],
        "uavs": [
            {
                "id": track.uav,
                "h": html.escape(track.uav),
                "c": track.colour,
                "r": track.radius,
                "v": track.speed,
                "d": round(track.takeoff_delay, 3),
                "t": _rounded(track.times, 3),
                "p": _rounded(track.positions.ravel(), 3),
            }
            for track in scene.tracks
        ],
    }


def _rounded(values: NDArray[Any], decimals: int) -> list[float | int]:
    """Values rounded for the page, integers written without a decimal point."""
    out: list[float | int] = []
    for v in np.round(np.asarray(values, np.float64), decimals).tolist():
        out.append(int(v) if v.is_integer() else v)
    return out


def _script_json(data: Any) -> str:
    """JSON safe inside a ``<script>`` element (no ``</`` can close it early)."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")


def _play_rates(span: float) -> list[float]:
    """Play rates (plan seconds per wall second): a round one near ``span / PLAY_SECONDS``, a
    slower and two faster ones."""
    target = max(span / PLAY_SECONDS, 1e-3)
    base = 10.0 ** math.floor(math.log10(target))
    nice = min((m * base for m in (1, 2, 5, 10)), key=lambda r: abs(math.log(r / target)))
    return [nice / 4, nice, nice * 4, nice * 16]


def _mark_text(mark: Any) -> str:
    when = "" if mark.time is None else f" at t={mark.time:.3f} s"
    who = ",".join(mark.uavs) or "-"
    return f"{mark.rule}: {who}{when}: {mark.message}"


def _marks_panel(scene: Scene) -> str:
    if not scene.marks:
        return '<p class="ok">no conflicts or violations</p>' if scene.tracks else ""
    items = []
    for mark in scene.marks:
        when = "" if mark.time is None else f' data-t="{mark.time:.6f}"'
        items.append(f'<li class="mark"{when}>{html.escape(_mark_text(mark))}</li>')
    return f"<h2>{len(scene.marks)} conflicts / violations</h2><ol>{''.join(items)}</ol>"


def _asset(name: str) -> str:
    """A page asset shipped with the package (``page.html``: the page template, its braces
    doubled for :meth:`str.format`; ``player.js``: the time slider and player)."""
    return resources.files("dtapp.viewer").joinpath(name).read_text(encoding="utf-8")
