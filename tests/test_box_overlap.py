"""The compiled box-overlap filter against its NumPy reference (``dtapp.segments``)."""

import numpy as np

from dtapp.kernels.box_overlap import meets_boxes_kernel
from dtapp.segments import meets_boxes


def _boxes(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    lo = rng.integers(0, 20, (n, 3)).astype(np.float64)
    hi = lo + rng.integers(0, 4, (n, 3))
    t0 = rng.integers(0, 50, n).astype(np.float64)
    t1 = t0 + rng.integers(0, 6, n)
    return lo, hi, t0, t1


def test_the_kernel_answers_as_the_reference_on_random_boxes() -> None:
    rng = np.random.default_rng(7)
    lo, hi, t0, t1 = _boxes(rng, 4000)
    lo[::97] = np.nan  # empty slots of the controller's table: never an overlap
    t0[::97] = t1[::97] = np.nan
    for m in (1, 3, 32):
        olo, ohi, ot0, ot1 = _boxes(rng, m)
        others = np.column_stack([olo, ohi, ot0, ot1])
        want = meets_boxes(lo, hi, t0, t1, others)
        got = meets_boxes_kernel(lo, hi, t0, t1, others)
        assert want.any() and not want.all()  # the sample has both answers
        np.testing.assert_array_equal(got, want)
        assert not got[::97].any()


def test_touching_boxes_overlap_and_apart_ones_do_not() -> None:
    others = np.array([[0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 10.0, 20.0]])
    lo = np.array([[1.0, 1.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    hi = lo + np.array([[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 1.0, 1.0]])
    lo[1, 0] = 1.0 + 1e-12  # just beyond the face x = 1
    t0 = np.array([20.0, 12.0, 0.0, 20.0 + 1e-12])
    t1 = np.array([30.0, 13.0, 10.0, 25.0])
    want = np.array([True, False, True, False])
    np.testing.assert_array_equal(meets_boxes(lo, hi, t0, t1, others), want)
    np.testing.assert_array_equal(meets_boxes_kernel(lo, hi, t0, t1, others), want)


def test_nothing_to_test_gives_no_overlap() -> None:
    empty = np.zeros((0, 3))
    none = meets_boxes_kernel(empty, empty, np.zeros(0), np.zeros(0), np.zeros((1, 8)))
    assert none.shape == (0,)
    lo = np.zeros((2, 3))
    assert not meets_boxes_kernel(lo, lo + 1, np.zeros(2), np.ones(2), np.zeros((0, 8))).any()
