"""The design space: (motor × transmission) × k_s × gains, enumerated by flat index in chunks.

A candidate is a flat index i into the cartesian product with shape
(n_combos, n_k, n_g1, n_g2), combos = motor × transmission (slowest), then k_s, then the two
gain axes: (ω_c, ζ_c) when gains come from targets (eqs 19-20), or (K_p, K_d) on a grid.
Nothing of size N is ever built: `decode` turns a chunk of indices into per-candidate values
inside the jitted kernel, so memory is bounded by the chunk whatever N is.

Per combo the lumped quantities that do not depend on k_s or the gains are precomputed with
`sea_opt.hardware.lump` (efficiency explicit): m_m [kg], b_m [N s/m], F_sat [N], V_sat [m/s],
continuous force F_cont [N] and actuator mass [kg] (motor + transmission + spring).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from .constraints import RATING_FIELDS, Ratings
from .hardware import Ballscrew, Gearbox, Motor, Spring, lump
from .task import Drive, stack_profiles
from .task_config import TaskData

COMBO_FIELDS = ("m_m", "b_m", "F_sat", "V_sat", "F_cont", "mass", "reduction", "k_t",
                "spring_mass_coeff", "spring_mass_fraction") + RATING_FIELDS
"""Per-combo arrays, SI: kg, N s/m, N, m/s, N, kg (rotary: kg m², N m s/rad, N m, rad/s);
reduction N; k_t the transmission's stiffness at the output [N/m] (inf: rigid);
spring_mass_coeff c [kg N/m] of the spring-mass model m_spring = c/k_s (0: the spring's mass
is the fixed part in `mass`); spring_mass_fraction: share of m_spring in m_m; then the
transmission's ratings at the output (sea_opt.constraints.Ratings, inf: unrated)."""

UNBOUNDED_FIELDS = ("k_t",) + RATING_FIELDS
"""Combo fields for which +inf is meaningful (rigid transmission, no rating)."""


@dataclass(frozen=True)
class Combo:
    """One (motor, transmission) pair and its lumped, k_s-independent figures (SI)."""

    motor: str
    transmission: str
    reduction: float
    """N [rad/m] for a ballscrew (2π/lead), the ratio [-] for a gearbox."""
    lead_mm: float | None
    m_m: float
    b_m: float
    F_sat: float
    V_sat: float
    F_cont: float
    mass: float
    k_t: float = math.inf
    spring_mass_coeff: float = 0.0
    spring_mass_fraction: float = 0.0
    repeated_peak: float = math.inf
    momentary_peak: float = math.inf
    average_load: float = math.inf
    max_speed: float = math.inf
    average_speed: float = math.inf
    buckling: float = math.inf
    dynamic_load: float = math.inf


@dataclass(frozen=True)
class DesignSpace:
    """The swept grid. combos: the (motor, transmission) pairs; k_s [N/m] log-spaced;
    gain axes: (ω_c [rad/s], ζ_c [-]) when gain_mode == 'targets', (K_p [-], K_d [s]) when
    'grid'."""

    combos: tuple[Combo, ...]
    k_s: np.ndarray
    gain_mode: str
    g1: np.ndarray
    g2: np.ndarray
    combo_arrays: dict[str, np.ndarray] = field(repr=False, default_factory=dict)
    task: TaskData | None = field(repr=False, default=None)
    """The study's [task] (per-pair drive figures and profiles), or None."""

    def __post_init__(self) -> None:
        if self.gain_mode not in ("targets", "grid"):
            raise ValueError(f"gain_mode must be 'targets' or 'grid', got {self.gain_mode!r}")
        if not self.combos:
            raise ValueError("the design space has no (motor, transmission) pair")
        arrays = {f: np.array([getattr(c, f) for c in self.combos], dtype=np.float64)
                  for f in COMBO_FIELDS}
        object.__setattr__(self, "combo_arrays", arrays)

    @property
    def shape(self) -> tuple[int, int, int, int]:
        return (len(self.combos), self.k_s.size, self.g1.size, self.g2.size)

    @property
    def size(self) -> int:
        return int(np.prod(self.shape, dtype=np.int64))

    def unravel(self, index: np.ndarray) -> tuple[np.ndarray, ...]:
        """(combo, k, g1, g2) indices of flat candidate indices (host side)."""
        return np.unravel_index(np.asarray(index, dtype=np.int64), self.shape)


def log_grid(lo: float, hi: float, count: int) -> np.ndarray:
    """`count` log-spaced values from lo to hi (both > 0); one value gives [lo]."""
    if count == 1:
        return np.array([lo], dtype=np.float64)
    return np.geomspace(lo, hi, count)


STEEL_DENSITY_KG_M3 = 7850.0
"""Screw shaft density for inertia and mass from diameter and length (solid steel cylinder)."""


def screw(lead_mm: float, efficiency: float, diameter_mm: float, length_mm: float,
          nut_mass_kg: float, viscous_N_s_per_m: float = 0.0) -> Ballscrew:
    """A ballscrew whose shaft inertia and mass follow from a solid steel cylinder:
    J = ρ π d⁴ L / 32 [kg m²], mass = ρ π d² L / 4 [kg] (+ nut)."""
    d = diameter_mm * 1e-3
    length = length_mm * 1e-3
    inertia = STEEL_DENSITY_KG_M3 * math.pi * d**4 * length / 32.0
    mass = STEEL_DENSITY_KG_M3 * math.pi * d**2 * length / 4.0 + nut_mass_kg
    return Ballscrew(name=f"lead {lead_mm:g} mm", lead_m=lead_mm * 1e-3, efficiency=efficiency,
                     inertia_kg_m2=inertia, nut_mass_kg=nut_mass_kg, mass_kg=mass,
                     viscous_friction_N_s_per_m=viscous_N_s_per_m)


def make_combo(motor: Motor, transmission: Ballscrew | Gearbox, spring: Spring,
               spring_fraction: float, lead_mm: float | None, *,
               ratings: dict[str, float] | None = None, k_t: float = math.inf,
               spring_mass_coeff: float = 0.0) -> Combo:
    """Lump one pair with `hardware.lump` (k_s of `spring` is irrelevant to every field).

    ratings: output-side `constraints.Ratings` fields (missing: inf); k_t: the transmission's
    stiffness at the output [N/m or N m/rad]; spring_mass_coeff [kg N/m]: see COMBO_FIELDS.
    """
    plant = lump(motor, transmission, spring, spring_fraction)
    n = transmission.reduction
    extra = dict(ratings or {})
    bad = [k for k in extra if k not in RATING_FIELDS]
    if bad:
        raise ValueError(f"make_combo: unknown rating(s) {bad}")
    return Combo(motor=motor.name, transmission=transmission.name, reduction=float(n),
                 lead_mm=lead_mm, m_m=plant.m_m, b_m=plant.b_m, F_sat=plant.F_sat,
                 V_sat=plant.V_sat,
                 F_cont=float(transmission.efficiency * motor.continuous_torque_N_m * n),
                 mass=float(motor.mass_kg + transmission.mass_kg + spring.mass_kg),
                 k_t=float(k_t), spring_mass_coeff=float(spring_mass_coeff),
                 spring_mass_fraction=float(spring_fraction if spring_mass_coeff else 0.0),
                 **{k: float(v) for k, v in extra.items()})


def spring_mass(p: dict, k_s):
    """The k_s-dependent spring mass c/k_s [kg] of one candidate's combo scalars `p`."""
    return p["spring_mass_coeff"] / k_s


def ratings_of(p: dict) -> Ratings:
    """The transmission ratings of one candidate's (or a batch's) combo scalars `p`."""
    return Ratings(**{f: p[f] for f in RATING_FIELDS}, reduction=p["reduction"])


def lumped_at(arrays: dict[str, np.ndarray], combo: np.ndarray,
              k_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m_m, k) of designs (pair indices, spring k_s) on the host: m_m with the spring-mass
    model's share, k the series stiffness of spring and transmission (what the plant sees)."""
    k_s = np.asarray(k_s, dtype=np.float64)
    m_m = (arrays["m_m"][combo]
           + arrays["spring_mass_fraction"][combo] * arrays["spring_mass_coeff"][combo] / k_s)
    return m_m, k_s / (1.0 + k_s / arrays["k_t"][combo])


def combo_masses(combo: Combo, k_s: float) -> tuple[float, float]:
    """(m_m, actuator mass) [kg] of one pair at spring stiffness k_s, the spring-mass model's
    share included (what the kernel uses; `Combo.m_m` and `Combo.mass` exclude it)."""
    m_spring = combo.spring_mass_coeff / float(k_s)
    return combo.m_m + combo.spring_mass_fraction * m_spring, combo.mass + m_spring


def spring_from_series(k_series: np.ndarray, k_t: np.ndarray) -> np.ndarray:
    """The spring stiffness k_s whose series with k_t is k_series: k/(1 − k/k_t); inf where
    k ≥ k_t (no spring is stiff enough), k where k_t = inf (host side)."""
    k = np.asarray(k_series, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = k / k_t
        out = np.where(ratio < 1.0, k / (1.0 - ratio), np.inf)
    return np.where(np.isnan(k), np.nan, out)


def decode(index: jax.Array, shape: tuple[int, int, int, int]) -> tuple[jax.Array, ...]:
    """(combo, k, g1, g2) of ONE flat index (traced int), row-major like np.unravel_index."""
    _, nk, n1, n2 = shape
    i2 = index % n2
    rest = index // n2
    i1 = rest % n1
    rest = rest // n1
    ik = rest % nk
    ic = rest // nk
    return ic, ik, i1, i2


def gather(space_arrays: dict[str, jax.Array], ic: jax.Array) -> dict[str, jax.Array]:
    """Per-combo scalars of one candidate."""
    return {f: space_arrays[f][ic] for f in COMBO_FIELDS}


def device_arrays(space: DesignSpace, dtype=jnp.float64) -> dict[str, jax.Array]:
    """The grids and combo arrays as JAX arrays (small: no array of size N)."""
    out = {f: jnp.asarray(v, dtype=dtype) for f, v in space.combo_arrays.items()}
    out["k_s"] = jnp.asarray(space.k_s, dtype=dtype)
    out["g1"] = jnp.asarray(space.g1, dtype=dtype)
    out["g2"] = jnp.asarray(space.g2, dtype=dtype)
    if space.task is not None:  # the task's arrays travel with the grids (small: pairs x P x n)
        out["task_drive"] = Drive(**{k: jnp.asarray(v, dtype=dtype)
                                     for k, v in space.task.drive.items()})
        out["task_profiles"] = stack_profiles(list(space.task.profiles), dtype=dtype)
        out["task_quadrant"] = jnp.asarray(space.task.quadrant_efficiency)
    return out
