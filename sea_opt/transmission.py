"""Transmission ratings and compliance: what a gear or a ballscrew can carry, how fast it may
turn, how long it lasts and how much it winds up, from datasheet figures (SI inside).

Formulas and their sources (the catalogue texts quoted in sea_opt/catalog/*.csv):

- Harmonic drive torsional stiffness, piecewise linear in torque (Harmonic Drive catalogue,
  "torsional stiffness" tables: K1 up to T1, K2 from T1 to T2, K3 above T2): the wind-up at
  torque T is φ(T) = T/K1 (T ≤ T1), T1/K1 + (T − T1)/K2 (T1 < T ≤ T2), and
  T1/K1 + (T2 − T1)/K2 + (T − T2)/K3 above. The stiffness in series with the spring is the
  secant T/φ(T) at the study's reference torque (the large-force requirement).
- Ballscrew critical speed (HIWIN catalogue BS-08-2-EN-1704-K): n_k = 2.71e8 f_n d_k / l_s²
  [rpm], d_k the thread minor diameter [mm], l_s the unsupported length [mm], f_n = 1.0,
  0.692, 0.446, 0.147 for fixed-fixed, fixed-supported, supported-supported, fixed-free;
  permissible 0.8 n_k. THK's rule N1 = λ2 d_c/l_b² 1e7 (λ2 = 21.9/15.1/9.7/3.4, 0.8 included)
  gives the same within 1.1 % for the first three mountings; for fixed-free HIWIN's is 6.3 %
  lower (the rule used errs safe).
- Ballscrew DN limit (both catalogues): shaft (HIWIN) or ball-circle (THK) diameter × speed
  ≤ DN [mm rpm].
- Buckling: Euler's column load P = π² E I / (K l)², I = π d_k⁴/64, effective-length factor
  K = 0.5, 0.7, 1.0, 2.0 for the four mountings (the theoretical values of the standard
  column table, e.g. AISC Specification Commentary Table C-A-7.1), E = 206 GPa (steel). No
  safety factor is applied: the margin is against the Euler load itself.
- Ballscrew rating life (ISO 3408-5, as both catalogues print it): L10 = (C_a / F_m)³ 1e6
  revolutions at a mean axial load F_m [N]; in hours at a mean speed n_m [rpm]:
  L_h = L10 / (60 n_m).
- Screw shaft axial stiffness E A / l with A = π d_k²/4 over the unsupported length, in
  series with the nut rigidity where the catalogue prints it (ground HIWIN rows).
"""

from __future__ import annotations

import math

MOUNTINGS = ("fixed-fixed", "fixed-supported", "supported-supported", "fixed-free")
"""Ballscrew end mountings (motor end first)."""

CRITICAL_SPEED_FACTOR = {"fixed-fixed": 1.0, "fixed-supported": 0.692,
                         "supported-supported": 0.446, "fixed-free": 0.147}
"""HIWIN f_n per mounting (critical speed)."""

EFFECTIVE_LENGTH_FACTOR = {"fixed-fixed": 0.5, "fixed-supported": 0.7,
                           "supported-supported": 1.0, "fixed-free": 2.0}
"""Euler column effective-length factor K per mounting (theoretical values)."""

STEEL_MODULUS_PA = 206e9
"""Young's modulus of screw steel [Pa] (HIWIN's 2.06e5 N/mm²)."""

PERMISSIBLE_CRITICAL_SPEED_FRACTION = 0.8
RPM = 2.0 * math.pi / 60.0


def _mounting(mounting: str) -> None:
    if mounting not in MOUNTINGS:
        raise ValueError(f"mounting must be one of {', '.join(MOUNTINGS)}, got {mounting!r}")


def harmonic_windup_rad(torque_N_m: float, T1: float, T2: float, K1: float, K2: float,
                        K3: float) -> float:
    """Wind-up φ [rad] of a harmonic drive at output torque T [N m] (piecewise K1/K2/K3 [N m/rad]
    with knees T1 < T2 [N m]); symmetric in the sign of T."""
    t = abs(torque_N_m)
    if t <= T1:
        return t / K1
    if t <= T2:
        return T1 / K1 + (t - T1) / K2
    return T1 / K1 + (T2 - T1) / K2 + (t - T2) / K3


def harmonic_secant_stiffness(torque_N_m: float, T1: float, T2: float, K1: float, K2: float,
                              K3: float) -> float:
    """T/φ(T) [N m/rad] at T > 0; K1 at T = 0 (the small-signal stiffness)."""
    if torque_N_m == 0:
        return K1
    return abs(torque_N_m) / harmonic_windup_rad(torque_N_m, T1, T2, K1, K2, K3)


def critical_speed_rpm(minor_diameter_mm: float, unsupported_length_mm: float,
                       mounting: str) -> float:
    """Permissible screw speed [rpm]: 0.8 × 2.71e8 f_n d_k / l_s² (HIWIN)."""
    _mounting(mounting)
    return (PERMISSIBLE_CRITICAL_SPEED_FRACTION * 2.71e8 * CRITICAL_SPEED_FACTOR[mounting]
            * minor_diameter_mm / unsupported_length_mm**2)


def buckling_load_N(minor_diameter_mm: float, unsupported_length_mm: float,
                    mounting: str, modulus_Pa: float = STEEL_MODULUS_PA) -> float:
    """Euler load π² E I/(K l)² [N] of the screw shaft as a column (I from the minor diameter)."""
    _mounting(mounting)
    d = minor_diameter_mm * 1e-3
    length = EFFECTIVE_LENGTH_FACTOR[mounting] * unsupported_length_mm * 1e-3
    inertia = math.pi * d**4 / 64.0
    return math.pi**2 * modulus_Pa * inertia / length**2


def rating_life_h(dynamic_load_rating_N: float, mean_load_N: float,
                  mean_speed_rpm: float) -> float:
    """L10 life [h] = (C_a/F_m)³ 1e6 / (60 n_m); inf at zero load or zero speed."""
    if mean_load_N <= 0 or mean_speed_rpm <= 0:
        return math.inf
    return (dynamic_load_rating_N / mean_load_N) ** 3 * 1e6 / (60.0 * mean_speed_rpm)


def screw_axial_stiffness_N_per_m(minor_diameter_mm: float, unsupported_length_mm: float,
                                  nut_rigidity_N_per_um: float | None = None,
                                  modulus_Pa: float = STEEL_MODULUS_PA) -> float:
    """Shaft E A/l [N/m] (A from the minor diameter) in series with the nut rigidity [N/µm]."""
    d = minor_diameter_mm * 1e-3
    k = modulus_Pa * math.pi * d**2 / 4.0 / (unsupported_length_mm * 1e-3)
    if nut_rigidity_N_per_um is not None:
        k = 1.0 / (1.0 / k + 1.0 / (nut_rigidity_N_per_um * 1e6))
    return k


def series_stiffness(k_spring, k_transmission):
    """1/(1/k_s + 1/k_t) = k_s/(1 + k_s/k_t): the spring and the transmission's compliance in
    series (same units; k_t = inf gives k_s exactly). Floats or (traced) arrays."""
    return k_spring / (1.0 + k_spring / k_transmission)


# ---------------------------------------------------------------------------------------------
# Catalog rows → output-side ratings (sea_opt.constraints.Ratings fields) and stiffness


def _or_inf(x: float | None) -> float:
    return math.inf if x is None else float(x)


def gearbox_ratings(ratings: dict[str, float | None], ratio: float,
                    reference_torque_N_m: float) -> tuple[dict[str, float], float]:
    """(Ratings fields at the output, stiffness k_t [N m/rad]) of a catalog gearbox row.

    `ratings`: the row's GEARBOX_RATING_COLUMNS (N m, rpm, N m/rad; None where blank).
    The momentary peak falls back to the repeated peak, the average-load limit to the rated
    torque; speeds are input speeds ÷ ratio [rad/s]; k_t is the secant stiffness at
    `reference_torque_N_m` (inf when the row prints no stiffness).
    """
    rep = _or_inf(ratings.get("repeated_peak_torque_N_m"))
    mom = ratings.get("momentary_peak_torque_N_m")
    avg = ratings.get("average_torque_limit_N_m")
    if avg is None:
        avg = ratings.get("rated_torque_N_m")
    out = {
        "repeated_peak": rep, "momentary_peak": rep if mom is None else float(mom),
        "average_load": _or_inf(avg),
        "max_speed": _or_inf(ratings.get("max_input_speed_rpm")) * RPM / ratio,
        "average_speed": _or_inf(ratings.get("average_input_speed_limit_rpm")) * RPM / ratio,
    }
    knees = [ratings.get(k) for k in ("stiffness_T1_N_m", "stiffness_T2_N_m",
                                      "stiffness_K1_N_m_per_rad", "stiffness_K2_N_m_per_rad",
                                      "stiffness_K3_N_m_per_rad")]
    k_t = math.inf if any(v is None for v in knees) else harmonic_secant_stiffness(
        reference_torque_N_m, *knees)
    return out, k_t


def ballscrew_ratings(row, unsupported_length_mm: float,
                      mounting: str) -> tuple[dict[str, float], float]:
    """(Ratings fields at the nut, axial stiffness k_t [N/m]) of a catalog ballscrew row
    (sea_opt.catalog.CatalogBallscrew).

    Peak loads against the static rating C_0a; the speed limit is the lowest of the
    permissible critical speed (needs the minor diameter), the DN limit over the ball-circle
    (else nominal) diameter and a printed maximum, as nut speed n lead/60 [m/s]; buckling and
    shaft stiffness need the minor diameter (inf where the row prints none).
    """
    dk = row.thread_minor_diameter_mm
    speeds = []
    if dk is not None:
        speeds.append(critical_speed_rpm(dk, unsupported_length_mm, mounting))
    if row.DN_limit_mm_rpm is not None:
        d = row.ball_circle_diameter_mm or row.nominal_diameter_mm
        speeds.append(row.DN_limit_mm_rpm / d)
    if row.max_speed_rpm is not None:
        speeds.append(row.max_speed_rpm)
    n_max = min(speeds) if speeds else math.inf
    lead_m = row.lead_mm * 1e-3
    out = {
        "repeated_peak": float(row.static_load_rating_N),
        "momentary_peak": float(row.static_load_rating_N),
        "max_speed": n_max / 60.0 * lead_m,
        "buckling": (buckling_load_N(dk, unsupported_length_mm, mounting)
                     if dk is not None else math.inf),
        "dynamic_load": float(row.dynamic_load_rating_N),
    }
    k_t = (screw_axial_stiffness_N_per_m(dk, unsupported_length_mm, row.rigidity_N_per_um)
           if dk is not None else math.inf)
    return out, k_t
