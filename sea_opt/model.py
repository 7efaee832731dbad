"""The paper's linear SEA model: groups, transfer functions, gain rules and closed-form metrics.

Every function here is written for ONE candidate (scalar arguments, 0-d arrays) in pure JAX,
so it can be `jax.vmap`ped over a batch and differentiated. Equation numbers are those of
Robinson, Pratt, Paluska & Pratt (1999). Units: SI, angular frequencies in rad/s.

Closed-loop and impedance use the friction-only group B (eq 8): the controller of eq 2 acts on
a motor whose force is commanded directly (the paper's "perfect force input"). The large-force
bandwidth uses B_emf (eq 14), which adds the back-EMF's equivalent damping F_sat/V_sat.

Every metric is exact: |G|² and |Z|² are ratios of quadratics in u = W² = (ω/ω_n)², so
crossings and extrema are roots of quadratics, solved here in the cancellation-free form.
The dtype follows the inputs: float64 inputs (with `jax_enable_x64`) give float64 results,
float32 inputs give float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ._types import TWO_PI, Array, Scalar
from .hardware import Plant
from .status import (  # noqa: F401  (re-exported: the status bits live in sea_opt.status)
    INPUT_FIELDS,
    STATUS_NON_FINITE,
    STATUS_UNSTABLE,
    describe_status,
)

# ---------------------------------------------------------------------------------------------
# Records


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Gains:
    """PD gains of eq 2: K_p [-] on the force error, K_d [s] on its derivative."""

    K_p: Scalar
    K_d: Scalar


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Groups:
    """Natural frequencies and dimensionless groups (eqs 7, 8, 14, 17).

    omega_n, omega_c [rad/s]; Omega, B, B_emf, Gamma, zeta_c, zeta_n [-].
    """

    omega_n: Array
    omega_c: Array
    Omega: Array
    B: Array
    B_emf: Array
    Gamma: Array
    zeta_c: Array
    zeta_n: Array


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Requirements:
    """What the metrics are measured against.

    force_required: F_req for the large-force bandwidth [N]
    stiction_force: stiction (breakaway) force F_s at the motor [N]
    impedance_band: upper end of the band [0, ω_band] for the impedance maximum [rad/s]
    """

    force_required: Scalar
    stiction_force: Scalar
    impedance_band: Scalar


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Metrics:
    """Closed-form metrics of one candidate.

    lfb [rad/s]: large-force bandwidth (eq 16 with B_emf); 0 when F_req ≥ F_sat cannot be met
    cl_bandwidth [rad/s]: lowest ω where |G_cl| = 1/√2
    cl_peak [-]: max over ω of |G_cl(jω)| (1 when there is no resonant peak)
    impedance_max [N/m]: max over 0 ≤ ω ≤ ω_band of |F_l/x_l| (eq 6)
    stiction_error [N]: F_s/(K_p+1) (eq 23)
    """

    groups: Groups
    lfb: Array
    cl_bandwidth: Array
    cl_peak: Array
    impedance_max: Array
    stiction_error: Array


# ---------------------------------------------------------------------------------------------
# Groups and gain rules


def _sqrt(x):
    """√x, on the host for host values: numpy's for numpy arrays and plain numbers (a host
    caller's design curves then compile nothing), JAX's for JAX arrays and tracers. Both are
    the correctly rounded square root, so the bits are the same either way."""
    if isinstance(x, np.ndarray | np.generic | float | int):
        with np.errstate(invalid="ignore"):
            return np.sqrt(x)
    return jnp.sqrt(x)


def natural_frequency(m_m: Scalar, k_s: Scalar) -> Array:
    """ω_n = √(k_s/m_m) [rad/s] (eq 7)."""
    return _sqrt(k_s / m_m)


def groups(plant: Plant, gains: Gains) -> Groups:
    """All groups of eqs 7, 8, 14, 17 and ζ_c = (Γ + B)/(2Ω) for one candidate."""
    omega_n = natural_frequency(plant.m_m, plant.k_s)
    omega_ratio = _sqrt(gains.K_p + 1.0)
    b = plant.b_m * omega_n / plant.k_s
    b_emf = (plant.b_m + plant.F_sat / plant.V_sat) * omega_n / plant.k_s
    gamma = gains.K_d * omega_n
    return Groups(
        omega_n=omega_n,
        omega_c=omega_n * omega_ratio,
        Omega=omega_ratio,
        B=b,
        B_emf=b_emf,
        Gamma=gamma,
        zeta_c=(gamma + b) / (2.0 * omega_ratio),
        zeta_n=b / 2.0,
    )


def gains_for(plant: Plant, omega_c: Scalar, zeta_c: Scalar) -> Gains:
    """PD gains that place the closed loop at ω_c [rad/s] with damping ζ_c (eqs 19-20).

    K_p = ω_c²/ω_n² − 1 and K_d = (2 ζ_c ω_c m_m − b_m)/k_s. K_d < 0 means the plant's own
    friction already exceeds the requested damping (eq 20 infeasible for a PD controller).
    """
    omega_n_sq = plant.k_s / plant.m_m
    k_p = omega_c**2 / omega_n_sq - 1.0
    k_d = (2.0 * zeta_c * omega_c * plant.m_m - plant.b_m) / plant.k_s
    return Gains(K_p=k_p, K_d=k_d)


def targets_for(plant: Plant, gains: Gains) -> tuple[Array, Array]:
    """Inverse of `gains_for`: (ω_c [rad/s], ζ_c [-]) that the gains produce."""
    g = groups(plant, gains)
    return g.omega_c, g.zeta_c


# ---------------------------------------------------------------------------------------------
# Transfer functions at complex s (dimensional, eqs 4-6) and S = s/ω_n (dimensionless, eqs 9-11)


def open_loop(s: Array, plant: Plant) -> Array:
    """F_l/F_m with the load fixed (eq 4) at complex s [rad/s]."""
    return 1.0 / (plant.m_m / plant.k_s * s**2 + plant.b_m / plant.k_s * s + 1.0)


def closed_loop(s: Array, plant: Plant, gains: Gains) -> Array:
    """F_l/F_d with the load fixed, PD with unity feed-forward (eq 5)."""
    num = gains.K_d * s + (gains.K_p + 1.0)
    den = (plant.m_m / plant.k_s * s**2 + (plant.b_m + plant.k_s * gains.K_d) / plant.k_s * s
           + (gains.K_p + 1.0))
    return num / den


def impedance(s: Array, plant: Plant, gains: Gains) -> Array:
    """F_l/x_l with zero force command (eq 6) [N/m]."""
    num = -(plant.m_m * s**2 + plant.b_m * s)
    den = (plant.m_m / plant.k_s * s**2 + (plant.b_m + plant.k_s * gains.K_d) / plant.k_s * s
           + (gains.K_p + 1.0))
    return num / den


def open_loop_dimensionless(S: Array, B: Scalar) -> Array:
    """G_ol(S) = 1/(S² + B S + 1) (eq 9)."""
    return 1.0 / (S**2 + B * S + 1.0)


def closed_loop_dimensionless(S: Array, Omega: Scalar, B: Scalar, Gamma: Scalar) -> Array:
    """G_cl(S) = (Γ S + Ω²)/(S² + (Γ + B) S + Ω²) (eq 10)."""
    return (Gamma * S + Omega**2) / (S**2 + (Gamma + B) * S + Omega**2)


def impedance_dimensionless(S: Array, Omega: Scalar, B: Scalar, Gamma: Scalar) -> Array:
    """Z_cl(S) = F_l/(k_s x_l) = −S(S + B)/(S² + (Γ + B) S + Ω²) (eq 11)."""
    return -S * (S + B) / (S**2 + (Gamma + B) * S + Omega**2)


def lfb_ratio(W: Array, B_emf: Scalar) -> Array:
    """F_l,max/F_sat = 1/√((1 − W²)² + (B W)²) at W = ω/ω_n (eq 16, B = B_emf of eq 14)."""
    return 1.0 / _sqrt((1.0 - W**2) ** 2 + (B_emf * W) ** 2)


# ---------------------------------------------------------------------------------------------
# Closed-form metrics


def _safe(cond: Array, x: Array, fallback: float = 1.0) -> Array:
    """x where cond holds, else a harmless value (keeps unused branches finite for gradients)."""
    return jnp.where(cond, x, fallback)


def _larger_root(p: Array, q: Array) -> Array:
    """Larger root of u² + p u + q = 0 when q ≤ 0 (so it is real and ≥ 0), without cancellation.

    The discriminant is formed scaled by s = max(|p|, 2√−q), so p² never overflows (a tiny
    m_m makes p ~ B² huge while the root stays ordinary)."""
    neg_q = -q > 0
    s = jnp.maximum(jnp.abs(p), jnp.where(neg_q, 2.0 * jnp.sqrt(_safe(neg_q, -q)), 0.0))
    s = _safe(s > 0, s)
    ps = p / s
    sq = s * jnp.sqrt(jnp.maximum(ps * ps - 4.0 * (q / s) / s, 0.0))
    positive_p = p > 0
    via_product = -2.0 * q / _safe(positive_p, p + sq)
    direct = 0.5 * (sq - p)
    return jnp.where(positive_p, via_product, direct)


def large_force_bandwidth(omega_n: Scalar, B_emf: Scalar, F_sat: Scalar,
                          force_required: Scalar) -> Array:
    """Largest ω [rad/s] with F_sat/√((1−W²)²+(B_emf W)²) ≥ F_req on all of [0, ω] (eq 16).

    With u = W² and r = (F_sat/F_req)² the condition is u² + (B²−2) u + (1 − r) ≤ 0, which
    holds from u = 0 up to the larger root when r ≥ 1. Returns 0 when F_req > F_sat.
    """
    r = (F_sat / force_required) ** 2
    meets = r >= 1.0
    # r < 1 answers 0; a stand-in r there keeps the unused branch's gradient finite.
    u = _larger_root(B_emf**2 - 2.0, 1.0 - _safe(meets, r, 2.0))
    return jnp.where(meets, omega_n * jnp.sqrt(u), 0.0)


def closed_loop_bandwidth(omega_n: Scalar, Omega: Scalar, B: Scalar, Gamma: Scalar) -> Array:
    """Lowest ω [rad/s] where |G_cl(jω)| = 1/√2.

    |G_cl|² = 1/2 gives u² + (D² − 2Ω² − 2Γ²) u − Ω⁴ = 0 with D = Γ + B: one positive root,
    so the crossing is unique and is the lowest one.
    """
    d = Gamma + B
    p = d * d - 2.0 * Omega**2 - 2.0 * Gamma**2
    u = _larger_root(p, -(Omega**4))
    return omega_n * jnp.sqrt(u)


def closed_loop_peak(Omega: Scalar, B: Scalar, Gamma: Scalar) -> Array:
    """max over ω ≥ 0 of |G_cl(jω)| [-].

    d|G|²/du ∝ −(a u² + 2c u − c h) with a = Γ², c = Ω⁴, h = a − (D² − 2Ω²) = 2Ω² − B(2Γ + B):
    a peak above the DC value 1 exists iff h > 0, at u* = Ω² h/(Ω² + R), R = √(Ω⁴ + a h).
    The resonance gap Ω² − u* = Ω² (R − X)/(Ω² + R), X = Ω² − B(2Γ + B), is formed without
    cancellation (R − X = h D²/(R + X) for X > 0), so a lightly damped loop keeps its
    accuracy in float32.
    """
    d = Gamma + B
    o2 = Omega**2
    a = Gamma**2
    h = 2.0 * o2 - B * (2.0 * Gamma + B)
    has_peak = h > 0
    h = _safe(has_peak, h)
    r = jnp.sqrt(o2 * o2 + a * h)
    x = o2 - B * (2.0 * Gamma + B)
    r_minus_x = jnp.where(x > 0, h * d * d / _safe(x > 0, r + x), r - x)
    u_star = o2 * h / (o2 + r)
    gap = o2 * r_minus_x / (o2 + r)
    peak_sq = (a * u_star + o2 * o2) / (gap * gap + d * d * u_star)
    return jnp.where(has_peak, jnp.sqrt(peak_sq), 1.0)


def impedance_maximum(k_s: Scalar, omega_n: Scalar, Omega: Scalar, B: Scalar, Gamma: Scalar,
                      omega_band: Scalar) -> Array:
    """max over 0 ≤ ω ≤ ω_band of |F_l/x_l| = k_s |Z_cl| [N/m] (eqs 6, 11).

    d|Z_cl|²/du ∝ −g u² + 2c u + B² c with c = Ω⁴, g = B² − D² + 2Ω² = 2Ω² − Γ(Γ + 2B): |Z|
    rises from 0 and, when g > 0, peaks once at u* = Ω² (Ω² + Y)/g, Y = √(Ω⁴ + g B²); else it
    rises monotonically to 1. The band maximum is at min(u*, U_band). At the peak the
    resonance gap Ω² − u* = −Ω² D²/(X + Y), X = Ω² − Γ(Γ + 2B), is formed without
    cancellation (X + Y = g D²/(Y − X) for X < 0), which keeps lightly damped loops accurate
    in float32.
    """
    d = Gamma + B
    o2 = Omega**2
    u_band = (omega_band / omega_n) ** 2
    g = 2.0 * o2 - Gamma * (Gamma + 2.0 * B)
    has_peak = g > 0
    g = _safe(has_peak, g)
    x = o2 - Gamma * (Gamma + 2.0 * B)
    y = jnp.sqrt(o2 * o2 + g * B * B)
    x_plus_y = jnp.where(x < 0, g * d * d / _safe(x < 0, y - x), x + y)
    u_star = o2 * (o2 + y) / g
    at_peak = has_peak & (u_star <= u_band)
    u_eval = jnp.where(at_peak, u_star, u_band)
    # Ω² − u: from the gap above at the peak, else the plain difference (off resonance).
    gap = jnp.where(at_peak, -o2 * d * d / _safe(at_peak, x_plus_y), o2 - u_eval)
    z_sq = u_eval * (u_eval + B * B) / (gap * gap + d * d * u_eval)
    return k_s * jnp.sqrt(z_sq)


def stiction_error(stiction_force: Scalar, K_p: Scalar) -> Array:
    """Static force error F_e ≈ F_s/(K_p + 1) = F_s/Ω² [N] (eqs 23-24)."""
    return stiction_force / (K_p + 1.0)


def metrics(plant: Plant, gains: Gains, req: Requirements) -> Metrics:
    """Every closed-form metric for one candidate."""
    g = groups(plant, gains)
    return Metrics(
        groups=g,
        lfb=large_force_bandwidth(g.omega_n, g.B_emf, plant.F_sat, req.force_required),
        cl_bandwidth=closed_loop_bandwidth(g.omega_n, g.Omega, g.B, g.Gamma),
        cl_peak=closed_loop_peak(g.Omega, g.B, g.Gamma),
        impedance_max=impedance_maximum(plant.k_s, g.omega_n, g.Omega, g.B, g.Gamma,
                                        req.impedance_band),
        stiction_error=stiction_error(req.stiction_force, gains.K_p),
    )


# ---------------------------------------------------------------------------------------------
# Per-candidate validity (a bit mask, so one bad row never aborts a batch)

def input_flags(plant: Plant, gains: Gains) -> Array:
    """Bit i set when INPUT_FIELDS[i] is out of its domain.

    m_m, k_s, F_sat, V_sat must be positive and finite; b_m non-negative and finite;
    K_p > −1 (so Ω is real and positive); K_d finite.
    """
    def bad_positive(x):
        return ~(jnp.isfinite(x) & (x > 0))

    checks = (
        bad_positive(plant.m_m),
        ~(jnp.isfinite(plant.b_m) & (plant.b_m >= 0)),
        bad_positive(plant.k_s),
        ~(jnp.isfinite(gains.K_p) & (gains.K_p > -1.0)),
        ~jnp.isfinite(gains.K_d),
        bad_positive(plant.F_sat),
        bad_positive(plant.V_sat),
    )
    flags = jnp.zeros((), dtype=jnp.int32)
    for bit, bad in enumerate(checks):
        flags = flags | jnp.where(bad, jnp.int32(1 << bit), jnp.int32(0))
    return flags


def status_flags(plant: Plant, gains: Gains, m: Metrics) -> Array:
    """Input flags, plus STATUS_UNSTABLE and STATUS_NON_FINITE for otherwise valid rows."""
    flags = input_flags(plant, gains)
    unstable = (m.groups.Gamma + m.groups.B) <= 0
    values = (m.lfb, m.cl_bandwidth, m.cl_peak, m.impedance_max, m.stiction_error,
              m.groups.omega_n, m.groups.B_emf, m.groups.zeta_c)
    g = m.groups
    squares = (g.B_emf**2, (g.Gamma + g.B) ** 2, g.Gamma**2, g.Omega**4)
    finite = (jnp.all(jnp.stack([jnp.isfinite(v) for v in (*values, *squares)]))
              & (g.omega_n > 0))
    flags = flags | jnp.where((flags == 0) & unstable, jnp.int32(STATUS_UNSTABLE), jnp.int32(0))
    flags = flags | jnp.where((flags == 0) & ~finite, jnp.int32(STATUS_NON_FINITE), jnp.int32(0))
    return flags


def hz(omega: Array) -> Array:
    """rad/s → Hz."""
    return omega / TWO_PI
