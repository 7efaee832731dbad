"""The convex start's building blocks against outside references: the Savitzky-Golay filter
against scipy.signal.savgol_filter, and the non-negative Huber regression against cvxpy's
solution of the same convex problem."""

import cvxpy as cp
import numpy as np
import pytest
from scipy.signal import savgol_filter

from sea_opt.identify.convex import _huber_fit
from sea_opt.identify.smoothing import savitzky_golay


@pytest.mark.parametrize("window", [5, 7, 13, 25])
@pytest.mark.parametrize("deriv", [0, 1, 2])
def test_savitzky_golay_matches_scipy(window, deriv):
    rng = np.random.default_rng(window * 10 + deriv)
    y = np.cumsum(rng.normal(size=400))
    ours = savitzky_golay(y, window, 3, deriv, 0.0017)
    ref = savgol_filter(y, window, 3, deriv=deriv, delta=0.0017)
    # the same least-squares polynomials, summed in another order: rounding only (the
    # second derivative divides by dt^2 = 3e-6, so a relative bound)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-11 * np.max(np.abs(ref)))


def test_savitzky_golay_rejects_an_even_window():
    with pytest.raises(ValueError, match="odd window"):
        savitzky_golay(np.zeros(20), 6, 3)


def test_huber_fit_reaches_the_convex_minimum():
    rng = np.random.default_rng(3)
    n = 600
    a = np.abs(rng.normal(size=(n, 4))) * np.array([1.0, 30.0, 0.2, 5.0])
    truth = np.array([0.8, 0.0, 2.0, 0.3])  # one parameter on its bound
    b = a @ truth + rng.normal(0.0, 0.05, n)
    b[rng.choice(n, 30, replace=False)] += rng.normal(0.0, 5.0, 30)  # outliers
    ours = _huber_fit(a, b, (True, True, True, True))
    # the same problem for cvxpy: the column scaling and the MAD scale sigma of _huber_fit
    scale = np.sqrt(np.mean(a * a, axis=0))
    an = a / scale
    ls, *_ = np.linalg.lstsq(an, b, rcond=None)
    res = an @ ls - b
    sigma = 1.4826 * float(np.median(np.abs(res - np.median(res))))
    th = cp.Variable(4, nonneg=True)
    cp.Problem(cp.Minimize(cp.sum(cp.huber((an @ th - b) / sigma, 1.345)))).solve()
    ref = th.value / scale

    def objective(x):
        u = np.abs(a @ x - b) / sigma
        return float(np.sum(np.where(u <= 1.345, u * u, 2 * 1.345 * u - 1.345**2)))

    # IRLS stops at a relative step of 1e-10 and cvxpy's interior point at its own
    # tolerance: the objectives agree to 1e-6 of their value, the estimates to 1e-4
    assert objective(ours) <= objective(ref) * (1 + 1e-6)
    np.testing.assert_allclose(ours, ref, rtol=1e-4, atol=1e-6 * np.max(np.abs(ref)))
