"""Pareto filter and hypervolume against brute force and pymoo."""

import numpy as np
import pytest
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from sea_opt import quality
from sea_opt.pareto import hypervolume, non_dominated, normalize


def brute_force(F):
    keep = np.ones(len(F), dtype=bool)
    for i in range(len(F)):
        dom = np.all(F <= F[i], axis=1) & np.any(F < F[i], axis=1)
        keep[i] = not dom.any()
    return keep


@pytest.mark.parametrize("k", [2, 3, 4])
def test_front_matches_brute_force_with_ties(rng, k):
    for _ in range(10):
        F = rng.integers(0, 5, size=(200, k)).astype(float)  # many ties and duplicates
        assert np.array_equal(non_dominated(F, block=16), brute_force(F))


@pytest.mark.parametrize("k", [2, 3, 4])
def test_front_matches_pymoo(rng, k):
    F = rng.random((3000, k))
    ours = np.flatnonzero(non_dominated(F))
    theirs = np.sort(NonDominatedSorting().do(F, only_non_dominated_front=True))
    assert np.array_equal(ours, theirs)


def test_front_when_every_point_is_non_dominated(rng):
    # Points on the simplex x + y + z = 1: none dominates another (worst case for culling).
    X = rng.random((2000, 3))
    X /= X.sum(axis=1, keepdims=True)
    assert non_dominated(X).all()
    Y = np.vstack([X, X[:10] + 0.01])  # shifted copies are dominated by their originals
    assert np.array_equal(non_dominated(Y), np.r_[np.ones(2000, bool), np.zeros(10, bool)])


def test_rejects_non_finite():
    with pytest.raises(ValueError, match="finite"):
        non_dominated(np.array([[0.0, np.nan]]))


def _area_2d(P: np.ndarray, ref: float) -> float:
    """Independent 2-D oracle: sorted by f0, each point adds the strip below the best f1
    of the points before it."""
    P = P[np.all(P < ref, axis=1)]
    P = P[np.lexsort((P[:, 1], P[:, 0]))]
    best = np.concatenate([[ref], np.minimum.accumulate(P[:, 1])[:-1]])
    return float(np.sum((ref - P[:, 0]) * np.maximum(best - P[:, 1], 0.0)))


@pytest.mark.parametrize("k", [2, 3, 4])
def test_hypervolume_is_exact_in_every_dimension(rng, k):
    # The one dispatch (moocore) against this package's own independent exact sweeps:
    # 2-D strips, 3-D staircase (quality.hypervolume_3d), 4-D slicing (quality.hypervolume_4d).
    # Both exact: the tolerance only absorbs summation order.
    F = rng.random((400 if k < 4 else 150, k))
    F[:, 0] = np.round(F[:, 0] * 20) / 20  # few levels, as the pair-fixed actuator mass
    P = F[non_dominated(F)]
    oracle = {2: lambda: _area_2d(P, 1.1), 3: lambda: quality.hypervolume_3d(P),
              4: lambda: quality.hypervolume_4d(P)}[k]()
    assert hypervolume(P, 1.1) == pytest.approx(oracle, rel=1e-12)


def test_hypervolume_single_point_closed_form():
    # One point at (0.1, 0.2, 0.3): the box to (1.1, 1.1, 1.1) has volume 1.0*0.9*0.8;
    # in 4-D with a fourth coordinate 0.6 the box is 1.0*0.9*0.8*0.5.
    assert hypervolume(np.array([[0.1, 0.2, 0.3]])) == pytest.approx(0.72, rel=1e-14)
    assert hypervolume(np.array([[0.1, 0.2, 0.3, 0.6]])) == pytest.approx(0.36, rel=1e-14)
    assert hypervolume(np.empty((0, 4))) == 0.0
    assert hypervolume(np.array([[1.2, 0.0]])) == 0.0  # beyond the reference: nothing


def test_normalize_maps_ideal_and_nadir():
    F = np.array([[1.0, 10.0], [3.0, 30.0]])
    Z = normalize(F, F.min(0), F.max(0))
    assert np.array_equal(Z, [[0.0, 0.0], [1.0, 1.0]])


@pytest.mark.parametrize("kind", ["sphere", "ties"])
def test_hypervolume_3d_large_or_tied_front_matches_pymoo(rng, kind):
    # A 3000-point front (every point non-dominated) and a grid with many equal coordinates:
    # the staircase sweep's insert/remove paths, against pymoo's exact algorithm.
    if kind == "sphere":
        P = np.abs(rng.normal(size=(3000, 3)))
        P /= np.linalg.norm(P, axis=1)[:, None]
    else:
        P = rng.integers(0, 5, size=(600, 3)) / 5.0
    ours = hypervolume(P, 1.1)
    assert ours == pytest.approx(quality.hypervolume_3d(P), rel=1e-12)  # both exact
