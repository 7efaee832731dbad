"""Non-dominated filters of the refined designs (objectives, pair, values), in a
deterministic order."""

from __future__ import annotations

import numpy as np

from .. import pareto


def non_dominated_3d(F: np.ndarray) -> np.ndarray:
    """Boolean mask of the non-dominated rows of F (n × 3, minimization, finite), exact, in
    O(n log n) per distinct f₀ value: rows sorted by f₀; a row is dominated by a row of
    smaller f₀ iff that row is no worse in (f₁, f₂), which a staircase of the earlier rows
    answers by binary search; rows of equal f₀ are compared among themselves in 2-D. Fast
    when f₀ takes few values (the pair-fixed actuator mass of a study); the generic
    `sea_opt.pareto.non_dominated` compares the front with itself, O(front²)."""
    F = np.asarray(F, dtype=np.float64)
    if F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"objectives must be an (n, 3) array, got shape {F.shape}")
    n = F.shape[0]
    keep = np.zeros(n, dtype=bool)
    if n == 0:
        return keep
    if not np.all(np.isfinite(F)):
        raise ValueError("objectives must be finite (flag invalid candidates before filtering)")
    order = np.lexsort((F[:, 2], F[:, 1], F[:, 0]))
    S = F[order]
    _, starts = np.unique(S[:, 0], return_index=True)
    ends = np.append(starts[1:], n)
    xs = np.empty(0)
    ys = np.empty(0)  # staircase of earlier rows: xs ascending, ys strictly descending
    alive_sorted = np.zeros(n, dtype=bool)
    for lo, hi in zip(starts, ends, strict=True):
        P = S[lo:hi, 1:]
        j = np.searchsorted(xs, P[:, 0], side="right") - 1
        dominated = (j >= 0) & (ys[np.maximum(j, 0)] <= P[:, 1]) if xs.size \
            else np.zeros(P.shape[0], dtype=bool)
        alive = ~dominated & pareto.non_dominated(P)
        alive_sorted[lo:hi] = alive
        if alive.any():
            X = np.concatenate([xs, P[alive, 0]])
            Y = np.concatenate([ys, P[alive, 1]])
            o = np.lexsort((Y, X))
            X, Y = X[o], Y[o]
            prev = np.concatenate([[np.inf], np.minimum.accumulate(Y)[:-1]])
            step = Y < prev
            xs, ys = X[step], Y[step]
    keep[order[alive_sorted]] = True
    return keep


def non_dominated_rows(F: np.ndarray) -> np.ndarray:
    """3 objectives: `non_dominated_3d` while f₀ (the actuator mass) takes at most 1000
    values, where its per-value staircase merge is the faster (measured in
    benchmarks/bench_nondominated.py), else `pareto.non_dominated_fast`; 4 objectives:
    `pareto.non_dominated_fast`."""
    if F.shape[1] == 3:
        if F.shape[0] == 0 or np.unique(F[:, 0]).size <= 1000:
            return non_dominated_3d(F)
        return pareto.non_dominated_fast(F)
    if F.shape[1] == 4 and F.shape[0]:
        return pareto.non_dominated_fast(F)
    return pareto.non_dominated(F)


def front_of(F, C, V, order: bool = True):
    """Non-dominated rows, sorted lexicographically (deterministic order) unless order=False."""
    if F.shape[0] == 0:
        return F, C.astype(np.int64), V
    keep = non_dominated_rows(F)
    F, C, V = F[keep], C[keep], V[keep]
    return ordered(F, C, V) if order else (F, C, V)


def ordered(F, C, V):
    """Rows sorted lexicographically by the objectives (deterministic order)."""
    order = np.lexsort(tuple(F[:, j] for j in range(F.shape[1] - 1, -1, -1)))
    return F[order], C[order].astype(np.int64), V[order]
