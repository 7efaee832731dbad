"""A rotary SEA driven through a periodic task, for ONE candidate: motion, torque, current,
power, energy per cycle and winding temperature; the task's margins and objectives.

The spring sits between the transmission output and the joint. With the spring torque equal to
the joint torque τ_l and compliance c = 1/k_s [rad/(N m)], the motor follows

    θ_m = N (θ_l + c τ_l),   ω_m = N (ω_l + c τ̇_l),   α_m = N (α_l + c τ̈_l)

and must supply (all at the motor shaft, SI)

    τ_m = J α_m + b ω_m + τ_C sign(ω_m) + (τ_l / N) · (1/η_f  if τ_l ω_m ≥ 0 else η_b)

J: rotor + transmission inertia at the motor side [kg m²]; b: viscous friction [N m s/rad];
τ_C: Coulomb friction [N m]; η_f, η_b: transmission efficiency when the motor drives the load
and when the load drives the motor (efficiency by quadrant). With `quadrant_efficiency=False`
the load term is τ_l/(N η_f) in every quadrant (the model whose energy is a convex quadratic
in c; sea_opt.compliance). Electrical side (a brushless motor as a DC motor, K_e = K_t in SI):

    i = τ_m / K_t,   V = R i + K_t ω_m,   P_cu = R i²,   P_el = V i = P_cu + τ_m ω_m

Energy per cycle: period × mean(P_el) with regeneration, period × mean(max(P_el, 0)) without.
Winding temperature: one thermal node with resistance R_th [K/W] to ambient and time
constant τ_w [s], C dT/dt = P_cu − (T − T_amb)/R_th, in its periodic steady state
(T = T_amb + R_th · P_cu filtered by 1/(1 + jωτ_w), harmonic by harmonic).

Limits (margins g ≤ 0 feasible, dimensionless): task_peak_torque max|τ_m| against
min(τ_peak, K_t I_max); task_voltage max|V| against the bus voltage (the torque-speed line
τ ≤ K_t (V_bus − K_t ω)/R in the driving quadrant); task_thermal the peak winding temperature
rise against T_max − T_amb; task_spring_deflection max|c τ_l| against the spring's travel.
Several profiles (speeds) must all be met: each margin is the worst over the profiles.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from ._types import Array
from .task_config import TASK_CONSTRAINTS, TASK_OBJECTIVES
from .task_profile import Profile

__all__ = ["TASK_CONSTRAINTS", "TASK_OBJECTIVES", "Drive", "Profiles", "evaluate",
           "evaluate_one", "stack_profiles", "trajectories"]

@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Drive:
    """What the task needs of one (motor, transmission) pair, at the motor side, SI.

    Fields are scalars for one pair or arrays with the pair axis first:
    ratio N [-]; efficiency_forward η_f, efficiency_backward η_b [-]; inertia J [kg m²];
    viscous b [N m s/rad]; coulomb τ_C [N m]; torque_constant K_t [N m/A]; resistance R [Ω];
    bus_voltage [V]; current_limit I_max [A]; peak_torque τ_peak [N m];
    thermal_resistance R_th [K/W]; winding_time_constant τ_w [s]; ambient_C, winding_max_C
    [°C]; max_deflection [rad] (spring travel; inf for none).
    """

    ratio: Array
    efficiency_forward: Array
    efficiency_backward: Array
    inertia: Array
    viscous: Array
    coulomb: Array
    torque_constant: Array
    resistance: Array
    bus_voltage: Array
    current_limit: Array
    peak_torque: Array
    thermal_resistance: Array
    winding_time_constant: Array
    ambient_C: Array
    winding_max_C: Array
    max_deflection: Array

    def take(self, i) -> Drive:
        """Pair i (an index or index array) of a batched Drive."""
        return jax.tree_util.tree_map(lambda x: x[i], self)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Profiles:
    """P task profiles of n samples each, stacked (P, n), SI; period [s] shape (P,)."""

    angle: Array
    velocity: Array
    acceleration: Array
    torque: Array
    torque_rate: Array
    torque_accel: Array
    period: Array


def stack_profiles(profiles: list[Profile], dtype=jnp.float64) -> Profiles:
    """Stack profiles with the same sample count into one Profiles record."""
    n = {p.samples for p in profiles}
    if len(n) != 1:
        raise ValueError(f"task profiles must have one sample count, got {sorted(n)}")

    def s(f):
        return jnp.asarray(np.stack([getattr(p, f) for p in profiles]), dtype=dtype)

    return Profiles(angle=s("angle"), velocity=s("velocity"), acceleration=s("acceleration"),
                    torque=s("torque"), torque_rate=s("torque_rate"),
                    torque_accel=s("torque_accel"),
                    period=jnp.asarray([p.period_s for p in profiles], dtype=dtype))


def periodic_first_order(x: Array, period: Array, time_constant: Array) -> Array:
    """Periodic steady state of y + τ dy/dt = x over one period of equally spaced samples
    (x: the trigonometric interpolant of the samples), harmonic by harmonic."""
    n = x.shape[-1]
    w = (2.0 * jnp.pi / period) * jnp.arange(n // 2 + 1, dtype=x.dtype)
    h = 1.0 / (1.0 + 1j * w * time_constant)
    return jnp.fft.irfft(jnp.fft.rfft(x) * h, n=n)


def spring_motion(d: Drive, deflection, deflection_rate, deflection_accel, angle, velocity,
                  acceleration, torque, quadrant_efficiency: bool | Array = True
                  ) -> dict[str, Array]:
    """Time series of ONE candidate on ONE profile for any series spring, given its deflection
    δ(t) [rad] and two derivatives: θ_m = N(θ_l + δ) and the model of the module docstring
    (SI). `quadrant_efficiency` (bool, may be a traced 0-d array) picks the load model."""
    n_ = d.ratio
    theta_m = n_ * (angle + deflection)
    omega_m = n_ * (velocity + deflection_rate)
    alpha_m = n_ * (acceleration + deflection_accel)
    backdriven = jnp.logical_and(quadrant_efficiency, torque * omega_m < 0)
    load = (torque / n_) * jnp.where(backdriven, d.efficiency_backward,
                                     1.0 / d.efficiency_forward)
    tau_m = d.inertia * alpha_m + d.viscous * omega_m + d.coulomb * jnp.sign(omega_m) + load
    current = tau_m / d.torque_constant
    copper = d.resistance * current * current
    voltage = d.resistance * current + d.torque_constant * omega_m
    return {"deflection": deflection, "motor_angle": theta_m, "motor_speed": omega_m,
            "motor_acceleration": alpha_m, "motor_torque": tau_m, "current": current,
            "voltage": voltage, "copper_loss": copper, "electrical_power": voltage * current,
            "mechanical_power": tau_m * omega_m}


def trajectories(d: Drive, k_s: Array, angle, velocity, acceleration, torque, torque_rate,
                 torque_accel, quadrant_efficiency: bool | Array = True) -> dict[str, Array]:
    """Time series of ONE candidate with a linear spring k_s [N m/rad] (δ = τ_l/k_s) on ONE
    profile (arrays of n samples): see `spring_motion`."""
    c = 1.0 / k_s
    return spring_motion(d, c * torque, c * torque_rate, c * torque_accel, angle, velocity,
                         acceleration, torque, quadrant_efficiency)


def profile_summary(d: Drive, k_s: Array, angle, velocity, acceleration, torque, torque_rate,
                    torque_accel, period, quadrant_efficiency: bool = True) -> dict[str, Array]:
    """Scalar figures of ONE candidate on ONE profile (SI; temperatures in °C)."""
    tr = trajectories(d, k_s, angle, velocity, acceleration, torque, torque_rate,
                      torque_accel, quadrant_efficiency)
    return motion_summary(d, tr, period)


def motion_summary(d: Drive, tr: dict[str, Array], period: Array) -> dict[str, Array]:
    """Scalar figures of ONE candidate's time series `tr` (`spring_motion`) over one period."""
    p_el = tr["electrical_power"]
    rise = d.thermal_resistance * periodic_first_order(tr["copper_loss"], period,
                                                       d.winding_time_constant)
    peaks = ("peak_torque", "peak_speed", "peak_voltage", "peak_deflection",
             "peak_electrical_power", "peak_mechanical_power")
    sums = ("energy_regen", "energy_no_regen", "mean_square_current")
    values = (jnp.abs(tr["motor_torque"]), jnp.abs(tr["motor_speed"]), jnp.abs(tr["voltage"]),
              jnp.abs(tr["deflection"]), p_el, jnp.abs(tr["mechanical_power"]),
              p_el, jnp.maximum(p_el, 0.0), tr["current"] ** 2)
    r = dict(zip(peaks + sums, _max_and_sum(values, len(peaks)), strict=True))
    n = p_el.shape[-1]
    ms = r.pop("mean_square_current") / n
    return {**{k: r[k] for k in peaks},
            "peak_temperature": d.ambient_C + jnp.max(rise),
            "energy_regen": period * r["energy_regen"] / n,
            "energy_no_regen": period * r["energy_no_regen"] / n,
            "rms_current": jnp.sqrt(ms),
            "rms_torque": d.torque_constant * jnp.sqrt(ms),
            "copper_energy": period * d.resistance * ms}


def _max_and_sum(values: tuple[Array, ...], n_max: int) -> tuple[Array, ...]:
    """Maxima of the first n_max arrays and sums of the rest, over the last axis, in one
    pass (one variadic reduction reads every sample once)."""
    dtype = values[0].dtype
    init = tuple(jnp.asarray(-jnp.inf if j < n_max else 0.0, dtype=dtype)
                 for j in range(len(values)))

    def combine(a, b):
        return tuple(jnp.maximum(x, y) if j < n_max else x + y
                     for j, (x, y) in enumerate(zip(a, b, strict=True)))

    return tuple(jax.lax.reduce(values, init, combine, (values[0].ndim - 1,)))


def summary(d: Drive, k_s: Array, prof: Profiles,
            quadrant_efficiency: bool = True) -> dict[str, Array]:
    """Figures of ONE candidate on every profile (each value has shape (P,))."""
    one = jax.vmap(profile_summary, in_axes=(None, None, 0, 0, 0, 0, 0, 0, 0, None))
    return one(d, k_s, prof.angle, prof.velocity, prof.acceleration, prof.torque,
               prof.torque_rate, prof.torque_accel, prof.period, quadrant_efficiency)


def margins(d: Drive, s: dict[str, Array]) -> Array:
    """The task's margins (TASK_CONSTRAINTS order) from `summary` of ONE candidate."""
    torque_limit = jnp.minimum(d.peak_torque, d.torque_constant * d.current_limit)
    rise_allowed = d.winding_max_C - d.ambient_C
    return jnp.stack([
        jnp.max(s["peak_torque"]) / torque_limit - 1.0,
        jnp.max(s["peak_voltage"]) / d.bus_voltage - 1.0,
        (jnp.max(s["peak_temperature"]) - d.ambient_C) / rise_allowed - 1.0,
        jnp.where(jnp.isinf(d.max_deflection), -jnp.inf,
                  jnp.max(s["peak_deflection"]) / d.max_deflection - 1.0),
    ])


def objectives(s: dict[str, Array]) -> dict[str, Array]:
    """The task objectives of ONE candidate from its `summary` (see TASK_OBJECTIVES)."""
    return {"task_energy_per_cycle": jnp.mean(s["energy_regen"]),
            "task_energy_per_cycle_no_regen": jnp.mean(s["energy_no_regen"]),
            "task_peak_electrical_power": jnp.max(s["peak_electrical_power"]),
            "task_rms_current": jnp.max(s["rms_current"])}


def evaluate_one(d: Drive, k_s: Array, prof: Profiles, quadrant_efficiency: bool = True):
    """(margins, objectives, summary) of ONE candidate."""
    s = summary(d, k_s, prof, quadrant_efficiency)
    return margins(d, s), objectives(s), s


def evaluate(d: Drive, k_s: Array, prof: Profiles, quadrant_efficiency: bool = True):
    """Batched `evaluate_one`: Drive fields and k_s with the candidate axis first."""
    return _evaluate_batched(d, k_s, prof, jnp.asarray(quadrant_efficiency))


@jax.jit
def _evaluate_batched(d, k_s, prof, quadrant):
    return jax.vmap(evaluate_one, in_axes=(0, 0, None, None))(d, k_s, prof, quadrant)
