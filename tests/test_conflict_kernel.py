"""The conflict kernels (dtapp.kernels.conflicts) against the NumPy reference and by hand.

FORMATS.md rule 5: a pair violates separation when, while both are airborne on their half-open
intervals, ``dist < r_i + r_j + safety_buffer - 1e-6``.
"""

from __future__ import annotations

import itertools
import subprocess
import sys

import numpy as np
import pytest
from numpy.typing import NDArray

from dtapp.kernels.conflicts import (
    ConflictIndex,
    ConflictPairs,
    Segments,
    find_conflicts,
    find_conflicts_reference,
)

TOL = 1e-6

# ---------------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------------


def make_segments(rows: list[tuple[int, float, float, tuple, tuple]]) -> Segments:
    """Segments from ``(uav, t0, t1, p0, p1)`` rows."""
    if not rows:
        return Segments.empty()
    uav, t0, t1, p0, p1 = zip(*rows, strict=True)
    return Segments(
        uav=np.array(uav, np.int32),
        t0=np.array(t0, np.float64),
        t1=np.array(t1, np.float64),
        p0=np.array(p0, np.float64).reshape(-1, 3),
        p1=np.array(p1, np.float64).reshape(-1, 3),
    )


def path_rows(uav: int, waypoints: list[tuple[float, float, float, float]]) -> list:
    """Rows of one path through ``(x, y, z, t)`` waypoints (a repeated point is a wait)."""
    return [(uav, a[3], b[3], a[:3], b[:3]) for a, b in itertools.pairwise(waypoints)]


def random_walk(
    rng: np.random.Generator, steps: int, grid: int, voxel: float, t_start: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A random 26-neighbour walk with waits, at a random constant speed: points and times."""
    speed = rng.uniform(1.0, 5.0)
    cell = rng.integers(0, grid, 3)
    cells, times = [cell], [t_start]
    for _ in range(steps):
        if rng.random() < 0.25:
            nxt, dt = cell, rng.uniform(0.05, 3.0)  # wait: a zero-velocity segment
        else:
            nxt = np.clip(cell + rng.integers(-1, 2, 3), 0, grid - 1)
            dist = float(np.linalg.norm(nxt - cell)) * voxel
            dt = dist / speed if dist > 0 else rng.uniform(0.05, 3.0)
        cells.append(nxt)
        times.append(times[-1] + dt)
        cell = nxt
    return np.array(cells, np.float64) * voxel, np.array(times)


def walk_segments(uav: int, points: NDArray[np.float64], times: NDArray[np.float64]) -> Segments:
    n = len(times) - 1
    return Segments(
        uav=np.full(n, uav, np.int32), t0=times[:-1], t1=times[1:], p0=points[:-1], p1=points[1:]
    )


def concat(parts: list[Segments]) -> Segments:
    parts = [p for p in parts if len(p)]
    if not parts:
        return Segments.empty()
    return Segments(
        uav=np.concatenate([p.uav for p in parts]),
        t0=np.concatenate([p.t0 for p in parts]),
        t1=np.concatenate([p.t1 for p in parts]),
        p0=np.concatenate([p.p0 for p in parts]),
        p1=np.concatenate([p.p1 for p in parts]),
    )


def take(seg: Segments, keep: NDArray[np.bool_] | NDArray[np.int64]) -> Segments:
    return Segments(seg.uav[keep], seg.t0[keep], seg.t1[keep], seg.p0[keep], seg.p1[keep])


def random_fleet(
    seed: int, n_uav: int, max_steps: int, grid: int = 6
) -> tuple[Segments, NDArray[np.float64], float]:
    rng = np.random.default_rng(seed)
    voxel = float(rng.choice([0.5, 1.0, 1.5]))
    horizon = float(rng.uniform(1.0, 40.0))
    parts = []
    for i in range(n_uav):
        if rng.random() < 0.1:
            continue  # a fleet row without a path
        points, times = random_walk(
            rng, int(rng.integers(1, max_steps + 1)), grid, voxel, rng.uniform(0, horizon)
        )
        parts.append(walk_segments(i, points, times))
    radius = rng.uniform(0.5, 2.0, n_uav + int(rng.integers(0, 3)))
    return concat(parts), radius, float(rng.uniform(0.0, 1.0))


def assert_same(got: ConflictPairs, want: ConflictPairs, label: str) -> None:
    assert np.array_equal(got.a, want.a) and np.array_equal(got.b, want.b), (
        f"{label}: pairs differ: got {list(zip(got.a, got.b, strict=True))[:10]}, "
        f"want {list(zip(want.a, want.b, strict=True))[:10]}"
    )
    np.testing.assert_allclose(got.time, want.time, rtol=0, atol=1e-9, err_msg=label)
    np.testing.assert_allclose(got.pos_a, want.pos_a, rtol=0, atol=1e-9, err_msg=label)
    np.testing.assert_allclose(got.pos_b, want.pos_b, rtol=0, atol=1e-9, err_msg=label)


def check_well_formed(
    pairs: ConflictPairs, radius: NDArray[np.float64], buffer: float, label: str
) -> None:
    assert np.all(pairs.a < pairs.b), label
    key = pairs.a.astype(np.int64) * (1 << 32) + pairs.b
    assert np.all(np.diff(key) > 0), f"{label}: not sorted and unique"
    dist = np.linalg.norm(pairs.pos_a - pairs.pos_b, axis=1)
    assert np.all(dist <= radius[pairs.a] + radius[pairs.b] + buffer - TOL + 1e-9), label


# ---------------------------------------------------------------------------------------------
# kernel == reference on seeded random fleets
# ---------------------------------------------------------------------------------------------

SIZES = [(2, 20), (5, 10), (12, 25), (30, 30), (60, 15)]


@pytest.mark.parametrize("seed", range(40))
def test_kernel_matches_reference_on_random_fleets(seed: int) -> None:
    n_uav, max_steps = SIZES[seed % len(SIZES)]
    segments, radius, buffer = random_fleet(seed, n_uav, max_steps)
    label = f"seed={seed} uavs={n_uav} segments={len(segments)} buffer={buffer:.3f}"
    want = find_conflicts_reference(segments, radius, buffer)
    got = find_conflicts(segments, radius, buffer)
    assert_same(got, want, label)
    check_well_formed(want, radius, buffer, label)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize(
    "grid", [{"cell_size": 0.7, "time_bucket": 0.2}, {"cell_size": 50.0, "time_bucket": 100.0}]
)
def test_grid_parameters_change_nothing(seed: int, grid: dict[str, float]) -> None:
    segments, radius, buffer = random_fleet(1000 + seed, 25, 20)
    label = f"seed={1000 + seed} grid={grid}"
    want = find_conflicts_reference(segments, radius, buffer)
    assert_same(ConflictIndex(segments, radius, buffer, **grid).pairs(), want, label)


def test_coarsening_under_an_entry_limit_changes_nothing() -> None:
    segments, radius, buffer = random_fleet(77, 30, 30)
    limit = 2 * len(segments)
    index = ConflictIndex(
        segments, radius, buffer, cell_size=0.2, time_bucket=0.05, max_entries=limit
    )
    assert index.entries <= limit
    assert index.cell_size > 0.2 or index.time_bucket > 0.05
    assert_same(index.pairs(), find_conflicts_reference(segments, radius, buffer), "seed=77")


@pytest.mark.parametrize("seed", range(5))
def test_segment_order_does_not_matter(seed: int) -> None:
    segments, radius, buffer = random_fleet(2000 + seed, 20, 25)
    perm = np.random.default_rng(seed).permutation(len(segments))
    want = find_conflicts(segments, radius, buffer)
    assert_same(find_conflicts(take(segments, perm), radius, buffer), want, f"seed={2000 + seed}")
    assert_same(
        find_conflicts_reference(take(segments, perm), radius, buffer), want, f"seed={2000 + seed}"
    )


def test_many_conflicts_grow_the_output() -> None:
    # Everyone hovers in one small box for a long time: far more violating segment pairs than
    # the initial output capacity, which must grow without losing any.
    rng = np.random.default_rng(3)
    parts = []
    for i in range(60):
        p = rng.uniform(0, 1, 3)
        times = np.arange(0.0, 41.0)
        parts.append(walk_segments(i, np.repeat(p[None], len(times), axis=0), times))
    segments = concat(parts)
    radius = np.full(60, 1.0)
    got = find_conflicts(segments, radius, 0.0)
    assert len(got) == 60 * 59 // 2
    assert_same(got, find_conflicts_reference(segments, radius, 0.0), "crowd")


# ---------------------------------------------------------------------------------------------
# grazing contacts at the threshold
# ---------------------------------------------------------------------------------------------


def both(segments: Segments, radius: NDArray[np.float64], buffer: float) -> ConflictPairs:
    want = find_conflicts_reference(segments, radius, buffer)
    assert_same(find_conflicts(segments, radius, buffer), want, "kernel vs reference")
    return want


GEOMETRIES = ["head-on", "pursuit", "crossing"]


def grazing_pair(geometry: str, offset: float) -> Segments:
    """Two UAVs whose closest approach is exactly ``offset`` (exact in binary arithmetic)."""
    if geometry == "head-on":  # opposite directions on parallel lines, closest at t = 5
        a = path_rows(0, [(0, 0, 0, 0), (10, 0, 0, 10)])
        b = path_rows(1, [(10, offset, 0, 0), (0, offset, 0, 10)])
    elif geometry == "pursuit":  # b overtakes a on a parallel line at t = 5
        a = path_rows(0, [(0, 0, 0, 0), (10, 0, 0, 10)])
        b = path_rows(1, [(-5, offset, 0, 0), (15, offset, 0, 10)])
    else:  # crossing at right angles, b passes above a at t = 5
        a = path_rows(0, [(-5, 0, 0, 0), (5, 0, 0, 10)])
        b = path_rows(1, [(0, -5, offset, 0), (0, 5, offset, 10)])
    return make_segments(a + b)


@pytest.mark.parametrize("geometry", GEOMETRIES)
@pytest.mark.parametrize(("r0", "r1", "buffer"), [(0.5, 1.25, 0.25), (2.0, 0.75, 0.5)])
def test_grazing_contact_at_the_threshold(
    geometry: str, r0: float, r1: float, buffer: float
) -> None:
    radius = np.array([r0, r1])
    rt = (r0 + r1 + buffer) - TOL  # the threshold, computed as the kernels compute it
    assert len(both(grazing_pair(geometry, rt), radius, buffer)) == 0
    assert len(both(grazing_pair(geometry, rt * (1 + 1e-12)), radius, buffer)) == 0
    below = both(grazing_pair(geometry, rt - 1e-9), radius, buffer)
    assert len(below) == 1 and (below.a[0], below.b[0]) == (0, 1)
    assert below.time[0] == pytest.approx(5.0, abs=1e-3)
    assert np.linalg.norm(below.pos_a[0] - below.pos_b[0]) == pytest.approx(rt, abs=1e-6)


@pytest.mark.parametrize("geometry", GEOMETRIES)
def test_entry_time_of_a_deep_conflict(geometry: str) -> None:
    radius = np.array([1.0, 0.5])
    buffer = 0.5
    rt = 2.0 - TOL
    got = both(grazing_pair(geometry, 0.0), radius, buffer)
    # Relative speed 2 (head-on), 1 (pursuit) or sqrt(2) (crossing), closing on t = 5.
    closing = {"head-on": 2.0, "pursuit": 1.0, "crossing": np.sqrt(2.0)}[geometry]
    assert got.time[0] == pytest.approx(5.0 - rt / closing, abs=1e-9)
    assert np.linalg.norm(got.pos_a[0] - got.pos_b[0]) == pytest.approx(rt, abs=1e-9)


def test_no_threshold_left_means_no_conflict() -> None:
    segments = grazing_pair("head-on", 0.0)
    assert len(both(segments, np.array([0.5, 0.5]), 0.0)) == 1
    assert len(find_conflicts(segments, np.array([0.5, 0.5]), 0.0, tol=1.0)) == 0
    assert len(find_conflicts_reference(segments, np.array([0.5, 0.5]), 0.0, tol=1.0)) == 0


# ---------------------------------------------------------------------------------------------
# half-open airborne intervals
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("start", "conflict"), [(5.0, False), (5.0 - 1e-3, True)])
def test_landing_as_the_other_takes_off(start: float, conflict: bool) -> None:
    # UAV 0 arrives at the origin, hovers and lands at t = 5; UAV 1 takes off there.
    a = path_rows(0, [(-3, 0, 0, 0), (0, 0, 0, 3), (0, 0, 0, 5)])
    take_off = [(0.0, 0.0, 0.0, start)] if start < 5.0 else []
    b = path_rows(1, [*take_off, (0, 0, 0, 5), (3, 0, 0, 8)])
    got = both(make_segments(a + b), np.array([1.0, 1.0]), 0.5)
    if not conflict:
        assert len(got) == 0
    else:
        assert len(got) == 1
        assert got.time[0] == start
        np.testing.assert_array_equal(got.pos_a[0], [0, 0, 0])
        np.testing.assert_array_equal(got.pos_b[0], [0, 0, 0])


def test_same_uav_never_conflicts_with_itself() -> None:
    rows = path_rows(3, [(0, 0, 0, 0), (1, 0, 0, 1), (0, 0, 0, 2), (0, 0, 0, 3)])
    assert len(both(make_segments(rows), np.ones(4), 1.0)) == 0


# ---------------------------------------------------------------------------------------------
# the first conflict time is the earliest over all violating segment pairs
# ---------------------------------------------------------------------------------------------


def test_first_conflict_is_the_earliest_entry() -> None:
    # UAV 0 hovers at the origin over [0, 100] in ten wait segments; UAV 1 passes it three
    # times. Segments are listed latest first, so array order cannot give the answer.
    hover = [(0.0, 0.0, 0.0, float(t)) for t in range(0, 101, 10)]
    visits = [
        (-20.0, 3.0, 0.0, 0.0),
        (20.0, 3.0, 0.0, 40.0),  # passes 3 m off at t = 20: no conflict for R = 2.5
        (20.0, 1.0, 0.0, 50.0),
        (-20.0, 1.0, 0.0, 90.0),  # passes 1 m off at t = 70
        (0.0, 0.0, 0.0, 95.0),
        (20.0, 0.0, 0.0, 96.0),
    ]
    rows = path_rows(0, hover)[::-1] + path_rows(1, visits)[::-1]
    radius = np.array([1.0, 1.0])
    got = both(make_segments(rows), radius, 0.5)
    rt = 2.5 - TOL
    assert len(got) == 1
    # Along x at speed 1 from x = 20 at t = 50: |(x, 1)| = rt when x = sqrt(rt^2 - 1).
    assert got.time[0] == pytest.approx(50 + 20 - np.sqrt(rt * rt - 1), abs=1e-9)
    np.testing.assert_allclose(got.pos_a[0], [0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(got.pos_b[0], [np.sqrt(rt * rt - 1), 1, 0], atol=1e-9)


# ---------------------------------------------------------------------------------------------
# query() and set_active()
# ---------------------------------------------------------------------------------------------


def expected_query(
    fleet: Segments, radius: NDArray[np.float64], buffer: float, path: Segments, row: int
) -> ConflictPairs:
    """The pairs of ``row`` in the fleet where ``path`` replaces row's own segments."""
    combined = concat([take(fleet, fleet.uav != row), take(path, np.arange(len(path)))])
    combined = Segments(
        np.where(np.arange(len(combined)) >= len(combined) - len(path), row, combined.uav),
        combined.t0,
        combined.t1,
        combined.p0,
        combined.p1,
    )
    pairs = find_conflicts_reference(combined, radius, buffer)
    mine_first = pairs.a == row
    mine_second = pairs.b == row
    other = np.where(mine_first, pairs.b, pairs.a)
    keep = mine_first | mine_second
    order = np.argsort(other[keep], kind="stable")
    return ConflictPairs(
        a=np.full(int(keep.sum()), row, np.int32),
        b=other[keep][order].astype(np.int32),
        time=pairs.time[keep][order],
        pos_a=np.where(mine_first[:, None], pairs.pos_a, pairs.pos_b)[keep][order],
        pos_b=np.where(mine_first[:, None], pairs.pos_b, pairs.pos_a)[keep][order],
    )


def random_path(seed: int, uav: int, grid: int = 6) -> Segments:
    rng = np.random.default_rng(seed)
    points, times = random_walk(rng, 30, grid, 1.0, rng.uniform(0, 10))
    return walk_segments(uav, points, times)


@pytest.mark.parametrize("seed", range(12))
def test_query_equals_filtering_pairs_of_fleet_plus_path(seed: int) -> None:
    fleet, radius, buffer = random_fleet(3000 + seed, 25, 25)
    fleet = take(fleet, fleet.uav < 25)
    radius = radius[:25]
    row = seed % 25
    path = random_path(seed, uav=99)  # path.uav is ignored
    index = ConflictIndex(fleet, radius, buffer)
    got = index.query(path, float(radius[row]), exclude=row)
    assert_same(got, expected_query(fleet, radius, buffer, path, row), f"seed={3000 + seed}")
    # The index is reusable: a second query, and pairs(), are unaffected by the first.
    assert_same(index.query(path, float(radius[row]), exclude=row), got, "repeat")
    assert_same(index.pairs(), find_conflicts_reference(fleet, radius, buffer), "pairs")


def test_query_for_a_new_uav_without_exclude() -> None:
    fleet, radius, buffer = random_fleet(4000, 20, 25)
    fleet = take(fleet, fleet.uav < 20)
    radius = radius[:20]
    path = random_path(4000, uav=0)
    got = ConflictIndex(fleet, radius, buffer).query(path, 1.3, exclude=-1)
    want = expected_query(fleet, np.append(radius, 1.3), buffer, path, 20)
    assert len(want) > 0
    assert np.all(got.a == -1)
    assert_same(
        ConflictPairs(np.full(len(got), 20, np.int32), got.b, got.time, got.pos_a, got.pos_b),
        want,
        "seed=4000",
    )


def test_set_active_drops_and_restores_a_uav() -> None:
    fleet, radius, buffer = random_fleet(5000, 25, 30)
    fleet = take(fleet, fleet.uav < 25)
    radius = radius[:25]
    path = random_path(5000, uav=0)
    index = ConflictIndex(fleet, radius, buffer)
    before = index.query(path, 1.0, exclude=0)
    all_pairs = index.pairs()
    assert len(before) >= 2, "test fleet too sparse"
    gone = int(before.b[0])
    index.set_active(gone, False)
    after = index.query(path, 1.0, exclude=0)
    keep = before.b != gone
    assert_same(
        after,
        ConflictPairs(
            before.a[keep],
            before.b[keep],
            before.time[keep],
            before.pos_a[keep],
            before.pos_b[keep],
        ),
        "inactive",
    )
    without = index.pairs()
    assert not np.any((without.a == gone) | (without.b == gone))
    assert_same(
        without, find_conflicts_reference(take(fleet, fleet.uav != gone), radius, buffer), "pairs"
    )
    index.set_active(gone, True)
    assert_same(index.query(path, 1.0, exclude=0), before, "restored")
    assert_same(index.pairs(), all_pairs, "restored pairs")


# ---------------------------------------------------------------------------------------------
# edge cases
# ---------------------------------------------------------------------------------------------


def test_empty_inputs() -> None:
    empty = Segments.empty()
    assert len(find_conflicts(empty, np.zeros(0), 0.5)) == 0
    assert len(find_conflicts_reference(empty, np.zeros(0), 0.5)) == 0
    index = ConflictIndex(empty, np.ones(3), 0.5)
    assert len(index.pairs()) == 0
    assert len(index.query(grazing_pair("head-on", 0.0), 1.0)) == 0
    index.set_active(2, False)
    full = ConflictIndex(grazing_pair("head-on", 0.0), np.ones(2), 0.5)
    assert len(full.query(empty, 1.0)) == 0
    one = make_segments(path_rows(0, [(0, 0, 0, 0), (1, 0, 0, 1)]))
    assert len(find_conflicts(one, np.ones(1), 0.5)) == 0


def test_radius_must_cover_every_row() -> None:
    with pytest.raises(ValueError, match="radius"):
        ConflictIndex(grazing_pair("head-on", 0.0), np.ones(1), 0.5)
    with pytest.raises(ValueError, match="radius"):
        find_conflicts_reference(grazing_pair("head-on", 0.0), np.ones(1), 0.5)


def test_importing_the_module_does_not_start_taichi() -> None:
    code = (
        "import dtapp.kernels.conflicts, dtapp.kernels.runtime as r, sys; "
        "assert not r.is_initialised() and 'taichi' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
