"""Exact 3- and 4-objective filter: sea_opt.pareto.non_dominated_fast against the generic
sea_opt.pareto.non_dominated, pymoo's NonDominatedSorting (first front only) and, for 3
objectives with few column-0 values, sea_opt.refine.non_dominated_3d.

Run: flock /tmp/sea-opt-bench.lock python benchmarks/bench_nondominated.py [--nsga-evaluations N]

Data (minimization form, seeded):
- 4-D archive-like: 300 actuator-mass levels, per level 1,333 points of a 3-objective
  trade-off surface (heavier levels trade better), half of them pushed off it by exponential
  noise: 400,000 rows, about 40 % on the front;
- 4-D NSGA-II archive: every feasible point pymoo NSGA-II evaluates on studies/biped-knee.toml
  (benchmarks/bench_race.py's nsga2, population 200, seed 0, N evaluations; 0 skips it);
- 3-D, 10^6 rows, 10^5 distinct column-0 values: uniform (a small front) and on the simplex
  f0 + f1 + f2 = 1 (every row on the front);
- biped-knee's default refinement, warm, with the new and the old refine.non_dominated_rows;
- 3-D refined-front-like, 50,000-100,000 rows on the simplex with L column-0 levels: the
  non_dominated_3d / non_dominated_fast choice in refine.non_dominated_rows (L <= 1000).
The generic filter is O(n · |front|): it is timed on the first 20,000 rows only, beside the
new one on the same rows; the new one (and pymoo) then alone at full size. Every timed pair is
first checked to return the same mask. Times are the best of 3 (1 for the generic filter
and for pymoo at full size). With the NSGA-II data, one archive merge is also timed the old
way (`pareto._cull` both ways) and the new way (the fast filter on front ∪ new).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from bench_pareto import best_of  # benchmarks/ is the script's directory
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from sea_opt import pareto, refine

PEER_ROWS = 20_000


def pymoo_mask(F: np.ndarray) -> np.ndarray:
    mask = np.zeros(F.shape[0], dtype=bool)
    mask[NonDominatedSorting().do(F, only_non_dominated_front=True)] = True
    return mask


def archive_like(rng: np.random.Generator, levels: int = 300, per_level: int = 1333) -> np.ndarray:
    """(levels · per_level, 4): mass levels in [1, 3] kg, per level a trade-off surface in the
    other three objectives scaled by mass^-0.7, half the points pushed off it (dominated)."""
    mass = np.sort(rng.uniform(1.0, 3.0, levels))
    blocks = []
    for m in mass:
        u = rng.dirichlet(np.ones(3), per_level)
        surface = (0.3 + u ** 0.7) / m ** 0.7
        noisy = rng.random(per_level) < 0.5
        surface[noisy] += rng.exponential(0.05, (int(noisy.sum()), 3))
        blocks.append(np.column_stack([np.full(per_level, m), surface]))
    F = np.vstack(blocks)
    return F[rng.permutation(F.shape[0])]


def nsga_archive(evaluations: int) -> np.ndarray:
    """Every feasible point NSGA-II evaluates on biped-knee (minimization form)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import bench_race

    from sea_opt import study
    from sea_opt.study import setup as study_setup

    path = Path(__file__).resolve().parent.parent / "studies" / "biped-knee.toml"
    s = study_setup.setup(study.load_config(path), path)
    seen: list[np.ndarray] = []

    class Recording(bench_race.Archive):
        def add(self, F: np.ndarray) -> None:
            if F.shape[0]:
                seen.append(np.array(F))
            super().add(F)

    bench_race.Archive = Recording
    t0 = time.perf_counter()
    front, _, _ = bench_race.nsga2(s, evaluations, 200, 0, checkpoints=4)
    A = np.concatenate(seen)
    print(f"NSGA-II on biped-knee: {evaluations} evaluations in {time.perf_counter() - t0:.1f} s"
          f" (archive merges by non_dominated_fast included), {A.shape[0]} feasible, "
          f"archive front {front.shape[0]}")
    return A


def compare(name: str, F: np.ndarray, peer_rows: int = PEER_ROWS, pymoo_full: bool = True):
    """Same-mask checks and timings of the new filter against its peers on F."""
    n, k = F.shape
    levels = np.unique(F[:, 0]).size
    fast = pareto.non_dominated_fast(F)
    print(f"\n{name}: {n} x {k}, {levels} distinct column-0 values, front {int(fast.sum())}")
    P = F[:peer_rows]
    mask = pareto.non_dominated_fast(P)
    assert np.array_equal(mask, pareto.non_dominated(P)), "generic filter differs"
    assert np.array_equal(mask, pymoo_mask(P)), "pymoo differs"
    t_fast = best_of(lambda: pareto.non_dominated_fast(P), 3)
    t_gen = best_of(lambda: pareto.non_dominated(P), 1)
    t_pym = best_of(lambda: pymoo_mask(P), 3)
    print(f"  first {P.shape[0]} rows (front {int(mask.sum())}): fast {t_fast:.3f} s, "
          f"generic {t_gen:.3f} s (ratio {t_gen / t_fast:.1f}x), pymoo {t_pym:.3f} s "
          f"(ratio {t_pym / t_fast:.2f}x)")
    t_full = best_of(lambda: pareto.non_dominated_fast(F), 3)
    line = f"  all {n} rows: fast {t_full:.3f} s"
    if pymoo_full:
        assert np.array_equal(fast, pymoo_mask(F)), "pymoo differs"
        t_pf = best_of(lambda: pymoo_mask(F), 1)
        line += f", pymoo {t_pf:.3f} s (ratio {t_pf / t_full:.2f}x)"
    print(line + " (target < 10 s)")


def archive_merge(A: np.ndarray) -> None:
    """One archive merge as bench_race.Archive did it before (new rows culled by the front,
    then the front by the surviving new rows: O(|front| x |new|)) and as it does now (the
    fast filter on front ∪ new)."""
    def cull_merge(front: np.ndarray, B: np.ndarray) -> np.ndarray:
        B = B[pareto.non_dominated(B)]
        B = B[~pareto._cull(front, B)]
        if B.shape[0]:
            front = front[~pareto._cull(B, front)]
        return np.concatenate([front, B])

    def fast_merge(front: np.ndarray, B: np.ndarray) -> np.ndarray:
        U = np.concatenate([front, B])
        return U[pareto.non_dominated_fast(U)]

    def rows(X: np.ndarray) -> np.ndarray:
        return X[np.lexsort(X.T[::-1])]

    print("\narchive merge, NSGA-II biped-knee rows: front of the first rows ∪ the next ones")
    for split, add in ((100_000, 20_000), (150_000, 50_000)):
        front = A[:split][pareto.non_dominated_fast(A[:split])]
        B = A[split:split + add]
        t = time.perf_counter()
        old = cull_merge(front, B)
        t_old = time.perf_counter() - t
        t = time.perf_counter()
        new = fast_merge(front, B)
        t_new = time.perf_counter() - t
        assert np.array_equal(rows(old), rows(new)), "merged fronts differ"
        print(f"  front {front.shape[0]} + {B.shape[0]} new: cull merge {t_old:.2f} s, fast "
              f"{t_new:.3f} s (ratio {t_old / t_new:.0f}x); merged front {new.shape[0]}")


def refine_warm() -> None:
    """Warm refine() at the defaults on biped-knee with refine.non_dominated_rows as now and as it
    was (the generic filter for 4 objectives); same front asserted."""
    import jax

    jax.config.update("jax_enable_x64", True)
    from sea_opt import study
    from sea_opt.study import setup as study_setup

    path = Path(__file__).resolve().parent.parent / "studies" / "biped-knee.toml"
    s = study_setup.setup(study.load_config(path), path)
    now = refine.non_dominated_rows

    def before(F: np.ndarray) -> np.ndarray:
        return refine.non_dominated_3d(F) if F.shape[1] == 3 else pareto.non_dominated(F)

    refine.refine(s)  # compile
    print("\nbiped-knee, refine() at the defaults, warm (best of 2):")
    fronts = []
    try:
        for name, f in (("generic filter", before), ("non_dominated_fast", now)):
            refine.non_dominated_rows = f
            best = None
            for _ in range(2):
                r = refine.refine(s)
                if best is None or r.seconds["total_s"] < best.seconds["total_s"]:
                    best = r
            fronts.append(best.front_f)
            print(f"  {name}: total {best.seconds['total_s']:.2f} s, of which densify front "
                  f"filtering {best.seconds['densify_front_s']:.2f} s; front "
                  f"{best.front_f.shape[0]}")
    finally:
        refine.non_dominated_rows = now
    assert np.array_equal(fronts[0], fronts[1]), "refined fronts differ"


def refine_rule(rng: np.random.Generator) -> None:
    print("\n3-D on the simplex, L column-0 levels: refine.non_dominated_3d vs non_dominated_fast"
          " (refine.non_dominated_rows takes non_dominated_3d for L <= 1000)")
    for L, n in ((50, 50_000), (300, 50_000), (1000, 100_000), (3000, 100_000),
                 (30_000, 300_000)):
        S = rng.random((n, 3))
        S /= S.sum(axis=1, keepdims=True)
        S[:, 0] = np.floor(S[:, 0] * L) / L
        assert np.array_equal(refine.non_dominated_3d(S), pareto.non_dominated_fast(S))
        t3 = best_of(lambda S=S: refine.non_dominated_3d(S), 3)
        tf = best_of(lambda S=S: pareto.non_dominated_fast(S), 3)
        print(f"  L = {L:6d}, n = {n:7d}: non_dominated_3d {t3:.3f} s, fast {tf:.3f} s "
              f"(fast / 3d = {tf / t3:.2f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-refine", action="store_true",
                    help="skip the warm refine() timing on biped-knee")
    ap.add_argument("--nsga-evaluations", type=int, default=400_000,
                    help="NSGA-II evaluations for the biped-knee archive data (0: skip)")
    args = ap.parse_args()
    rng = np.random.default_rng(1999)
    compare("4-D archive-like (synthetic)", archive_like(rng))
    if args.nsga_evaluations > 0:
        A = nsga_archive(args.nsga_evaluations)
        compare("4-D NSGA-II archive, biped-knee (every feasible evaluation)", A)
        archive_merge(A)
    U = rng.random((1_000_000, 3))
    U[:, 0] = rng.integers(0, 100_000, U.shape[0])
    compare("3-D uniform, column 0 integer", U)
    # On the plane f0 + f1 + f2 = 1 no row dominates another: the front is every row.
    f0 = rng.integers(0, 100_000, 1_000_000) / 100_000
    u = rng.random(f0.size)
    S = np.column_stack([f0, u * (1 - f0), (1 - u) * (1 - f0)])
    compare("3-D on the simplex, column 0 integer / 10^5", S)
    refine_rule(rng)
    if not args.no_refine:
        refine_warm()


if __name__ == "__main__":
    main()
