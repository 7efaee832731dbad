"""The hypervolume dispatch (sea_opt.pareto.hypervolume, moocore) against this package's own
exact sweeps (quality.hypervolume_3d, quality.hypervolume_4d, a 2-D strip sum), on the same
seeded fronts in one process; every timed pair is first checked to agree to 1e-12.

Run: python benchmarks/bench_hypervolume.py   (about 10 s)
"""

from __future__ import annotations

import time

import numpy as np

from sea_opt import pareto, quality


def simplex(rng, n: int, k: int) -> np.ndarray:
    x = rng.random((n, k))
    return x / x.sum(axis=1, keepdims=True)  # every row on the front


def strips_2d(P: np.ndarray, ref: float = pareto.REFERENCE) -> float:
    P = P[np.lexsort((P[:, 1], P[:, 0]))]
    best = np.concatenate([[ref], np.minimum.accumulate(P[:, 1])[:-1]])
    return float(np.sum((ref - P[:, 0]) * np.maximum(best - P[:, 1], 0.0)))


def best_of(fn, repeat: int = 3) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    rng = np.random.default_rng(0)
    own = {2: strips_2d, 3: quality.hypervolume_3d, 4: quality.hypervolume_4d}
    for n, k in ((100_000, 2), (50_000, 3), (200, 4), (2_000, 4)):
        P = simplex(rng, n, k)
        a, b = pareto.hypervolume(P), own[k](P)
        assert abs(a - b) <= 1e-12 * abs(b), (n, k, a, b)
        t_dispatch = best_of(lambda P=P: pareto.hypervolume(P))
        t_own = best_of(lambda P=P, k=k: own[k](P), 1 if k == 4 else 3)
        print(f"{n:>7} x {k}: moocore {t_dispatch * 1e3:9.2f} ms, own exact "
              f"{t_own * 1e3:9.2f} ms, ratio {t_own / t_dispatch:7.1f}")


if __name__ == "__main__":
    main()
