"""Gradient refinement of the Pareto front with optax: continuous design variables per
discrete (motor, transmission), many scalarizations at once.

A grid front is only as fine as the grid. For each (motor, transmission) pair with at least
one feasible grid point, the continuous variables are refined by gradient descent through
the exact closed-form metrics (sea_opt.model), with the study's one-design kernel
(`sea_opt.kernel.evaluate_design`, reused unchanged: metrics, constraint margins and
objectives are not re-derived here).

Variables, in a normalized box y ∈ [0, 1]³ (projected after every step):
  y₀ → log k_s over the study's [k_s_min, k_s_max]
  y₁ → log ω_c over the gain grid's range (or K_p, linearly, when gains are a K_p/K_d grid
       whose lower end is not positive; log K_p otherwise)
  y₂ → ζ_c over the grid's range, linearly (or K_d)
so that a step of 0.01 is 1 % of every range: well scaled whatever the units.

Scalarization: objectives that depend on the continuous variables (all but actuator_mass and
continuous_force, which are fixed by the pair) are normalized per pair by that pair's grid
front (ideal, nadir), and each problem minimizes a smooth augmented weighted Chebyshev
function τ·logsumexp(w_j (z_j − z*_j)/τ) + ρ Σ w_j z_j (utopia z* = −0.2, ρ = 0.01) with
weights spread over the simplex, vertices included (angles for two objectives, a simplex
lattice for more). Rays from z* in the directions 1/w
cross the pair's front at spread-out points, including its non-convex parts (a weighted sum
would not). Pairs then merge into the global front: two designs of one pair tie in the
pair-only objectives, so a global front point is a pair front point.

Constraints g ≤ 0 (the sweep's dimensionless margins, g = 0.1 is 10 % over a limit): PHR
augmented Lagrangian, L = s(y) + Σ [max(0, λ + μ(g + δ))² − λ²]/(2μ), inner adam steps under
`jax.lax.scan`, then λ ← max(0, λ + μ(g + δ)) and μ ← growth·μ per round. Margins are O(1) and
the normalized objective is O(1), so μ₀ = 10 makes a 10 % violation cost about as much as the
whole objective range; growing μ drives the violation to the δ = 1e-4 safety margin while the
multipliers carry the active constraints (no ill-conditioning from an ever-larger pure
penalty). Every (pair, weight) problem is one row of a `jax.vmap`, solved in fixed batches of
CHUNK problems: one compiled program per study and solver settings, whatever the problem
counts (no recompilation between stages or effort levels).

The final designs are evaluated again, exactly, with the same kernel inside the same compiled
program; only feasible ones (status ok, every margin ≤ 0, finite objectives) are kept and
merged with the grid front. Then (`densify`) designs are interpolated in the unit box between
neighbouring front designs of one pair and evaluated exactly once each: a pair's front is a
smooth curve (surface) in the box, and a point between two nearby optima costs one
evaluation instead of a solve.

Units: SI and rad/s inside (k_s in N/m or N m/rad, ω_c in rad/s).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import optax

from . import kernel, pareto, space

FIXED_BY_PAIR = ("actuator_mass", "continuous_force")
"""Objectives that depend only on the (motor, transmission) pair, not on k_s or the gains."""

UTOPIA = -0.2
"""Chebyshev reference in per-pair normalized coordinates, beyond the pair's grid ideal (the
refined front extends past the grid's extremes by up to a grid step)."""

AUGMENT = 0.01
"""ρ of the augmented Chebyshev term ρ Σ w_j z_j: keeps single-objective weights well posed
and excludes weakly dominated solutions."""

SAFETY = 1e-4
"""The solver aims at g ≤ −δ so that the exact re-evaluation finds g ≤ 0."""

FINITE_FLOOR = -1e3
"""Unset limits give g = −inf (never binding); they enter the Lagrangian as this finite value."""


@dataclass(frozen=True)
class RefineSettings:
    """How the refinement runs.

    scalarizations: weight vectors per (motor, transmission) pair in stage 1 [-]
    focus_scalarizations: weight vectors per pair in stage 2, on average, for the pairs that
        reach the front after stage 1 [-] (shared in proportion to each pair's part of the
        front, `focus_counts`); 0 skips stage 2
    rounds: augmented-Lagrangian rounds [-]; between two rounds the multipliers and the
        penalty are updated (rounds − 1 updates; 1 is a pure penalty)
    steps: adam steps per round [-]
    learning_rate: adam step size in the normalized box [-] (cosine-decayed to 1 % of it)
    penalty: initial μ [-]; penalty_growth: μ factor per round [-]
    temperature: τ of the smooth Chebyshev maximum [-]
    densify: designs interpolated (in the unit box) between neighbouring designs of one pair
        on the final front, per neighbour pair [-], each evaluated exactly once; 0 skips it
    start_k_s_count: k_s values of the grid refinement starts from, a subset of the study's
        k_s grid [-]; 0 takes all of them. A coarse start spends fewer
        evaluations before the first step (the solves then move k_s off the grid); a pair
        with no feasible design in it is started from more values (`start_grid`).
    start_gain_count: values of each gain the start grid takes from the study's [-]; 0
        takes them all. As with k_s, the solves move the gains between grid values.
    """

    scalarizations: int = 16
    focus_scalarizations: int = 192
    rounds: int = 2
    steps: int = 5
    learning_rate: float = 0.03
    penalty: float = 10.0
    penalty_growth: float = 4.0
    temperature: float = 0.01
    densify: int = 0
    start_k_s_count: int = 8
    start_gain_count: int = 3

    def __post_init__(self) -> None:
        for name in ("scalarizations", "rounds", "steps"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"RefineSettings.{name} must be a whole number >= 1, got {v!r}")
        for name in ("learning_rate", "penalty", "temperature"):
            v = getattr(self, name)
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"RefineSettings.{name} must be a positive finite number, "
                                 f"got {v!r}")
        for name in ("focus_scalarizations", "densify"):
            f = getattr(self, name)
            if not isinstance(f, int) or isinstance(f, bool) or f < 0:
                raise ValueError(f"RefineSettings.{name} must be a whole number >= 0, "
                                 f"got {f!r}")
        for name in ("start_k_s_count", "start_gain_count"):
            c = getattr(self, name)
            if not isinstance(c, int) or isinstance(c, bool) or (c != 0 and c < 2):
                raise ValueError(f"RefineSettings.{name} must be 0 (all of the study's values) "
                                 f"or a whole number >= 2, got {c!r}")
        g = self.penalty_growth
        if not isinstance(g, int | float) or not math.isfinite(g) or g < 1:
            raise ValueError(f"RefineSettings.penalty_growth must be a finite number >= 1, "
                             f"got {g!r}")

    @property
    def total_steps(self) -> int:
        return self.rounds * self.steps


# ---------------------------------------------------------------------------------------------
# The box of continuous variables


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


# ---------------------------------------------------------------------------------------------
# ONE continuous design: the study's kernel (sea_opt.kernel.evaluate_design)


def design_one(problem: kernel.DesignProblem, ic, values):
    """(margins, status, f) of ONE design: pair `ic` (traced int) at continuous
    values = (k_s, g1, g2) (SI; g1, g2 = ω_c [rad/s], ζ_c or K_p, K_d [s]); f in minimization
    form (maximized objectives negated)."""
    e = kernel.evaluate_values(problem, ic, values)
    return e.margins, e.status, e.objectives


def evaluate_designs(s, combo: np.ndarray, values: np.ndarray):
    """Exact (margins, status, f, feasible) of designs given by pair index and
    (k_s, g1, g2) values (n × 3, SI). Host arrays out."""
    e = kernel.evaluate_designs(s.problem, combo, values)
    return e.margins, e.status, e.objectives, e.feasible


# ---------------------------------------------------------------------------------------------
# Weights and the batched solve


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


CHUNK = 256
"""Problems per solver call: every stage is cut into batches of this size (the last one padded
with copies of its first row, dropped after), so that one compiled program serves every stage
and every problem count of a study: no recompilation when the counts change."""


MARGIN_SCALE = {"sampled_loop_stability": 10.0}
"""Factors on margins inside the solver's Lagrangian only (the reported margins and the
feasibility test are unscaled). The sampled-loop margin ρ − 1 spans 0.21 between its 5th and
95th percentiles over biped-knee's grid with a 1 kHz [controller], the other margins 0.6 to
55: unscaled, a penalty that holds the others barely resists the objectives' pull across
the stability boundary. On that study at the defaults, 10 raised the final designs feasible
from 33 % / 1 % (stages 1 / 2) to 72 % / 78 % and the refined front's hypervolume from
0.771 to 0.796 (grid front 0.749; 100 and 1000 gave 0.788 and 0.789)."""


def _margin_scale(constraint_names: tuple[str, ...]) -> tuple[float, ...] | None:
    """MARGIN_SCALE over a study's constraints; None when every factor is 1."""
    scale = tuple(MARGIN_SCALE.get(n, 1.0) for n in constraint_names)
    return None if all(x == 1.0 for x in scale) else scale


def _solve_key(settings: RefineSettings) -> tuple:
    """The settings the compiled solver depends on (not the scalarization counts)."""
    return (settings.rounds, settings.steps, float(settings.learning_rate),
            float(settings.penalty), float(settings.penalty_growth),
            float(settings.temperature))


@functools.lru_cache(maxsize=8)
def _solver(box: Box, varying: tuple[int, ...], key: tuple,
            margin_scale: tuple[float, ...] | None = None):
    """jit(vmap(solve one scalarized problem, then evaluate its final design exactly)) for a
    given study shape and solver settings `key` (see `_solve_key`). The exact re-evaluation
    is fused into the same program (no second dispatch, no host round trip of the designs).

    Every gradient step evaluates the design it stands on with the sweep's kernel (the
    forward pass of the value-and-gradient), so each iterate's objectives and feasibility
    come out too, at no extra evaluation: the iterates are designs evaluated like any
    other, and their feasible ones join the front (an archive of everything evaluated)."""
    rounds, steps, learning_rate, penalty, growth, tau = key
    vary = np.array(varying)
    schedule = optax.cosine_decay_schedule(learning_rate, rounds * steps, alpha=0.01)
    opt = optax.adam(schedule)

    def feasible_of(g, status, f):
        return (status == 0) & jnp.all(g <= 0) & jnp.all(jnp.isfinite(f))

    def one_problem(ic, y0, w, ideal, span, problem):
        def parts(y):
            values = box.to_values(y)
            g, status, f = design_one(problem, ic, values)
            z = (f[vary] - ideal) / span
            s = tau * jax.nn.logsumexp(w * (z - UTOPIA) / tau) + AUGMENT * jnp.sum(w * z)
            record = (values, f, feasible_of(g, status, f))
            g = jnp.where(jnp.isfinite(g), g, FINITE_FLOOR) + SAFETY
            if margin_scale is not None:
                g = g * jnp.asarray(margin_scale)  # still aims at every g ≤ −δ
            return s, g, record

        def objective_and_margins(y):
            s, g, record = parts(y)
            return (s, g), record

        def step(carry, i):
            # L = s + Σ [max(0, λ + μ g)² − λ²] / (2μ); each step evaluates the design once:
            # value, margins and (by one vector-Jacobian product) the gradient of L.
            y, state, lam, mu = carry
            (s, g), pullback, record = jax.vjp(objective_and_margins, y, has_aux=True)
            # A round ends where the next begins: λ ← max(0, λ + μ g) and μ ← growth μ from
            # the margins of the design the round ended on, which this step stands on.
            new_round = (i > 0) & (i % steps == 0)
            lam = jnp.where(new_round, jnp.maximum(0.0, lam + mu * g), lam)
            mu = jnp.where(new_round, mu * growth, mu)
            (grad,) = pullback((jnp.ones_like(s), jnp.maximum(0.0, lam + mu * g)))
            upd, state = opt.update(grad, state, y)
            y = jnp.clip(optax.apply_updates(y, upd), 0.0, 1.0)
            return (y, state, lam, mu), record

        n_g = jax.eval_shape(parts, y0)[1].shape[0]
        lam0 = jnp.zeros((n_g,), dtype=y0.dtype)
        mu0 = jnp.asarray(penalty, dtype=y0.dtype)
        (y, _, _, _), path = jax.lax.scan(step, (y0, opt.init(y0), lam0, mu0),
                                          jnp.arange(rounds * steps))
        values = box.to_values(y)
        g, status, f = design_one(problem, ic, values)
        t = rounds * steps
        path_values, path_f, path_ok = path
        return (values, f, feasible_of(g, status, f), jnp.reshape(path_values, (t, 3)),
                jnp.reshape(path_f, (t, -1)), jnp.reshape(path_ok, (t,)))

    return jax.jit(jax.vmap(one_problem, in_axes=(0, 0, 0, 0, 0, None)))


# ---------------------------------------------------------------------------------------------
# The grid, then refinement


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
class Stage:
    """One batched solve: problems (pair, weight), their iterates and exact final designs.

    combo: pair per problem; values (problems × 3, SI) and f (minimization form), feasible:
    the final designs after exact re-evaluation. path_values (problems × steps × 3, SI),
    path_f, path_feasible: the design each gradient step stood on (step 0 is the start,
    a point already known) and its exact objectives and feasibility, from the forward pass
    of that step's value-and-gradient. Empty (problems × 0 …) for interpolated designs.
    """

    combo: np.ndarray
    values: np.ndarray
    f: np.ndarray
    feasible: np.ndarray
    path_values: np.ndarray
    path_f: np.ndarray
    path_feasible: np.ndarray
    steps: int = 0
    """Gradient steps per problem (0: interpolated designs, evaluated once each)."""

    @property
    def problems(self) -> int:
        return int(self.combo.size)

    @property
    def evaluations(self) -> int:
        return self.problems * (self.steps + 1)

    def archive(self, evaluated: int | None = None):
        """(objectives, pair, values) of the feasible designs among the first `evaluated`
        evaluations of every problem (all steps + 1, by default): iterates 1 … evaluated−1
        (iterate 0 is the start, a known point) and, once all are spent, the final designs."""
        total = self.path_values.shape[1]
        evaluated = total + 1 if evaluated is None else evaluated
        last = min(evaluated, total)
        ok = self.path_feasible[:, 1:last]
        combo = np.repeat(self.combo[:, None], ok.shape[1], axis=1)[ok]
        F, C, V = [self.path_f[:, 1:last][ok]], [combo], [self.path_values[:, 1:last][ok]]
        if evaluated > total:
            F.append(self.f[self.feasible])
            C.append(self.combo[self.feasible])
            V.append(self.values[self.feasible])
        return np.concatenate(F), np.concatenate(C).astype(np.int64), np.concatenate(V)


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


def _problems(box: Box, vary: np.ndarray, W, pairs: np.ndarray, combo: np.ndarray,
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


def _stage(s, box: Box, varying: tuple[int, ...], settings: RefineSettings,
           rows) -> Stage:
    """Solve the problems `rows` in CHUNK-sized batches (one compiled program)."""
    solve = _solver(box, varying, _solve_key(settings), _margin_scale(s.constraint_names))
    problem = s.problem
    n = rows[0].shape[0]
    outs = []
    for start in range(0, n, CHUNK):
        m = min(CHUNK, n - start)
        sl = np.arange(start, start + CHUNK)
        sl[m:] = start  # padding rows: copies of the first, dropped below
        outs.append((m, solve(*(jnp.asarray(r[sl]) for r in rows), problem)))
    # One transfer per batch after every batch has been dispatched.
    got = [(m, jax.device_get(o)) for m, o in outs]
    values, f, feasible, path_values, path_f, path_feasible = (
        np.concatenate([np.asarray(o[j])[:m] for m, o in got]) for j in range(6))
    return Stage(combo=rows[0], values=values, f=f, feasible=feasible, path_values=path_values,
                 path_f=path_f, path_feasible=path_feasible, steps=settings.total_steps)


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
    return _front(np.concatenate([front[0], F]), np.concatenate([front[1], C]),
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
    front = _front(F, C, V, order=False)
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
        st = _stage(s, box, varying, settings,
                    _problems(box, vary, W, pairs, known[1], known[0], known[2]))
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
    front_f, front_c, front_v = _ordered(*front)
    seconds["total_s"] = time.perf_counter() - t0
    evaluations = grid.evaluations + sum(st.evaluations for st in stages)
    return RefineResult(stages=stages, front_f=front_f, front_combo=front_c,
                        front_values=front_v, box=box, evaluations=evaluations,
                        seconds=seconds, grid_candidates=int(grid.index.size),
                        screen_evaluations=grid.screen_evaluations)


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


def _front(F, C, V, order: bool = True):
    """Non-dominated rows, sorted lexicographically (deterministic order) unless order=False."""
    if F.shape[0] == 0:
        return F, C.astype(np.int64), V
    keep = non_dominated_rows(F)
    F, C, V = F[keep], C[keep], V[keep]
    return _ordered(F, C, V) if order else (F, C, V)


def _ordered(F, C, V):
    """Rows sorted lexicographically by the objectives (deterministic order)."""
    order = np.lexsort(tuple(F[:, j] for j in range(F.shape[1] - 1, -1, -1)))
    return F[order], C[order].astype(np.int64), V[order]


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
    front = _front(F, C, V, order=False)
    out = [(grid.evaluations, _ordered(*front)[0])]
    spent = grid.evaluations
    for st in r.stages:
        total = st.steps + 1
        counts = sorted(set(np.unique(np.geomspace(1, total, points).astype(int))) | {total})
        for e in counts:
            Fa, Ca, Va = st.archive(e)
            out.append((int(spent + st.problems * e),
                        _ordered(*_front(np.concatenate([front[0], Fa]),
                                         np.concatenate([front[1], Ca]),
                                         np.concatenate([front[2], Va]), order=False))[0]))
        spent += st.evaluations
        front = _with_stage(front, st)
    return out


# ---------------------------------------------------------------------------------------------
# In a design study (`sea-opt run` with [refine] enabled = true)


def settings_from_config(section: dict) -> RefineSettings:
    """RefineSettings from a resolved [refine] section (sea_opt.sweep_config.REFINE_KEYS)."""
    return RefineSettings(**{k: v for k, v in section.items() if k != "enabled"})
