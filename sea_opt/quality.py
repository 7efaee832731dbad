"""Front quality: normalized hypervolume and IGD+ against a reference front.

All objectives are minimized (maximized ones negated, as in sea_opt.sweep). Both measures
work in coordinates normalized by stated ideal and nadir points (z = (f − ideal)/(nadir −
ideal)); the hypervolume's reference point is 1.1 in every normalized coordinate
(sea_opt.pareto.REFERENCE). Three objectives: exact, by a sweep along f₂ that keeps the 2-D
staircase of the points seen so far and updates its area per inserted point (O(n log n) plus
the points each insertion removes; `sea_opt.pareto.hypervolume` re-sorts every slice, O(n²
log n), too slow for the 10⁴-point archives of an evolutionary run). Four objectives: exact,
by slicing along the coordinate with the fewest distinct values (in a design study, the
actuator mass, fixed by the (motor, transmission) pair: a few hundred levels) and summing the
3-objective volumes of the slabs. These two are independent exact algorithms, kept as oracles
of the one hypervolume dispatch (`sea_opt.pareto.hypervolume`, moocore), which every study
figure goes through.

IGD+ (Ishibuchi et al. 2015, "Modified distance calculation in generational distance and
inverted generational distance"): the mean over reference points r of the smallest
d⁺(a, r) = √(Σ_j max(a_j − r_j, 0)²) over front points a; 0 when the front weakly dominates
every reference point. Unlike IGD it never rewards a point for being better than the
reference.
"""

from __future__ import annotations

import bisect

import numpy as np

from . import pareto


def hypervolume_3d(P: np.ndarray, ref: float = pareto.REFERENCE) -> float:
    """Exact hypervolume of points P (n × 3, minimization) below (ref, ref, ref).

    Points sorted by f₂; the region dominated in (f₀, f₁) by the points so far is a
    staircase (x ascending, y strictly descending) whose area A grows as points arrive;
    the volume is Σ A_i (z_{i+1} − z_i). Inserting p adds ∫ max(0, y_stair(x) − p_y) dx over
    [p_x, ref], which only the staircase points p dominates (removed) and its left
    neighbour contribute to.
    """
    return _hypervolume_3d_sweep(P, ref)[0]


def _hypervolume_3d_sweep(P: np.ndarray, ref: float) -> tuple[float, np.ndarray]:
    """(hypervolume_3d of P, mask of the rows of P below ref that the sweep did not find
    weakly dominated by an earlier row): a row outside the mask adds nothing to the volume
    of any superset of P."""
    P = np.asarray(P, dtype=np.float64)
    alive = np.zeros(P.shape[0], dtype=bool)
    inside = np.flatnonzero(np.all(P < ref, axis=1))
    if inside.size == 0:
        return 0.0, alive
    order = inside[np.lexsort((P[inside, 1], P[inside, 0], P[inside, 2]))]
    Q = P[order]
    xs: list[float] = []
    ys: list[float] = []
    area = 0.0
    volume = 0.0
    z = Q[:, 2].tolist()
    z.append(ref)
    kept = np.zeros(order.size, dtype=bool)
    for i, (px, py) in enumerate(Q[:, :2].tolist()):
        j = bisect.bisect_right(xs, px) - 1  # last point with x <= px: smallest y so far
        if not (j >= 0 and ys[j] <= py):
            kept[i] = True
            height = (ys[j] if j >= 0 else ref) - py
            x0 = px
            k = j + 1
            while k < len(xs) and ys[k] > py:
                area += (xs[k] - x0) * height
                x0, height = xs[k], ys[k] - py
                k += 1
            x_end = xs[k] if k < len(xs) else ref
            area += (x_end - x0) * height
            del xs[j + 1:k]
            del ys[j + 1:k]
            xs.insert(j + 1, px)
            ys.insert(j + 1, py)
        volume += area * (z[i + 1] - z[i])
    alive[order[kept]] = True
    return float(volume), alive


def hypervolume_4d(P: np.ndarray, ref: float = pareto.REFERENCE,
                   max_levels: int = 20_000) -> float:
    """Exact hypervolume of points P (n × 4, minimization) below (ref, ref, ref, ref).

    Slices along the coordinate c with the fewest distinct values v₁ < … < v_L: between v_i
    and v_{i+1} (v_{L+1} = ref) the dominated region's cross-section is the 3-objective region
    of the points with P_c ≤ v_i, so the volume is Σ hypervolume_3d(those) · (v_{i+1} − v_i).
    A point weakly dominated in the other three coordinates by one of a level at or below
    its own adds nothing to any later slice either, so each slice's sweep carries forward
    only the points the previous sweep kept: the cost is L sweeps over the 3-objective front
    of the levels so far plus the new level, not over all points below. A ValueError when L
    exceeds `max_levels` (`sea_opt.pareto.hypervolume` has no such limit).
    """
    P = np.asarray(P, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 4:
        raise ValueError(f"points must be an (n, 4) array, got shape {P.shape}")
    P = P[np.all(P < ref, axis=1)]
    if P.shape[0] == 0:
        return 0.0
    counts = [np.unique(P[:, j]).size for j in range(4)]
    c = int(np.argmin(counts))
    if counts[c] > max_levels:
        raise ValueError(f"hypervolume_4d: {counts[c]} distinct levels in the sparsest "
                         f"coordinate exceed max_levels = {max_levels}")
    rest = [j for j in range(4) if j != c]
    P = P[np.argsort(P[:, c], kind="stable")]
    levels, starts = np.unique(P[:, c], return_index=True)
    ends = np.append(starts[1:], P.shape[0])
    upper = np.append(levels[1:], ref)
    volume = 0.0
    carried = np.empty((0, 3))
    for start, end, lo, hi in zip(starts, ends, levels, upper, strict=True):
        S = np.concatenate([carried, P[start:end][:, rest]])
        area, alive = _hypervolume_3d_sweep(S, ref)
        volume += area * (hi - lo)
        carried = S[alive]
    return float(volume)


def normalized_hypervolume(F: np.ndarray, ideal: np.ndarray, nadir: np.ndarray) -> float:
    """Exact hypervolume of the points F (n × k, minimization) normalized by (ideal, nadir),
    reference point 1.1 per coordinate (`sea_opt.pareto.hypervolume`). 0 for an empty set."""
    F = np.asarray(F, dtype=np.float64)
    if F.shape[0] == 0:
        return 0.0
    return pareto.hypervolume(pareto.normalize(F, ideal, nadir))


def igd_plus(F: np.ndarray, reference: np.ndarray, ideal: np.ndarray, nadir: np.ndarray,
             max_pairs: int = 1 << 21) -> float:
    """IGD+ of F against the reference front (both n × k, minimization), normalized by
    (ideal, nadir). +inf for an empty F; computed in blocks of reference points so that at
    most `max_pairs` (reference, front) pairs are held at once (memory max_pairs × k)."""
    F = np.asarray(F, dtype=np.float64)
    R = np.asarray(reference, dtype=np.float64)
    if F.ndim != 2 or R.ndim != 2 or F.shape[1] != R.shape[1]:
        raise ValueError(f"front and reference must be (n, k) arrays with the same k, got "
                         f"{F.shape} and {R.shape}")
    if R.shape[0] == 0:
        raise ValueError("the reference front is empty")
    if F.shape[0] == 0:
        return float("inf")
    A = pareto.normalize(F, ideal, nadir)
    Z = pareto.normalize(R, ideal, nadir)
    block = max(1, max_pairs // A.shape[0])
    total = 0.0
    for start in range(0, Z.shape[0], block):
        z = Z[start:start + block]
        d = np.maximum(A[None, :, :] - z[:, None, :], 0.0)
        total += float(np.sqrt((d * d).sum(axis=2)).min(axis=1).sum())
    return total / Z.shape[0]
