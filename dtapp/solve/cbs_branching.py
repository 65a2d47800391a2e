"""How batch CBS/ECBS splits a conflict into two constraints (Ho et al. 2019's CBS for UTM,
the paper's Sec. 5 baselines), in continuous time and exact geometry.

A conflict is two UAVs ``i`` and ``j`` closer than ``R = r_i + r_j + safety_buffer`` (FORMATS
rule 5). The high level takes the pair's *first* violation and the piece of each path that
is flown at that instant: a move (fixed geometry and duration, departing at ``x``) or a
hover (at one voxel over a run of rows). Each branch constrains one UAV's *own* action, and
the pair of constraints is **sound**: every conflict-free plan keeps at least one of them,
because every plan breaking both has ``i`` and ``j`` closer than ``R`` (closer than the
planning threshold ``R + PLAN_MARGIN``, to be exact). So no solution is cut off and CBS stays
complete and optimal (under the leg search's move model). Each constraint also forbids the
action the current plan takes, so the same conflict never comes back on a branch.

- **Move against move** (continuous-time CBS, Andreychuk et al.): whether ``i`` departing at
  ``s`` and ``j`` departing at ``s'`` collide depends only on ``s' - s``, and the colliding
  offsets form an open interval ``(lo, hi)``. With ``j`` fixed, ``i``'s colliding departures
  end at ``x_j - lo`` (:func:`~dtapp.kernels.occupancy.move_window`); with ``i`` fixed,
  ``j``'s end at ``x_i + hi``. The constraints "``i`` not departing in ``[x_i, x_j - lo)``"
  and "``j`` not departing in ``[x_j, x_i + hi)``": any ``s`` and ``s'`` breaking both have
  ``lo < s' - s < hi``, a collision.
- **Move against hover**: ``i``'s move, departing at ``s``, is inside the ball of radius
  ``R`` round ``j``'s hover voxel during ``(s + e, s + f)`` (:func:`~dtapp.kernels.occupancy.
  ball_window`); ``j`` is present there over ``[a, b]`` (a hover, or a single instant: a
  take-off or a pass-through). For any ``m`` in ``(x_i + e, min(b, x_i + f)]`` with ``beta =
  m - (x_i + e)``: "``i`` not departing in ``[x_i, x_i + beta)``" and "``j`` not present at
  the voxel during ``[m, x_i + f)``". Any ``s`` and presence instant ``tau`` breaking both
  have ``e < tau - s < f``: ``i`` is inside the ball while ``j`` is at its centre. ``m = b``
  when ``j``'s presence ends inside ``i``'s pass, so either branch settles the conflict (a
  split at the middle would leave a chain of ever smaller shifts towards ``b``); else the
  overlap's middle, and a long hover is settled by a few splits of half the pass each.
- **Presence against presence**: two hovers cannot be a first violation (two hovers close
  at one instant are close just before it), but two take-offs at one instant from close
  voxels (a shared hub) are. Both UAVs are kept off their voxels during one window of length
  ``delta`` round the instant (see :func:`_both_present` for why any two presences in it
  are too close).
- A UAV that is already too close at the instant it *departs* a voxel (it takes off, or
  leaves, next to traffic) is treated as present at that voxel, not as flying one of its 26
  moves: a move constraint would leave it the other 25 directions, each a new branch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dtapp.kernels.occupancy import PLAN_MARGIN, ball_window, move_window
from dtapp.model import Scenario, UavPath
from dtapp.search.constraints import Move, Presence

Constraint = Presence | Move
Cell = tuple[int, int, int]


@dataclass(frozen=True)
class Piece:
    """The part of a path flown at one instant: a move (``cell`` to ``target`` departing at
    ``t0``, arriving ``t1``) or a hover at ``cell`` over ``[t0, t1]`` (``target`` is None)."""

    cell: Cell
    target: Cell | None
    t0: float
    t1: float


def piece_at(path: UavPath, t: float) -> Piece:
    """The piece of ``path`` flown just after instant ``t`` (a hover: its whole run of rows)."""
    times = path.times
    k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
    here, there = _cell(path.cells[k]), _cell(path.cells[k + 1])
    if here != there:
        return Piece(here, there, float(times[k]), float(times[k + 1]))
    lo, hi = k, k + 1
    while lo > 0 and _cell(path.cells[lo - 1]) == here:
        lo -= 1
    while hi + 1 < len(times) and _cell(path.cells[hi + 1]) == here:
        hi += 1
    return Piece(here, None, float(times[lo]), float(times[hi]))


def branch(
    scenario: Scenario, i: int, path_i: UavPath, j: int, path_j: UavPath, t: float
) -> tuple[Constraint, Constraint]:
    """The two branches' constraints, for UAV ``i`` and UAV ``j``, of their first violation at
    instant ``t``."""
    fleet = scenario.fleet
    vs = scenario.grid.voxel_size
    rho = float(fleet.radius[i] + fleet.radius[j]) + scenario.safety_buffer + PLAN_MARGIN
    a, b = piece_at(path_i, t), piece_at(path_j, t)
    # a UAV already too close at the instant it leaves a voxel (typically its take-off into
    # traffic) is constrained on its presence there, not on one of its 26 moves
    pa = _present(a, path_i, path_j, t, rho, vs)
    pb = _present(b, path_j, path_i, t, rho, vs)
    if pa.target is None and pb.target is None:
        speeds = (float(fleet.speed[i]), float(fleet.speed[j]))
        return _both_present(pa, pb, t, rho, vs, speeds)
    if pa.target is None and _splits(b, pa, rho, vs):
        return _mover_and_hover(b, pa, rho, vs)[::-1]
    if pb.target is None and _splits(a, pb, rho, vs):
        return _mover_and_hover(a, pb, rho, vs)
    if a.target is not None and b.target is not None:
        return _moves(a, b, rho, vs), _moves(b, a, rho, vs)
    # a true hover against a move with no room to split (numerically touching)
    mover, hover = (a, b) if a.target is not None else (b, a)
    pair = _mover_and_hover(mover, hover, rho, vs)
    return pair if mover is a else pair[::-1]


def _present(
    mine: Piece, path: UavPath, other_path: UavPath, t: float, rho: float, vs: float
) -> Piece:
    """``mine`` as a presence: a hover as it is; a move that departs at ``t`` from within
    ``rho`` of the other UAV as the presence at its start voxel up to the departure; any
    other move as it is."""
    if mine.target is None or mine.t0 != t:
        return mine
    here = np.array(_point(mine.cell, vs))
    if not np.linalg.norm(_position(other_path, t, vs) - here) < rho:
        return mine
    start = mine.t0
    k = int(np.searchsorted(path.times, t, side="right")) - 1
    while k > 0 and _cell(path.cells[k - 1]) == mine.cell:
        k -= 1
        start = float(path.times[k])
    return Piece(mine.cell, None, start, mine.t0)


def _splits(mover: Piece, hover: Piece, rho: float, vs: float) -> bool:
    """Whether the move-hover split has room: the mover is inside the hover's ball before the
    presence ends."""
    if mover.target is None:
        return False
    t_in, t_out = _ball(hover.cell, mover, rho, vs)
    return max(t_in, hover.t0) <= min(t_out, hover.t1) and t_in < min(t_out, hover.t1)


def _position(path: UavPath, t: float, vs: float) -> np.ndarray:
    times = path.times
    k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
    t0, t1 = float(times[k]), float(times[k + 1])
    p0, p1 = path.cells[k] * vs, path.cells[k + 1] * vs
    if t1 <= t0:
        return np.asarray(p1, np.float64)
    return np.asarray(p0 + (p1 - p0) * ((t - t0) / (t1 - t0)), np.float64)


def _point(c: Cell, vs: float) -> tuple[float, float, float]:
    return (c[0] * vs, c[1] * vs, c[2] * vs)


def _velocity(p: Piece, vs: float) -> tuple[float, float, float]:
    assert p.target is not None
    d = p.t1 - p.t0
    a, b = _point(p.cell, vs), _point(p.target, vs)
    return ((b[0] - a[0]) / d, (b[1] - a[1]) / d, (b[2] - a[2]) / d)


def _moves(mine: Piece, other: Piece, rho: float, vs: float) -> Move:
    """``mine`` may not depart from its departure to the end of its window of departures
    that collide with ``other`` as flown."""
    assert mine.target is not None
    window = move_window(
        _point(mine.cell, vs),
        _velocity(mine, vs),
        mine.t1 - mine.t0,
        _point(other.cell, vs),
        _velocity(other, vs),
        other.t0,
        other.t1,
        rho,
    )
    end = window[1] if window is not None and window[1] > mine.t0 else _just_after(mine.t0)
    return Move(mine.cell, mine.target, mine.t0, end)


def _ball(centre: Cell, mover: Piece, rho: float, vs: float) -> tuple[float, float]:
    """When ``mover`` is inside the ball of radius ``rho`` round ``centre``'s centre."""
    start = _point(mover.cell, vs)
    return ball_window(_point(centre, vs), start, _velocity(mover, vs), mover.t0, mover.t1, rho)


def _mover_and_hover(mover: Piece, hover: Piece, rho: float, vs: float) -> tuple[Move, Presence]:
    assert mover.target is not None
    t_in, t_out = _ball(hover.cell, mover, rho, vs)
    lo, hi = max(t_in, hover.t0), min(t_out, hover.t1)
    if not (hi >= lo and hi > t_in):
        # numerically touching only (never for a violation the conflict kernel reports): the
        # mover's departure and an instant of the presence, each forbidden alone
        at = min(max(lo, hover.t0), hover.t1)
        return Move(mover.cell, mover.target, mover.t0, _just_after(mover.t0)), Presence(
            hover.cell, math.nextafter(at, -math.inf), math.nextafter(at, math.inf)
        )
    # the presence window [m, t_out) and the move window [x, x + m - t_in), m in (t_in, hi]:
    # m = hi when the presence ends inside the mover's pass (a take-off, a pass-through),
    # which settles the conflict in either branch; else the overlap's middle
    middle = hi if hi < t_out else 0.5 * (lo + hi)
    beta = middle - t_in
    move = Move(mover.cell, mover.target, mover.t0, max(mover.t0 + beta, _just_after(mover.t0)))
    return move, Presence(hover.cell, math.nextafter(middle, -math.inf), t_out)


def _both_present(
    a: Piece, b: Piece, t: float, rho: float, vs: float, speeds: tuple[float, float]
) -> tuple[Presence, Presence]:
    """Two presences at once (two hovers, or two take-offs at one instant): each UAV kept
    off its voxel for one window of length ``delta`` holding ``t``. Whichever of two such
    presences comes later finds the other UAV at most ``v delta`` from its own voxel (and
    still airborne: nobody lands within a move's duration of a voxel it is present at), so
    ``delta = min((rho - gap) / v, voxel / v)`` over both speeds keeps them closer than
    ``rho``."""
    gap = float(np.linalg.norm(np.subtract(_point(a.cell, vs), _point(b.cell, vs))))
    delta = min(min((rho - gap) / v, vs / v) for v in speeds)
    lo = math.nextafter(t, -math.inf)
    hi = lo + delta if delta > 0.0 else math.nextafter(t, math.inf)
    return Presence(a.cell, lo, max(hi, math.nextafter(t, math.inf))), Presence(
        b.cell, lo, max(hi, math.nextafter(t, math.inf))
    )


def _just_after(t: float) -> float:
    return math.nextafter(t, math.inf)


def _cell(c: np.ndarray) -> Cell:
    return (int(c[0]), int(c[1]), int(c[2]))
