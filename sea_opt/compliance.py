"""Energy-optimal compliance of a linear SEA over a periodic task, for ONE (motor,
transmission) pair (Bolívar, Rezazadeh & Gregg 2018/2019).

Model (sea_opt.task with `quadrant_efficiency=False` and no Coulomb friction): with
compliance c = 1/k_s the motor torque and speed are affine in c,

    τ_m = A + B c,  A = J N α_l + b N ω_l + τ_l/(N η_f),  B = J N τ̈_l + b N τ̇_l
    ω_m = W₀ + W₁ c, W₀ = N ω_l, W₁ = N τ̇_l

so the electrical energy per cycle (regeneration allowed), E = T·mean(R τ_m²/K_t² + τ_m ω_m),
is a quadratic e₀ + e₁ c + e₂ c² (mean over the task's profiles); e₂ = T·mean(R B²/K_t² + B W₁)
is ≥ 0 on a periodic task (the inertial cross term integrates to zero), so the unconstrained
optimum is c* = −e₁/(2e₂). The actuator limits are convex in c: |τ_m| ≤ min(τ_peak, K_t I_max)
and |V| = |R τ_m/K_t + K_t ω_m| ≤ V_bus at every sample (affine), |c τ_l| ≤ travel, the winding
temperature T_amb + R_th·(P_cu filtered by the thermal node) ≤ T_max at every sample (a
convex quadratic in c per sample), and the study's k_s range. Since c is a scalar, each limit is
an interval of c and their intersection is the feasible set: the constrained optimum is c*
clipped into it, exact (`optimal_one`). `cvxpy_problem` states the same problem for cvxpy.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ._types import Array
from .task import Drive, Profiles, periodic_first_order


def affine_terms(d: Drive, prof: Profiles) -> dict[str, Array]:
    """A, B, W₀, W₁ (shape (P, n)) of ONE pair: τ_m = A + B c, ω_m = W₀ + W₁ c (SI)."""
    n = d.ratio
    a = (d.inertia * n * prof.acceleration + d.viscous * n * prof.velocity
         + prof.torque / (n * d.efficiency_forward))
    b = d.inertia * n * prof.torque_accel + d.viscous * n * prof.torque_rate
    return {"A": a, "B": b, "W0": n * prof.velocity, "W1": n * prof.torque_rate}


def energy_coefficients(d: Drive, prof: Profiles) -> Array:
    """(e₀, e₁, e₂) [J, J N m/rad, J (N m/rad)²]: mean energy per cycle = e₀ + e₁ c + e₂ c²."""
    t = affine_terms(d, prof)
    r = d.resistance / d.torque_constant**2
    a, b, w0, w1 = t["A"], t["B"], t["W0"], t["W1"]
    per = prof.period[:, None]
    e0 = jnp.mean(per * jnp.mean(r * a * a + a * w0, axis=-1, keepdims=True))
    e1 = jnp.mean(per * jnp.mean(2 * r * a * b + a * w1 + b * w0, axis=-1, keepdims=True))
    e2 = jnp.mean(per * jnp.mean(r * b * b + b * w1, axis=-1, keepdims=True))
    return jnp.stack([e0, e1, e2])


def _affine_interval(a: Array, b: Array, limit: Array) -> tuple[Array, Array]:
    """The c interval where |a + b c| ≤ limit at every sample (empty: lo > hi)."""
    safe = jnp.where(b == 0, 1.0, b)
    r1, r2 = (-limit - a) / safe, (limit - a) / safe
    lo = jnp.where(b > 0, r1, jnp.where(b < 0, r2, -jnp.inf))
    hi = jnp.where(b > 0, r2, jnp.where(b < 0, r1, jnp.inf))
    ok = (b != 0) | (jnp.abs(a) <= limit)
    return (jnp.where(ok, lo, jnp.inf).max(), jnp.where(ok, hi, -jnp.inf).min())


def _quadratic_interval(q0: Array, q1: Array, q2: Array) -> tuple[Array, Array]:
    """The c interval where q0 + q1 c + q2 c² ≤ 0 at every sample, q2 ≥ 0."""
    disc = q1 * q1 - 4 * q2 * q0
    root = jnp.sqrt(jnp.maximum(disc, 0.0))
    quad = q2 > 0
    s2 = jnp.where(quad, 2 * q2, 1.0)
    # Stable roots: q = -(q1 + sign(q1) root)/2, roots q/q2 and q0/q
    q = -0.5 * (q1 + jnp.where(q1 >= 0, root, -root))
    qs = jnp.where(q == 0, 1.0, q)
    r_a = jnp.where(q == 0, -q1 / s2, q / jnp.where(quad, q2, 1.0))
    r_b = jnp.where(q == 0, -q1 / s2, q0 / qs)
    lo_q, hi_q = jnp.minimum(r_a, r_b), jnp.maximum(r_a, r_b)
    s1 = jnp.where(q1 == 0, 1.0, q1)
    lo_l = jnp.where(q1 < 0, -q0 / s1, -jnp.inf)
    hi_l = jnp.where(q1 > 0, -q0 / s1, jnp.inf)
    ok_l = (q1 != 0) | (q0 <= 0)
    lo = jnp.where(quad, jnp.where(disc >= 0, lo_q, jnp.inf), jnp.where(ok_l, lo_l, jnp.inf))
    hi = jnp.where(quad, jnp.where(disc >= 0, hi_q, -jnp.inf), jnp.where(ok_l, hi_l, -jnp.inf))
    return lo.max(), hi.min()


LIMIT_NAMES = ("k_s_range", "peak_torque", "voltage", "spring_deflection", "thermal")


def limit_terms(d: Drive, prof: Profiles) -> dict[str, Array]:
    """Coefficients of every limit of ONE pair, per profile and sample (SI):
    affine |a + b c| ≤ L for torque and voltage; thermal q0 + q1 c + q2 c² ≤ 0."""
    t = affine_terms(d, prof)
    a, b = t["A"], t["B"]
    kt, r = d.torque_constant, d.resistance
    filt = jax.vmap(periodic_first_order, in_axes=(0, 0, None))
    scale = d.thermal_resistance * r / kt**2
    h_aa = filt(a * a, prof.period, d.winding_time_constant)
    h_ab = filt(a * b, prof.period, d.winding_time_constant)
    h_bb = filt(b * b, prof.period, d.winding_time_constant)
    return {
        "torque_a": a, "torque_b": b,
        "torque_limit": jnp.minimum(d.peak_torque, kt * d.current_limit),
        "voltage_a": r * a / kt + kt * t["W0"], "voltage_b": r * b / kt + kt * t["W1"],
        "q0": scale * h_aa - (d.winding_max_C - d.ambient_C), "q1": 2 * scale * h_ab,
        # The sampled thermal kernel is positive for τ_w above about a fifth of the period
        # (catalog motors: tens of seconds against a 1 s stride); a negative q2 elsewhere is
        # clipped to 0, which only tightens the limit and keeps it convex.
        "q2": jnp.maximum(scale * h_bb, 0.0),
    }


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Optimum:
    """Energy-optimal compliance of one pair (or a batch, pair axis first), SI.

    c_free: unconstrained optimum −e₁/(2e₂) [rad/(N m)] (inf where e₂ ≤ 0);
    c_opt: constrained optimum [rad/(N m)]; feasible: some c meets every limit;
    energy_free, energy_opt: energy per cycle at them [J]; coefficients (e₀, e₁, e₂);
    lower, upper: the c interval of each limit (LIMIT_NAMES order).
    """

    c_free: Array
    c_opt: Array
    feasible: Array
    energy_free: Array
    energy_opt: Array
    coefficients: Array
    lower: Array
    upper: Array

    @property
    def k_free(self) -> Array:
        return 1.0 / self.c_free

    @property
    def k_opt(self) -> Array:
        return 1.0 / self.c_opt


def optimal_one(d: Drive, prof: Profiles, k_min: Array, k_max: Array) -> Optimum:
    """Energy-optimal compliance of ONE pair within k_s ∈ [k_min, k_max] [N m/rad] and the
    actuator limits (see module docstring); exact (every limit is an interval of c)."""
    e = energy_coefficients(d, prof)
    lt = limit_terms(d, prof)
    travel = jnp.where(jnp.isinf(d.max_deflection), jnp.inf,
                       d.max_deflection / jnp.max(jnp.abs(prof.torque)))
    bounds = [(1.0 / k_max, 1.0 / k_min),
              _affine_interval(lt["torque_a"], lt["torque_b"], lt["torque_limit"]),
              _affine_interval(lt["voltage_a"], lt["voltage_b"], d.bus_voltage),
              (-travel, travel),
              _quadratic_interval(lt["q0"], lt["q1"], lt["q2"])]
    lower = jnp.stack([jnp.asarray(b[0], dtype=e.dtype) for b in bounds])
    upper = jnp.stack([jnp.asarray(b[1], dtype=e.dtype) for b in bounds])
    lo, hi = jnp.max(lower), jnp.min(upper)
    feasible = lo <= hi
    convex = e[2] > 0
    c_free = jnp.where(convex, -e[1] / (2 * jnp.where(convex, e[2], 1.0)), jnp.inf)

    def energy(c):
        return e[0] + e[1] * c + e[2] * c * c

    ends = jnp.where(energy(lo) <= energy(hi), lo, hi)
    c_opt = jnp.where(convex, jnp.clip(c_free, lo, hi), ends)
    c_opt = jnp.where(feasible, c_opt, jnp.nan)
    return Optimum(c_free=c_free, c_opt=c_opt, feasible=feasible,
                   energy_free=jnp.where(convex, energy(c_free), -jnp.inf),
                   energy_opt=energy(c_opt), coefficients=e, lower=lower, upper=upper)


@jax.jit
def optimal(d: Drive, prof: Profiles, k_min: Array, k_max: Array) -> Optimum:
    """`optimal_one` over every pair (Drive fields with the pair axis first)."""
    return jax.vmap(optimal_one, in_axes=(0, None, None, None))(d, prof, k_min, k_max)


def cvxpy_problem(d: Drive, prof: Profiles, k_min: float, k_max: float):
    """The same problem for cvxpy, for ONE pair (host arrays): returns (problem, c variable
    scaled by k_ref = √(k_min k_max), so c = x / k_ref). Reference formulation for tests."""
    import cvxpy as cp

    e = np.asarray(energy_coefficients(d, prof), dtype=np.float64)
    lt = {k: np.asarray(v, dtype=np.float64).ravel() for k, v in limit_terms(d, prof).items()}
    k_ref = float(np.sqrt(k_min * k_max))
    x = cp.Variable()
    c = x / k_ref
    e_scale = max(abs(e[0]), 1e-12)
    cons = [c >= 1.0 / k_max, c <= 1.0 / k_min,
            cp.abs(lt["torque_a"] + lt["torque_b"] * c) <= float(lt["torque_limit"][0]),
            cp.abs(lt["voltage_a"] + lt["voltage_b"] * c) <= float(np.asarray(d.bus_voltage)),
            lt["q0"] + lt["q1"] * c + lt["q2"] * cp.square(c) <= 0]
    if np.isfinite(float(np.asarray(d.max_deflection))):
        cons.append(c * float(np.max(np.abs(np.asarray(prof.torque))))
                    <= float(np.asarray(d.max_deflection)))
    obj = cp.Minimize((e[1] * c + e[2] * cp.square(c)) / e_scale)
    return cp.Problem(obj, cons), x, k_ref
