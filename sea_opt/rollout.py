"""Time-domain rollouts of the SEA under sampled PD force control, with its nonlinearities.

One candidate per kernel (`rollout_one`), a `lax.scan` over the control samples of a fixed
horizon, vmapped over candidates once at the public entry point (`rollout`), jit there.

Plant (Fig. 2): mass m_m [kg] at x_m [m], viscous friction b_m [N s/m], spring k_s [N/m] to the
load at x_l [m]; spring force F_l = k_s (x_m − x_l) [N]:

    m_m ẍ_m = F_m − b_m ẋ_m − F_f − k_s (x_m − x_l)

Controller (eq 2) at f_s = sample_rate_hz with zero-order hold: at t_k = k/f_s it reads the
sensor, e_k = F_d − F_meas, and commands F_m,cmd = F_d + K_p e_k + D_k with the derivative

    D_k = (τ D_{k−1} + K_d (e_k − e_{k−1})) / (τ + T),    τ = 1/(2π derivative_cutoff_hz)

(backward-Euler discretization of K_d s/(τ s + 1); τ = 0, no filter, is the backward
difference). The command reaches the motor `delay_samples` periods later and is held.

Between samples the plant is advanced in `substeps` fixed steps of h = T/substeps by the exact
exponential (ZOH) map of the linear mass-spring-damper, with the motor force, dry friction and
saturation limit held over each sub-step and the imposed load position first-order held. The
linear regime is therefore exact at any sub-step count; the nonlinear terms are first order in
h (tests check both). Nonlinearities:

- motor saturation, eq 12: |F_m| ≤ F_sat (1 − |v_m|/V_sat), zero past V_sat, evaluated at each
  sub-step from the motor speed. Below the limit the motor delivers the command exactly (a
  current-controlled motor: back-EMF does NOT damp the loop, it only shrinks the limit);
- dry friction: Coulomb F_c when moving, stiction F_s at rest, solved implicitly each sub-step
  (the friction impulse is whatever stops the mass, up to the limit): the mass really sticks,
  with v = 0 and x frozen exactly, until |F_m − F_l| exceeds F_s (Karnopp's condition);
- spring travel limit: an inelastic hard stop at |x_m − x_l| = spring_travel_m;
- force sensor: additive Gaussian noise (seeded `jax.random` key, one draw per sample) and a
  quantization step; an optional encoder quantizes x_m for the logs.

Metrics are accumulated in the scan carry, so memory is flat in the horizon when no trajectory
is kept. Units: SI, rad/s inside; record fields carry their units in their names.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from . import model
from ._types import Array, Scalar
from .hardware import Plant
from .model import Gains
from .sampled import (  # noqa: F401  (the sampled-loop names, re-exported for callers)
    Controller,
    expm_small,
    loop_matrix,
    matmul_small,
    plant_maps,
    sampled_loop_matrix,
    sampled_loop_stable,
    sampled_spectral_radius,
    sampled_spectral_radius_one,
    spectral_radius,
)
from .sampled import require_finite as _finite
from .scenarios import Scenario
from .status import (  # noqa: F401  (re-exported: the status bits live in sea_opt.status)
    STATUS_DIVERGED,
    STATUS_SAMPLED_UNSTABLE,
    describe_status,
)

# ---------------------------------------------------------------------------------------------
# Records


def _is_concrete(x) -> bool:
    return isinstance(x, int | float | np.ndarray | np.generic)


@partial(jax.tree_util.register_dataclass, data_fields=["coulomb_N", "stiction_N"],
         meta_fields=["velocity_window_m_per_s"])
@dataclass(frozen=True)
class Friction:
    """Dry friction at the motor mass (on top of the plant's viscous b_m).

    coulomb_N: kinetic (Coulomb) friction F_c while moving [N]
    stiction_N: breakaway (static) friction F_s at rest [N]; None = equal to coulomb_N; ≥ F_c
    velocity_window_m_per_s: |v_m| at or below which the mass counts as at rest (Karnopp's
        window) [m/s]; 0 = exactly at rest (the implicit solve makes rest exact)
    Fields may be batched arrays (one value per candidate).
    """

    coulomb_N: Scalar = 0.0
    stiction_N: Scalar | None = None
    velocity_window_m_per_s: float = 0.0

    def __post_init__(self) -> None:
        if self.stiction_N is None:
            object.__setattr__(self, "stiction_N", self.coulomb_N)
        for name in ("coulomb_N", "stiction_N"):
            v = getattr(self, name)
            if _is_concrete(v):
                a = np.asarray(v, dtype=float)
                if not (np.all(np.isfinite(a)) and np.all(a >= 0)):
                    raise ValueError(f"Friction.{name} must be finite and non-negative, got {v!r}")
        if _is_concrete(self.coulomb_N) and _is_concrete(self.stiction_N):
            if np.any(np.asarray(self.stiction_N, float) < np.asarray(self.coulomb_N, float)):
                raise ValueError("Friction.stiction_N must be >= Friction.coulomb_N "
                                 "(breakaway is at least the kinetic friction)")
        _finite("Friction", "velocity_window_m_per_s", self.velocity_window_m_per_s, lower=0.0)


@partial(jax.tree_util.register_dataclass, data_fields=[],
         meta_fields=["noise_std_N", "quantization_N", "encoder_resolution_m",
                      "random_quantizer_phase", "deflection_resolution_m",
                      "deflection_noise_std_m"])
@dataclass(frozen=True)
class Sensor:
    """The force sensor the controller reads (static).

    noise_std_N: standard deviation of additive white Gaussian noise per sample [N]
    quantization_N: force quantization step [N]; 0 = none (Table I's 2.5 N minimum resolvable
        force is the kind of figure this models)
    encoder_resolution_m: x_m encoder step for logs [m]; 0 = exact x_m
    random_quantizer_phase: where the quantizer's steps sit relative to zero force is drawn
        per run from the run's key (an offset o uniform in [−q/2, q/2), reading
        q·round((F + o)/q) − o); False: steps at multiples of q. With it, a metric that
        quantization makes chaotic can be averaged over runs (sea_opt.verify does).
    """

    noise_std_N: float = 0.0
    quantization_N: float = 0.0
    encoder_resolution_m: float = 0.0
    random_quantizer_phase: bool = False
    deflection_resolution_m: float = 0.0
    deflection_noise_std_m: float = 0.0
    """A deflection sensor on the spring instead of a load cell: the reading is k_s times a
    deflection quantized in steps of deflection_resolution_m [m] (force quantum k_s × step,
    per candidate) with Gaussian deflection noise [m]; set these or the _N fields, not both."""

    def __post_init__(self) -> None:
        for name in ("noise_std_N", "quantization_N", "encoder_resolution_m",
                     "deflection_resolution_m", "deflection_noise_std_m"):
            _finite("Sensor", name, getattr(self, name), lower=0.0)
        if (self.deflection_resolution_m > 0 or self.deflection_noise_std_m > 0) and (
                self.quantization_N > 0 or self.noise_std_N > 0):
            raise ValueError("Sensor: a deflection sensor (deflection_*_m) or a load cell "
                             "(quantization_N, noise_std_N), not both")
        if not isinstance(self.random_quantizer_phase, bool):
            raise ValueError("Sensor.random_quantizer_phase must be True or False, "
                             f"got {self.random_quantizer_phase!r}")


MOTOR_ENVELOPES = ("symmetric", "four_quadrant")


@partial(jax.tree_util.register_dataclass, data_fields=["spring_travel_m"],
         meta_fields=["saturation", "motor_envelope"])
@dataclass(frozen=True)
class Limits:
    """Hard limits.

    saturation: apply the motor limit (static)
    spring_travel_m: spring deflection at which the hard stop engages [m]; inf = no stop
        (may be a batched array)
    motor_envelope (static): "symmetric", eq 12 as the paper applies it,
        |F_m| ≤ F_sat (1 − |v_m|/V_sat) whatever the force's sign; or "four_quadrant":
        driving (F_m and v_m of one sign) on eq 12's torque-speed line, braking (F_m
        opposing v_m, or v_m = 0) up to the current limit F_sat at any speed
    """

    saturation: bool = True
    spring_travel_m: Scalar = math.inf
    motor_envelope: str = "symmetric"

    def __post_init__(self) -> None:
        if not isinstance(self.saturation, bool):
            raise ValueError(f"Limits.saturation must be True or False, got {self.saturation!r}")
        if self.motor_envelope not in MOTOR_ENVELOPES:
            raise ValueError(f"Limits.motor_envelope must be one of {MOTOR_ENVELOPES}, "
                             f"got {self.motor_envelope!r}")
        v = self.spring_travel_m
        if _is_concrete(v):
            a = np.asarray(v, dtype=float)
            if not np.all(a > 0) or np.any(np.isnan(a)):
                raise ValueError(f"Limits.spring_travel_m must be positive (inf for no stop), "
                                 f"got {v!r}")


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class RolloutMetrics:
    """What one rollout measures (accumulated in the scan; no trajectory needed).

    Step scenarios only (NaN otherwise): rise_time_s (10-90 %, inf if 90 % never reached),
    overshoot [-] (peak above the final value, as a fraction of it), settling_time_s (into ±2 %
    and staying, from the step; inf if not settled by the horizon end).
    Window (settle_s → horizon): rms_error_N and max_error_N of F_d − F_l (true force);
    amplitude_N and phase_rad of F_l's fundamental at the command frequency (Sine: against
    F_d's sine; LoadMotion: against x_l's sine; NaN for other scenarios);
    saturation_ratio_max [-], the largest |F_m,cmd|/F_sat + |v_m|/V_sat (four quadrants: the
    speed term only while driving): the motor's limit binds exactly when this exceeds 1, and
    for a linear response it scales with the command
    amplitude, so amplitude/ratio is the largest amplitude held without saturating.
    Whole horizon: peak_motor_force_N, peak_motor_speed_m_per_s, time_saturated_s,
    spring_limit_hit (bool), final_force_N.
    status: bit mask (0 = ok): model.INPUT_FIELDS bits 0-6, STATUS_SAMPLED_UNSTABLE,
    STATUS_DIVERGED.
    """

    rise_time_s: Array
    overshoot: Array
    settling_time_s: Array
    rms_error_N: Array
    max_error_N: Array
    amplitude_N: Array
    phase_rad: Array
    saturation_ratio_max: Array
    peak_motor_force_N: Array
    peak_motor_speed_m_per_s: Array
    time_saturated_s: Array
    spring_limit_hit: Array
    final_force_N: Array
    status: Array


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Trajectory:
    """Per-sample records at the control instants t_k (arrays of the horizon's length).

    t [s]; F_d, F_m_cmd (controller output), F_m (after saturation), F_l (true spring force),
    F_l_meas (sensor) [N]; x_m [m], x_m_meas (encoder) [m], v_m [m/s], x_l [m].
    """

    t: Array
    F_d: Array
    F_m_cmd: Array
    F_m: Array
    F_l: Array
    F_l_meas: Array
    x_m: Array
    x_m_meas: Array
    v_m: Array
    x_l: Array


CPU_COMPILER_OPTIONS = {"xla_cpu_prefer_vector_width": 512}
"""XLA options for the rollout programs. The sub-step chain is a long serial dependency per
candidate, so on CPU it is bound by latency, not arithmetic: 16-wide (AVX-512) vectors carry
twice the candidates through each chain of 8-wide ones, about 1.5-2x the throughput where the
processor has them (without AVX-512 the code generator falls back to what it has). Other
backends ignore the option."""

_UNROLL_MAX = 8
"""Sub-steps per control period written out in the compiled program; more run in a loop."""


# ---------------------------------------------------------------------------------------------
# Sensor noise: a counter-based hash of (candidate seed, sample index), then Box-Muller


def _noise_seed(key: Array) -> Array:
    """Two 32-bit words per candidate, drawn once from its jax.random key."""
    return jax.random.bits(key, (2,), jnp.uint32)


def _mix32(x: Array) -> Array:
    """A 32-bit integer finalizer (xor-shift-multiply); a bijection with full avalanche."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def _sincos_turns(u: Array) -> tuple[Array, Array]:
    """(cos 2πu, sin 2πu) by quadrant reduction and Taylor polynomials on [−π/4, π/4].

    Plain multiplies and adds, so they vectorize: XLA's CPU backend lowers `jnp.sin`/`jnp.cos`
    of a vector to one scalar library call per element. Truncation below the dtype's rounding
    (float32: 5 terms each, error < 2e-9; float64: 9-10 terms, error < 1e-19).
    """
    w = 4.0 * u
    nearest = jnp.round(w)
    phi = (w - nearest) * (math.pi / 2.0)
    quadrant = nearest.astype(jnp.int32) & 3
    z = phi * phi
    terms = 5 if jnp.dtype(u.dtype) == jnp.dtype(jnp.float32) else 10
    sin_poly = jnp.zeros_like(z)
    for k in range(terms - 1, -1, -1):
        sin_poly = sin_poly * z + (-1.0) ** k / math.factorial(2 * k + 1)
    cos_poly = jnp.zeros_like(z)
    for k in range(terms, -1, -1):
        cos_poly = cos_poly * z + (-1.0) ** k / math.factorial(2 * k)
    sin_phi, cos_phi = phi * sin_poly, cos_poly
    cos_t = jnp.where(quadrant == 0, cos_phi, jnp.where(
        quadrant == 1, -sin_phi, jnp.where(quadrant == 2, -cos_phi, sin_phi)))
    sin_t = jnp.where(quadrant == 0, sin_phi, jnp.where(
        quadrant == 1, cos_phi, jnp.where(quadrant == 2, -sin_phi, -cos_phi)))
    return cos_t, sin_t


def _gaussian_pair(seed: Array, j: Array, dtype) -> Array:
    """Standard normal draws for samples 2j (real part) and 2j+1 (imaginary part): both outputs
    of one Box-Muller transform of two hashed uniforms in (0, 1), as one complex number (one
    array, so one fused loop computes both).

    jax.random draws cost more than the whole plant step on a CPU, so the per-sample noise is
    hashed from the counter and a seed that jax.random gives each candidate once.
    """
    kk = _mix32(j.astype(jnp.uint32) * jnp.uint32(0x9E3779B9))
    a = _mix32(kk ^ seed[0])
    b = _mix32(kk ^ seed[1])
    scale = 1.0 / 4294967296.0
    u1 = (a.astype(dtype) + 0.5) * scale
    u2 = (b.astype(dtype) + 0.5) * scale
    r = jnp.sqrt(-2.0 * jnp.log(u1))
    cos_t, sin_t = _sincos_turns(u2)
    return jax.lax.complex(r * cos_t, r * sin_t)


# ---------------------------------------------------------------------------------------------
# The plant state between control samples: one complex number per candidate
#
# XLA's CPU backend emits one loop per output of a fusion: with x_m, v_m and the hard-stop flag
# carried as three arrays, the unrolled sub-step chain would be computed three times per
# control period. Carried as ONE array, z = x_m + i v_m, with the sticky hard-stop flag in the
# least significant mantissa bit of v_m, the chain is one loop. Storing the flag rounds v_m to
# nearest-even on a grid one bit coarser, once per control period (float32: 6e-8 relative;
# float64: 1e-16), which is below the rounding of the sub-step arithmetic itself.

_UINT = {jnp.dtype(jnp.float32): jnp.uint32, jnp.dtype(jnp.float64): jnp.uint64}


def _pack_state(x: Array, v: Array, flag: Array) -> Array:
    """z = x + i v with `flag` (bool) stored in v's lowest mantissa bit."""
    uint = _UINT[jnp.dtype(v.dtype)]
    bits = jax.lax.bitcast_convert_type(v, uint)
    one = jnp.asarray(1, uint)
    rounded = (bits + (bits & (bits >> 1) & one)) & ~one  # the last bit to nearest even
    # A NaN's payload could carry into the sign bit: non-finite values keep their bits.
    bits = jnp.where(jnp.isfinite(v), rounded, bits & ~one) | flag.astype(uint)
    return jax.lax.complex(x, jax.lax.bitcast_convert_type(bits, v.dtype))


def _unpack_state(z: Array) -> tuple[Array, Array, Array]:
    """(x, v, flag) from `_pack_state`'s z; v with the flag bit cleared, so a mass at rest
    reads exactly v = 0 whatever the flag."""
    bits = jax.lax.bitcast_convert_type(jnp.imag(z), _UINT[jnp.dtype(jnp.real(z).dtype)])
    one = jnp.ones((), bits.dtype)
    v = jax.lax.bitcast_convert_type(bits & ~one, jnp.real(z).dtype)
    return jnp.real(z), v, (bits & one) != 0


# ---------------------------------------------------------------------------------------------
# The kernel: one candidate


def _window(scenario: Scenario, controller: Controller, dtype) -> tuple[int, Array]:
    """(n_steps, first window step): for a periodic scenario the window holds whole periods.

    The first window step may depend on the scenario's data (its frequency), so it is traced.
    """
    n = controller.steps(scenario.horizon_s)
    f_s = controller.sample_rate_hz
    if scenario.periodic:
        f = jnp.asarray(scenario.frequency_hz, dtype)
        periods = jnp.maximum(jnp.floor((scenario.horizon_s - scenario.settle_s) * f + 1e-9), 1.0)
        length = jnp.clip(jnp.round(periods / f * f_s), 1, n).astype(jnp.int32)
        return n, n - length
    start = int(math.ceil(scenario.settle_s * f_s - 1e-9))
    return n, jnp.asarray(min(start, n - 1), jnp.int32)


def rollout_one(plant: Plant, gains: Gains, scenario: Scenario, controller: Controller,
                friction: Friction = Friction(), sensor: Sensor = Sensor(),
                limits: Limits = Limits(), key: Array | None = None,
                keep_trajectory: bool = False,
                check_stability: bool = True) -> tuple[RolloutMetrics, Trajectory | None]:
    """Roll out ONE candidate (scalar plant and gains) through `scenario`.

    The dtype follows plant.m_m (float32 or float64). `key` seeds the sensor noise (needed only
    when sensor.noise_std_N > 0). Returns the metrics and, with keep_trajectory, the per-sample
    trajectory. check_stability=False skips the sampled-loop spectral radius (and its status
    bit) for a caller that computes it once for several scenarios. Not jitted: vmap and jit
    it, or call `rollout`.
    """
    dtype = jnp.asarray(plant.m_m).dtype
    if not jnp.issubdtype(dtype, jnp.floating):
        dtype = jnp.result_type(float)
    c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    k_s = c(plant.k_s)
    F_sat, V_sat = c(plant.F_sat), c(plant.V_sat)
    K_p, K_d = c(gains.K_p), c(gains.K_d)
    F_c, F_s = c(friction.coulomb_N), c(friction.stiction_N)
    travel = c(limits.spring_travel_m)
    v_win = c(friction.velocity_window_m_per_s)

    T = controller.period_s
    n_sub = controller.substeps
    h = T / n_sub
    tau = controller.filter_time_constant_s
    d = controller.delay_samples
    n_steps, k_win = _window(scenario, controller, dtype)
    n_win = (n_steps - k_win).astype(dtype)
    moves_load = scenario.moves_load
    omega_ref = scenario.reference_frequency if scenario.periodic else None
    level = scenario.step_level if scenario.has_step else None
    step_start = scenario.start_s if scenario.has_step else 0.0

    phi, g0, g1 = plant_maps(plant, h, dtype)
    p00, p01, p10, p11 = phi[0, 0], phi[0, 1], phi[1, 0], phi[1, 1]
    g0x, g0v, g1x, g1v = g0[0], g0[1], g1[0], g1[1]
    hold_s = g0v * F_s  # |v_free| a stiction force F_s can cancel over one sub-step
    hold_c = g0v * F_c  # ... and a kinetic force F_c
    x_per_v = g0x / g0v  # position change per velocity change of a force impulse
    inv_v_sat = 1.0 / V_sat
    f_alpha = c(tau / (tau + T))
    f_beta = K_d / c(tau + T)
    # Force noise and quantum: a load cell's own, or k_s times a deflection sensor's.
    noisy = sensor.noise_std_N > 0 or sensor.deflection_noise_std_m > 0
    quantized = sensor.quantization_N > 0 or sensor.deflection_resolution_m > 0
    noise_std = (c(sensor.noise_std_N) if sensor.noise_std_N > 0
                 else k_s * c(sensor.deflection_noise_std_m))
    quantum = (c(sensor.quantization_N) if sensor.quantization_N > 0
               else k_s * c(sensor.deflection_resolution_m))
    seed = _noise_seed(key) if noisy else None
    q_offset = c(0.0)
    if quantized and sensor.random_quantizer_phase:
        phase_bits = _mix32(_noise_seed(jax.random.fold_in(key, 0x51A5E))[0])
        q_offset = quantum * (phase_bits.astype(dtype) / 4294967296.0 - 0.5)

    four_quadrant = limits.motor_envelope == "four_quadrant"

    def limit(v, cmd):
        """The force the motor can give at speed v [N] in the direction of cmd: eq 12's
        line (symmetric, or driving only in four quadrants; braking: the current limit)."""
        line = F_sat * jnp.maximum(1.0 - jnp.abs(v) * inv_v_sat, 0.0)
        return jnp.where(cmd * v > 0, line, F_sat) if four_quadrant else line

    def speed_share(v, cmd):
        """|v|/V_sat where eq 12's line applies (the saturation ratio's speed part)."""
        r = jnp.abs(v) * inv_v_sat
        return jnp.where(cmd * v > 0, r, 0.0) if four_quadrant else r

    def substep(x, v, cmd, x_l0, x_l1, v_l1):
        """One sub-step h: exact linear map, saturation, implicit dry friction, hard stop."""
        at_rest = (v == 0.0) if friction.velocity_window_m_per_s == 0 else jnp.abs(v) <= v_win
        if limits.saturation:
            f_lim = limit(v, cmd)
            f_m = jnp.clip(cmd, -f_lim, f_lim)
        else:
            f_m = cmd
        u0 = f_m + k_s * x_l0 if moves_load else f_m
        x_free = p00 * x + p01 * v + g0x * u0
        v_free = p10 * x + p11 * v + g0v * u0
        if moves_load:
            du = k_s * (x_l1 - x_l0)
            x_free = x_free + g1x * du
            v_free = v_free + g1v * du
        # Implicit dry friction: the impulse that stops the mass, capped at F_s at rest, F_c
        # moving. Friction force f over the sub-step changes v by −g0v f and x by −g0x f, so
        # v_new = v_free − clip(v_free, ±g0v f_max) and x moves with it by g0x/g0v. At rest
        # and held (v_new = 0 exactly) the position is frozen exactly.
        hold = jnp.where(at_rest, hold_s, hold_c)
        v_new = v_free - jnp.clip(v_free, -hold, hold)
        stuck = at_rest & (v_new == 0.0)
        x_new = jnp.where(stuck, x, x_free - x_per_v * (v_free - v_new))
        # Inelastic hard stop on the spring deflection.
        if moves_load:
            defl = x_new - x_l1
            over = jnp.abs(defl) > travel
            x_new = jnp.where(over, x_l1 + jnp.clip(defl, -travel, travel), x_new)
            v_new = jnp.where(over & ((v_new - v_l1) * defl > 0), v_l1, v_new)
        else:  # the same with x_l = v_l = 0, fewer operations
            x_stop = jnp.clip(x_new, -travel, travel)
            over = x_stop != x_new
            v_new = jnp.where(over & (v_new * x_new > 0), 0.0, v_new)
            x_new = x_stop
        return x_new, v_new, over

    def step(carry, _):
        k, z, pair, e_prev, deriv, buf, acc = carry
        x, v, hit = _unpack_state(z)
        t = k.astype(dtype) * c(T)
        f_d, x_l, _ = scenario.signals(t)
        f_l = k_s * (x - x_l)
        meas = f_l
        if seed is not None:
            # The draw for sample k was made in an earlier iteration: read from the carry, it
            # is computed once instead of inside every consumer of the measurement. A new
            # Box-Muller pair every other sample (k is the same for every candidate, so the
            # branch is a real branch under vmap).
            eta = jnp.where(k % 2 == 0, jnp.real(pair), jnp.imag(pair))
            meas = meas + noise_std * eta
            pair = jax.lax.cond(k % 2 == 1, lambda: _gaussian_pair(seed, (k + 1) // 2, dtype),
                                lambda: pair)
        if quantized:
            q = quantum
            meas = q * jnp.round((meas + q_offset) / q) - q_offset
        meas = jax.lax.optimization_barrier(meas)
        e = f_d - meas
        deriv = f_alpha * deriv + f_beta * (e - e_prev)
        u = f_d + K_p * e + deriv
        if d > 0:
            cmd = buf[0]
            buf = jnp.concatenate([buf[1:], u[None]])
        else:
            cmd = u
        # Materialize the controller's outputs once: without the barrier XLA's loop fusion
        # would recompute the sensor and controller inside every consumer of them.
        e, deriv, u, cmd = jax.lax.optimization_barrier((e, deriv, u, cmd))

        (peak_f, peak_v, sat_n, sum_e2, max_e, proj_s, proj_c,
         y_prev, t10, t90, y_max, t_out, ratio_max) = acc
        # Sample-rate metrics (the state at t_k, the command held from t_k).
        if limits.saturation:
            lim0 = limit(v, cmd)
            f_m0 = jnp.clip(cmd, -lim0, lim0)
            ratio = jnp.abs(cmd) / F_sat + speed_share(v, cmd)
            sat_n = sat_n + (ratio > 1.0).astype(dtype)
        else:
            f_m0 = cmd
            ratio = jnp.zeros((), dtype)
        peak_f = jnp.maximum(peak_f, jnp.abs(f_m0))
        peak_v = jnp.maximum(peak_v, jnp.abs(v))
        in_win = k >= k_win
        err = f_d - f_l
        sum_e2 = sum_e2 + jnp.where(in_win, err * err, 0.0)
        max_e = jnp.maximum(max_e, jnp.where(in_win, jnp.abs(err), 0.0))
        ratio_max = jnp.maximum(ratio_max, jnp.where(in_win, ratio, 0.0))
        if omega_ref is not None:
            ref_phase = c(omega_ref) * t
            proj_s = proj_s + jnp.where(in_win, f_l * jnp.sin(ref_phase), 0.0)
            proj_c = proj_c + jnp.where(in_win, f_l * jnp.cos(ref_phase), 0.0)
        if level is not None:
            y = f_l / c(level)
            dy = jnp.where(y == y_prev, 1.0, y - y_prev)
            t_prev = t - c(T)
            first = k > 0
            t10 = jnp.where(jnp.isinf(t10) & (y >= 0.1) & (y_prev < 0.1) & first,
                            t_prev + (0.1 - y_prev) / dy * c(T), t10)
            t90 = jnp.where(jnp.isinf(t90) & (y >= 0.9) & (y_prev < 0.9) & first,
                            t_prev + (0.9 - y_prev) / dy * c(T), t90)
            y_max = jnp.maximum(y_max, y)
            t_out = jnp.where(jnp.abs(y - 1.0) > 0.02, t, t_out)
            y_prev = y

        # Plant between samples: `substeps` sub-steps, unrolled up to _UNROLL_MAX (a loop
        # beyond: compile time grows with the unrolled length).
        x_new, v_new = x, v
        zero = jnp.zeros((), dtype)
        if n_sub <= _UNROLL_MAX:
            if moves_load:
                t_sub = [t + c(j * h) for j in range(n_sub + 1)]
                loads = [scenario.signals(tj)[1:] for tj in t_sub]
            else:
                loads = [(zero, zero)] * (n_sub + 1)
            for j in range(n_sub):
                x_new, v_new, over = substep(x_new, v_new, cmd, loads[j][0], loads[j + 1][0],
                                             loads[j + 1][1])
                hit = hit | over
        else:
            def sub_body(j, state):
                xs, vs_, hs = state
                if moves_load:
                    xl0 = scenario.signals(t + j.astype(dtype) * c(h))[1]
                    xl1, vl1 = scenario.signals(t + (j + 1).astype(dtype) * c(h))[1:]
                else:
                    xl0 = xl1 = vl1 = zero
                xs, vs_, over = substep(xs, vs_, cmd, xl0, xl1, vl1)
                return xs, vs_, hs | over

            x_new, v_new, hit = jax.lax.fori_loop(0, n_sub, sub_body, (x_new, v_new, hit))
        z_new = _pack_state(x_new, v_new, hit)

        acc = (peak_f, peak_v, sat_n, sum_e2, max_e, proj_s, proj_c,
               y_prev, t10, t90, y_max, t_out, ratio_max)
        new_carry = (k + 1, z_new, pair, e, deriv, buf, acc)
        if keep_trajectory:
            x_meas = x
            if sensor.encoder_resolution_m > 0:
                r = c(sensor.encoder_resolution_m)
                x_meas = r * jnp.round(x / r)
            rec = Trajectory(t=t, F_d=f_d, F_m_cmd=u, F_m=f_m0, F_l=f_l, F_l_meas=meas, x_m=x,
                             x_m_meas=x_meas, v_m=v, x_l=x_l)
            return new_carry, rec
        return new_carry, None

    zero = jnp.zeros((), dtype)
    inf = c(jnp.inf)
    acc0 = (zero, zero, zero, zero, zero, zero, zero,
            zero, inf, inf, c(-jnp.inf), c(-1.0), zero)
    buf0 = jnp.zeros((d,), dtype)
    z0 = _pack_state(zero, zero, jnp.zeros((), bool))
    pair0 = (jax.lax.complex(zero, zero) if seed is None
             else _gaussian_pair(seed, jnp.zeros((), jnp.int32), dtype))
    carry0 = (jnp.zeros((), jnp.int32), z0, pair0, zero, zero, buf0, acc0)
    carry, traj = jax.lax.scan(step, carry0, None, length=n_steps)
    _, z, _, _, _, _, acc = carry
    x, v, hit = _unpack_state(z)
    (peak_f, peak_v, sat_n, sum_e2, max_e, proj_s, proj_c,
     _, t10, t90, y_max, t_out, sat_ratio_win) = acc
    nan = c(jnp.nan)

    if omega_ref is not None:
        a_s = 2.0 * proj_s / n_win
        a_c = 2.0 * proj_c / n_win
        amplitude = jnp.sqrt(a_s * a_s + a_c * a_c)
        phase = jnp.arctan2(a_c, a_s)
    else:
        amplitude, phase = nan, nan
    if level is not None:
        rise = t90 - t10
        overshoot = jnp.maximum(y_max - 1.0, 0.0)
        last_t = c((n_steps - 1) * T)
        settling = jnp.where(t_out >= last_t, inf, jnp.maximum(t_out + c(T) - c(step_start), 0.0))
    else:
        rise, overshoot, settling = nan, nan, nan
    x_l_end = scenario.signals(c(n_steps * T))[1]
    final_force = k_s * (x - x_l_end)

    flags = model.input_flags(plant, gains)
    if check_stability:
        radius = sampled_spectral_radius_one(plant, gains, controller, dtype)
        flags = flags | jnp.where((flags == 0) & ~(radius < 1.0),
                                  jnp.int32(STATUS_SAMPLED_UNSTABLE), jnp.int32(0))
    finite = jnp.isfinite(x) & jnp.isfinite(v) & jnp.isfinite(sum_e2) & jnp.isfinite(peak_f)
    flags = flags | jnp.where(finite, jnp.int32(0), jnp.int32(STATUS_DIVERGED))

    metrics = RolloutMetrics(
        rise_time_s=rise,
        overshoot=overshoot,
        settling_time_s=settling,
        rms_error_N=jnp.sqrt(sum_e2 / n_win),
        max_error_N=max_e,
        amplitude_N=amplitude,
        phase_rad=phase,
        saturation_ratio_max=sat_ratio_win if limits.saturation else nan,
        peak_motor_force_N=peak_f,
        peak_motor_speed_m_per_s=peak_v,
        time_saturated_s=sat_n * c(T),
        spring_limit_hit=hit,
        final_force_N=final_force,
        status=flags,
    )
    return metrics, (traj if keep_trajectory else None)


# ---------------------------------------------------------------------------------------------
# Batched entry points


@partial(jax.jit, static_argnames=("keep_trajectory",), compiler_options=CPU_COMPILER_OPTIONS)
def _rollout_batched(plant, gains, scenario, controller, friction, sensor, limits, keys,
                     keep_trajectory=False):
    fn = lambda p, g, f, lim, k: rollout_one(p, g, scenario, controller, f, sensor, lim, k,  # noqa: E731
                                             keep_trajectory)
    return jax.vmap(fn)(plant, gains, friction, limits, keys)


def rollout(plant: Plant, gains: Gains, scenario: Scenario, controller: Controller,
            friction: Friction = Friction(), sensor: Sensor = Sensor(),
            limits: Limits = Limits(), seed: int = 0,
            keep_trajectory: bool = False) -> tuple[RolloutMetrics, Trajectory | None]:
    """Roll out a batch of candidates (Plant and Gains fields 1-d, batch axis first).

    Friction and Limits fields may be scalars (shared) or batch arrays. The arithmetic dtype is
    plant.m_m's (float32 is the fast path). Candidate i's sensor noise is drawn from
    fold_in(key(seed), i): the same seed gives the same bytes whatever the batch holds around it.
    Returns batched RolloutMetrics and, with keep_trajectory (meant for a few candidates), a
    Trajectory with arrays of shape (batch, samples).
    """
    n = int(np.shape(plant.m_m)[0])
    dtype = np.asarray(plant.m_m).dtype if not isinstance(plant.m_m, jax.Array) else plant.m_m.dtype

    def batch(x):
        a = jnp.asarray(x, dtype)
        return jnp.broadcast_to(a, (n,)) if a.ndim == 0 else a

    friction = dataclasses.replace(friction, coulomb_N=batch(friction.coulomb_N),
                                   stiction_N=batch(friction.stiction_N))
    limits = dataclasses.replace(limits, spring_travel_m=batch(limits.spring_travel_m))
    base = jax.random.key(seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.arange(n))
    return _rollout_batched(plant, gains, scenario, controller, friction, sensor, limits, keys,
                            keep_trajectory=keep_trajectory)
