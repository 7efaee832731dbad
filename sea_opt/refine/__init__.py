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

from .fronts import non_dominated_3d, non_dominated_rows
from .scalarization import (
    AUGMENT,
    FIXED_BY_PAIR,
    FOCUS_FLOOR,
    UTOPIA,
    Box,
    focus_counts,
    weights,
)
from .settings import RefineSettings, settings_from_config
from .solver import CHUNK, FINITE_FLOOR, MARGIN_SCALE, SAFETY, Stage, design_one, evaluate_designs
from .stages import (
    EXACT_BATCH,
    PAIR_ONLY_CONSTRAINTS,
    GridResult,
    RefineResult,
    effort_curve,
    evaluate_grid,
    grid_values,
    refine,
    screen_pairs,
    start_grid,
    start_index,
)

__all__ = [
    "AUGMENT", "CHUNK", "EXACT_BATCH", "FINITE_FLOOR", "FIXED_BY_PAIR", "FOCUS_FLOOR",
    "MARGIN_SCALE", "PAIR_ONLY_CONSTRAINTS", "SAFETY", "UTOPIA", "Box", "GridResult",
    "RefineResult", "RefineSettings", "Stage", "design_one", "effort_curve", "evaluate_designs",
    "evaluate_grid", "focus_counts", "grid_values", "non_dominated_3d", "non_dominated_rows",
    "refine", "screen_pairs", "settings_from_config", "start_grid", "start_index", "weights",
]
