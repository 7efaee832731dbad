"""The scalarization of a pair's front: the unit box of continuous variables, weight vectors
spread over the simplex, their shares among the pairs on the front, and the scalarized
problems (pair, start, weight, normalization) the solver takes."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from .. import pareto, space

FIXED_BY_PAIR = ("actuator_mass", "continuous_force")
"""Objectives that depend only on the (motor, transmission) pair, not on k_s or the gains."""

UTOPIA = -0.2
"""Chebyshev reference in per-pair normalized coordinates, beyond the pair's grid ideal (the
refined front extends past the grid's extremes by up to a grid step)."""

AUGMENT = 0.01
"""ρ of the augmented Chebyshev term ρ Σ w_j z_j: keeps single-objective weights well posed
and excludes weakly dominated solutions."""


@dataclass(frozen=True)
class Box:
    """Bounds of the three continuous variables, each mapped from y ∈ [0, 1]: lo, hi in SI
    (k_s, then the two gain axes) and whether the axis is logarithmic."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    log: tuple[bool, bool, bool]

    @classmethod
    def of(cls, ds: space.DesignSpace) -> Box:
        axes = (ds.k_s, ds.g1, ds.g2)
        lo = tuple(float(a.min()) for a in axes)
        hi = tuple(float(a.max()) for a in axes)
        # k_s always log; the first gain axis (ω_c or K_p) log when positive; ζ_c / K_d linear.
        log = (True, lo[1] > 0, False)
        return cls(lo=lo, hi=hi, log=log)

    def _ends(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        lo = np.array(self.lo)
        hi = np.array(self.hi)
        lg = np.array(self.log)
        a = np.where(lg, np.log(np.where(lg, lo, 1.0)), lo)
        b = np.where(lg, np.log(np.where(lg, hi, 1.0)), hi)
        return a, b, lg

    def to_values(self, y):
        """y (..., 3) in [0, 1] → (k_s, g1, g2) values (..., 3), jnp-traceable."""
        a, b, lg = self._ends()
        y = jnp.asarray(y)
        lead = (1,) * (y.ndim - 1) + (3,)  # explicit broadcast over any leading batch axes
        t = jnp.reshape(jnp.asarray(a), lead) + y * jnp.reshape(jnp.asarray(b - a), lead)
        return jnp.where(jnp.reshape(jnp.asarray(lg), lead), jnp.exp(t), t)

    def to_values_host(self, y: np.ndarray) -> np.ndarray:
        """`to_values` on the host in numpy (no device program): y (n × 3) → values (n × 3),
        clipped to [lo, hi] (exp(log hi) may round one ulp past hi)."""
        a, b, lg = self._ends()
        t = a + np.asarray(y, dtype=np.float64) * (b - a)
        return np.clip(np.where(lg, np.exp(t), t), np.array(self.lo), np.array(self.hi))

    def to_unit(self, values: np.ndarray) -> np.ndarray:
        """Inverse of `to_values` on the host (clipped to [0, 1])."""
        a, b, lg = self._ends()
        t = np.where(lg, np.log(np.where(lg, values, 1.0)), values)
        span = np.where(b > a, b - a, 1.0)
        return np.clip((t - a) / span, 0.0, 1.0)


def weights(count: int, k: int) -> np.ndarray:
    """`count` non-negative weight vectors spread over the k-simplex (rows sum to 1),
    the single-objective vertices included (the augmented term keeps those well posed).

    k = 1: ones. k = 2: directions at evenly spaced angles over [0, π/2] (π/4 for one).
    k ≥ 3: a simplex lattice of the smallest order with at least `count` points, thinned
    evenly to `count` (the vertices kept first).
    """
    if not isinstance(count, int) or isinstance(count, bool) or count < 1:
        raise ValueError(f"count must be a whole number >= 1, got {count!r}")
    return _weights(count, k).copy()


@functools.lru_cache(maxsize=256)
def _weights(count: int, k: int) -> np.ndarray:
    """`weights`, cached: stage 2 asks for a count per pair at every call of `refine`."""
    if k == 1:
        return np.ones((count, 1))
    if k == 2:
        t = np.array([np.pi / 4]) if count == 1 else np.linspace(0.0, np.pi / 2, count)
        w = np.stack([np.cos(t), np.sin(t)], axis=1)
        w[np.abs(w) < 1e-15] = 0.0
        return w / w.sum(axis=1, keepdims=True)
    h = 1
    while math.comb(h + k - 1, k - 1) < count:
        h += 1
    pts = np.array([p for p in np.ndindex(*([h + 1] * k)) if sum(p) == h], dtype=np.float64)
    vertex = (pts == h).any(axis=1)
    rest = pts[~vertex]
    n_rest = max(0, count - k)
    pick = np.unique(np.round(np.linspace(0, rest.shape[0] - 1, n_rest)).astype(int)) \
        if n_rest and rest.shape[0] else np.empty(0, dtype=int)
    lattice = np.concatenate([pts[vertex], rest[pick]])[:count] / h
    return lattice


FOCUS_FLOOR = 4
"""Fewest stage-2 weights any pair on the front gets, however small its share of the front."""


def focus_counts(front_combo: np.ndarray, per_pair: int) -> tuple[np.ndarray, np.ndarray]:
    """(pairs, weights each) for stage 2: the pairs on the merged front share
    `per_pair` × (their number) weights in proportion to how many front points each holds,
    at least FOCUS_FLOOR (or `per_pair`, if smaller) each. Largest remainders round the shares
    to whole numbers, so the total is kept unless the floor lifts it."""
    pairs, held = np.unique(front_combo, return_counts=True)
    total = per_pair * pairs.size
    floor = min(FOCUS_FLOOR, per_pair)
    share = held / held.sum() * total
    count = np.floor(share).astype(np.int64)
    order = np.argsort(-(share - count), kind="stable")
    count[order[:total - count.sum()]] += 1
    return pairs, np.maximum(count, floor)


def problems(box: Box, vary: np.ndarray, W, pairs: np.ndarray, combo: np.ndarray,
              F: np.ndarray, V: np.ndarray):
    """Rows (pair, y0, w, ideal, span) for every pair × weight; `W` is one weight array for
    all pairs or a function of the pair giving its own. Per pair: normalization by the
    pair's front among the known feasible points (F, V with pair `combo`), and each weight
    starts at that front's best point for it."""
    rows_c, rows_y, rows_w, rows_ideal, rows_span = [], [], [], [], []
    for c in pairs:
        Wc = W(int(c)) if callable(W) else W
        sel = combo == c
        fc = F[sel][:, vary]
        front = pareto.non_dominated(fc)
        ideal = fc[front].min(axis=0)
        nadir = fc[front].max(axis=0)
        span = np.where(nadir > ideal, nadir - ideal, np.maximum(np.abs(ideal), 1e-12) * 0.1)
        z = (fc[front] - ideal) / span
        y_front = box.to_unit(V[sel][front])
        cheb = np.max(Wc[:, None, :] * (z[None, :, :] - UTOPIA), axis=2)
        best = np.argmin(cheb, axis=1)
        rows_c.append(np.full(Wc.shape[0], c, dtype=np.int64))
        rows_y.append(y_front[best])
        rows_w.append(Wc)
        rows_ideal.append(np.tile(ideal, (Wc.shape[0], 1)))
        rows_span.append(np.tile(span, (Wc.shape[0], 1)))
    return tuple(np.concatenate(r) for r in (rows_c, rows_y, rows_w, rows_ideal, rows_span))
