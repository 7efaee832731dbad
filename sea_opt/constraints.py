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
    average_speed: Scalar = 0.0
    """task mean speed [m/s] (0: unset), against the transmission's average input speed
    limit and in its rating life"""
    life_h: Scalar = 0.0
    """required L10 rating life [h] of the ballscrew (0: unset)"""
    life_mean_force: Scalar = 0.0
    """mean axial load F_m [N] of the life formula (the cube-mean of the task's load)"""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Ratings:
    """A transmission's ratings seen at its output (SI: N or N m, m/s or rad/s; +inf where the
    datasheet prints none, so the constraint never binds).

    repeated_peak: load every task cycle may reach (gear repeated-peak torque, maxon
    intermittent torque, ballscrew static load rating C_0a); momentary_peak: load the motor
    may put through it at most (gear momentary peak; else the repeated peak); average_load:
    limit on the task's RMS load (gear average-torque limit, else its rated torque);
    max_speed, average_speed: input-speed limits divided by the reduction N (ballscrew: the
    lower of the permissible critical speed and the DN limit); buckling: Euler load of the
    screw shaft [N]; dynamic_load: ballscrew C_a [N]; reduction: N [rad/m or -] (for the
    life's revolutions).
    """

    repeated_peak: Array
    momentary_peak: Array
    average_load: Array
    max_speed: Array
    average_speed: Array
    buckling: Array
    dynamic_load: Array
    reduction: Array


RATING_FIELDS = ("repeated_peak", "momentary_peak", "average_load", "max_speed",
                 "average_speed", "buckling", "dynamic_load")
"""Rating fields carried per (motor, transmission) pair (sea_opt.space), + inf when unrated."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Candidate:
    """What a constraint may look at: lumped plant, gains, closed-form metrics, and the
    continuous force F_cont [N] the motor sustains through the transmission; the
    transmission's `ratings` (None: none known) and the spring's own stiffness `spring_k_s`
    [N/m] where the plant's k_s is the series stiffness of spring and transmission (None:
    the plant's)."""

    plant: Plant
    gains: model.Gains
    metrics: model.Metrics
    continuous_force: Array
    ratings: Ratings | None = None
    spring_k_s: Array | None = None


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
    """(F_peak/k_s)/travel − 1: the spring does not bottom out at the task peak force
    (k_s the spring's own stiffness, not the series stiffness with the transmission)."""
    k_spring = c.plant.k_s if c.spring_k_s is None else c.spring_k_s
    deflection = lim.peak_force / k_spring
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


def _unrated(c: Candidate) -> bool:
    return c.ratings is None  # static: whether the study carries ratings at all


def _over_rating(load: Array, rating: Array, given: Array) -> Array:
    """load/rating − 1 where the load is given and the rating printed (finite), else −inf."""
    ok = given & jnp.isfinite(rating)
    return jnp.where(ok, load / jnp.where(ok, rating, 1.0) - 1.0, -jnp.inf)


def transmission_repeated_peak(c: Candidate, lim: Limits) -> Array:
    """F_peak/F_repeated − 1: the task peak load within the repeated-peak rating."""
    if _unrated(c):
        return jnp.asarray(-jnp.inf)
    return _over_rating(lim.peak_force, c.ratings.repeated_peak, lim.peak_force > 0)


def transmission_momentary_peak(c: Candidate, lim: Limits) -> Array:
    """F_sat/F_momentary − 1: the largest force the motor can push through (eq 12's F_sat, e.g.
    against an obstacle) within the momentary-peak rating."""
    del lim
    if _unrated(c):
        return jnp.asarray(-jnp.inf)
    return _over_rating(c.plant.F_sat, c.ratings.momentary_peak, jnp.asarray(True))


def transmission_average_load(c: Candidate, lim: Limits) -> Array:
    """F_rms/F_average − 1: the task RMS load within the average-load (or rated) rating."""
    if _unrated(c):
        return jnp.asarray(-jnp.inf)
    return _over_rating(lim.rms_force, c.ratings.average_load, lim.rms_force > 0)


def transmission_input_speed(c: Candidate, lim: Limits) -> Array:
    """v_task/v_max − 1: the task speed within the transmission's input-speed limit (÷ N)."""
    if _unrated(c):
        return jnp.asarray(-jnp.inf)
    return _over_rating(lim.task_speed, c.ratings.max_speed, lim.task_speed > 0)


def transmission_average_speed(c: Candidate, lim: Limits) -> Array:
    """v_mean/v_average − 1: the task mean speed within the average input-speed limit (÷ N)."""
    if _unrated(c):
        return jnp.asarray(-jnp.inf)
    return _over_rating(lim.average_speed, c.ratings.average_speed, lim.average_speed > 0)


def screw_buckling(c: Candidate, lim: Limits) -> Array:
    """F_peak/P_Euler − 1: the screw shaft does not buckle under the task peak force."""
    if _unrated(c):
        return jnp.asarray(-jnp.inf)
    return _over_rating(lim.peak_force, c.ratings.buckling, lim.peak_force > 0)


def rating_life(c: Candidate, lim: Limits) -> Array:
    """L_req/L10 − 1 with L10 [h] = (C_a/F_m)³ 1e6 / (revolutions per hour at the mean speed,
    v_mean N/2π × 3600): the ballscrew outlives the required hours (ISO 3408-5 rating life)."""
    if _unrated(c):
        return jnp.asarray(-jnp.inf)
    r = c.ratings
    set_ = ((lim.life_h > 0) & (lim.life_mean_force > 0) & (lim.average_speed > 0)
            & jnp.isfinite(r.dynamic_load))
    fm = jnp.where(set_, lim.life_mean_force, 1.0)
    rev_per_h = jnp.where(set_, lim.average_speed, 1.0) * r.reduction / (2 * jnp.pi) * 3600.0
    life_h = (jnp.where(set_, r.dynamic_load, 1.0) / fm) ** 3 * 1e6 / rev_per_h
    return jnp.where(set_, lim.life_h / life_h - 1.0, -jnp.inf)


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
    "transmission_repeated_peak": transmission_repeated_peak,
    "transmission_momentary_peak": transmission_momentary_peak,
    "transmission_average_load": transmission_average_load,
    "transmission_input_speed": transmission_input_speed,
    "transmission_average_speed": transmission_average_speed,
    "screw_buckling": screw_buckling,
    "rating_life": rating_life,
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
                "derivative_gain", "damping", "transmission_repeated_peak",
                "transmission_momentary_peak", "transmission_average_load",
                "transmission_input_speed", "transmission_average_speed", "screw_buckling",
                "rating_life")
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
                req: model.Requirements, lim: Limits,
                ratings: Ratings | None = None) -> KsInterval:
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
                     continuous_force=jnp.asarray(continuous_force_N, dtype=jnp.result_type(m)),
                     ratings=ratings)
    fixed = jnp.stack([CONSTRAINTS[n](cand, lim) for n in FIXED_CHECKS])
    return KsInterval(lower=jnp.stack([k_lfb, k_travel]),
                      upper=jnp.stack([k_stiction, k_impedance, k_kp]), fixed=fixed)
