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


def move_window(
    start: NDArray[np.float64],
    velocity: NDArray[np.float64],
    duration: float,
    q0: NDArray[np.float64],
    u: NDArray[np.float64],
    a: float,
    b: float,
    rho: float,
) -> tuple[float, float] | None:
    """Departure times ``x`` for which the move ``start + velocity (t - x)``, ``t in [x, x +
    duration]``, comes closer than ``rho`` to ``q0 + u (t - a)``, ``t in [a, b]``.

    Returns the closure ``(lo, hi)`` of the (open, convex) set, or None when it is empty or
    a single point.
    """
    big_a = start - q0 + u * a  # relative position at (x, s) = (0, 0)
    bx = -u
    bs = velocity - u
    r2 = rho * rho

    def f(x: float, s: float) -> float:
        r = big_a + bx * x + bs * s
        return float(r @ r)

    def inside(x: float, s: float) -> bool:
        eps = 1e-12 * max(1.0, abs(x) + abs(s))
        return -eps <= s <= duration + eps and a - eps <= x + s <= b + eps

    xs: list[float] = []
    d = duration
    for x, s in ((a, 0.0), (b, 0.0), (a - d, d), (b - d, d)):
        if f(x, s) <= r2:
            xs.append(x)
    aa, ab, as_ = float(big_a @ big_a), float(big_a @ bx), float(big_a @ bs)
    xx, xs_, ss = float(bx @ bx), float(bx @ bs), float(bs @ bs)
    # edges s = const: F(x) = xx x^2 + 2 (ab + xs_ s) x + (aa + 2 as_ s + ss s^2)
    for s in (0.0, d):
        for x in _quadratic_roots(xx, 2.0 * (ab + xs_ * s), aa + 2.0 * as_ * s + ss * s * s - r2):
            if inside(x, s):
                xs.append(x)
    # edges x + s = c: x = c - s, r = (A + Bx c) + (Bs - Bx) s
    dd = bs - bx
    for c in (a, b):
        base = big_a + bx * c
        for s in _quadratic_roots(float(dd @ dd), 2.0 * float(base @ dd), float(base @ base) - r2):
            if inside(c - s, s):
                xs.append(c - s)
    # vertical tangency: dF/ds = 0 -> s = -(as_ + xs_ x) / ss, then F(x, s(x)) = r2
    if ss > 0.0:
        k0, k1 = -as_ / ss, -xs_ / ss  # s = k0 + k1 x
        c0 = big_a + bs * k0
        c1 = bx + bs * k1
        for x in _quadratic_roots(float(c1 @ c1), 2.0 * float(c0 @ c1), float(c0 @ c0) - r2):
            if inside(x, k0 + k1 * x):
                xs.append(x)
    if not xs:
        return None
    lo, hi = min(xs), max(xs)
    return (lo, hi) if hi > lo else None


def hover_entry(
    point: NDArray[np.float64],
    t_from: float,
    q0: NDArray[np.float64],
    u: NDArray[np.float64],
    a: float,
    b: float,
    rho: float,
) -> float:
    """First time ``t >= t_from`` in ``[a, b]`` at which ``q0 + u (t - a)`` is closer than
    ``rho`` to ``point``; ``inf`` if never (hovering up to that time does not conflict)."""
    lo = max(t_from, a)
    if lo >= b:
        return math.inf
    d0 = q0 + u * (lo - a) - point
    c = float(d0 @ d0) - rho * rho
    if c < 0.0:
        return lo
    qa, qb = float(u @ u), 2.0 * float(d0 @ u)
    roots = [r for r in _quadratic_roots(qa, qb, c) if r >= 0.0] if qa > 0.0 else []
    if len(roots) < 2 or roots[1] - roots[0] <= 0.0:
        return math.inf  # tangent or no crossing: never strictly closer
    entry = lo + roots[0]
    return entry if entry < b else math.inf


def ball_exit(
    point: NDArray[np.float64],
    q0: NDArray[np.float64],
    u: NDArray[np.float64],
    a: float,
    b: float,
    rho: float,
) -> float:
    """When ``q0 + u (t - a)``, ``t in [a, b]``, last leaves the open ball of radius ``rho``
    around ``point``; ``-inf`` if it is never inside."""
    d0 = q0 - point
    c = float(d0 @ d0) - rho * rho
    qa, qb = float(u @ u), 2.0 * float(d0 @ u)
    if qa == 0.0:
        return b if c < 0.0 else -math.inf
    roots = _quadratic_roots(qa, qb, c)
    if len(roots) < 2 or roots[1] <= roots[0]:
        return -math.inf
    lo, hi = a + roots[0], a + roots[1]
    if hi <= a or lo >= b:
        return -math.inf
    return min(hi, b)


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

    def insert(self, row: int, segments: Segments) -> None:
        """Add UAV ``row``'s path (replacing any path it had)."""
        self.remove(row)
        self.uav = np.concatenate([self.uav, np.full(len(segments), row, np.int32)])
        self.t0 = np.concatenate([self.t0, segments.t0])
        self.t1 = np.concatenate([self.t1, segments.t1])
        self.p0 = np.concatenate([self.p0, segments.p0])
        self.p1 = np.concatenate([self.p1, segments.p1])

    def remove(self, row: int) -> None:
        """Drop UAV ``row``'s path, if any."""
        keep = self.uav != row
        if keep.all():
            return
        self.uav, self.t0, self.t1 = self.uav[keep], self.t0[keep], self.t1[keep]
        self.p0, self.p1 = self.p0[keep], self.p1[keep]

    def rows(self) -> set[int]:
        return set(np.unique(self.uav).tolist())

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
