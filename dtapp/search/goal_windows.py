"""When a conflict-free arrival at a leg's goal is possible at all: the goal's blocked times.

An improvement on the paper's Sec. 4.2 order (fewest conflicts, then earliest arrival). A
UAV whose delivery is next to a busy hub must find 10 s of handover with nobody near; until
such a window, every conflict-free state of the search is expanded, however far off the
window is (hundreds of thousands of states on city-500). The other UAVs' segments tell in
advance when a conflict-free arrival is impossible: at time ``t`` the UAV is at the goal and
then hovers there for ``wait`` seconds, so ``t`` must avoid ``(lo_k - wait, hi_k)`` for every
other UAV's segment ``k`` that is inside the open ball of radius ``rho_k`` (the search's
conflict distance) round the goal on ``(lo_k, hi_k)``.

For a state with no conflicts so far, ``W(g + h)`` (the first unblocked instant at or after
its earliest possible arrival) is a lower bound of every conflict-free completion, so the
search orders those states by ``max(g + w h, W(g + h) + (w - 1) h)``: states that could only
arrive in a blocked period wait behind the ones that can arrive when the goal is clear. With a
weighted order (``w > 1``) the raised key keeps the weighting of the remaining flight that
every unblocked key has, so that both are ranked on one scale (at the bare ``W(g + h)``, one
search in the controller's traffic spent 100,000 expansions where the plain order found the
path in 256). States that already met someone keep the plain order (their completions may meet
more). Nothing is pruned: the bound only orders, so the search stays complete.

Each blocked interval is narrowed by :data:`EDGE` seconds at both ends, so that float rounding
against the search's own conflict test can only make the bound lower.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import NDArray

from dtapp.kernels.conflicts import Segments
from dtapp.kernels.occupancy import PLAN_MARGIN, SoftObstacles
from dtapp.kernels.traffic import TrafficIndex
from dtapp.search.legs import LegRequest

EDGE = 1e-9
"""Seconds taken off each end of a blocked interval."""
PAST_MARGIN = 1.0
"""Seconds before a leg's departure from which :func:`goal_blocks` reads the traffic: far
more than the rounding of the search's arrival bounds, so that no arrival it asks about
can fall before the blocks it is given start to be exact."""


def blocked_arrivals(
    segments: Segments,
    radius: NDArray[np.float64],
    safety_buffer: float,
    my_radius: float,
    self_row: int,
    point: NDArray[np.float64],
    wait: float,
    speed: float = math.inf,
    approach: float = 0.0,
) -> NDArray[np.float64]:
    """``(m, 2)`` sorted, disjoint open intervals of arrival times at ``point`` (metres) from
    which a hover of ``wait`` seconds would meet one of ``segments`` (``self_row``'s own
    excluded), or the approach would: flying at most ``speed`` (m/s) from a start
    ``approach`` metres away (see :func:`_approach_end`). Any segments may be given: those
    that never come near add nothing."""
    keep = segments.uav != self_row
    t0, t1 = segments.t0[keep], segments.t1[keep]
    p0, p1 = segments.p0[keep], segments.p1[keep]
    rho = my_radius + radius[segments.uav[keep]] + safety_buffer + PLAN_MARGIN
    span = t1 - t0
    u = (p1 - p0) / span[:, None]
    d0 = p0 - np.asarray(point, np.float64)
    qa = np.einsum("ij,ij->i", u, u)
    qb = 2.0 * np.einsum("ij,ij->i", d0, u)
    qc = np.einsum("ij,ij->i", d0, d0) - rho * rho
    lo = np.full(len(t0), np.inf)
    hi = np.full(len(t0), -np.inf)
    still = qa == 0.0
    inside = still & (qc < 0.0)
    lo[inside], hi[inside] = t0[inside], t1[inside]
    disc = qb * qb - 4.0 * qa * qc
    moving = ~still & (disc > 0.0)
    root = np.sqrt(disc[moving])
    a = qa[moving]
    lo[moving] = np.maximum(t0[moving] + (-qb[moving] - root) / (2.0 * a), t0[moving])
    hi[moving] = np.minimum(t0[moving] + (-qb[moving] + root) / (2.0 * a), t1[moving])
    near = hi > lo
    if speed < math.inf and approach > 0.0 and near.any():
        hi[near] = _approach_end(
            lo[near], hi[near], t0[near], d0[near], u[near], rho[near], speed, approach
        )
    # only segments that do enter the ball block anything (one whose ball crossing lies
    # outside its time span has lo > hi, and widening by the wait must not make it real)
    lo, hi = lo[near] - max(wait, 0.0) + EDGE, hi[near] - EDGE
    real = hi > lo
    return merge_open(lo[real], hi[real])


def _approach_end(
    lo: NDArray[np.float64],
    hi: NDArray[np.float64],
    t0: NDArray[np.float64],
    d0: NDArray[np.float64],
    u: NDArray[np.float64],
    rho: NDArray[np.float64],
    speed: float,
    approach: float,
) -> NDArray[np.float64]:
    """Per segment, an end ``E >= hi`` such that every arrival in ``(lo, E)`` meets it on the
    way in. Arriving at ``t``, the UAV is at time ``tau <= t`` within ``speed (t - tau)`` of
    the goal, and airborne while that is less than ``approach`` (its start is farther); the
    segment, at ``d(tau)`` from the goal, is then closer than ``rho`` whenever
    ``d(tau) + speed (t - tau) < rho``. So each ``tau`` of ``[lo, hi]`` blocks
    ``[tau, tau + min(approach, rho - d(tau)) / speed)``; their union is ``(lo, E)`` with
    ``E`` the largest ``end(tau) = tau + min(approach, rho - d(tau)) / speed``.

    ``end`` is concave on ``[lo, hi]`` (``d`` is convex along a straight move), so its
    maximum is at an end of the span, at a kink of the ``min`` (where ``d = rho - approach``)
    or where ``tau + (rho - d) / speed`` is stationary (``d' = speed``): all in closed form
    with ``d(tau)^2 = |u|^2 s^2 + d_min^2``, ``s`` the time from the closest approach, and
    ``d' = speed`` at ``s = speed d_min / (|u| sqrt(|u|^2 - speed^2))`` (never, if the
    segment is no faster than ``speed``: then ``end`` only grows). Any ``tau`` gives a sound
    ``E``; the largest candidate is the exact maximum."""

    def end(tau: NDArray[np.float64]) -> NDArray[np.float64]:
        tau = np.clip(tau, lo, hi)
        d = np.linalg.norm(d0 + u * (tau - t0)[:, None], axis=1)
        return tau + np.clip(np.minimum(approach, rho - d), 0.0, None) / speed

    uu = np.einsum("ij,ij->i", u, u)
    du = np.einsum("ij,ij->i", d0, u)
    moving = uu > 0.0
    safe_uu = np.where(moving, uu, 1.0)
    closest = np.where(moving, t0 - du / safe_uu, hi)  # time of the closest approach
    d_min2 = np.maximum(np.einsum("ij,ij->i", d0, d0) - du * du / safe_uu, 0.0)
    fast = uu > speed * speed
    stationary = np.where(
        fast,
        closest + speed * np.sqrt(d_min2) / np.sqrt(np.where(fast, uu * (uu - speed * speed), 1.0)),
        hi,
    )
    kink = np.maximum(rho - approach, 0.0)
    reach2 = (kink * kink - d_min2) / safe_uu
    crossing = moving & (reach2 >= 0.0)
    s_kink = np.sqrt(np.where(crossing, reach2, 0.0))
    candidates = [lo, hi, stationary, closest - s_kink, closest + s_kink]
    return np.maximum.reduce([hi, *(end(tau) for tau in candidates)])


def merge_open(lo: NDArray[np.float64], hi: NDArray[np.float64]) -> NDArray[np.float64]:
    """The union of open intervals ``(lo, hi)`` as sorted disjoint ones (touching ends stay
    apart: the shared instant is in neither)."""
    if len(lo) == 0:
        return np.zeros((0, 2), np.float64)
    order = np.lexsort((hi, lo))
    lo, hi = lo[order], hi[order]
    reach = np.maximum.accumulate(hi)
    starts = np.ones(len(lo), np.bool_)
    starts[1:] = lo[1:] >= reach[:-1]
    out = np.empty((int(np.count_nonzero(starts)), 2), np.float64)
    out[:, 0] = lo[starts]
    out[:, 1] = np.maximum.reduceat(hi, np.flatnonzero(starts))
    return out


def first_clear(blocks: NDArray[np.float64], t: float) -> float:
    """The first instant ``>= t`` in none of ``blocks`` (:func:`blocked_arrivals`)."""
    i = bisect.bisect_right(blocks[:, 1].tolist(), t)
    if i < len(blocks) and blocks[i, 0] < t:
        return float(blocks[i, 1])
    return t


def goal_blocks(
    soft: TrafficIndex | SoftObstacles, voxel_size: float, request: LegRequest, self_row: int
) -> NDArray[np.float64]:
    """:func:`blocked_arrivals` at ``request.goal`` among the paths of ``soft`` (either
    store; from a :class:`TrafficIndex`, only the segments that come near the goal, end
    after ``request.depart`` less :data:`PAST_MARGIN` and begin before the latest arrival
    (deadline or endurance) plus the handover and :data:`PAST_MARGIN`).

    Exact for every arrival from ``request.depart`` plus the straight flight to the goal,
    the earliest any leg from that departure (or a later one) can arrive, up to the latest
    arrival the leg allows, which is all its users ask about: a segment that ends at
    ``t1`` blocks arrivals until ``t1`` plus the approach's flight at most
    (:func:`_approach_end`), so one that ends before the departure blocks nothing from that
    instant on; one that begins at ``t0`` blocks arrivals from ``t0`` less the handover on,
    so one that begins after the deadline's handover blocks none the leg may take. Later
    blocks are left out: a busy day's traffic runs many minutes past a request's deadline
    (at the city's hubs, reading 7 minutes more of it took a call from 2.2 to 3.3 ms).
    Beyond the deadline the first clear instant (:func:`first_clear`) may then come earlier
    than with every segment, never at or before the deadline, so it stays a lower bound and
    a leg search that orders by it stays complete."""
    point = np.asarray(request.goal, np.float64) * voxel_size
    latest = min(request.latest_arrival, request.latest_arrival_endurance)
    before = latest + max(request.goal_wait, 0.0) + PAST_MARGIN
    near = nearby_traffic(
        soft, point, request.radius + 1.0, after=request.depart - PAST_MARGIN, before=before
    )
    return blocked_arrivals(
        near,
        soft.radius,
        soft.safety_buffer,
        request.radius,
        self_row,
        point,
        request.goal_wait,
        request.speed,
        approach_distance(request, voxel_size),
    )


def nearby_traffic(
    soft: TrafficIndex | SoftObstacles,
    point: NDArray[np.float64],
    reach: float,
    after: float = -math.inf,
    before: float = math.inf,
) -> Segments:
    """The segments of ``soft`` that may come within ``reach`` plus any UAV's conflict
    distance of ``point`` (metres) and begin at or before ``before`` (either store): from a
    :class:`TrafficIndex`, those its grid lists near the point that end at or after
    ``after`` (:meth:`TrafficIndex.near`); from a :class:`SoftObstacles` store, all the
    others."""
    if isinstance(soft, TrafficIndex):
        return soft.near(point, reach + soft.max_radius + soft.safety_buffer, after, before)
    k = soft.t0 <= before
    return Segments(soft.uav[k], soft.t0[k], soft.t1[k], soft.p0[k], soft.p1[k])


def approach_distance(request: LegRequest, voxel_size: float) -> float:
    """Metres between the leg's start and goal (the UAV is airborne nearer the goal)."""
    gap = np.asarray(request.goal, np.float64) - np.asarray(request.start, np.float64)
    return float(np.linalg.norm(gap)) * voxel_size
