"""Soft obstacles: other UAVs' planned paths, for the single-agent search (paper Sec. 4.1).

SFIPP-ST treats the other UAVs as *soft* obstacles: coming closer than ``r_i + r_j +
safety_buffer`` to one is allowed but counted. This module holds their segments (straight
space-time pieces, as in :mod:`dtapp.kernels.conflicts`), lets one UAV's path be inserted or
removed in place (the LNS repair replans a few UAVs at a time), and answers, exactly, the two
questions the search asks about a transition "hover at ``H`` from ``g``, then move ``H -> H'``
departing at ``x``":

- :func:`hover_entry`: the first instant a hover at ``H`` comes too close to a soft segment;
  hovering beyond it conflicts.
- :func:`move_window`: the open interval of departure times ``x`` for which the move comes
  too close to a soft segment. The set is convex: with ``s = t - x`` the relative position is
  affine in ``(x, s)``, so the conflict region is an ellipse (or strip) cut by the
  parallelogram ``0 <= s <= d, a <= x + s <= b``, and its projection on ``x`` is an interval.
  Its ends are found among the parallelogram's vertices, the ellipse's crossings of the four
  edges, and the ellipse's points of vertical tangency (closed form, quadratics only).

Departing exactly at an end of a window touches the threshold and is not a conflict. The
planning threshold is ``R + margin`` (a small margin keeps plans clear of the validator's
``R - 1e-6``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.conflicts import Segments

PLAN_MARGIN = 1e-6
"""Planned separation exceeds ``r_i + r_j + safety_buffer`` by this much (metres)."""


def _quadratic_roots(qa: float, qb: float, qc: float) -> list[float]:
    """Real roots of ``qa x^2 + qb x + qc = 0`` (linear when ``qa == 0``)."""
    if qa == 0.0:
        return [] if qb == 0.0 else [-qc / qb]
    disc = qb * qb - 4.0 * qa * qc
    if disc < 0.0:
        return []
    root = math.sqrt(disc)
    return [(-qb - root) / (2.0 * qa), (-qb + root) / (2.0 * qa)]


Vec = tuple[float, float, float]


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _axpy(a: Vec, k: float, b: Vec) -> Vec:
    """``a + k * b``."""
    return (a[0] + k * b[0], a[1] + k * b[1], a[2] + k * b[2])


def move_window(
    start: Vec,
    velocity: Vec,
    duration: float,
    q0: Vec,
    u: Vec,
    a: float,
    b: float,
    rho: float,
) -> tuple[float, float] | None:
    """Departure times ``x`` for which the move ``start + velocity (t - x)``, ``t in [x, x +
    duration]``, comes closer than ``rho`` to ``q0 + u (t - a)``, ``t in [a, b]``.

    Returns the closure ``(lo, hi)`` of the (open, convex) set, or None when it is empty or
    a single point. Scalar arithmetic in a fixed order, mirrored by the Taichi version.
    """
    base = (start[0] - q0[0] + u[0] * a, start[1] - q0[1] + u[1] * a, start[2] - q0[2] + u[2] * a)
    bx = (-u[0], -u[1], -u[2])
    bs = (velocity[0] - u[0], velocity[1] - u[1], velocity[2] - u[2])
    r2 = rho * rho
    d = duration
    aa, ab, as_ = _dot(base, base), _dot(base, bx), _dot(base, bs)
    xx, xs_, ss = _dot(bx, bx), _dot(bx, bs), _dot(bs, bs)

    def f(x: float, s: float) -> float:
        return aa + 2.0 * x * ab + 2.0 * s * as_ + x * x * xx + 2.0 * x * s * xs_ + s * s * ss

    def inside(x: float, s: float) -> bool:
        eps = 1e-12 * max(1.0, abs(x) + abs(s))
        return -eps <= s <= d + eps and a - eps <= x + s <= b + eps

    lo, hi, found = math.inf, -math.inf, False
    for x, s in ((a, 0.0), (b, 0.0), (a - d, d), (b - d, d)):
        if f(x, s) <= r2:
            lo, hi, found = min(lo, x), max(hi, x), True
    # edges s = const: F(x) = xx x^2 + 2 (ab + xs_ s) x + (aa + 2 as_ s + ss s^2)
    for s in (0.0, d):
        for x in _quadratic_roots(xx, 2.0 * (ab + xs_ * s), aa + 2.0 * as_ * s + ss * s * s - r2):
            if inside(x, s):
                lo, hi, found = min(lo, x), max(hi, x), True
    # edges x + s = c: x = c - s, r = (base + bx c) + (bs - bx) s
    dd = (bs[0] - bx[0], bs[1] - bx[1], bs[2] - bx[2])
    for c in (a, b):
        e0 = _axpy(base, c, bx)
        for s in _quadratic_roots(_dot(dd, dd), 2.0 * _dot(e0, dd), _dot(e0, e0) - r2):
            if inside(c - s, s):
                lo, hi, found = min(lo, c - s), max(hi, c - s), True
    # vertical tangency: dF/ds = 0 -> s = k0 + k1 x, then F(x, s(x)) = r2
    if ss > 0.0:
        k0, k1 = -as_ / ss, -xs_ / ss
        c0 = _axpy(base, k0, bs)
        c1 = _axpy(bx, k1, bs)
        for x in _quadratic_roots(_dot(c1, c1), 2.0 * _dot(c0, c1), _dot(c0, c0) - r2):
            if inside(x, k0 + k1 * x):
                lo, hi, found = min(lo, x), max(hi, x), True
    if not found or not hi > lo:
        return None
    return (lo, hi)


def hover_entry(
    point: Vec, t_from: float, q0: Vec, u: Vec, a: float, b: float, rho: float
) -> float:
    """First time ``t >= t_from`` in ``[a, b]`` at which ``q0 + u (t - a)`` is closer than
    ``rho`` to ``point``; ``inf`` if never (hovering up to that time does not conflict)."""
    lo = max(t_from, a)
    if lo >= b:
        return math.inf
    d0 = (
        q0[0] + u[0] * (lo - a) - point[0],
        q0[1] + u[1] * (lo - a) - point[1],
        q0[2] + u[2] * (lo - a) - point[2],
    )
    c = _dot(d0, d0) - rho * rho
    if c < 0.0:
        return lo
    qa = _dot(u, u)
    if qa == 0.0:
        return math.inf
    roots = _quadratic_roots(qa, 2.0 * _dot(d0, u), c)
    if len(roots) < 2 or roots[0] < 0.0 or not roots[1] > roots[0]:
        return math.inf  # moving away, tangent, or no crossing: never strictly closer
    entry = lo + roots[0]
    return entry if entry < b else math.inf


def ball_exit(point: Vec, q0: Vec, u: Vec, a: float, b: float, rho: float) -> float:
    """When ``q0 + u (t - a)``, ``t in [a, b]``, last leaves the open ball of radius ``rho``
    around ``point``; ``-inf`` if it is never inside."""
    d0 = (q0[0] - point[0], q0[1] - point[1], q0[2] - point[2])
    c = _dot(d0, d0) - rho * rho
    qa = _dot(u, u)
    if qa == 0.0:
        return b if c < 0.0 else -math.inf
    roots = _quadratic_roots(qa, 2.0 * _dot(d0, u), c)
    if len(roots) < 2 or not roots[1] > roots[0]:
        return -math.inf
    lo, hi = a + roots[0], a + roots[1]
    if hi <= a or lo >= b:
        return -math.inf
    return min(hi, b)


def ball_window(point: Vec, q0: Vec, u: Vec, a: float, b: float, rho: float) -> tuple[float, float]:
    """The open time interval during which ``q0 + u (t - a)``, ``t in [a, b]``, is inside the
    open ball of radius ``rho`` around ``point``; ``(inf, -inf)`` if never."""
    d0 = (q0[0] - point[0], q0[1] - point[1], q0[2] - point[2])
    c = _dot(d0, d0) - rho * rho
    qa = _dot(u, u)
    if qa == 0.0:
        return (a, b) if c < 0.0 else (math.inf, -math.inf)
    roots = _quadratic_roots(qa, 2.0 * _dot(d0, u), c)
    if len(roots) < 2 or not roots[1] > roots[0]:
        return (math.inf, -math.inf)
    lo, hi = max(a + roots[0], a), min(a + roots[1], b)
    return (lo, hi) if hi > lo else (math.inf, -math.inf)


@dataclass
class SoftObstacles:
    """The other UAVs' segments, one UAV's path at a time inserted or removed in place.

    This is the plain NumPy store used by the reference search; each query filters by time
    and by an axis-aligned box, then applies the exact functions above per segment.
    """

    radius: NDArray[np.float64]
    """Radius per fleet row."""
    safety_buffer: float
    uav: NDArray[np.int32] = field(default_factory=lambda: np.zeros(0, np.int32))
    t0: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    t1: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    p0: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    p1: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    hard: frozenset[int] = frozenset()
    """Rows that are obstacles, not soft ones (as ``TrafficIndex.insert``'s ``hard``);
    replaced, never changed in place."""

    def insert(self, row: int, segments: Segments, hard: bool = False) -> None:
        """Add UAV ``row``'s path (replacing any path it had); ``hard``: see :attr:`hard`."""
        self.remove(row)
        if hard:
            self.hard = self.hard | {row}
        self.uav = np.concatenate([self.uav, np.full(len(segments), row, np.int32)])
        self.t0 = np.concatenate([self.t0, segments.t0])
        self.t1 = np.concatenate([self.t1, segments.t1])
        self.p0 = np.concatenate([self.p0, segments.p0])
        self.p1 = np.concatenate([self.p1, segments.p1])

    def remove(self, row: int) -> None:
        """Drop UAV ``row``'s path, if any."""
        if row in self.hard:
            self.hard = self.hard - {row}
        keep = self.uav != row
        if keep.all():
            return
        self.uav, self.t0, self.t1 = self.uav[keep], self.t0[keep], self.t1[keep]
        self.p0, self.p1 = self.p0[keep], self.p1[keep]

    def rows(self) -> set[int]:
        return set(np.unique(self.uav).tolist())

    def hard_rows(self) -> set[int]:
        return set(self.hard)

    def candidates(
        self,
        t_lo: float,
        t_hi: float,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        reach: float,
    ) -> NDArray[np.int64]:
        """Segments overlapping ``[t_lo, t_hi]`` in time whose box comes within ``reach`` of
        the box ``[lo, hi]`` (``reach`` must cover the radii)."""
        if len(self.uav) == 0:
            return np.zeros(0, np.int64)
        t_ok = (self.t1 >= t_lo) & (self.t0 <= t_hi)
        seg_lo = np.minimum(self.p0, self.p1)
        seg_hi = np.maximum(self.p0, self.p1)
        s_ok = np.all((seg_lo <= hi + reach) & (seg_hi >= lo - reach), axis=1)
        return np.flatnonzero(t_ok & s_ok)
