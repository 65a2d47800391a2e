"""The safe flight interval table (dtapp.kernels.sfi, dtapp.search.intervals) by hand and at random.

Semantics (the paper's Definition 4 with FORMATS.md rule 4): an NFZ active on the closed
``[ts, te]`` blocks its voxels exactly there; a voxel's safe intervals are the closed pieces
of ``[0, inf)`` left over, touching NFZs merge, zero-length NFZs split nothing, obstacles have
no interval.
"""

from __future__ import annotations

import subprocess
import sys
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

import tests.builders as b
from dtapp import parse_scenario
from dtapp.kernels import sfi
from dtapp.kernels.sfi import (
    SafeIntervals,
    build_safe_intervals,
    build_safe_intervals_reference,
)
from dtapp.search.intervals import safe_intervals

INF = np.inf
NO_BOXES = np.zeros((0, 6), np.int64)
NO_VOXELS = np.zeros((0, 3), np.int64)
Nfz = tuple[NDArray[np.int64], NDArray[np.int64], float, float]


def box_nfz(box: list[int], ts: float, te: float) -> Nfz:
    return (np.array([box], np.int64), NO_VOXELS, ts, te)


def voxel_nfz(voxels: list[list[int]], ts: float, te: float) -> Nfz:
    return (NO_BOXES, np.array(voxels, np.int64).reshape(-1, 3), ts, te)


def both(shape: tuple[int, int, int], mask: NDArray[np.bool_], nfz: list[Nfz]) -> SafeIntervals:
    """The kernel's table, after checking it is identical to the reference's."""
    got = build_safe_intervals(shape, mask, nfz)
    ref = build_safe_intervals_reference(shape, mask, nfz)
    assert_same(got, ref)
    return got


def assert_same(got: SafeIntervals, ref: SafeIntervals, msg: str = "") -> None:
    assert got.shape == ref.shape, msg
    np.testing.assert_array_equal(got.offsets, ref.offsets, err_msg=msg)
    np.testing.assert_array_equal(got.starts, ref.starts, err_msg=msg)
    np.testing.assert_array_equal(got.ends, ref.ends, err_msg=msg)


def free(shape: tuple[int, int, int]) -> NDArray[np.bool_]:
    return np.zeros(shape, np.bool_)


# ---------------------------------------------------------------------------------------------
# by hand
# ---------------------------------------------------------------------------------------------


def test_no_nfz_everything_free_obstacles_none() -> None:
    shape = (3, 4, 2)
    mask = free(shape)
    mask[1, 2, 1] = mask[0, 0, 0] = True
    table = both(shape, mask, [])
    assert table.intervals((1, 2, 1)) == [] and table.intervals((0, 0, 0)) == []
    assert table.intervals((2, 3, 1)) == [(0.0, INF)]
    assert len(table) == 24 - 2
    np.testing.assert_array_equal(table.counts(), (~mask).reshape(-1).astype(np.int64))


def test_one_nfz() -> None:
    shape = (4, 4, 2)
    table = both(shape, free(shape), [box_nfz([1, 1, 0, 3, 2, 1], 5.0, 9.0)])
    for cell in [(1, 1, 0), (2, 1, 0)]:
        assert table.intervals(cell) == [(0.0, 5.0), (9.0, INF)]
    for cell in [(0, 1, 0), (1, 2, 0), (1, 1, 1), (3, 1, 0)]:
        assert table.intervals(cell) == [(0.0, INF)]


def test_closed_ends_touching_is_allowed() -> None:
    shape = (1, 1, 1)
    table = both(shape, free(shape), [voxel_nfz([[0, 0, 0]], 5.0, 9.0)])
    assert table.find(0, 5.0) == 0 and table.find(0, 9.0) == 1
    assert table.find(0, 5.0000001) == -1 and table.find(0, 8.9999999) == -1
    assert table.find(0, 0.0) == 0 and table.find(0, 1e9) == 1


@pytest.mark.parametrize(
    ("intervals", "expected"),
    [
        ([(5.0, 9.0), (7.0, 12.0)], [(0.0, 5.0), (12.0, INF)]),  # overlapping
        ([(5.0, 9.0), (9.0, 12.0)], [(0.0, 5.0), (12.0, INF)]),  # touching
        ([(9.0, 12.0), (5.0, 9.0)], [(0.0, 5.0), (12.0, INF)]),  # touching, other order
        ([(5.0, 12.0), (6.0, 7.0)], [(0.0, 5.0), (12.0, INF)]),  # nested
        ([(5.0, 9.0), (5.0, 9.0)], [(0.0, 5.0), (9.0, INF)]),  # identical
        ([(5.0, 9.0), (10.0, 12.0)], [(0.0, 5.0), (9.0, 10.0), (12.0, INF)]),  # disjoint
        (
            [(10.0, 12.0), (1.0, 2.0), (5.0, 9.0)],
            [(0.0, 1.0), (2.0, 5.0), (9.0, 10.0), (12.0, INF)],
        ),
    ],
)
def test_two_or_more_nfzs_on_one_voxel(
    intervals: list[tuple[float, float]], expected: list[tuple[float, float]]
) -> None:
    shape = (2, 2, 2)
    nfz = [voxel_nfz([[1, 0, 1]], ts, te) for ts, te in intervals]
    table = both(shape, free(shape), nfz)
    assert table.intervals((1, 0, 1)) == expected
    assert table.intervals((0, 0, 1)) == [(0.0, INF)]


def test_nfz_from_time_zero_leaves_no_zero_length_interval() -> None:
    shape = (2, 1, 1)
    table = both(shape, free(shape), [voxel_nfz([[0, 0, 0]], 0.0, 4.0)])
    assert table.intervals((0, 0, 0)) == [(4.0, INF)]
    assert table.find(0, 0.0) == -1 and table.find(0, 4.0) == 0
    # Two NFZs from 0, merged; one from 0 touching a later one.
    table = both(
        shape,
        free(shape),
        [voxel_nfz([[0, 0, 0]], 0.0, 4.0), voxel_nfz([[0, 0, 0]], 4.0, 6.0)],
    )
    assert table.intervals((0, 0, 0)) == [(6.0, INF)]


def test_zero_length_nfz_splits_nothing() -> None:
    shape = (2, 1, 1)
    cases: list[tuple[list[tuple[float, float]], list[tuple[float, float]]]] = [
        ([(5.0, 5.0)], [(0.0, INF)]),
        ([(0.0, 0.0)], [(0.0, INF)]),
        ([(5.0, 5.0), (5.0, 5.0)], [(0.0, INF)]),
        ([(5.0, 5.0), (5.0, 9.0)], [(0.0, 5.0), (9.0, INF)]),
        ([(9.0, 9.0), (5.0, 9.0)], [(0.0, 5.0), (9.0, INF)]),
        ([(2.0, 2.0), (5.0, 9.0)], [(0.0, 5.0), (9.0, INF)]),
        ([(6.0, 6.0), (5.0, 9.0)], [(0.0, 5.0), (9.0, INF)]),
    ]
    for intervals, expected in cases:
        nfz = [voxel_nfz([[1, 0, 0]], ts, te) for ts, te in intervals]
        assert both(shape, free(shape), nfz).intervals((1, 0, 0)) == expected, intervals


def test_box_plus_single_voxels_and_obstacles() -> None:
    shape = (5, 4, 3)
    mask = free(shape)
    mask[1, 1, 0] = True  # an obstacle inside the NFZ box: still no interval
    zone: Nfz = (
        np.array([[0, 0, 0, 2, 2, 1], [4, 3, 2, 4, 4, 3]], np.int64),  # the second box is empty
        np.array([[4, 3, 2], [0, 0, 0]], np.int64),  # one voxel also in the box
        10.0,
        20.0,
    )
    table = both(shape, mask, [zone, voxel_nfz([[4, 3, 2]], 15.0, 30.0)])
    for cell in [(0, 0, 0), (0, 1, 0), (1, 0, 0)]:
        assert table.intervals(cell) == [(0.0, 10.0), (20.0, INF)]
    assert table.intervals((1, 1, 0)) == []
    assert table.intervals((4, 3, 2)) == [(0.0, 10.0), (30.0, INF)]
    assert table.intervals((2, 0, 0)) == [(0.0, INF)]
    assert table.intervals((0, 0, 1)) == [(0.0, INF)]


def test_nfz_on_obstacles_only() -> None:
    shape = (2, 2, 1)
    mask = free(shape)
    mask[0, 0, 0] = True
    table = both(shape, mask, [voxel_nfz([[0, 0, 0]], 1.0, 2.0)])
    assert table.intervals((0, 0, 0)) == [] and len(table) == 3


def test_find_and_first_interval_at() -> None:
    shape = (3, 1, 1)
    mask = free(shape)
    mask[2, 0, 0] = True
    nfz = [voxel_nfz([[0, 0, 0]], 5.0, 9.0), voxel_nfz([[0, 0, 0]], 12.0, 13.0)]
    table = both(shape, mask, nfz)
    # voxel 0: k = 0 [0, 5], 1 [9, 12], 2 [13, inf); voxel 1: k = 3 [0, inf); voxel 2: none.
    flat = np.array([0, 0, 0, 0, 0, 0, 0, 1, 1, 2])
    t = np.array([0.0, 5.0, 6.0, 9.0, 12.5, 13.0, 1e12, 0.0, 7.0, 1.0])
    np.testing.assert_array_equal(table.first_interval_at(flat, t), [0, 0, 1, 1, 2, 2, 2, 3, 3, -1])
    assert [table.find(int(f), float(x)) for f, x in zip(flat, t, strict=True)] == [
        0, 0, -1, 1, -1, 2, 2, 3, 3, -1,
    ]  # fmt: skip
    np.testing.assert_array_equal(table.find_many(flat, t), [0, 0, -1, 1, -1, 2, 2, 3, 3, -1])
    assert table.first_interval_at(np.zeros(0, np.int64), np.zeros(0)).shape == (0,)
    assert table.find_many(np.zeros(0, np.int64), np.zeros(0)).shape == (0,)
    with pytest.raises(IndexError):
        table.first_interval_at(np.array([3]), np.array([0.0]))


def test_bad_input_is_refused() -> None:
    shape = (2, 2, 2)
    with pytest.raises(ValueError, match="t_start"):
        build_safe_intervals(shape, free(shape), [voxel_nfz([[0, 0, 0]], 5.0, 4.0)])
    with pytest.raises(ValueError, match="t_start"):
        build_safe_intervals(shape, free(shape), [voxel_nfz([[0, 0, 0]], -1.0, 4.0)])
    with pytest.raises(ValueError, match="t_start"):
        build_safe_intervals(shape, free(shape), [voxel_nfz([[0, 0, 0]], 1.0, INF)])
    with pytest.raises(ValueError, match="outside"):
        build_safe_intervals(shape, free(shape), [voxel_nfz([[2, 0, 0]], 1.0, 2.0)])
    with pytest.raises(ValueError, match="outside"):
        build_safe_intervals(shape, free(shape), [box_nfz([0, 0, 0, 3, 1, 1], 1.0, 2.0)])
    with pytest.raises(ValueError, match="obstacle_mask"):
        build_safe_intervals(shape, np.zeros((2, 2, 3), np.bool_), [])
    with pytest.raises(ValueError, match="obstacle_mask"):
        build_safe_intervals(shape, np.zeros(shape, np.int8), [])  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# seeded random grids: kernel == reference
# ---------------------------------------------------------------------------------------------


def random_case(seed: int) -> tuple[tuple[int, int, int], NDArray[np.bool_], list[Nfz]]:
    rng = np.random.default_rng(seed)
    shape = (int(rng.integers(1, 8)), int(rng.integers(1, 7)), int(rng.integers(1, 5)))
    mask = rng.random(shape) < rng.uniform(0.0, 0.4)
    hi = np.array(shape)
    times = np.array([0.0, 1.0, 2.5, 4.0, 5.0, 7.5, 10.0])  # few values: touching, identical
    nfz: list[Nfz] = []
    for _ in range(int(rng.integers(0, 7))):
        if nfz and rng.random() < 0.15:
            nfz.append(nfz[int(rng.integers(len(nfz)))])  # an identical NFZ
            continue
        m = int(rng.integers(0, 3))
        if rng.random() < 0.5:  # large boxes: NFZs overlap in space
            lo = rng.integers(0, hi // 2 + 1, (m, 3))
            up = hi - rng.integers(0, hi // 2 + 1, (m, 3))
        else:  # anywhere, some empty
            lo = rng.integers(0, hi, (m, 3))
            up = lo + rng.integers(0, hi - lo + 1)
        boxes = np.hstack([lo, up]).astype(np.int64)
        voxels = rng.integers(0, hi, (int(rng.integers(0, 5)), 3)).astype(np.int64)
        if rng.random() < 0.4:
            ts, te = np.sort(rng.choice(times, 2))
        elif rng.random() < 0.6:
            ts = rng.choice(times)
            te = ts + rng.choice([0.0, 1.0, 1.5, 2.5])  # short: several per voxel
        else:
            ts = rng.uniform(0.0, 10.0)
            te = ts + rng.choice([0.0, rng.uniform(0.0, 5.0)])
        nfz.append((boxes, voxels, float(ts), float(te)))
    return shape, mask, nfz


@pytest.mark.parametrize("block", range(4))
def test_kernel_matches_reference_on_random_grids(block: int) -> None:
    for seed in range(block * 100, (block + 1) * 100):
        shape, mask, nfz = random_case(seed)
        got = build_safe_intervals(shape, mask, nfz)
        ref = build_safe_intervals_reference(shape, mask, nfz)
        assert_same(got, ref, f"seed {seed}")
        check_invariants(got, mask, f"seed {seed}")
        # find / first_interval_at against brute force over the table.
        rng = np.random.default_rng(seed + 10_000)
        flat = rng.integers(0, got.n_voxels, 30)
        t = rng.choice([0.0, 1.0, 2.5, 5.0, 7.5, 10.0, 12.0, rng.uniform(0, 12)], 30)
        first = got.first_interval_at(flat, t)
        for f, x, k in zip(flat.tolist(), t.tolist(), first.tolist(), strict=True):
            lo, hi = int(got.offsets[f]), int(got.offsets[f + 1])
            later = [j for j in range(lo, hi) if got.ends[j] >= x]
            assert k == (later[0] if later else -1), f"seed {seed}"
            inside = [j for j in range(lo, hi) if got.starts[j] <= x <= got.ends[j]]
            assert got.find(f, x) == (inside[0] if inside else -1), f"seed {seed}"
        found = got.find_many(flat, t)
        assert found.tolist() == [got.find(f, x) for f, x in zip(flat, t, strict=True)]


def check_invariants(table: SafeIntervals, mask: NDArray[np.bool_], msg: str) -> None:
    counts = table.counts()
    flat_mask = mask.reshape(-1)
    assert (counts[flat_mask] == 0).all() and (counts[~flat_mask] >= 0).all(), msg
    assert (table.ends > table.starts).all(), msg  # no zero-length interval
    last = table.offsets[1:][counts > 0] - 1
    nonlast = np.setdiff1d(np.arange(len(table)), last)
    assert (table.ends[nonlast] < table.starts[nonlast + 1]).all(), msg  # sorted, disjoint


def test_deterministic_under_many_overlapping_nfzs() -> None:
    # Many NFZ intervals on the same voxels, scattered by atomics in any order.
    shape = (20, 20, 5)
    rng = np.random.default_rng(7)
    mask = rng.random(shape) < 0.1
    nfz: list[Nfz] = []
    for _ in range(25):
        ts = float(rng.integers(0, 40))
        nfz.append(box_nfz([2, 3, 0, 18, 19, 5], ts, ts + float(rng.integers(0, 6))))
    ref = build_safe_intervals_reference(shape, mask, nfz)
    for _ in range(3):
        assert_same(build_safe_intervals(shape, mask, nfz), ref)


def test_many_single_voxels_and_whole_grid_boxes() -> None:
    shape = (12, 11, 6)
    rng = np.random.default_rng(11)
    mask = rng.random(shape) < 0.2
    cells = rng.integers(0, shape, (500, 3)).astype(np.int64)  # with repeats
    nfz: list[Nfz] = [
        (NO_BOXES, cells, 3.0, 8.0),
        box_nfz([0, 0, 0, *shape], 8.0, 10.0),  # touches the first: merges with it
        (np.array([[0, 0, 0, 12, 11, 6], [2, 2, 2, 5, 5, 5]], np.int64), cells[:50], 20.0, 21.0),
        voxel_nfz(cells[:200].tolist(), 0.0, 1.0),
    ]
    table = both(shape, mask, nfz)
    check_invariants(table, mask, "many voxels")
    cell = tuple(int(c) for c in cells[0])
    if not mask[cell]:
        assert table.intervals(cell) == [(1.0, 3.0), (10.0, 20.0), (21.0, INF)]


# ---------------------------------------------------------------------------------------------
# size, the scenario adapter, laziness
# ---------------------------------------------------------------------------------------------


def test_fifty_million_voxels_without_nfz() -> None:
    shape = (1000, 1000, 50)
    mask = np.zeros(shape, np.bool_)
    mask[:, :, 0] = True  # 1M obstacle voxels
    table = build_safe_intervals(shape, mask, [])  # its speed is benchmarks/bench_sfi.py's
    n = 50_000_000
    assert table.offsets.shape == (n + 1,) and table.offsets.dtype == np.int64
    assert table.starts.shape == (n - 1_000_000,) and table.ends.shape == table.starts.shape
    assert table.intervals((999, 999, 0)) == [] and table.intervals((999, 999, 1)) == [(0.0, INF)]
    assert int(table.offsets[-1]) == n - 1_000_000


def test_numpy_table_for_huge_grids_matches_the_kernel() -> None:
    # Grids beyond Taichi's 32-bit indices, without NFZs, fall back to this numpy path.
    shape = (9, 7, 5)
    mask = np.random.default_rng(3).random(shape) < 0.3
    assert_same(sfi._empty_table(shape, mask), build_safe_intervals(shape, mask, []))


def test_kernel_path_on_a_large_grid() -> None:
    shape = (200, 200, 25)  # 1M voxels, two NFZs
    mask = np.zeros(shape, np.bool_)
    mask[50:60, 50:60, :10] = True
    nfz = [
        box_nfz([40, 40, 5, 80, 80, 15], 100.0, 300.0),
        box_nfz([70, 70, 0, 120, 90, 25], 200.0, 500.0),
    ]
    table = build_safe_intervals(shape, mask, nfz)
    assert table.intervals((45, 45, 6)) == [(0.0, 100.0), (300.0, INF)]
    assert table.intervals((75, 75, 10)) == [(0.0, 100.0), (500.0, INF)]
    assert table.intervals((100, 80, 24)) == [(0.0, 200.0), (500.0, INF)]
    assert table.intervals((55, 55, 6)) == []
    assert table.intervals((0, 0, 0)) == [(0.0, INF)]
    n_obstacle = int(mask.sum())
    in_a = 40 * 40 * 10 - 10 * 10 * 5
    in_b = 50 * 20 * 25
    both_ab = 10 * 10 * 10
    assert len(table) == (200 * 200 * 25 - n_obstacle) + in_a + in_b - both_ab


def tiny_scenario() -> dict[str, Any]:
    return b.scenario(
        shape=(6, 5, 3),
        obstacles={"voxels": [[3, 3, 0]], "boxes": [[0, 4, 0, 2, 5, 3]]},
        no_fly_zones=[
            {
                "id": "a",
                "boxes": [[2, 0, 0, 4, 2, 2]],
                "voxels": [[5, 4, 2]],
                "t_start": 5.0,
                "t_end": 9.0,
            },
            {"id": "b", "voxels": [[3, 1, 1], [3, 3, 0]], "t_start": 9.0, "t_end": 20.0},
            {"id": "c", "voxels": [[0, 0, 0]], "t_start": 0.0, "t_end": 0.0},
        ],
    )


def test_scenario_adapter() -> None:
    scenario = parse_scenario(tiny_scenario())
    table = safe_intervals(scenario)
    assert safe_intervals(scenario) is table  # cached per scenario object
    nfz = [(z.region.boxes, z.region.voxels, z.t_start, z.t_end) for z in scenario.no_fly_zones]
    ref = build_safe_intervals_reference(scenario.grid.shape, scenario.obstacle_mask, nfz)
    assert_same(table, ref)
    assert table.intervals((2, 0, 0)) == [(0.0, 5.0), (9.0, INF)]
    assert table.intervals((3, 1, 1)) == [(0.0, 5.0), (20.0, INF)]
    assert table.intervals((5, 4, 2)) == [(0.0, 5.0), (9.0, INF)]
    assert table.intervals((3, 3, 0)) == [] and table.intervals((1, 4, 2)) == []
    assert table.intervals((0, 0, 0)) == [(0.0, INF)]
    flat = int(scenario.grid.flat_index(np.array([3, 1, 1])))
    assert table.find(flat, 7.0) == -1 and table.find(flat, 20.0) >= 0
    other = parse_scenario(tiny_scenario())
    assert safe_intervals(other) is not table


def test_table_arrays_are_read_only() -> None:
    table = safe_intervals(parse_scenario(tiny_scenario()))
    with pytest.raises(ValueError):
        table.starts[0] = 1.0


def test_importing_does_not_start_taichi() -> None:
    code = (
        "import dtapp.search.intervals, dtapp.kernels.sfi, dtapp.kernels.runtime as r, sys; "
        "assert not r.is_initialised() and 'taichi' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
