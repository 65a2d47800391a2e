"""Grid coordinates to and from WGS84, for the geographic imports and exports.

FORMATS.md puts ``grid.geo`` at the centre of voxel ``[0, 0, 0]``. dtapp's grid axes are
x = east, y = north, z = up, in metres of ``voxel_size`` per voxel. Positions map through an
azimuthal equidistant projection centred on ``grid.geo`` (pyproj/PROJ ``aeqd`` on the WGS84
ellipsoid): distances and bearings from the origin are exact, and over a city-sized grid
(a few km) the scale error stays below 1e-6, far inside any voxel. Altitude is
``alt_m + z`` metres above the ellipsoid, with Earth's curvature ignored (a 2 km offset
drops the surface by 0.3 m, the same for every UAV there, so separations are kept).

Time: ``time_origin`` is ``t = 0`` as an RFC 3339 UTC timestamp; :func:`absolute_time` and
:func:`relative_time` convert seconds to and from it.
"""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from dtapp.errors import DtappError
from dtapp.model import GeoOrigin, Grid

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LocalFrame:
    """Metres east/north/up of ``origin`` (the centre of voxel ``[0, 0, 0]``) and WGS84."""

    origin: GeoOrigin

    @cached_property
    def _forward(self):  # type: ignore[no-untyped-def]
        from pyproj import Transformer

        local = (
            f"+proj=aeqd +lat_0={self.origin.lat!r} +lon_0={self.origin.lng!r} "
            "+x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        return Transformer.from_crs(local, "EPSG:4326", always_xy=True)

    def to_wgs84(self, east: ArrayLike, north: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``(lat, lng)`` in degrees of local ``(east, north)`` metres."""
        lng, lat = self._forward.transform(
            np.asarray(east, dtype=np.float64), np.asarray(north, dtype=np.float64)
        )
        return np.asarray(lat, dtype=np.float64), np.asarray(lng, dtype=np.float64)

    def from_wgs84(self, lat: ArrayLike, lng: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Local ``(east, north)`` metres of ``(lat, lng)`` degrees."""
        east, north = self._forward.transform(
            np.asarray(lng, dtype=np.float64),
            np.asarray(lat, dtype=np.float64),
            direction="INVERSE",
        )
        return np.asarray(east, dtype=np.float64), np.asarray(north, dtype=np.float64)

    def altitude(self, up: ArrayLike) -> FloatArray:
        """Metres above the WGS84 ellipsoid of local ``up`` metres."""
        return self.origin.alt_m + np.asarray(up, dtype=np.float64)


def local_frame(grid: Grid, what: str) -> LocalFrame:
    """The grid's local frame; a one-line error naming ``what`` needs it when it has none."""
    if grid.geo is None:
        raise DtappError(f"grid.geo: {what} needs the scenario's WGS84 origin, and it has none")
    return LocalFrame(grid.geo)


def parse_time_origin(text: str) -> datetime:
    """The UTC instant of an RFC 3339 ``time_origin`` (already checked by the scenario reader)."""
    stamp = text.strip().replace("z", "Z").replace("t", "T")
    leap = stamp[17:19] == "60"
    if leap:
        stamp = stamp[:17] + "59" + stamp[19:]
    moment = datetime.fromisoformat(stamp.replace("Z", "+00:00")).astimezone(UTC)
    return moment + timedelta(seconds=1) if leap else moment


def absolute_time(origin: datetime, seconds: float) -> datetime:
    """The UTC instant ``seconds`` after ``origin``."""
    return origin + timedelta(seconds=float(seconds))


def relative_time(origin: datetime, moment: datetime) -> float:
    """Seconds from ``origin`` to ``moment`` (an aware datetime)."""
    return (moment.astimezone(UTC) - origin).total_seconds()


def format_time(moment: datetime) -> str:
    """RFC 3339 in UTC with millisecond precision and a ``Z``."""
    text = moment.astimezone(UTC).isoformat(timespec="milliseconds")
    return text.replace("+00:00", "Z")
