"""The rollout's input and output records: friction, sensor, limits, the load on the spring's
output, the drive train between motor and spring (backlash, a nonlinear spring), and what a
rollout measures. PyTrees: numeric fields that may differ per candidate are data, the rest
static. Units: SI (rotary designs: kg m², N m, rad); the unit is in every field's name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial

import jax
import numpy as np

from ._types import Array, Scalar
from .sampled import require_finite as _finite
from .spring_table import SpringTable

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


@partial(jax.tree_util.register_dataclass,
         data_fields=["mass_kg", "stiffness_N_per_m", "damping_N_s_per_m"], meta_fields=[])
@dataclass(frozen=True)
class Load:
    """A mass on the spring's output, tied to its environment (the load-coupled scenarios).

    mass_kg: load mass m_l [kg] (rotary: kg m²), > 0
    stiffness_N_per_m: environment stiffness k_e [N/m] (rotary: N m/rad), ≥ 0; 0 = a free mass
        (the fixed load of the other scenarios is the limit k_e → ∞)
    damping_N_s_per_m: environment damping b_e [N s/m] (rotary: N m s/rad), ≥ 0
    Fields may be batched arrays (one value per candidate).
    """

    mass_kg: Scalar = 1.0
    stiffness_N_per_m: Scalar = 0.0
    damping_N_s_per_m: Scalar = 0.0

    def __post_init__(self) -> None:
        for name, positive in (("mass_kg", True), ("stiffness_N_per_m", False),
                               ("damping_N_s_per_m", False)):
            v = getattr(self, name)
            if _is_concrete(v):
                a = np.asarray(v, dtype=float)
                ok = np.all(np.isfinite(a)) and (np.all(a > 0) if positive else np.all(a >= 0))
                if not ok:
                    kind = "positive" if positive else "non-negative"
                    raise ValueError(f"Load.{name} must be finite and {kind}, got {v!r}")


@partial(jax.tree_util.register_dataclass, data_fields=["backlash_m", "spring"],
         meta_fields=["has_backlash"])
@dataclass(frozen=True)
class Drivetrain:
    """What sits between the motor mass and the load besides a linear spring.

    backlash_m: total transmission backlash b at the spring's side [m] (rotary: rad), ≥ 0: a
        deadband of width b in series with the spring (sea_opt.spring_table); may be batched.
        Reflect a catalog figure with `backlash_at_output` first.
    spring: a nonlinear spring (SpringTable) in place of the plant's linear k_s, or None. The
        plant's k_s then serves the linear checks only (sampled-loop radius, gain rules, the
        force quantum of a deflection sensor): give the table's small-signal stiffness there.
    has_backlash (static): whether the deadband is modelled; derived from backlash_m when it
        is a plain number (an all-zero backlash leaves the rollout exactly as without).
    """

    backlash_m: Scalar = 0.0
    spring: SpringTable | None = None
    has_backlash: bool | None = None

    def __post_init__(self) -> None:
        v = self.backlash_m
        if _is_concrete(v):
            a = np.asarray(v, dtype=float)
            if not (np.all(np.isfinite(a)) and np.all(a >= 0)):
                raise ValueError(f"Drivetrain.backlash_m must be finite and non-negative, "
                                 f"got {v!r}")
            if self.has_backlash is None:
                object.__setattr__(self, "has_backlash", bool(np.any(a > 0)))
        elif self.has_backlash is None:
            object.__setattr__(self, "has_backlash", True)

    @property
    def active(self) -> bool:
        """Whether the spring path differs from the linear k_s (static)."""
        return bool(self.has_backlash) or self.spring is not None


ARCMIN_RAD = math.pi / (180.0 * 60.0)


def backlash_at_output(backlash_arcmin: float, lead_m: float | None = None) -> float:
    """A gearbox's backlash [arcmin, at its output shaft, as catalogs print it] at the spring:
    in rad for a rotary actuator (the spring on the gearbox output), or through a ballscrew of
    lead [m/rev] after the gearbox: the nut's axial play lead · angle/2π [m]."""
    rad = backlash_arcmin * ARCMIN_RAD
    return rad if lead_m is None else rad * lead_m / (2.0 * math.pi)
