"""Non-dominated filtering and hypervolume. Every objective is minimized.

`non_dominated(F)` returns the mask of Pareto-optimal rows of F (n × k, k = 1..4) without an
O(n²) comparison over all points:

- k = 2: sort by (f₀, f₁); a point is on the front iff its f₁ is strictly below the running
  minimum of f₁ over every earlier point with a smaller f₀ (ties in f₀ handled by grouping):
  O(n log n).
- k ≥ 3: cull first with weighted-sum minimizers (each is non-dominated): the equal-weight
  one over all points (one vectorized pass), then a grid of weights over the survivors.
  Sort what is left lexicographically (a point can only be dominated by one before it);
  repeatedly take the first `block` survivors: their mutual non-dominated rows are final
  front points, and every later row they dominate is culled in one vectorized pass. Cost
  O(n k) for the first cull plus O(m log m + m · |front| · k) on the m survivors; a front
  that is a large share of n (strongly conflicting objectives) approaches O(n · |front|).

`non_dominated_fast(F)` (k = 3, 4) gives the same mask and is never O(n²): values become
dense ranks, equal rows are merged, and "is a lexicographically earlier row ≤ in the other
columns" is answered by divide and conquer with one sort per pass; O(n log² n) for k = 3,
O(n log² n · log L) for k = 4 with L the distinct values of its sparsest column (the
actuator mass of a study). Use it for large fronts (10⁵ rows and more).

Equal rows do not dominate each other: duplicates on the front are all kept.

Hypervolume of a front (minimization) in coordinates normalized by stated ideal and nadir
points, reference point 1.1 in every normalized coordinate (points beyond it are clipped out):
exact for every k (`hypervolume`, the one dispatch: moocore's exact algorithms, measured
faster than this package's own exact 2-D, 3-D and 4-D sweeps, which stay as test oracles).
"""

from __future__ import annotations

import moocore
import numpy as np

REFERENCE = 1.1
"""Reference point in every normalized coordinate (GUIDE §5)."""


def _front_2d(F: np.ndarray) -> np.ndarray:
    n = F.shape[0]
    order = np.lexsort((F[:, 1], F[:, 0]))
    f0 = F[order, 0]
    f1 = F[order, 1]
    # Best f1 among points with strictly smaller f0 (earlier groups).
    new_group = np.empty(n, dtype=bool)
    new_group[0] = True
    new_group[1:] = f0[1:] != f0[:-1]
    group_id = np.cumsum(new_group) - 1
    group_min = np.minimum.reduceat(f1, np.flatnonzero(new_group))
    prefix = np.minimum.accumulate(group_min)
    before = np.concatenate([[np.inf], prefix[:-1]])[group_id]
    # Within a group (equal f0) only the smallest f1 survive (dominates larger f1).
    keep_sorted = (f1 < before) & (f1 == group_min[group_id])
    mask = np.zeros(n, dtype=bool)
    mask[order[keep_sorted]] = True
    return mask


def _dominated_by(front: np.ndarray, X: np.ndarray) -> np.ndarray:
    """For each row of X: does some row of `front` dominate it? (|front| × |X| comparisons,
    column by column so no |front| × |X| × k temporary is built)."""
    if front.shape[0] == 0:
        return np.zeros(X.shape[0], dtype=bool)
    a, b = front[:, 0][:, None], X[:, 0][None, :]
    le, lt = a <= b, a < b
    for j in range(1, X.shape[1]):
        a, b = front[:, j][:, None], X[:, j][None, :]
        le &= a <= b
        lt |= a < b
    return np.any(le & lt, axis=0)


def _cull_columns(P: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Mask of points (given as contiguous columns, k × n) dominated by some row of P."""
    out = np.zeros(cols.shape[1], dtype=bool)
    le = np.empty(cols.shape[1], dtype=bool)
    lt = np.empty(cols.shape[1], dtype=bool)
    tmp = np.empty(cols.shape[1], dtype=bool)
    for q in P:
        np.greater_equal(cols[0], q[0], out=le)
        np.greater(cols[0], q[0], out=lt)
        for j in range(1, cols.shape[0]):
            np.greater_equal(cols[j], q[j], out=tmp)
            le &= tmp
            np.greater(cols[j], q[j], out=tmp)
            lt |= tmp
        le &= lt
        out |= le
    return out


def _cull(P: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Mask of rows of R dominated by some row of P (column-wise while P is small, else
    broadcast in bounded pieces)."""
    if P.shape[0] <= 32:
        return _cull_columns(P, np.ascontiguousarray(R.T))
    out = np.zeros(R.shape[0], dtype=bool)
    step = max(1, (1 << 20) // max(1, P.shape[0]))
    for start in range(0, R.shape[0], step):
        out[start:start + step] = _dominated_by(P, R[start:start + step])
    return out


def _weights(k: int, levels: int) -> np.ndarray:
    """Strictly positive weight vectors: every combination of `levels` values in [0.05, 1]."""
    g = np.linspace(0.05, 1.0, levels)
    return np.stack(np.meshgrid(*([g] * k), indexing="ij"), axis=-1).reshape(-1, k)


def _champions(cols: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Points minimizing strictly positive weighted sums: each is non-dominated (a point
    dominating it would have a strictly smaller sum), so they cull safely before sorting."""
    n = cols.shape[1]
    sample = cols[:, :: max(1, n // 1000)]  # the scale only steers the weights
    lo, hi = sample.min(axis=1), sample.max(axis=1)
    scale = np.where(hi > lo, hi - lo, 1.0)
    w = weights / scale
    if w.shape[0] > 8 and w.shape[0] * n <= 1 << 20:
        # Many weights, small n: one einsum (its own loops; a threaded BLAS gemm is erratic
        # on a machine whose cores are busy).
        sums = np.einsum("mk,kn->mn", w, cols, optimize=False)
        return np.unique(np.argmin(sums, axis=1)).astype(np.int64)
    picks = set()
    total = np.empty(n)
    for row in w:  # large n: plain vector arithmetic, bounded temporaries
        np.multiply(cols[0], row[0], out=total)
        for j in range(1, cols.shape[0]):
            total += row[j] * cols[j]
        picks.add(int(np.argmin(total)))
    return np.array(sorted(picks), dtype=np.int64)


def _champion_round(F: np.ndarray, survivors: np.ndarray | None,
                    weights: np.ndarray) -> np.ndarray:
    """Indices (into F) of the survivors not dominated by the round's champions."""
    if survivors is None:
        survivors = np.arange(F.shape[0])
        cols = np.ascontiguousarray(F.T)
    else:
        cols = np.ascontiguousarray(F[survivors].T)
    champ = _champions(cols, weights)
    alive = ~_cull_columns(cols.T[champ], cols)
    alive[champ] = True
    return survivors[alive]


def _first_cull(F: np.ndarray) -> np.ndarray:
    """Indices of the rows not dominated by the equal-weight (range-scaled) champion, on
    strided column views of F (no transposed copy of the whole array)."""
    n, k = F.shape
    sample = F[:: max(1, n // 1000)]
    lo, hi = sample.min(axis=0), sample.max(axis=0)
    scale = np.where(hi > lo, hi - lo, 1.0)
    total = F[:, 0] / scale[0]
    for j in range(1, k):
        total += F[:, j] / scale[j]
    q = F[int(np.argmin(total))]
    le = F[:, 0] >= q[0]
    lt = F[:, 0] > q[0]
    tmp = np.empty(n, dtype=bool)
    for j in range(1, k):
        np.greater_equal(F[:, j], q[j], out=tmp)
        le &= tmp
        np.greater(F[:, j], q[j], out=tmp)
        lt |= tmp
    le &= lt
    return np.flatnonzero(~le)


def _front_kd(F: np.ndarray, block: int) -> np.ndarray:
    n, k = F.shape
    # Round 1: the equal-weight champion over everything (one pass, culls most points);
    # round 2: a denser weight grid on what is left.
    survivors = _first_cull(F)
    if survivors.size > 4 * block:
        survivors = _champion_round(F, survivors, _weights(k, 3))
    mask = np.zeros(n, dtype=bool)
    mask[survivors[_front_kd_sorted(F[survivors], block)]] = True
    return mask


def _front_kd_sorted(F: np.ndarray, block: int) -> np.ndarray:
    n, k = F.shape
    order = np.lexsort(tuple(F[:, j] for j in range(k - 1, -1, -1)))
    S = F[order]
    remaining = np.arange(n)
    keep: list[np.ndarray] = []
    while remaining.size:
        # The first rows in lexicographic order can only be dominated by earlier rows: those
        # already culled the rest, so the block's own non-dominated rows are final.
        head = remaining[:block]
        X = S[head]
        found = head[~_dominated_by(X, X)]
        keep.append(found)
        rest = remaining[block:]
        if rest.size:
            rest = rest[~_cull(S[found], S[rest])]
        remaining = rest
    mask = np.zeros(n, dtype=bool)
    mask[order[np.concatenate(keep)]] = True
    return mask


def _checked_objectives(F, ok_columns, expected: str) -> np.ndarray:
    """F as a float64 (n × k) array, k accepted by `ok_columns`, every value finite."""
    F = np.asarray(F, dtype=np.float64)
    if F.ndim != 2 or not ok_columns(F.shape[1]):
        raise ValueError(f"objectives must be {expected}, got shape {F.shape}")
    if F.shape[0] and not np.all(np.isfinite(F)):
        raise ValueError("objectives must be finite (flag invalid candidates before filtering)")
    return F


def non_dominated(F: np.ndarray, block: int = 64) -> np.ndarray:
    """Boolean mask of the non-dominated rows of F (n × k, minimization, finite values)."""
    F = _checked_objectives(F, lambda k: k >= 1, "a 2-d array (n, k)")
    n, k = F.shape
    if n == 0:
        return np.zeros(0, dtype=bool)
    if k == 1:
        return F[:, 0] == F[:, 0].min()
    if k == 2:
        return _front_2d(F)
    return _front_kd(F, block)


def normalize(F: np.ndarray, ideal: np.ndarray, nadir: np.ndarray) -> np.ndarray:
    """(F − ideal)/(nadir − ideal), per column; a column with nadir == ideal maps to 0."""
    span = np.where(nadir > ideal, nadir - ideal, 1.0)
    return (F - ideal) / span


def hypervolume(P: np.ndarray, ref: float = REFERENCE) -> float:
    """Exact hypervolume of normalized points P (n × k, minimization) below (ref, …, ref):
    the one dispatch every front's hypervolume goes through. k = 1: ref − min; k ≥ 2:
    `moocore.hypervolume` (exact: HV3D+ for 3, HV4D+ for 4, WFG above; measured 200 points × 4
    objectives in 0.2 ms, 20,000 × 4 in 0.6 s on the development machine). Points not below
    ref in every coordinate add nothing and are dropped first; 0 for an empty set."""
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 2:
        raise ValueError(f"points must be an (n, k) array, got shape {P.shape}")
    P = P[np.all(P < ref, axis=1)]
    if P.shape[0] == 0:
        return 0.0
    if P.shape[1] == 1:
        return float(ref - P[:, 0].min())
    return float(moocore.hypervolume(P, ref=np.full(P.shape[1], ref)))


def _dense_ranks(x: np.ndarray) -> tuple[np.ndarray, int]:
    """Ranks 0..r−1 of the values of x, equal values sharing a rank (so ≤ between ranks is
    ≤ between values, −0.0 and 0.0 included), and the count r of distinct values."""
    values, inverse = np.unique(x, return_inverse=True)
    return inverse.astype(np.int64).reshape(-1), int(values.size)


def _dominated_2d_prefix(seg: np.ndarray, y: np.ndarray, z: np.ndarray, ny: int, nz: int,
                         contrib: np.ndarray, query: np.ndarray) -> np.ndarray:
    """For each query row p: is there a contributor row q < p (array position) of the same
    segment with y_q ≤ y_p and z_q ≤ z_p? (y, z: dense ranks below ny, nz; seg non-decreasing.)

    Divide and conquer on the position, all blocks of one size at once: at pass m every pair
    (q < p) whose positions first differ in bit m meets once, q in the left half of a block of
    2^(m+1) positions and p in the right half. One pass sorts the rows taking part by (block
    and segment, y, half) and takes a running minimum of the left rows' z per group (groups
    kept apart by offsets, so one `np.minimum.accumulate` serves all). A query found dominated
    leaves later passes, and so does a contributor that is also a query: whatever it would
    have dominated, the earlier row dominating it dominates too. O(n log n) per pass, log₂ n
    passes.
    """
    n = y.shape[0]
    dominated = np.zeros(n, dtype=bool)
    pos = np.flatnonzero(contrib | query)  # the rows still taking part, by position
    S, Y, Z, C, Q = seg[pos], y[pos], z[pos], contrib[pos], query[pos]
    for m in range(max(1, int(n - 1).bit_length())):
        right_half = ((pos >> m) & 1).astype(bool)
        part = np.flatnonzero((C & ~right_half) | (Q & right_half))
        if part.size < 2:
            continue
        block = pos[part] >> (m + 1)
        s = S[part]
        new = np.empty(part.size, dtype=bool)
        new[0] = True
        np.not_equal(block[1:], block[:-1], out=new[1:])
        new[1:] |= s[1:] != s[:-1]
        starts = np.flatnonzero(new)
        ends = np.append(starts[1:], part.size) - 1
        # Left rows precede right rows in a group: it has both iff it opens with a left row
        # and closes with a right one. Only such groups take part.
        rh = right_half[part]
        useful = ~rh[starts] & rh[ends]
        if not useful.any():
            continue
        gid = np.cumsum(new) - 1
        take = useful[gid]
        part, gid, rh = part[take], gid[take], rh[take]
        order = np.argsort(gid * (2 * ny) + 2 * Y[part] + rh)
        rows, g, rh = part[order], gid[order], rh[order]
        offset = (int(g[-1]) + 1 - g) * (nz + 1)
        best = np.minimum.accumulate(np.where(rh, nz, Z[rows]) + offset) - offset
        hit = rows[rh & (best <= Z[rows])]
        if hit.size:
            dominated[pos[hit]] = True
            keep = np.ones(pos.size, dtype=bool)
            keep[hit] = False
            pos, S, Y, Z, C, Q = pos[keep], S[keep], Y[keep], Z[keep], C[keep], Q[keep]
    return dominated & query


def _dominated_unique_3d(R: np.ndarray, nr: list[int]) -> np.ndarray:
    """Dominated rows of distinct rank rows R (n × 3) sorted lexicographically: a row is
    dominated iff an earlier one is ≤ in columns 1 and 2 (≤ in column 0 by the order, and
    distinct)."""
    n = R.shape[0]
    every = np.ones(n, dtype=bool)
    return _dominated_2d_prefix(np.zeros(n, dtype=np.int64), R[:, 1], R[:, 2], nr[1], nr[2],
                                every, every)


def _dominated_unique_4d(R: np.ndarray, nr: list[int]) -> np.ndarray:
    """Dominated rows of distinct rank rows R (n × 4) sorted lexicographically, column 0 the
    level. Within a level: the 3-objective rule (an earlier row of the level ≤ in columns 2,
    3). Across levels: divide and conquer on the level, all blocks at once: at pass m the
    surviving rows of the lower half of each block of 2^(m+1) levels may dominate those of
    the upper half, iff ≤ in columns 1..3 (strictly lower level): sorted by (block, column
    1, lower first), that is the same two-column prefix question. Each (lower level, upper
    level) pair meets in one pass; log₂ L passes for L levels."""
    n = R.shape[0]
    every = np.ones(n, dtype=bool)
    level = R[:, 0]
    dominated = _dominated_2d_prefix(level, R[:, 2], R[:, 3], nr[2], nr[3], every, every)
    for m in range(int(nr[0] - 1).bit_length()):
        upper = ((level >> m) & 1).astype(bool)
        sel = np.flatnonzero(~dominated)
        block = level[sel] >> (m + 1)
        key = block * (2 * nr[1]) + 2 * R[sel, 1] + upper[sel]
        order = np.argsort(key)
        rows = sel[order]
        up = upper[rows]
        hit = _dominated_2d_prefix(block[order], R[rows, 2], R[rows, 3], nr[2], nr[3], ~up, up)
        dominated[rows[hit]] = True
    return dominated


def _packed(cols: list[np.ndarray], counts: list[int]) -> list[np.ndarray]:
    """Rank columns packed, left to right, into as few int64 keys as keep every product of
    counts below 2⁶² (lexicographic order of the keys = that of the columns)."""
    keys = [cols[0].copy()]
    span = counts[0]
    for c, r in zip(cols[1:], counts[1:], strict=True):
        if span * r < 1 << 62:
            keys[-1] = keys[-1] * r + c
            span *= r
        else:
            keys.append(c.copy())
            span = r
    return keys


def non_dominated_fast(F: np.ndarray) -> np.ndarray:
    """Boolean mask of the non-dominated rows of F (n × 3 or n × 4, minimization, finite).

    Same answer as `non_dominated`: a row is dropped iff another row is ≤ in every column and
    < in one; equal rows are all kept. Never O(n²): values are replaced by dense ranks, equal
    rows merged, the distinct rows sorted lexicographically (a row can only be dominated by
    an earlier one) and the question "is an earlier row ≤ in the other columns" answered by
    divide and conquer with one sort per pass (`_dominated_2d_prefix`). 3 objectives:
    O(n log² n). 4 objectives: the column with the fewest distinct values (L of them, the
    actuator mass of a study) leads, and log₂ L cross-level passes are added:
    O(n log² n · log L).
    """
    F = _checked_objectives(F, lambda k: k in (3, 4), "an (n, 3) or (n, 4) array")
    n, k = F.shape
    if n == 0:
        return np.zeros(0, dtype=bool)
    # Rows the equal-weight champion dominates are dominated; every non-dominated row
    # survives this O(n k) pass, so the front of the survivors is the front.
    alive = _first_cull(F)
    G = F[alive]
    ranked = [_dense_ranks(G[:, j]) for j in range(k)]
    if k == 4:
        lead = int(np.argmin([r for _, r in ranked]))
        ranked = [ranked[lead]] + [ranked[j] for j in range(k) if j != lead]
    cols = [c for c, _ in ranked]
    nr = [r for _, r in ranked]
    keys = _packed(cols, nr)
    order = np.lexsort(keys[::-1]) if len(keys) > 1 else np.argsort(keys[0], kind="stable")
    first = np.empty(alive.size, dtype=bool)
    first[0] = True
    first[1:] = False
    for key in keys:
        sk = key[order]
        first[1:] |= sk[1:] != sk[:-1]
    unique_id = np.cumsum(first) - 1
    U = np.stack([c[order[first]] for c in cols], axis=1)
    dominated = _dominated_unique_3d(U, nr) if k == 3 else _dominated_unique_4d(U, nr)
    kept = np.empty(alive.size, dtype=bool)
    kept[order] = ~dominated[unique_id]
    mask = np.zeros(n, dtype=bool)
    mask[alive[kept]] = True
    return mask
