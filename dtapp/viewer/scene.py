"""What ``dtapp show`` draws, as plain data both renderers share (HTML and PNG).

- Obstacles become a few merged boxes (:func:`dtapp.boxes.mask_to_boxes`): every voxel of
  the union is in exactly one box and no box holds a free voxel.
- Each NFZ likewise becomes merged boxes of its region, with its closed active window.
- Each planned UAV becomes a :class:`Track`: its rows' times and positions in metres (voxel
  centre ``cell * voxel_size``). Interior rows where the velocity does not change (the middle
  of a straight run, or of a hover split into many rows) are dropped: with straight segments
  at constant velocity between rows this leaves the motion exactly as it was.
- Conflicts and violations are those of :func:`dtapp.validate.validate`, each with a time
  and position where the validator gives one.

Decisions where the spec is silent: a path for a UAV the scenario does not know is not drawn
(the validator reports it); ``max_uavs`` keeps the first ``N`` UAVs of the fleet in scenario
order, with only the marks that touch a kept UAV (or no UAV); colours are spread around the hue
circle by the golden angle, so neighbours in the fleet get clearly different colours.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from dtapp.boxes import mask_to_boxes, region_boxes
from dtapp.model import Scenario, Solution, UavPath

Boxes = NDArray[np.int64]
"""``(n, 6)`` half-open voxel boxes ``[x0, y0, z0, x1, y1, z1]``."""

_GOLDEN_ANGLE = 0.38196601125010515  # 1 - 1/phi, as a fraction of the hue circle
_VELOCITY_TOL = 1e-9


@dataclass(frozen=True, eq=False)
class ZoneShape:
    """One temporal NFZ as merged boxes, active on ``[t_start, t_end]``."""

    id: str
    boxes: Boxes
    t_start: float
    t_end: float


@dataclass(frozen=True, eq=False)
class Track:
    """One UAV's flight: ``times`` ``(L,)`` s and ``positions`` ``(L, 3)`` metres."""

    uav: str
    colour: str
    times: NDArray[np.float64]
    positions: NDArray[np.float64]
    radius: float
    speed: float
    t_init: float

    @property
    def takeoff_delay(self) -> float:
        return float(self.times[0] - self.t_init)

    def position_at(self, t: float) -> NDArray[np.float64] | None:
        """Centre at time ``t``, or ``None`` when not in the airspace (``[t_0, t_L)``)."""
        times = self.times
        if not times[0] <= t < times[-1]:
            return None
        k = int(np.searchsorted(times, t, side="right")) - 1
        span = times[k + 1] - times[k]
        share = 0.0 if span <= 0 else (t - times[k]) / span
        return np.asarray(
            self.positions[k] + share * (self.positions[k + 1] - self.positions[k]), np.float64
        )


@dataclass(frozen=True)
class Mark:
    """A conflict or violation: rule, UAVs, message, and where/when, if known (metres, s)."""

    rule: str
    uavs: tuple[str, ...]
    message: str
    time: float | None
    position: tuple[float, float, float] | None


@dataclass(frozen=True, eq=False)
class Scene:
    """Everything a renderer needs; positions in metres, times in seconds."""

    title: str
    summary: str
    shape: tuple[int, int, int]
    voxel_size: float
    obstacles: Boxes
    zones: tuple[ZoneShape, ...]
    uav_ids: tuple[str, ...]
    colours: tuple[str, ...]
    hubs: NDArray[np.float64]
    deliveries: NDArray[np.float64]
    tracks: tuple[Track, ...]
    marks: tuple[Mark, ...]
    warnings: tuple[str, ...]

    @property
    def extent(self) -> NDArray[np.float64]:
        """Metres from the centre of voxel [0,0,0] to the far faces, per axis (x, y, z)."""
        return (np.asarray(self.shape, np.float64) - 0.5) * self.voxel_size

    @property
    def time_range(self) -> tuple[float, float]:
        """From the first take-off (or NFZ start) to the last landing (or NFZ end)."""
        starts = [float(t.times[0]) for t in self.tracks] + [z.t_start for z in self.zones]
        ends = [float(t.times[-1]) for t in self.tracks] + [z.t_end for z in self.zones]
        if not starts:
            return 0.0, 1.0
        lo, hi = min(starts), max(ends)
        return (lo, hi) if hi > lo else (lo, lo + 1.0)


def uav_colour(index: int) -> str:
    """A distinct ``#rrggbb`` colour for the UAV at fleet row ``index``."""
    hue = (index * _GOLDEN_ANGLE) % 1.0
    lightness = 0.42 if index % 2 == 0 else 0.55
    r, g, b = colorsys.hls_to_rgb(hue, lightness, 0.85)
    return f"#{round(r * 255):02x}{round(g * 255):02x}{round(b * 255):02x}"


def simplify_path(cells: NDArray[np.int64], times: NDArray[np.float64]) -> NDArray[np.int64]:
    """Indices of the rows to keep: the first, the last, and where the velocity changes."""
    n = len(times)
    if n <= 2:
        return np.arange(n)
    delta = np.diff(cells, axis=0)
    dt = np.diff(times)
    same_step = np.all(delta[1:] == delta[:-1], axis=1)
    hover = np.all(delta[1:] == 0, axis=1)
    same_pace = np.abs(dt[1:] - dt[:-1]) <= _VELOCITY_TOL * np.maximum(1.0, dt[:-1])
    redundant = same_step & (hover | same_pace)
    keep = np.ones(n, np.bool_)
    keep[1:-1] = ~redundant
    return np.flatnonzero(keep)


def build_scene(
    scenario: Scenario,
    solution: Solution | None,
    *,
    title: str | None = None,
    max_uavs: int | None = None,
) -> Scene:
    """Gather what to draw; with a solution, validate it and keep its violations as marks."""
    fleet, grid = scenario.fleet, scenario.grid
    vs = grid.voxel_size
    n_drawn = len(fleet) if max_uavs is None else min(max_uavs, len(fleet))
    drawn = set(fleet.ids[:n_drawn])
    colours = tuple(uav_colour(i) for i in range(n_drawn))
    zones = tuple(
        ZoneShape(z.id, region_boxes(z.region, grid.shape), z.t_start, z.t_end)
        for z in scenario.no_fly_zones
    )
    tracks: list[Track] = []
    marks: list[Mark] = []
    warnings: list[str] = []
    summary = f"{len(fleet)} UAVs, no plan"
    if solution is not None:
        from dtapp.check import validate

        report = validate(scenario, solution)
        warnings.extend(report.warnings)
        chosen: dict[int, UavPath] = {}
        for path in solution.paths:
            row = fleet.index.get(path.uav)
            if row is not None and row < n_drawn and row not in chosen and len(path):
                chosen[row] = path
        for row in sorted(chosen):
            path = chosen[row]
            keep = simplify_path(path.cells, path.times)
            tracks.append(
                Track(
                    uav=fleet.ids[row],
                    colour=colours[row],
                    times=path.times[keep].astype(np.float64),
                    positions=path.cells[keep].astype(np.float64) * vs,
                    radius=float(fleet.radius[row]),
                    speed=float(fleet.speed[row]),
                    t_init=float(fleet.t_init[row]),
                )
            )
        for v in report.violations:
            if v.uavs and not drawn.intersection(v.uavs):
                continue
            where = None if v.voxel is None else (v.voxel[0] * vs, v.voxel[1] * vs, v.voxel[2] * vs)
            marks.append(Mark(v.rule, v.uavs, v.message, v.time, where))
        verdict = "valid" if report.valid else f"INVALID ({len(report.violations)} violations)"
        summary = (
            f"{solution.status}, {verdict}: {report.n_paths}/{report.n_uavs} UAVs planned, "
            f"{len(report.conflicting_pairs)} conflicting pairs, "
            f"flowtime {report.flowtime:.1f} s, makespan {report.makespan:.1f} s"
        )
    if n_drawn < len(fleet):
        summary += f"; showing the first {n_drawn} UAVs"
    return Scene(
        title=title if title is not None else (scenario.name or "dtapp scenario"),
        summary=summary,
        shape=grid.shape,
        voxel_size=vs,
        obstacles=mask_to_boxes(scenario.obstacle_mask),
        zones=zones,
        uav_ids=tuple(fleet.ids[:n_drawn]),
        colours=colours,
        hubs=fleet.hub[:n_drawn].astype(np.float64) * vs,
        deliveries=fleet.delivery[:n_drawn].astype(np.float64) * vs,
        tracks=tuple(tracks),
        marks=tuple(marks),
        warnings=tuple(warnings),
    )
