"""Trajectories as CSV (``dtapp export csv``): every UAV's centre sampled over its flight.

Columns ``uav,t,x,y,z``: seconds and grid-frame metres (``x = i * voxel_size``, voxel
centres); then ``lat,lng,alt`` (degrees, metres above the WGS84 ellipsoid) when the scenario
has ``grid.geo``, and ``time`` (RFC 3339 UTC) when it has ``time_origin``. Rows are sorted by
UAV id, then time.

Decisions where the format is silent:

- Samples are ``t_0 + k / rate`` over the airborne interval ``[t_0, t_L]`` (both ends
  included, so a landing is a row), plus every row time of the path: interpolating linearly
  between consecutive CSV rows reproduces the planned motion exactly, turns included.
- ``t``, ``x``, ``y``, ``z`` keep full double precision; ``lat``/``lng`` have 9 decimals
  (0.1 mm), ``alt`` 4; ``time`` has microseconds and is computed with numpy's datetime64
  (vectorised; the same instant :func:`dtapp.geodesy.absolute_time` gives, to the
  microsecond).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dtapp.exports.sampling import positions_at, sample_times
from dtapp.geodesy import LocalFrame, parse_time_origin
from dtapp.model import Scenario, UavPath


def trajectory_csv(scenario: Scenario, paths: Sequence[UavPath], rate_hz: float) -> str:
    """The CSV text of ``paths`` (already checked as motion) sampled at ``rate_hz``."""
    frame = LocalFrame(scenario.grid.geo) if scenario.grid.geo is not None else None
    origin = _datetime64(scenario.time_origin) if scenario.time_origin is not None else None
    header = ["uav", "t", "x", "y", "z"]
    if frame is not None:
        header += ["lat", "lng", "alt"]
    if origin is not None:
        header.append("time")
    lines = [",".join(header)]
    for path in sorted(paths, key=lambda p: p.uav):
        times = sample_times(path, rate_hz)
        pos = positions_at(path, scenario.grid.voxel_size, times)
        columns = [
            [path.uav] * len(times),
            _full(times),
            _full(pos[:, 0]),
            _full(pos[:, 1]),
            _full(pos[:, 2]),
        ]
        if frame is not None:
            lat, lng = frame.to_wgs84(pos[:, 0], pos[:, 1])
            alt = frame.altitude(pos[:, 2])
            columns += [_fixed(lat, 9), _fixed(lng, 9), _fixed(alt, 4)]
        if origin is not None:
            stamps = origin + np.rint(times * 1e6).astype("timedelta64[us]")
            columns.append([s + "Z" for s in np.datetime_as_string(stamps, unit="us").tolist()])
        lines.extend(",".join(row) for row in zip(*columns, strict=True))
    return "\n".join(lines) + "\n"


def _datetime64(time_origin: str) -> np.datetime64:
    moment = parse_time_origin(time_origin)
    return np.datetime64(moment.replace(tzinfo=None), "us")


def _full(values: np.ndarray) -> list[str]:
    return [repr(v) for v in values.tolist()]


def _fixed(values: np.ndarray, decimals: int) -> list[str]:
    spec = f".{decimals}f"
    return [format(v, spec) for v in values.tolist()]
