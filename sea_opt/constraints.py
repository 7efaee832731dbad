"""Named design constraints g(x) ≤ 0 (feasible) for ONE candidate, and the paper's closed-form
k_s interval (section V-B) for one (motor, transmission, ω_c, ζ_c).

Every margin is dimensionless and scaled so that g = 0 is the limit and g = 0.1 means 10 %
over it. Each constraint is one small pure function of the candidate's plant, gains, metrics
and a `Limits` record; `CONSTRAINTS` lists them by name. A limit that a study does not set is
+inf (or −inf for a lower bound) and its margin is then −inf: never binding.

Units: SI, rad/s. For a rotary actuator read N as N m, m as rad, kg as kg m².
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from . import model
from ._types import Array, Scalar
from .hardware import Plant


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Limits:
    """What the task asks of the actuator (SI; inf / 0 where a study sets no limit).

    omega_o [rad/s]: operational bandwidth the large-force bandwidth must reach (eq 16)
    stiction_error_max [N]: allowed static force error F_s/(K_p+1) (eq 23)
    impedance_max [N/m]: allowed max |F_l/x_l| over [0, ω_band] (eq 6)
    peak_force [N]: task peak force, against F_sat
    task_speed [m/s]: task speed, against the no-load speed V_sat
    rms_force [N]: task RMS force, against the continuous force F_cont
    travel [m]: spring deflection allowed at the task peak force
    zeta_min, zeta_max [-]: closed-loop damping range
    force_at_speed [-]: 1 to require the peak force at the task speed, 0 not to
    """

    omega_o: Scalar
    stiction_error_max: Scalar
    impedance_max: Scalar
    peak_force: Scalar
    task_speed: Scalar
    rms_force: Scalar
    travel: Scalar
    zeta_min: Scalar
    zeta_max: Scalar
    force_at_speed: Scalar = 1.0
    """1: require the peak force at the task speed (eq 12's line); 0: check the two apart."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Candidate:
    """What a constraint may look at: lumped plant, gains, closed-form metrics, and the
    continuous force F_cont [N] the motor sustains through the transmission."""

    plant: Plant
    gains: model.Gains
    metrics: model.Metrics
    continuous_force: Array


def _ratio_over(value: Array, limit: Scalar) -> Array:
    """value/limit − 1, and −inf when the limit is +inf (unset)."""
    return jnp.where(jnp.isinf(limit), -jnp.inf, value / limit - 1.0)


def large_force_bandwidth(c: Candidate, lim: Limits) -> Array:
    """1 − LFB/ω_o: F_l,max ≥ F_req must hold up to ω_o (eq 16 with B_emf, eq 14)."""
    return jnp.where(lim.omega_o > 0, 1.0 - c.metrics.lfb / lim.omega_o, -jnp.inf)


def stiction(c: Candidate, lim: Limits) -> Array:
    """F_s/(K_p+1) / F_e,max − 1 (eq 23)."""
    return _ratio_over(c.metrics.stiction_error, lim.stiction_error_max)


def impedance(c: Candidate, lim: Limits) -> Array:
    """max over [0, ω_band] of |Z| / Z_max − 1 (eq 6)."""
    return _ratio_over(c.metrics.impedance_max, lim.impedance_max)


def peak_force(c: Candidate, lim: Limits) -> Array:
    """F_peak/F_sat − 1: the motor's force limit through the transmission covers the task."""
    return jnp.where(lim.peak_force > 0, lim.peak_force / c.plant.F_sat - 1.0, -jnp.inf)


def no_load_speed(c: Candidate, lim: Limits) -> Array:
    """v_task/V_sat − 1: the task speed is below the no-load speed (eq 12)."""
    return jnp.where(lim.task_speed > 0, lim.task_speed / c.plant.V_sat - 1.0, -jnp.inf)


def force_at_speed(c: Candidate, lim: Limits) -> Array:
    """F_peak / (F_sat (1 − v_task/V_sat)) − 1: the peak force is deliverable at the task
    speed under eq 12's torque-speed line (+inf at or past the no-load speed). Set by
    peak_force and task_speed together; −inf when either is unset."""
    avail = c.plant.F_sat * (1.0 - lim.task_speed / c.plant.V_sat)
    g = jnp.where(avail > 0, lim.peak_force / jnp.where(avail > 0, avail, 1.0) - 1.0, jnp.inf)
    return jnp.where((lim.peak_force > 0) & (lim.task_speed > 0) & (lim.force_at_speed > 0),
                     g, -jnp.inf)


def continuous_force(c: Candidate, lim: Limits) -> Array:
    """F_rms/F_cont − 1: thermal limit (continuous torque through the transmission)."""
    return jnp.where(lim.rms_force > 0, lim.rms_force / c.continuous_force - 1.0, -jnp.inf)


def spring_travel(c: Candidate, lim: Limits) -> Array:
    """(F_peak/k_s)/travel − 1: the spring does not bottom out at the task peak force."""
    deflection = lim.peak_force / c.plant.k_s
    return jnp.where((lim.peak_force > 0) & jnp.isfinite(lim.travel),
                     deflection / lim.travel - 1.0, -jnp.inf)


def proportional_gain(c: Candidate, lim: Limits) -> Array:
    """−K_p ≤ 0: Ω = √(K_p+1) ≥ 1, the controller does not lower the bandwidth (eq 8)."""
    del lim
    return -c.gains.K_p


def derivative_gain(c: Candidate, lim: Limits) -> Array:
    """−Γ = −K_d ω_n ≤ 0: eq 20 feasible for a PD controller (K_d ≥ 0)."""
    del lim
    return -c.gains.K_d * c.metrics.groups.omega_n


def damping(c: Candidate, lim: Limits) -> Array:
    """max(ζ_min − ζ_c, ζ_c − ζ_max): closed-loop damping inside the study's range."""
    z = c.metrics.groups.zeta_c
    return jnp.maximum(lim.zeta_min - z, z - lim.zeta_max)


CONSTRAINTS: dict[str, Callable[[Candidate, Limits], Array]] = {
    "large_force_bandwidth": large_force_bandwidth,
    "stiction": stiction,
    "impedance": impedance,
    "peak_force": peak_force,
    "no_load_speed": no_load_speed,
    "force_at_speed": force_at_speed,
    "continuous_force": continuous_force,
    "spring_travel": spring_travel,
    "proportional_gain": proportional_gain,
    "derivative_gain": derivative_gain,
    "damping": damping,
}
"""Every named constraint, in the order summaries list them."""


def margins(c: Candidate, lim: Limits) -> Array:
    """All margins of one candidate as a vector in CONSTRAINTS order."""
    return jnp.stack([f(c, lim) for f in CONSTRAINTS.values()])


# ---------------------------------------------------------------------------------------------
# The paper's design procedure: the k_s interval for one (motor, transmission, ω_c, ζ_c)

INTERVAL_BOUNDS = ("large_force_bandwidth", "spring_travel", "stiction", "impedance",
                   "proportional_gain")
"""k_s-dependent bounds: the first two are lower bounds, the last three upper bounds."""

FIXED_CHECKS = ("peak_force", "no_load_speed", "force_at_speed", "continuous_force",
                "derivative_gain", "damping")
"""Constraints that do not depend on k_s when gains come from (ω_c, ζ_c): all or nothing."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class KsInterval:
    """k_s bounds [N/m] from each constraint, and the k_s-independent margins.

    lower: (LFB, spring travel); upper: (stiction, impedance, K_p ≥ 0); fixed: FIXED_CHECKS
    margins (≤ 0 feasible). The open interval is [max(lower), min(upper)] when every fixed
    margin is ≤ 0; it is empty otherwise or when max(lower) > min(upper).
    """

    lower: Array
    upper: Array
    fixed: Array

    @property
    def k_min(self) -> Array:
        return jnp.max(self.lower)

    @property
    def k_max(self) -> Array:
        return jnp.min(self.upper)


def lfb_lower_bound(m_m: Scalar, b_m: Scalar, F_sat: Scalar, V_sat: Scalar,
                    force_required: Scalar, omega_o: Scalar) -> Array:
    """Smallest k_s [N/m] whose large-force bandwidth reaches ω_o [rad/s] (eq 16, B_emf).

    With a = ω_o² m_m, c = (b_m + F_sat/V_sat)²/m_m and r = (F_sat/F_req)², the requirement
    u² + (B_emf² − 2)u + 1 − r ≤ 0 at u = a/k_s becomes (1 − r)k² − 2a k + a² + a c ≤ 0.
    For r > 1 that holds exactly for k_s ≥ (√(r a² + (r − 1) a c) − a)/(r − 1): the condition
    is monotone in k_s, and this root is the closed-form lower bound. +inf when F_sat ≤ F_req
    (no spring helps); 0 when ω_o = 0.
    """
    a = omega_o**2 * m_m
    c = (b_m + F_sat / V_sat) ** 2 / m_m
    r = (F_sat / force_required) ** 2
    feasible = r > 1.0
    rm1 = jnp.where(feasible, r - 1.0, 1.0)
    # Cancellation-free form of (√D − a)/(r − 1): multiply by (√D + a)/(√D + a).
    root_d = jnp.sqrt(r * a * a + rm1 * a * c)
    k = (a * a + a * c) / (root_d + a)
    return jnp.where(feasible, k, jnp.inf)


def ks_interval(plant_at: Plant, omega_c: Scalar, zeta_c: Scalar, continuous_force_N: Scalar,
                req: model.Requirements, lim: Limits) -> KsInterval:
    """Closed-form k_s interval for one (motor, transmission) at gains set by (ω_c, ζ_c).

    `plant_at` supplies m_m, b_m, F_sat, V_sat (its k_s is ignored). Bounds:
    LFB (lower, see `lfb_lower_bound`); spring travel k ≥ F_peak/travel; stiction
    F_s k/(m ω_c²) ≤ F_e,max → k ≤ F_e,max m ω_c²/F_s; impedance: with eqs 19-20 the
    impedance is |Z(jω)| = k |s(m s + b)| / (m |s² + 2ζ_c ω_c s + ω_c²|), exactly linear in
    k, so k ≤ Z_max / z₁ with z₁ = max|Z|/k over the band; K_p ≥ 0 → k ≤ m ω_c².
    """
    m, b = plant_at.m_m, plant_at.b_m
    k_lfb = jnp.where(lim.omega_o > 0,
                      lfb_lower_bound(m, b, plant_at.F_sat, plant_at.V_sat,
                                      req.force_required, lim.omega_o), 0.0)
    k_travel = jnp.where((lim.peak_force > 0) & jnp.isfinite(lim.travel),
                         lim.peak_force / lim.travel, 0.0)
    wc2 = omega_c**2
    k_stiction = jnp.where((req.stiction_force > 0) & jnp.isfinite(lim.stiction_error_max),
                           lim.stiction_error_max * m * wc2 / req.stiction_force, jnp.inf)
    # Impedance per unit stiffness, evaluated at k_ref = m ω_c² (K_p = 0); exact by linearity.
    k_ref = m * wc2
    ref = Plant(m_m=m, b_m=b, k_s=k_ref, F_sat=plant_at.F_sat, V_sat=plant_at.V_sat)
    gains = model.gains_for(ref, omega_c, zeta_c)
    g = model.groups(ref, gains)
    z1 = model.impedance_maximum(k_ref, g.omega_n, g.Omega, g.B, g.Gamma,
                                 req.impedance_band) / k_ref
    k_impedance = jnp.where(jnp.isfinite(lim.impedance_max), lim.impedance_max / z1, jnp.inf)
    k_kp = k_ref
    # k_s-independent checks (gains from targets): reuse the named margins at k_ref.
    metrics = model.metrics(ref, gains, req)
    cand = Candidate(plant=ref, gains=gains, metrics=metrics,
                     continuous_force=jnp.asarray(continuous_force_N, dtype=jnp.result_type(m)))
    fixed = jnp.stack([CONSTRAINTS[n](cand, lim) for n in FIXED_CHECKS])
    return KsInterval(lower=jnp.stack([k_lfb, k_travel]),
                      upper=jnp.stack([k_stiction, k_impedance, k_kp]), fixed=fixed)
