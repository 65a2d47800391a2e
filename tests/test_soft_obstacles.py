"""Soft-obstacle geometry (kernels/occupancy.py) against brute-force closest approach."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dtapp.kernels.conflicts import Segments
from dtapp.kernels.occupancy import SoftObstacles, hover_entry, move_window


def min_distance(
    p: np.ndarray,
    v: np.ndarray,
    x: float,
    d: float,
    q0: np.ndarray,
    u: np.ndarray,
    a: float,
    b: float,
) -> float:
    """Exact minimum distance over the (closed) overlap of the two time windows."""
    lo, hi = max(x, a), min(x + d, b)
    if hi < lo:
        return math.inf
    d0 = (p + v * (lo - x)) - (q0 + u * (lo - a))
    dv = v - u
    aa = float(dv @ dv)
    s = 0.0 if aa == 0.0 else min(max(-float(d0 @ dv) / aa, 0.0), hi - lo)
    e = d0 + dv * s
    return math.sqrt(float(e @ e))


@pytest.mark.parametrize("seed", range(40))
def test_move_window_matches_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-3, 3, 3)
    offset = rng.integers(-1, 2, 3).astype(float)
    d = float(np.linalg.norm(offset) / rng.uniform(0.5, 3)) or 1.0
    v = offset / d
    q0 = rng.uniform(-3, 3, 3)
    a = float(rng.uniform(-4, 4))
    b = a + float(rng.uniform(0.2, 5))
    u = (rng.uniform(-3, 3, 3) if rng.random() < 0.8 else np.zeros(3)) / (b - a)
    rho = float(rng.uniform(0.5, 3))
    window = move_window(p, v, d, q0, u, a, b, rho)
    for x in np.linspace(a - d - 2, b + 2, 801):
        dist = min_distance(p, v, float(x), d, q0, u, a, b)
        if window is None:
            assert dist >= rho - 1e-7, (seed, x)
        elif window[0] + 1e-6 < x < window[1] - 1e-6:
            assert dist < rho + 1e-7, (seed, x, window)
        elif x < window[0] - 1e-6 or x > window[1] + 1e-6:
            assert dist >= rho - 1e-7, (seed, x, window)


def test_move_window_head_on_and_parked() -> None:
    # a UAV parked at the origin on [0, 100]; we fly along x from -5 to -4 in 1 s
    window = move_window(
        np.array([-5.0, 0, 0]),
        np.array([1.0, 0, 0]),
        1.0,
        np.zeros(3),
        np.zeros(3),
        0.0,
        100.0,
        4.5,
    )
    # conflicts while the overlap is longer than an instant and we are within 4.5 m (x < 99.5)
    assert window == pytest.approx((-1.0, 99.5))
    window = move_window(
        np.array([-10.0, 0, 0]),
        np.array([1.0, 0, 0]),
        1.0,
        np.zeros(3),
        np.zeros(3),
        0.0,
        100.0,
        4.5,
    )
    assert window is None


def test_hover_entry() -> None:
    # a UAV flies past (0, 0, 0) along x at 1 m/s, at x = t - 10
    q0, u = np.array([-10.0, 0, 0]), np.array([1.0, 0, 0])
    assert hover_entry(np.zeros(3), 0.0, q0, u, 0.0, 20.0, 2.0) == pytest.approx(8.0)
    assert hover_entry(np.zeros(3), 9.0, q0, u, 0.0, 20.0, 2.0) == 9.0  # already too close
    assert hover_entry(np.zeros(3), 13.0, q0, u, 0.0, 20.0, 2.0) == math.inf  # it has passed
    assert hover_entry(np.array([0.0, 2.0, 0]), 0.0, q0, u, 0.0, 20.0, 2.0) == math.inf  # grazes


def test_insert_and_remove_in_place() -> None:
    soft = SoftObstacles(radius=np.ones(3), safety_buffer=0.5)
    seg = Segments(
        uav=np.zeros(2, np.int32),
        t0=np.array([0.0, 1.0]),
        t1=np.array([1.0, 2.0]),
        p0=np.zeros((2, 3)),
        p1=np.ones((2, 3)),
    )
    soft.insert(1, seg)
    soft.insert(2, seg)
    assert soft.rows() == {1, 2} and len(soft.uav) == 4
    soft.insert(1, seg)  # replaces
    assert len(soft.uav) == 4
    soft.remove(2)
    assert soft.rows() == {1}
    assert soft.candidates(0.5, 0.6, np.zeros(3), np.zeros(3), 0.1).tolist() == [0]
