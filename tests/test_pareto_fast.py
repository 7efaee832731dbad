"""pareto.non_dominated_fast (3 and 4 objectives) against brute-force dominance and pymoo.

Masks are compared exactly: dominance is a comparison of the given floats, no tolerance.
"""

import numpy as np
import pytest
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from sea_opt import refine
from sea_opt.pareto import non_dominated, non_dominated_fast


def brute_force(F: np.ndarray) -> np.ndarray:
    """Row i is kept unless some row is <= in every column and < in one (O(n²))."""
    le = np.all(F[:, None, :] <= F[None, :, :], axis=2)  # le[j, i]: row j <= row i
    lt = np.any(F[:, None, :] < F[None, :, :], axis=2)
    return ~np.any(le & lt, axis=0)


def _sets(rng, k: int):
    """Random sets of the kinds the filter must get right, each with its name."""
    n = 400
    yield "continuous", rng.random((n, k))
    X = rng.random((n, k))
    X /= X.sum(axis=1, keepdims=True)  # all mutually non-dominated ...
    yield "simplex with shifted copies", np.vstack([X, X[:50] + 1e-3])  # ... but the copies
    yield "integers 0..3 (heavy ties)", rng.integers(0, 4, size=(n, k)).astype(float)
    yield "integers 0..9", rng.integers(0, 10, size=(n, k)).astype(float)
    C = rng.random((n, k))
    C[:, 0] = rng.integers(0, 6, size=n)  # few distinct values in column 0
    yield "few column-0 values", C
    D = rng.random((n // 2, k))
    yield "duplicated rows", np.vstack([D, D[::-1], D[:20]])
    T = rng.random((n, k))
    T[:, 1] = np.round(T[:, 1], 1)  # ties in one continuous column
    T[:, k - 1] = np.round(T[:, k - 1], 1)
    yield "ties in two columns", T
    # Heavier levels trade worse in the other columns; dominated noise on top.
    lv = rng.integers(0, 30, size=n).astype(float)
    S = rng.dirichlet(np.ones(k - 1), size=n) / (1.0 + 0.02 * lv[:, None])
    S += rng.exponential(0.01, size=S.shape) * (rng.random((n, 1)) < 0.5)
    yield "levels with trade-off surfaces", np.column_stack([lv, S])


@pytest.mark.parametrize("k", [3, 4])
def test_matches_brute_force(rng, k):
    for name, F in _sets(rng, k):
        assert np.array_equal(non_dominated_fast(F), brute_force(F)), name


@pytest.mark.parametrize("k", [3, 4])
def test_matches_brute_force_many_small_sets(rng, k):
    # Odd sizes exercise every block layout of the divide and conquer.
    for n in range(1, 70):
        F = rng.integers(0, 3, size=(n, k)).astype(float)
        assert np.array_equal(non_dominated_fast(F), brute_force(F)), n


def test_4d_level_column_anywhere(rng):
    # The column with the fewest distinct values leads, whichever it is.
    for lead in range(4):
        F = rng.random((500, 4))
        F[:, lead] = rng.integers(0, 7, size=500)
        assert np.array_equal(non_dominated_fast(F), brute_force(F)), lead


def test_signed_zero_is_a_tie():
    # -0.0 == 0.0: the two rows are equal, neither dominates the other.
    F = np.array([[0.0, 1.0, 2.0], [-0.0, 1.0, 2.0], [0.0, 1.0, 3.0]])
    assert non_dominated_fast(F).tolist() == [True, True, False]


@pytest.mark.parametrize("k", [3, 4])
def test_matches_pymoo_and_generic_filter(rng, k):
    F = rng.random((5000, k))
    ours = np.flatnonzero(non_dominated_fast(F))
    theirs = np.sort(NonDominatedSorting().do(F, only_non_dominated_front=True))
    assert np.array_equal(ours, theirs)
    assert np.array_equal(non_dominated_fast(F), non_dominated(F))


@pytest.mark.parametrize("k", [3, 4])
def test_empty_and_one_row(k):
    assert non_dominated_fast(np.zeros((0, k))).shape == (0,)
    assert non_dominated_fast(np.ones((1, k))).tolist() == [True]
    assert non_dominated_fast(np.ones((3, k))).tolist() == [True, True, True]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_rejects_non_finite(bad):
    F = np.ones((4, 4))
    F[2, 1] = bad
    with pytest.raises(ValueError, match="finite"):
        non_dominated_fast(F)


@pytest.mark.parametrize("shape", [(5,), (5, 2), (5, 5)])
def test_rejects_other_shapes(shape):
    with pytest.raises(ValueError, match=r"\(n, 3\) or \(n, 4\)"):
        non_dominated_fast(np.ones(shape))


@pytest.mark.parametrize("levels", [5, 2000])
def test_refine_filter_both_branches(rng, levels):
    # refine.non_dominated_rows picks non_dominated_3d for few column-0 values, else the new one.
    F = rng.random((3000, 3))
    F[:, 0] = rng.integers(0, levels, size=3000)
    assert np.array_equal(refine.non_dominated_rows(F), brute_force(F))
    G = rng.random((1500, 4))
    G[:, 0] = rng.integers(0, 9, size=1500)
    assert np.array_equal(refine.non_dominated_rows(G), brute_force(G))
