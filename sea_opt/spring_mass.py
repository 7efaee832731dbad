"""Spring mass from the energy the spring must store (SI).

A linear spring of stiffness k carrying the design force F stores U = F²/(2k) [J] (rotary:
T²/(2k) with T [N m], k [N m/rad]). Its material, loaded to at most the allowable stress σ,
holds at most u = c σ²/M [J/m³] on average (M the modulus the stress works against, c the
shape factor of how evenly the stress fills the material). So the least active material is
V = U/u and its mass

    m = ρ U / u = ρ F² M / (2 c σ² k)   [kg],   i.e. m = C / k with C = ρ F² M / (2 c σ²).

Shape factors (stress energy of the elementary load case, derived from the textbook stress and
energy formulas; the same index σ²/(E ρ) is Ashby's material index for springs, Ashby,
"Materials Selection in Mechanical Design", chapter on springs):

- `helical_compression` and `torsion_bar`: round wire or bar in torsion, τ = T r/J and
  U = T² l/(2 G J) give u = τ²/(4G), c = 1/4, M = G (curvature and direct shear neglected:
  the Wahl factor would raise the peak stress, so the mass is a lower bound).
- `helical_torsion` (rotary coil spring): round wire in uniform bending, σ = M c/I and
  U = M² l/(2 E I) give u = σ²/(8E), c = 1/8, M = E.
- `leaf`: a rectangular cantilever of constant section with an end load, σ_max = 6 F l/(b h²)
  and U = F² l³/(6 E I) give u = σ_max²/(18 E), c = 1/18, M = E.

Only the active material is counted (ends, inactive coils, clamps and fittings are the study's
fixed `spring.mass_g`, added on top). Default material for the shear kinds: music wire ASTM
A228, G = 80.0 GPa (Shigley's Mechanical Engineering Design, 9th ed., Table 10-5, d > 0.125 in),
allowable shear stress 0.45 S_ut (Table 10-6, static, set not removed) with
S_ut = A/d^m, A = 2211 MPa mm^m, m = 0.145 (Table 10-4) at d = 5 mm: 0.45 × 1750 = 787 MPa;
density 7850 kg/m³. The bending kinds have no default material: a study names E and σ.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SHAPE_FACTOR = {"helical_compression": 0.25, "torsion_bar": 0.25, "helical_torsion": 0.125,
                "leaf": 1.0 / 18.0}
"""c of u = c σ²/M per spring kind."""

SHEAR_KINDS = ("helical_compression", "torsion_bar")
"""Kinds whose stress is shear (M = G); the others are in bending (M = E)."""

KINDS = ("fixed",) + tuple(SHAPE_FACTOR)
"""`fixed`: the spring's mass is the study's constant spring.mass_g (no model)."""

MUSIC_WIRE_SHEAR_MODULUS_GPA = 80.0
MUSIC_WIRE_ALLOWABLE_SHEAR_MPA = 0.45 * 2211.0 / 5.0**0.145
STEEL_DENSITY_KG_M3 = 7850.0


@dataclass(frozen=True)
class SpringMaterial:
    """modulus_Pa: G (shear kinds) or E (bending kinds) [Pa]; allowable_stress_Pa: τ or σ
    [Pa]; density_kg_m3 [kg/m³]."""

    modulus_Pa: float
    allowable_stress_Pa: float
    density_kg_m3: float = STEEL_DENSITY_KG_M3

    def __post_init__(self) -> None:
        for f in ("modulus_Pa", "allowable_stress_Pa", "density_kg_m3"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"SpringMaterial.{f} must be a positive finite number, got {v!r}")


MUSIC_WIRE = SpringMaterial(modulus_Pa=MUSIC_WIRE_SHEAR_MODULUS_GPA * 1e9,
                            allowable_stress_Pa=MUSIC_WIRE_ALLOWABLE_SHEAR_MPA * 1e6)
"""The shear kinds' default material (see the module docstring)."""


def mass_coefficient(kind: str, design_force: float, material: SpringMaterial) -> float:
    """C [kg N/m] (rotary: kg N m/rad) of m = C/k for a spring of `kind` carrying
    `design_force` [N] (rotary: [N m]); 0 for kind 'fixed'."""
    if kind not in KINDS:
        raise ValueError(f"spring kind must be one of {', '.join(KINDS)}, got {kind!r}")
    if kind == "fixed":
        return 0.0
    if not (math.isfinite(design_force) and design_force > 0):
        raise ValueError(f"design_force must be a positive finite number, got {design_force!r}")
    c = SHAPE_FACTOR[kind]
    return (material.density_kg_m3 * design_force**2 * material.modulus_Pa
            / (2.0 * c * material.allowable_stress_Pa**2))


def spring_mass_kg(kind: str, k: float, design_force: float, material: SpringMaterial) -> float:
    """Least active mass [kg] of a spring of stiffness k [N/m or N m/rad] storing F²/(2k)."""
    return mass_coefficient(kind, design_force, material) / k
