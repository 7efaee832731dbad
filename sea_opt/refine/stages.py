"""The refinement's stages: the pair screen and the start grid, stage 1 (every pair with a
feasible grid point), stage 2 (the pairs on the front, more weights), the interpolated designs
(densify), the merged front, and the effort curve."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import kernel, space
from .fronts import front_of, ordered
from .scalarization import FIXED_BY_PAIR, Box, focus_counts, problems, weights
from .settings import RefineSettings
from .solver import Stage, solve_stage


@dataclass
class GridResult:
    """Every grid candidate's minimization-form objectives and feasibility (host arrays)."""

    index: np.ndarray
    f: np.ndarray
    feasible: np.ndarray
    seconds: float
    screen_evaluations: int = 0
    """Evaluations spent screening pairs before the grid (`screen_pairs`)."""

    @property
    def evaluations(self) -> int:
        return int(self.index.size) + self.screen_evaluations


PAIR_ONLY_CONSTRAINTS = {"peak_force": "peak_force", "no_load_speed": "task_speed",
                         "force_at_speed": "task_speed", "continuous_force": "rms_force"}
"""Constraints that depend on the (motor, transmission) pair only (F_sat, V_sat and the
continuous force), not on k_s or the gains (sea_opt.constraints), and the Limits field
that sets each (0: unset, the margin is −inf and never binds)."""


def screen_pairs(s) -> tuple[np.ndarray, int]:
    """(pairs that pass every pair-only constraint, evaluations spent): one evaluation per
    pair, at the middle k_s and the first gain values. A pair failing a pair-only margin
    fails it at every design, so dropping it loses no feasible design. Without a pair-only
    limit set in the study, every pair passes and nothing is spent."""
    ds = s.space
    n_c, n_k, _, _ = ds.shape
    cols = [j for j, n in enumerate(s.constraint_names) if n in PAIR_ONLY_CONSTRAINTS
            and float(getattr(s.lim, PAIR_ONLY_CONSTRAINTS[n])) > 0]
    if not cols:
        return np.arange(n_c, dtype=np.int64), 0
    index = np.ravel_multi_index((np.arange(n_c), np.full(n_c, n_k // 2), np.zeros(n_c, int),
                                  np.zeros(n_c, int)), ds.shape)
    g = _exact_batches(s, *grid_values(ds, index))[0][:, cols]
    return np.flatnonzero(np.all(~(g > 0), axis=1)).astype(np.int64), int(n_c)


def _spread(n: int, count: int) -> np.ndarray:
    """`count` of n indices evenly spread, both ends kept (all of them for count 0 or ≥ n)."""
    if count == 0 or count >= n:
        return np.arange(n, dtype=np.int64)
    return np.unique(np.round(np.linspace(0, n - 1, count)).astype(np.int64))


def start_index(ds: space.DesignSpace, k_s_count: int = 0, pairs: np.ndarray | None = None,
                gain_count: int = 0) -> np.ndarray | None:
    """Flat indices of the pairs `pairs` (all by default) × `k_s_count` of the study's k_s
    values × `gain_count` of each gain axis's values, each evenly spread in index with both
    ends kept (0, or at least the axis's length: all of them). None for the whole grid."""
    n_c, n_k, n_1, n_2 = ds.shape
    lengths = (n_k, n_1, n_2)
    axes = [_spread(n, c) for n, c in zip(lengths, (k_s_count, gain_count, gain_count),
                                          strict=True)]
    pairs = np.arange(n_c) if pairs is None else np.asarray(pairs, dtype=np.int64)
    if pairs.size == n_c and all(a.size == n for a, n in zip(axes, lengths, strict=True)):
        return None
    grid = np.meshgrid(pairs, *axes, indexing="ij")
    return np.ravel_multi_index(tuple(g.ravel() for g in grid), ds.shape)


def start_grid(s, settings: RefineSettings) -> GridResult:
    """The grid refinement starts from: the pairs passing `screen_pairs`, with
    `settings.start_k_s_count` k_s values and `settings.start_gain_count` values of each
    gain (0: all of the study's). A pair with no feasible design there is sampled again with
    a quarter of the step on each axis (m → 4m − 3 values; only designs not yet evaluated),
    until one is feasible or the study grid is used up: a pair with a feasible design on the
    study grid is never left out. Its evaluations include the screen's."""
    t0 = time.perf_counter()
    ds = s.space
    pairs, spent = screen_pairs(s)
    k_count, g_count = settings.start_k_s_count, settings.start_gain_count
    # (empty first parts: a screen that keeps no pair gives an empty start grid)
    parts_index = [np.empty(0, dtype=np.int64)]
    parts_f = [np.empty((0, len(s.objectives)))]
    parts_ok = [np.empty(0, dtype=bool)]
    seen = np.empty(0, dtype=np.int64)
    todo = pairs
    while todo.size:
        index = start_index(ds, k_count, todo, g_count)
        index = np.arange(ds.size, dtype=np.int64) if index is None else index
        index = np.setdiff1d(index, seen)
        _, _, f, feasible = _exact_batches(s, *grid_values(ds, index))
        parts_index.append(index)
        parts_f.append(f)
        parts_ok.append(feasible)
        seen = np.union1d(seen, index)
        todo = np.setdiff1d(todo, ds.unravel(index[feasible])[0])
        if k_count == 0 and g_count == 0:
            break
        k_count, g_count = (0 if c == 0 or 4 * c - 3 >= n else 4 * c - 3
                            for c, n in ((k_count, ds.shape[1]), (g_count, max(ds.shape[2:]))))
    return GridResult(index=np.concatenate(parts_index), f=np.concatenate(parts_f),
                      feasible=np.concatenate(parts_ok), seconds=time.perf_counter() - t0,
                      screen_evaluations=spent)


EXACT_BATCH = 512
"""Designs per call of the exact one-design kernel (`_exact_batches`): the pair screen, the
start grid and the interpolated designs all run in batches of this size (the last padded),
so one compiled program serves the three, whatever their counts."""


def _exact_batches(s, combo: np.ndarray, values: np.ndarray):
    """(margins, status, f, feasible) host arrays of designs (pair, (k_s, g1, g2) values)
    through the kernel in EXACT_BATCH-sized padded batches, every batch dispatched before
    the first transfer (sea_opt.kernel.evaluate_designs)."""
    e = kernel.evaluate_designs(s.problem, combo, values, chunk=EXACT_BATCH)
    return e.margins, e.status, e.objectives, e.feasible


def _grid_outputs(s, index: np.ndarray):
    """(margins, f, feasible) of flat grid indices through the kernel, in padded chunks of
    the study's chunk size (or fewer)."""
    chunk = max(1, min(s.config["outputs"]["chunk_size"], index.size))
    e = kernel.evaluate_indices(s.problem, s.axes, index, chunk)
    return e.margins, e.objectives, e.feasible


def evaluate_grid(s, index: np.ndarray | None = None) -> GridResult:
    """Grid candidates (all, or the flat indices `index`) through the sweep's batched
    kernel, chunk by chunk (memory: n × k objectives; for the study's coarse grid, not for
    huge sweeps: use sweep.run_sweep)."""
    t0 = time.perf_counter()
    index = np.arange(s.space.size, dtype=np.int64) if index is None \
        else np.asarray(index, dtype=np.int64)
    _, f, feasible = _grid_outputs(s, index)
    return GridResult(index=index, f=f, feasible=feasible, seconds=time.perf_counter() - t0)


@dataclass
class RefineResult:
    """Refined designs and the merged front.

    stages: the batched solves in order (1: every pair with a feasible grid point; 2: the
    pairs on the front after stage 1, with more weights; then, with `densify`, the
    interpolated designs, steps = 0). combo, values (n × 3: k_s [N/m or
    N m/rad], then ω_c [rad/s] and ζ_c [-], or K_p [-] and K_d [s]), f (n × k, minimization
    form), feasible: every refined design after exact re-evaluation. front_f, front_combo,
    front_values: the non-dominated feasible points of grid ∪ feasible refined designs.
    evaluations: grid candidates + one per problem per gradient step + one per problem for
    the exact re-evaluation (a value-and-gradient counts as one evaluation) + one per
    interpolated design.
    """

    stages: list[Stage]
    front_f: np.ndarray
    front_combo: np.ndarray
    front_values: np.ndarray
    box: Box
    evaluations: int
    seconds: dict
    grid_candidates: int = 0
    """Grid candidates refinement started from (the study grid or its subset)."""
    screen_evaluations: int = 0
    """Evaluations of the pair screen before the grid (`screen_pairs`)."""

    @property
    def combo(self) -> np.ndarray:
        return np.concatenate([st.combo for st in self.stages]) if self.stages \
            else np.empty(0, dtype=np.int64)

    @property
    def values(self) -> np.ndarray:
        return np.concatenate([st.values for st in self.stages]) if self.stages \
            else np.empty((0, 3))

    @property
    def f(self) -> np.ndarray:
        return np.concatenate([st.f for st in self.stages]) if self.stages \
            else np.empty((0, self.front_f.shape[1]))

    @property
    def feasible(self) -> np.ndarray:
        return np.concatenate([st.feasible for st in self.stages]) if self.stages \
            else np.empty(0, dtype=bool)

    def archive(self):
        """(objectives, pair, values) of every feasible off-grid design evaluated: each
        stage's final designs, iterates and interpolated designs (Stage.archive)."""
        k = self.front_f.shape[1]
        parts = [st.archive() for st in self.stages]
        if not parts:
            return np.empty((0, k)), np.empty(0, dtype=np.int64), np.empty((0, 3))
        return tuple(np.concatenate([p[j] for p in parts]) for j in range(3))


def grid_values(ds: space.DesignSpace, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(pair index, (k_s, g1, g2) values) of flat grid indices."""
    ic, ik, i1, i2 = ds.unravel(index)
    return ic, np.stack([ds.k_s[ik], ds.g1[i1], ds.g2[i2]], axis=1)


def _segments(box: Box, vary: np.ndarray, F: np.ndarray, C: np.ndarray, V: np.ndarray,
              count: int) -> tuple[np.ndarray, np.ndarray]:
    """(pair, unit-box point) of `count` designs evenly spaced on each segment between
    neighbouring front designs of one pair: consecutive along the pair's front with two
    varying objectives, each design's two nearest (in normalized objectives) with more."""
    if F.shape[0] < 2:
        return np.empty(0, dtype=np.int64), np.empty((0, 3))
    Z = F[:, vary]
    lo, hi = Z.min(axis=0), Z.max(axis=0)
    Z = (Z - lo) / np.where(hi > lo, hi - lo, 1.0)
    Y = box.to_unit(V)
    a_idx, b_idx = [], []
    for c in np.unique(C):
        rows = np.flatnonzero(C == c)
        if rows.size < 2:
            continue
        if vary.size <= 2:
            rows = rows[np.lexsort(tuple(Z[rows, j] for j in range(vary.size - 1, -1, -1)))]
            a_idx.append(rows[:-1])
            b_idx.append(rows[1:])
        else:
            # The two nearest other designs of each (k-d tree: O(n log n), not the O(n²)
            # distance matrix), each neighbour pair once.
            from scipy.spatial import cKDTree

            P = Z[rows]
            k = min(3, rows.size)
            _, near = cKDTree(P).query(P, k=k)
            i = np.repeat(np.arange(rows.size), k)
            j = near.reshape(-1)
            ok = (j != i) & (j < rows.size)
            pairs = np.unique(np.stack([np.minimum(i[ok], j[ok]), np.maximum(i[ok], j[ok])],
                                       axis=1), axis=0)
            a_idx.append(rows[pairs[:, 0]])
            b_idx.append(rows[pairs[:, 1]])
    if not a_idx:
        return np.empty(0, dtype=np.int64), np.empty((0, 3))
    a, b = np.concatenate(a_idx), np.concatenate(b_idx)
    t = (np.arange(1, count + 1) / (count + 1))[None, :, None]
    y = (1.0 - t) * Y[a][:, None, :] + t * Y[b][:, None, :]
    return np.repeat(C[a], count).astype(np.int64), y.reshape(-1, 3)


def _with_stage(front, st):
    """The running (objectives, pair, values) front merged with the feasible designs a stage
    evaluated (its final designs and its iterates)."""
    F, C, V = st.archive()
    return front_of(np.concatenate([front[0], F]), np.concatenate([front[1], C]),
                  np.concatenate([front[2], V]), order=False)


def _densify(s, box: Box, vary: np.ndarray, front, count: int) -> Stage:
    """Interpolated designs between neighbouring front designs of each pair, evaluated
    exactly (`_exact_batches`: the program the screen and the start grid use)."""
    combo, y = _segments(box, vary, *front, count)
    values = box.to_values_host(y)
    _, _, f, feas = _exact_batches(s, combo, values)
    k = len(s.objectives)
    return Stage(combo=combo, values=values, f=f, feasible=feas,
                 path_values=np.empty((combo.size, 0, 3)), path_f=np.empty((combo.size, 0, k)),
                 path_feasible=np.empty((combo.size, 0), dtype=bool), steps=0)


def refine(s, settings: RefineSettings | None = None,
           grid: GridResult | None = None) -> RefineResult:
    """Refine the study's front: grid → stage 1 (every pair with a feasible grid point,
    `scalarizations` weights each) → stage 2 (the pairs on the merged front,
    `focus_scalarizations` weights each on average, more to a pair holding more of the
    front, started from what stage 1 found) → merged front.
    Each stage is a vmapped, jitted solve (CHUNK problems per call) whose final designs are
    re-evaluated exactly in the same program. `grid` may be passed when already computed (its
    evaluations are counted either way); by default `start_grid(s, settings)`: a sub-grid
    of the study grid (`start_k_s_count` k_s values, `start_gain_count` values per gain,
    widened for a pair with no feasible design) over the pairs that `screen_pairs` keeps.
    The merged front holds every feasible design evaluated: grid points, final designs,
    iterates and interpolated designs."""
    if settings is None:
        settings = RefineSettings()
    if not isinstance(settings, RefineSettings):
        raise ValueError(f"settings must be a RefineSettings, got {type(settings).__name__}")
    t0 = time.perf_counter()
    if grid is None:
        grid = start_grid(s, settings)
    t_grid = time.perf_counter()
    ds = s.space
    varying = tuple(j for j, n in enumerate(s.objectives) if n not in FIXED_BY_PAIR)
    vary = np.array(varying, dtype=np.int64)
    box = Box.of(ds)
    F = grid.f[grid.feasible]
    C, V = grid_values(ds, grid.index[grid.feasible])
    stages: list[Stage] = []
    seconds = {"grid_s": t_grid - t0}
    plan = [settings.scalarizations]
    if settings.focus_scalarizations:
        plan.append(settings.focus_scalarizations)
    # The global front of what is known so far (a union's front is the front of its parts'
    # fronts, so each stage filters only the previous front and its own feasible designs).
    front = front_of(F, C, V, order=False)
    seconds["grid_front_s"] = time.perf_counter() - t_grid
    for q, count in enumerate(plan):
        if F.shape[0] == 0 or not varying:
            break
        ta = time.perf_counter()
        # Stage 1: every pair, normalized by its own front among all its feasible grid points.
        # Stage 2: the pairs on the merged front, each normalized by (and started from) its
        # own points on that front only: the weights then aim at the segment of the pair's
        # front that is globally non-dominated, not at parts other pairs dominate.
        known = (F, C, V) if q == 0 else front
        if q == 0:
            pairs = np.unique(known[1])
            W = weights(count, len(varying))
        else:
            # Stage 2 spends its weights where the front is: a pair holding more of the
            # merged front (a longer stretch of it, or a surface with three varying
            # objectives) gets proportionally more.
            pairs, per = focus_counts(known[1], count)
            W = {int(c): weights(int(n), len(varying))
                 for c, n in zip(pairs, per, strict=True)}.__getitem__
        st = solve_stage(s, box, varying, settings,
                    problems(box, vary, W, pairs, known[1], known[0], known[2]))
        stages.append(st)
        tb = time.perf_counter()
        front = _with_stage(front, st)
        seconds[f"stage{q + 1}_s"] = tb - ta
        seconds[f"stage{q + 1}_front_s"] = time.perf_counter() - tb
    if settings.densify and stages:
        ta = time.perf_counter()
        st = _densify(s, box, vary, front, settings.densify)
        stages.append(st)
        tb = time.perf_counter()
        front = _with_stage(front, st)
        seconds["densify_s"] = tb - ta
        seconds["densify_front_s"] = time.perf_counter() - tb
    front_f, front_c, front_v = ordered(*front)
    seconds["total_s"] = time.perf_counter() - t0
    evaluations = grid.evaluations + sum(st.evaluations for st in stages)
    return RefineResult(stages=stages, front_f=front_f, front_combo=front_c,
                        front_values=front_v, box=box, evaluations=evaluations,
                        seconds=seconds, grid_candidates=int(grid.index.size),
                        screen_evaluations=grid.screen_evaluations)


def effort_curve(s, r: RefineResult, grid: GridResult,
                 points: int = 8) -> list[tuple[int, np.ndarray]]:
    """(evaluations, merged front) had each stage stopped early: after 1 … steps + 1
    evaluations per problem (`points` log-spaced counts per stage, the last included), the
    front of the grid, the earlier stages' designs and the designs this stage had evaluated
    by then (sea_opt.refine.Stage.archive). Starts with the grid; ends with r's front."""
    if not isinstance(points, int) or points < 1:
        raise ValueError(f"points must be a whole number >= 1, got {points!r}")
    F = grid.f[grid.feasible]
    C, V = grid_values(s.space, grid.index[grid.feasible])
    front = front_of(F, C, V, order=False)
    out = [(grid.evaluations, ordered(*front)[0])]
    spent = grid.evaluations
    for st in r.stages:
        total = st.steps + 1
        counts = sorted(set(np.unique(np.geomspace(1, total, points).astype(int))) | {total})
        for e in counts:
            Fa, Ca, Va = st.archive(e)
            out.append((int(spent + st.problems * e),
                        ordered(*front_of(np.concatenate([front[0], Fa]),
                                         np.concatenate([front[1], Ca]),
                                         np.concatenate([front[2], Va]), order=False))[0]))
        spent += st.evaluations
        front = _with_stage(front, st)
    return out
