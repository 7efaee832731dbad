"""Component records (motor, transmission, spring) and their lumping into the paper's plant.

The paper's model (Robinson et al. 1999, Fig. 2) is a mass m_m with viscous friction b_m,
driven by a motor force F_m and connected to the load through a spring k_s. Real components
map onto it through the transmission reduction N [rad/m] (ballscrew: N = 2π/lead; rotary
gearbox: N = gear ratio, dimensionless, and the plant is then in rotary units):

    m_m   = e · (J_rotor + J_transmission) · N² + m_out + f_spring · m_spring   [kg]
    b_m   = e · b_rotor · N² + b_transmission                                   [N s/m]
    F_sat = η_F · τ_peak · N                                                    [N]
    F_cont= η · τ_cont · N                                                      [N]
    V_sat = ω_no-load / N                                                       [m/s]

Efficiency by direction (`lump(..., direction=)`): the rotor's torque balance τ − J θ̈ = τ_in
with the output force F = η N τ_in (driving: power flows motor → load) gives
F = η N τ − η J N² ẍ, so the driving plant has e = η and η_F = η; back-driven (power flows
load → motor) τ_in = η′ F/N gives F = (J N² ẍ − N τ)/η′, so e = η_F = 1/η′. The default
`kinetic` direction is the efficiency-free kinetic-energy equivalent e = 1 with η_F = η (the
plant every sweep uses; docs/catalog.md states the error this makes in the LFB and impedance).
A lossy transmission's dry friction grows with the force it carries: `transmission_friction_N`.

f_spring = 1/3 is Rayleigh's effective-mass fraction for a spring with one end fixed (the load
end, in the paper's fixed-load case); set it to 0 to lump the motor and nut alone. With a
gearbox the plant's "mass" is a rotary inertia [kg m²]: the spring then needs its own rotary
inertia (`Spring.rotary_inertia_kg_m2`), else lump refuses a nonzero f_spring · m_spring.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from ._types import TWO_PI, pytree_dataclass

if TYPE_CHECKING:
    import jax

SPRING_EFFECTIVE_MASS_FRACTION = 1.0 / 3.0


def _check_positive(owner: str, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"{owner}.{name} must be a positive finite number, got {value!r}")


def _check_non_negative(owner: str, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        raise ValueError(f"{owner}.{name} must be a non-negative finite number, got {value!r}")


def _check_efficiency(owner: str, name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and 0 < value <= 1):
        raise ValueError(f"{owner}.{name} must lie in (0, 1], got {value!r}")


@dataclass(frozen=True)
class Motor:
    """A brushless motor, as its datasheet gives it (SI units).

    rotor_inertia_kg_m2: rotor inertia J_rotor [kg m²]
    torque_constant_N_m_per_A: K_t [N m/A]
    peak_torque_N_m, continuous_torque_N_m: torque limits at the shaft [N m]
    no_load_speed_rad_s: no-load speed at rated voltage [rad/s]
    mass_kg: motor mass [kg]
    viscous_friction_N_m_s_per_rad: rotor viscous friction b_rotor [N m s/rad], default 0
    """

    name: str
    rotor_inertia_kg_m2: float
    torque_constant_N_m_per_A: float
    peak_torque_N_m: float
    continuous_torque_N_m: float
    no_load_speed_rad_s: float
    mass_kg: float
    viscous_friction_N_m_s_per_rad: float = 0.0

    def __post_init__(self) -> None:
        for f in ("rotor_inertia_kg_m2", "torque_constant_N_m_per_A", "peak_torque_N_m",
                  "continuous_torque_N_m", "no_load_speed_rad_s", "mass_kg"):
            _check_positive("Motor", f, getattr(self, f))
        _check_non_negative("Motor", "viscous_friction_N_m_s_per_rad",
                            self.viscous_friction_N_m_s_per_rad)
        if self.continuous_torque_N_m > self.peak_torque_N_m:
            raise ValueError(
                f"Motor.continuous_torque_N_m ({self.continuous_torque_N_m}) exceeds "
                f"Motor.peak_torque_N_m ({self.peak_torque_N_m})")


def voltage_limited_torque_N_m(speed_rad_s: float, torque_constant_N_m_per_A: float,
                               terminal_resistance_ohm: float, bus_voltage_V: float) -> float:
    """K_t (V − K_t ω)/R [N m]: the torque a bus of V [V] drives at speed ω [rad/s] through
    the winding resistance R [Ω], with the back-EMF constant K_e = K_t (SI). The straight
    torque-speed line from stall K_t V/R to no-load V/K_t (driving quadrant)."""
    k = torque_constant_N_m_per_A
    return k * (bus_voltage_V - k * speed_rad_s) / terminal_resistance_ohm


def motor_envelope(motor: Motor, bus_voltage_V: float,
                   terminal_resistance_ohm: float | None = None,
                   current_limit_A: float | None = None) -> tuple[float, float]:
    """(τ_0 [N m], ω_0 [rad/s]) of the one straight line eq 12 draws for this motor and drive.

    The driving-quadrant envelope is min(τ_peak, K_t I_max, K_t (V − K_t ω)/R): the motor's
    torque rating, the drive's current limit and the bus voltage's torque-speed line. Eq 12
    allows one line τ_0 (1 − ω/ω_0); with ω_0 = V/K_t (the voltage line's own no-load speed,
    not a printed speed) and τ_0 = the envelope at ω = 0, that line lies on or under the
    envelope at every speed (it is the chord under both the flat limits and the voltage line,
    which share ω_0), so the paper's model stays conservative. R None: the voltage line's stall
    end is not known and τ_0 is min(τ_peak, K_t I_max).
    """
    _check_positive("motor_envelope", "bus_voltage_V", bus_voltage_V)
    k = motor.torque_constant_N_m_per_A
    tau0 = motor.peak_torque_N_m
    if current_limit_A is not None:
        _check_positive("motor_envelope", "current_limit_A", current_limit_A)
        tau0 = min(tau0, k * current_limit_A)
    if terminal_resistance_ohm is not None:
        _check_positive("motor_envelope", "terminal_resistance_ohm", terminal_resistance_ohm)
        tau0 = min(tau0, voltage_limited_torque_N_m(0.0, k, terminal_resistance_ohm,
                                                    bus_voltage_V))
    return tau0, bus_voltage_V / k


@dataclass(frozen=True)
class Ballscrew:
    """A ballscrew: rotary motor motion to linear nut motion.

    lead_m: travel per revolution [m/rev]; reduction N = 2π/lead [rad/m]
    efficiency: forward (driving) efficiency η in (0, 1]
    backdrive_efficiency: back-driven efficiency η′ in (0, 1] (None: equal to η)
    inertia_kg_m2: screw shaft inertia about its axis [kg m²]
    nut_mass_kg: translating mass of the nut and what moves with it [kg]
    mass_kg: total screw assembly mass [kg]
    viscous_friction_N_s_per_m: linear viscous friction at the nut [N s/m], default 0
    """

    name: str
    lead_m: float
    efficiency: float
    inertia_kg_m2: float
    nut_mass_kg: float
    mass_kg: float
    viscous_friction_N_s_per_m: float = 0.0
    backdrive_efficiency: float | None = None

    def __post_init__(self) -> None:
        _check_positive("Ballscrew", "lead_m", self.lead_m)
        _check_efficiency("Ballscrew", "efficiency", self.efficiency)
        if self.backdrive_efficiency is not None:
            _check_efficiency("Ballscrew", "backdrive_efficiency", self.backdrive_efficiency)
        for f in ("inertia_kg_m2", "nut_mass_kg", "viscous_friction_N_s_per_m"):
            _check_non_negative("Ballscrew", f, getattr(self, f))
        _check_positive("Ballscrew", "mass_kg", self.mass_kg)

    @property
    def reduction(self) -> float:
        """N = 2π/lead [rad/m]."""
        return TWO_PI / self.lead_m

    @property
    def output_mass_kg(self) -> float:
        return self.nut_mass_kg

    @property
    def output_viscous_friction(self) -> float:
        return self.viscous_friction_N_s_per_m


@dataclass(frozen=True)
class Gearbox:
    """A rotary reduction (planetary, harmonic, belt) for a rotary SEA.

    ratio: input speed / output speed N [-]
    efficiency: forward efficiency η in (0, 1]
    backdrive_efficiency: back-driven efficiency η′ in (0, 1] (None: equal to η)
    inertia_kg_m2: gearbox inertia seen at its input (motor) side [kg m²]
    mass_kg: gearbox mass [kg]
    output_inertia_kg_m2: inertia moving with the output stage [kg m²], default 0
    """

    name: str
    ratio: float
    efficiency: float
    inertia_kg_m2: float
    mass_kg: float
    output_inertia_kg_m2: float = 0.0
    viscous_friction_N_m_s_per_rad: float = 0.0
    backdrive_efficiency: float | None = None

    def __post_init__(self) -> None:
        _check_positive("Gearbox", "ratio", self.ratio)
        _check_efficiency("Gearbox", "efficiency", self.efficiency)
        if self.backdrive_efficiency is not None:
            _check_efficiency("Gearbox", "backdrive_efficiency", self.backdrive_efficiency)
        for f in ("inertia_kg_m2", "output_inertia_kg_m2", "viscous_friction_N_m_s_per_rad"):
            _check_non_negative("Gearbox", f, getattr(self, f))
        _check_positive("Gearbox", "mass_kg", self.mass_kg)

    @property
    def reduction(self) -> float:
        return self.ratio

    @property
    def output_mass_kg(self) -> float:
        return self.output_inertia_kg_m2

    @property
    def output_viscous_friction(self) -> float:
        return self.viscous_friction_N_m_s_per_rad


Transmission = Ballscrew | Gearbox


@dataclass(frozen=True)
class Spring:
    """The series spring.

    k_s_N_per_m: stiffness [N/m] (rotary: N m/rad)
    mass_kg: spring mass [kg]
    max_deflection_m: travel before the spring bottoms out [m] (rotary: rad)
    rotary_inertia_kg_m2: inertia of a rotary spring about the joint axis [kg m²] (None: not
    known; a gearbox plant then cannot take a share of the spring's mass)
    """

    k_s_N_per_m: float
    mass_kg: float
    max_deflection_m: float
    rotary_inertia_kg_m2: float | None = None

    def __post_init__(self) -> None:
        _check_positive("Spring", "k_s_N_per_m", self.k_s_N_per_m)
        _check_non_negative("Spring", "mass_kg", self.mass_kg)
        _check_positive("Spring", "max_deflection_m", self.max_deflection_m)
        if self.rotary_inertia_kg_m2 is not None:
            _check_non_negative("Spring", "rotary_inertia_kg_m2", self.rotary_inertia_kg_m2)


def _is_concrete(x) -> bool:
    """True for plain numbers and NumPy arrays (validated); False for tracers and placeholders."""
    return isinstance(x, int | float | np.ndarray | np.generic)


@pytree_dataclass
@dataclass(frozen=True)
class Plant:
    """The paper's lumped plant (Fig. 2), SI units; fields may be scalars or batched arrays.

    m_m: dynamic (reflected) mass [kg]; b_m: viscous friction [N s/m]; k_s: spring [N/m];
    F_sat: motor force limit through the transmission [N]; V_sat: no-load speed at the output
    [m/s]. A PyTree, so it passes through jit and vmap. Concrete values are validated.
    """

    m_m: float | jax.Array
    b_m: float | jax.Array
    k_s: float | jax.Array
    F_sat: float | jax.Array
    V_sat: float | jax.Array

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not _is_concrete(value):
                continue
            arr = np.asarray(value, dtype=float)
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"Plant.{f.name} must be finite")
            if f.name == "b_m":
                if np.any(arr < 0):
                    raise ValueError("Plant.b_m must be non-negative")
            elif np.any(arr <= 0):
                raise ValueError(f"Plant.{f.name} must be positive")


@dataclass(frozen=True)
class Actuator:
    """A (motor, transmission, spring) choice and the figures derived from it."""

    motor: Motor
    transmission: Transmission
    spring: Spring
    spring_effective_mass_fraction: float = field(default=SPRING_EFFECTIVE_MASS_FRACTION)

    def __post_init__(self) -> None:
        f = self.spring_effective_mass_fraction
        if not (math.isfinite(f) and 0 <= f <= 1):
            raise ValueError(f"Actuator.spring_effective_mass_fraction must lie in [0, 1], got {f}")

    @property
    def plant(self) -> Plant:
        return lump(self.motor, self.transmission, self.spring, self.spring_effective_mass_fraction)

    @property
    def continuous_force_N(self) -> float:
        t = self.transmission
        return t.efficiency * self.motor.continuous_torque_N_m * t.reduction

    @property
    def mass_kg(self) -> float:
        return self.motor.mass_kg + self.transmission.mass_kg + self.spring.mass_kg


DIRECTIONS = ("kinetic", "driving", "backdriven")
"""How `lump` applies efficiency (module docstring)."""


def _spring_share(transmission: Transmission, spring: Spring, fraction: float) -> float:
    """f_spring × the spring's mass [kg] (ballscrew) or rotary inertia [kg m²] (gearbox)."""
    if isinstance(transmission, Ballscrew):
        return fraction * spring.mass_kg
    if spring.rotary_inertia_kg_m2 is not None:
        return fraction * spring.rotary_inertia_kg_m2
    if fraction > 0 and spring.mass_kg > 0:
        raise ValueError(
            "lump: a gearbox plant is rotary (m_m in kg m²) and the spring's mass "
            f"({spring.mass_kg} kg) is not an inertia: give Spring.rotary_inertia_kg_m2 or set "
            "spring_effective_mass_fraction = 0")
    return 0.0


def lump(motor: Motor, transmission: Transmission, spring: Spring,
         spring_effective_mass_fraction: float = SPRING_EFFECTIVE_MASS_FRACTION,
         direction: str = "kinetic") -> Plant:
    """Map components onto the paper's plant through the reduction N (see module docstring).

    direction: 'kinetic' (e = 1, F_sat = η τ N: the sweeps' plant), 'driving' (e = η_F = η)
    or 'backdriven' (e = η_F = 1/η′).
    """
    if direction not in DIRECTIONS:
        raise ValueError(f"lump: direction must be one of {', '.join(DIRECTIONS)}, "
                         f"got {direction!r}")
    n = transmission.reduction
    eta = transmission.efficiency
    eta_back = (transmission.backdrive_efficiency
                if transmission.backdrive_efficiency is not None else eta)
    scale, force_eff = {"kinetic": (1.0, eta), "driving": (eta, eta),
                        "backdriven": (1.0 / eta_back, 1.0 / eta_back)}[direction]
    m_m = (scale * (motor.rotor_inertia_kg_m2 + transmission.inertia_kg_m2) * n**2
           + transmission.output_mass_kg
           + _spring_share(transmission, spring, spring_effective_mass_fraction))
    b_m = scale * motor.viscous_friction_N_m_s_per_rad * n**2 + transmission.output_viscous_friction
    f_sat = force_eff * motor.peak_torque_N_m * n
    v_sat = motor.no_load_speed_rad_s / n
    return Plant(m_m=float(m_m), b_m=float(b_m), k_s=float(spring.k_s_N_per_m),
                 F_sat=float(f_sat), V_sat=float(v_sat))


def transmission_friction_N(force_N: float, efficiency: float) -> float:
    """(1 − η)|F| [N] (rotary: N m): the dry friction a transmission of efficiency η adds when
    it carries F, the loss that makes F_out = η F_in (135 N at 1350 N for η = 0.9)."""
    _check_efficiency("transmission_friction_N", "efficiency", efficiency)
    return (1.0 - efficiency) * abs(force_N)
