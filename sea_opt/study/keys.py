"""The keys of a design-sweep study config (docs/study-config.md): the `Key` record, the
value checks, and the sections every study has ([study], [parts], [spring], [requirements],
[gains], [objectives], [outputs], [controller], ...), linear and rotary.

Every key has a type, a unit in its name, a default (or is required) and a physical check;
sea_opt.study.schema validates a config against them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..objectives import OBJECTIVES
from ..output_paths import STUDY_NAME_RULE, is_study_name
from ..spring_mass import KINDS as SPRING_KINDS
from ..transmission import MOUNTINGS

REQUIRED = object()


def optional(check):
    return lambda x: x is None or check(x)


def _spring_model_keys(force_unit: str, kinds_doc: str) -> dict:
    """[spring] keys of the spring-mass model (sea_opt.spring_mass), linear or rotary."""
    return {
        "kind": Key((str,), "fixed", lambda x: x in SPRING_KINDS,
                    f"one of {', '.join(SPRING_KINDS)}",
                    f"spring-mass model (sea_opt.spring_mass): 'fixed' is mass_g alone; "
                    f"{kinds_doc} add to mass_g the least active mass that stores the design "
                    "force, m = C/k_s"),
        f"design_force_{force_unit}": Key(NUM, None, optional(positive), "a positive number",
                                          f"force the spring must carry "
                                          f"[{force_unit.replace('_', ' ')}] "
                                          "(default the requirements' peak, else the "
                                          "large-force requirement)"),
        "modulus_GPa": Key(NUM, None, optional(positive), "a positive number",
                           "G (helical_compression, torsion_bar) or E (leaf, helical_torsion) "
                           "[GPa]; default music wire G = 80.0 for the shear kinds"),
        "allowable_stress_MPa": Key(NUM, None, optional(positive), "a positive number",
                                    "allowable shear or bending stress [MPa]; default "
                                    "787 (music wire, 0.45 S_ut at 5 mm) for the shear kinds"),
        "density_kg_m3": Key(NUM, 7850.0, positive, "a positive number",
                             "spring material density [kg/m3] (steel)"),
    }


@dataclass(frozen=True)
class Key:
    """One config key: accepted Python types, default (REQUIRED if none), check, meaning."""

    types: tuple[type, ...]
    default: Any
    check: Callable[[Any], bool] | None
    expected: str
    doc: str


def positive(x) -> bool:
    return math.isfinite(x) and x > 0


def non_negative(x) -> bool:
    return math.isfinite(x) and x >= 0


def positive_or_inf(x) -> bool:
    return x > 0 and not math.isnan(x)


def efficiency_value(x) -> bool:
    return 0 < x <= 1


def positive_list(x) -> bool:
    return len(x) > 0 and all(isinstance(v, int | float) and not isinstance(v, bool)
                              and positive(v) for v in x)


def finite_list(x) -> bool:
    return len(x) > 0 and all(isinstance(v, int | float) and not isinstance(v, bool)
                              and math.isfinite(v) for v in x)


def part_names(x) -> bool:
    return x == "all" or (isinstance(x, list) and len(x) > 0
                          and all(isinstance(v, str) and v for v in x))


NUM = (int, float)
COMMON = {
    "study": {
        "name": Key((str,), REQUIRED, is_study_name, STUDY_NAME_RULE,
                    "results go to results/<name>/"),
        "kind": Key((str,), "design-sweep", lambda x: x == "design-sweep", "'design-sweep'",
                    "study kind"),
        "description": Key((str,), "", None, "a string", "free text"),
        "actuator": Key((str,), "linear", lambda x: x in ("linear", "rotary"),
                        "'linear' or 'rotary'", "ballscrew (linear) or gearbox (rotary)"),
        "seed": Key((int,), 0, lambda x: x >= 0, "a whole number >= 0",
                    "default seed of the time-domain sensor noise ([verify] seed)"),
    },
    "parts": {
        "motors": Key((str, list), "all", part_names, "'all' or a list of motor names",
                      "motors to sweep"),
        "motors_csv": Key((str,), "", None, "a path",
                          "extra motors (catalog format), relative to the study file"),
        "use_catalog": Key((bool,), True, None, "true or false",
                           "include the shipped motor catalog"),
        "peak_current_A": Key(NUM, None, positive, "a positive number",
                              "amplifier peak current [A]: caps each motor's peak torque "
                              "(and continuous torque) at K_t x I_peak; unset: no cap"),
        "bus_voltage_V": Key(NUM, None, positive, "a positive number",
                             "drive bus voltage [V]: each motor's no-load speed becomes V/K_t "
                             "and its peak torque at most the stall torque K_t V/R (R where "
                             "printed), hardware.motor_envelope; unset: the printed no-load "
                             "speed and peak torque"),
        "plant": Key((str,), "", None, "a path",
                     "a design file (docs/design-file.md, e.g. written by sea-opt fit "
                     "--plant-out), relative to the study file: its plant is the one pair "
                     "swept, in place of motors x transmissions"),
    },
    "gains": {
        "mode": Key((str,), "targets", lambda x: x in ("targets", "grid"),
                    "'targets' or 'grid'", "gains from (omega_c, zeta_c) by eqs 19-20, or a grid"),
        "omega_c_hz": Key((list,), None, positive_list, "a list of positive numbers",
                          "closed-loop natural frequencies [Hz] (mode targets)"),
        "zeta_c": Key((list,), None, positive_list, "a list of positive numbers",
                      "closed-loop damping ratios [-] (mode targets)"),
        "K_p": Key((list,), None, finite_list, "a list of numbers", "[-] (mode grid)"),
        "K_d_s": Key((list,), None, finite_list, "a list of numbers", "[s] (mode grid)"),
    },
    "controller": {
        "sample_rate_hz": Key(NUM, None, positive, "a positive number",
                              "control rate [Hz]; set it to apply the sampled-loop stability "
                              "constraint (sea_opt.rollout)"),
        "derivative_cutoff_hz": Key(NUM, math.inf, positive_or_inf, "a positive number or inf",
                                    "derivative filter cutoff [Hz]"),
        "delay_samples": Key((int,), 0, lambda x: x >= 0, "a whole number >= 0",
                             "control periods of delay"),
    },
    "objectives": {
        "names": Key((list,), REQUIRED,
                     lambda x: 2 <= len(x) <= 4 and len(set(x)) == len(x)
                     and all(v in OBJECTIVES for v in x),
                     f"2 to 4 distinct names from {', '.join(OBJECTIVES)}",
                     "objectives of the Pareto front"),
    },
    "outputs": {
        "candidates_parquet": Key((bool,), False, None, "true or false",
                                  "write every candidate to candidates.parquet"),
        "candidates_parquet_max": Key((int,), 2_000_000, lambda x: x > 0, "a whole number > 0",
                                      "refuse candidates.parquet above this many rows"),
        "chunk_size": Key((int,), 1 << 16, lambda x: x > 0, "a whole number > 0",
                          "candidates per vectorized chunk (bounds memory)"),
        "plot_sample": Key((int,), 20000, lambda x: x > 0, "a whole number > 0",
                           "candidates drawn in the Pareto scatter (deterministic stride)"),
        "plots": Key((bool,), True, None, "true or false", "draw the PNG figures"),
        "checkpoint_interval_s": Key(NUM, 10.0, lambda x: x >= 0 and not math.isnan(x),
                                     "a non-negative number or inf",
                                     "seconds between sweep checkpoints (0: after every "
                                     "chunk; inf: none), docs/scaling.md"),
        "reference_motor": Key((str,), None, lambda x: bool(x), "a motor name",
                               "the reference design's motor: the report's headline states "
                               "its k_s interval (docs/report.md)"),
        "reference_transmission": Key((str,), None, lambda x: bool(x), "a transmission name",
                                      "the reference design's transmission (as in "
                                      "ks_intervals.csv)"),
        "reference_omega_c_hz": Key(NUM, None, positive, "a positive number",
                                    "the reference design's omega_c [Hz]"),
    },
}

LINEAR = {
    "transmission": {
        "leads_mm": Key((list, str), None,
                        lambda x: x == "catalog" or positive_list(x),
                        "'catalog' or a list of positive leads",
                        "ballscrew leads [mm/rev] (give this or ballscrews)"),
        "ballscrews": Key((str, list), None, part_names, "'all' or a list of ballscrew names",
                          "catalog ballscrews (sea_opt/catalog/ballscrews.csv): lead, minor "
                          "diameter, load ratings, nut mass and efficiencies from the row "
                          "(give this or leads_mm)"),
        "ballscrews_csv": Key((str,), "", None, "a path",
                              "extra ballscrews (catalog format), relative to the study file"),
        "screw_mounting": Key((str,), "fixed-supported", lambda x: x in MOUNTINGS,
                              f"one of {', '.join(MOUNTINGS)}",
                              "end mounting (critical speed, buckling) of catalog ballscrews"),
        "efficiency": Key(NUM, 0.9, efficiency_value, "a number in (0, 1]",
                          "forward efficiency (multiplies F_sat and F_cont only)"),
        "screw_diameter_mm": Key(NUM, None, positive, "a positive number",
                                 "screw shaft diameter [mm] (solid steel: inertia, mass); "
                                 "required with leads_mm, catalog ballscrews use their own"),
        "screw_length_mm": Key(NUM, REQUIRED, positive, "a positive number",
                               "screw shaft (unsupported) length [mm]"),
        "nut_mass_g": Key(NUM, REQUIRED, non_negative, "a non-negative number",
                          "translating nut mass [g] (catalog ballscrews: where the row "
                          "prints none)"),
        "viscous_friction_N_s_per_m": Key(NUM, 0.0, non_negative, "a non-negative number",
                                          "viscous friction at the nut, b_m [N s/m]"),
    },
    "spring": {
        "k_s_min_N_per_m": Key(NUM, REQUIRED, positive, "a positive number", "[N/m]"),
        "k_s_max_N_per_m": Key(NUM, REQUIRED, positive, "a positive number", "[N/m]"),
        "k_s_count": Key((int,), REQUIRED, lambda x: x >= 1, "a whole number >= 1",
                         "log-spaced values"),
        "mass_g": Key(NUM, 0.0, non_negative, "a non-negative number", "spring mass [g]"),
        "effective_mass_fraction": Key(NUM, 1.0 / 3.0, lambda x: 0 <= x <= 1,
                                       "a number in [0, 1]", "share of spring mass in m_m"),
        "max_deflection_mm": Key(NUM, math.inf, positive_or_inf, "a positive number",
                                 "spring travel [mm] at the task peak force"),
        **_spring_model_keys("N", "helical_compression (die or coil spring) and leaf"),
    },
    "outputs": {
        "reference_k_s_N_per_m": Key(NUM, None, positive, "a positive number",
                                     "a k_s [N/m] to mark on the interval plot (e.g. a "
                                     "built design)"),
    },
    "requirements": {
        "force_required_N": Key(NUM, REQUIRED, positive, "a positive number",
                                "F_req of the large-force bandwidth [N]"),
        "operational_bandwidth_hz": Key(NUM, REQUIRED, non_negative, "a non-negative number",
                                        "omega_o [Hz]: LFB must reach it"),
        "stiction_force_N": Key(NUM, 0.0, non_negative, "a non-negative number",
                                "stiction force F_s at the motor side [N]"),
        "stiction_error_max_N": Key(NUM, math.inf, positive_or_inf, "a positive number",
                                    "allowed F_s/(K_p+1) [N]"),
        "impedance_band_hz": Key(NUM, None, non_negative, "a non-negative number",
                                 "band of the impedance maximum [Hz] (default omega_o)"),
        "impedance_max_N_per_m": Key(NUM, math.inf, positive_or_inf, "a positive number",
                                     "allowed max |Z| in the band [N/m]"),
        "peak_force_N": Key(NUM, 0.0, non_negative, "a non-negative number",
                            "task peak force [N] (vs F_sat, spring travel)"),
        "task_speed_m_per_s": Key(NUM, 0.0, non_negative, "a non-negative number",
                                  "task speed [m/s] (vs no-load speed)"),
        "rms_force_N": Key(NUM, 0.0, non_negative, "a non-negative number",
                           "task RMS force [N] (vs continuous force)"),
        "average_speed_m_per_s": Key(NUM, 0.0, non_negative, "a non-negative number",
                                     "task mean speed [m/s] (vs the transmission's average "
                                     "input speed; ballscrew life)"),
        "life_h": Key(NUM, 0.0, non_negative, "a non-negative number",
                      "required ballscrew L10 rating life [h] at the mean speed (0: unchecked)"),
        "life_mean_force_N": Key(NUM, None, optional(positive), "a positive number",
                                 "mean axial load F_m of the life formula [N], the cube-mean "
                                 "of the task's load (default rms_force_N)"),
        "zeta_c_min": Key(NUM, 0.0, non_negative, "a non-negative number", "[-]"),
        "zeta_c_max": Key(NUM, math.inf, positive_or_inf, "a positive number", "[-]"),
        "force_at_speed": Key((bool,), True, None, "true or false",
                              "require the peak force at the task speed on eq 12's "
                              "torque-speed line (false: the paper's separate checks)"),
        "sensor_resolution_mm": Key(NUM, 0.0, non_negative, "a non-negative number",
                                    "spring deflection resolution [mm] (dynamic range)"),
    },
}

ROTARY = {
    "transmission": {
        "gearboxes": Key((str, list), "all", part_names, "'all' or a list of gearbox names",
                         "gearboxes to sweep"),
        "gearboxes_csv": Key((str,), "", None, "a path", "extra gearboxes (catalog format)"),
        "efficiency_assumed": Key(NUM, None, efficiency_value, "a number in (0, 1]",
                                  "efficiency for gearboxes whose datasheet gives none"),
        "viscous_friction_N_m_s_per_rad": Key(NUM, 0.0, non_negative, "a non-negative number",
                                              "b_m at the output [N m s/rad]"),
    },
    "spring": {
        "k_s_min_N_m_per_rad": Key(NUM, REQUIRED, positive, "a positive number", "[N m/rad]"),
        "k_s_max_N_m_per_rad": Key(NUM, REQUIRED, positive, "a positive number", "[N m/rad]"),
        "k_s_count": Key((int,), REQUIRED, lambda x: x >= 1, "a whole number >= 1",
                         "log-spaced values"),
        "mass_g": Key(NUM, 0.0, non_negative, "a non-negative number",
                      "spring mass [g] (actuator mass only; its inertia is neglected)"),
        "max_deflection_deg": Key(NUM, math.inf, positive_or_inf, "a positive number",
                                  "spring travel [deg] at the task peak torque"),
        **_spring_model_keys("N_m", "torsion_bar and helical_torsion"),
    },
    "outputs": {
        "reference_k_s_N_m_per_rad": Key(NUM, None, positive, "a positive number",
                                         "a k_s [N m/rad] to mark on the interval plot"),
    },
    "requirements": {
        "torque_required_N_m": Key(NUM, REQUIRED, positive, "a positive number",
                                   "torque of the large-force bandwidth [N m]"),
        "operational_bandwidth_hz": Key(NUM, REQUIRED, non_negative, "a non-negative number",
                                        "omega_o [Hz]"),
        "stiction_torque_N_m": Key(NUM, 0.0, non_negative, "a non-negative number",
                                   "stiction torque at the output side [N m]"),
        "stiction_error_max_N_m": Key(NUM, math.inf, positive_or_inf, "a positive number",
                                      "allowed stiction error [N m]"),
        "impedance_band_hz": Key(NUM, None, non_negative, "a non-negative number", "[Hz]"),
        "impedance_max_N_m_per_rad": Key(NUM, math.inf, positive_or_inf, "a positive number",
                                         "allowed max |Z| [N m/rad]"),
        "peak_torque_N_m": Key(NUM, 0.0, non_negative, "a non-negative number", "[N m]"),
        "task_speed_rad_per_s": Key(NUM, 0.0, non_negative, "a non-negative number", "[rad/s]"),
        "rms_torque_N_m": Key(NUM, 0.0, non_negative, "a non-negative number", "[N m]"),
        "average_speed_rad_per_s": Key(NUM, 0.0, non_negative, "a non-negative number",
                                       "task mean speed [rad/s] (vs the gearbox's average "
                                       "input speed)"),
        "zeta_c_min": Key(NUM, 0.0, non_negative, "a non-negative number", "[-]"),
        "zeta_c_max": Key(NUM, math.inf, positive_or_inf, "a positive number", "[-]"),
        "force_at_speed": Key((bool,), True, None, "true or false",
                              "require the peak force at the task speed on eq 12's "
                              "torque-speed line (false: the paper's separate checks)"),
        "sensor_resolution_deg": Key(NUM, 0.0, non_negative, "a non-negative number",
                                     "spring deflection resolution [deg]"),
    },
}
