"""Savitzky-Golay smoothing and differentiation of a uniformly sampled signal.

Each output sample is the value (or a derivative) at that sample of the least-squares
polynomial through the `window` samples centred on it; within half a window of either end
the polynomial through the first (last) `window` samples is used instead, so the output has
the input's length and no padding enters it. (scipy.signal.savgol_filter computes the same,
tests/test_identify_convex.py holds it to that; importing scipy.signal would add about 0.85 s to
every `sea-opt fit`.)
"""

from __future__ import annotations

import math

import numpy as np


def _polynomial_fit(window: int, order: int) -> np.ndarray:
    """(order + 1, window): row k maps `window` samples at z = -half..half (in samples) to the
    coefficient of z^k of their least-squares polynomial."""
    half = window // 2
    z = np.arange(-half, half + 1, dtype=float)
    return np.linalg.pinv(z[:, None] ** np.arange(order + 1)[None, :])


def _derivative_at(coefficients: np.ndarray, z: np.ndarray, deriv: int) -> np.ndarray:
    """d^deriv/dz^deriv of Σ_k c_k z^k at the points z; coefficients (order + 1,)."""
    out = np.zeros_like(z, dtype=float)
    for k in range(deriv, coefficients.shape[0]):
        out += coefficients[k] * (math.factorial(k) / math.factorial(k - deriv)) * z ** (k - deriv)
    return out


def savitzky_golay(y: np.ndarray, window: int, order: int, deriv: int = 0,
                   delta: float = 1.0) -> np.ndarray:
    """The `deriv`-th derivative (per unit of `delta` [s], the sample spacing) of the degree
    `order` least-squares polynomial through `window` samples (odd, > order, <= len(y)) around
    each sample of y."""
    y = np.asarray(y, dtype=float)
    if window % 2 != 1 or not order < window <= y.shape[0] or deriv > order:
        raise ValueError(f"savitzky_golay: need an odd window in ({order}, {y.shape[0]}] and "
                         f"deriv <= order; got window {window}, order {order}, deriv {deriv}")
    half = window // 2
    fit = _polynomial_fit(window, order)
    per_sample = delta**deriv  # d/dz (z in samples) to d/dt
    out = np.empty_like(y)
    # interior: a fixed weighting of the window (deriv! times the z^deriv coefficient)
    weights = fit[deriv] * (math.factorial(deriv) / per_sample)
    out[half:y.shape[0] - half] = np.correlate(y, weights, mode="valid")
    # ends: the polynomial through the first / last window, evaluated off its centre
    offsets = np.arange(-half, 0, dtype=float)
    out[:half] = _derivative_at(fit @ y[:window], offsets, deriv) / per_sample
    out[y.shape[0] - half:] = _derivative_at(fit @ y[-window:], -offsets[::-1], deriv) \
        / per_sample
    return out
