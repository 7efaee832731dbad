"""The strict schema of a design-sweep study config (see docs/study-config.md).

Every key has a type, a unit in its name, a default (or is required) and a physical check.
Unknown or misspelled keys, wrong types, missing required keys and impossible values raise
ConfigError naming the file and `section.key`. `resolve` returns the config with every default
filled in (what summary.json records and `config_hash` hashes).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError
from .objectives import OBJECTIVES, VERIFY_OBJECTIVES
from .output_paths import STUDY_NAME_RULE, is_study_name
from .spring_mass import KINDS as SPRING_KINDS
from .task_config import TASK_OBJECTIVES, task_keys
from .task_config import check as check_task
from .transmission import MOUNTINGS

REQUIRED = object()


def _opt(check):
    return lambda x: x is None or check(x)


def _spring_model_keys(force_unit: str, kinds_doc: str) -> dict:
    """[spring] keys of the spring-mass model (sea_opt.spring_mass), linear or rotary."""
    return {
        "kind": Key((str,), "fixed", lambda x: x in SPRING_KINDS,
                    f"one of {', '.join(SPRING_KINDS)}",
                    f"spring-mass model (sea_opt.spring_mass): 'fixed' is mass_g alone; "
                    f"{kinds_doc} add to mass_g the least active mass that stores the design "
                    "force, m = C/k_s"),
        f"design_force_{force_unit}": Key(NUM, None, _opt(_pos), "a positive number",
                                          f"force the spring must carry "
                                          f"[{force_unit.replace('_', ' ')}] "
                                          "(default the requirements' peak, else the "
                                          "large-force requirement)"),
        "modulus_GPa": Key(NUM, None, _opt(_pos), "a positive number",
                           "G (helical_compression, torsion_bar) or E (leaf, helical_torsion) "
                           "[GPa]; default music wire G = 80.0 for the shear kinds"),
        "allowable_stress_MPa": Key(NUM, None, _opt(_pos), "a positive number",
                                    "allowable shear or bending stress [MPa]; default "
                                    "787 (music wire, 0.45 S_ut at 5 mm) for the shear kinds"),
        "density_kg_m3": Key(NUM, 7850.0, _pos, "a positive number",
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


def _pos(x) -> bool:
    return math.isfinite(x) and x > 0


def _nonneg(x) -> bool:
    return math.isfinite(x) and x >= 0


def _pos_or_inf(x) -> bool:
    return x > 0 and not math.isnan(x)


def _eff(x) -> bool:
    return 0 < x <= 1


def _pos_list(x) -> bool:
    return len(x) > 0 and all(isinstance(v, int | float) and not isinstance(v, bool)
                              and _pos(v) for v in x)


def _finite_list(x) -> bool:
    return len(x) > 0 and all(isinstance(v, int | float) and not isinstance(v, bool)
                              and math.isfinite(v) for v in x)


def _names(x) -> bool:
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
        "motors": Key((str, list), "all", _names, "'all' or a list of motor names",
                      "motors to sweep"),
        "motors_csv": Key((str,), "", None, "a path",
                          "extra motors (catalog format), relative to the study file"),
        "use_catalog": Key((bool,), True, None, "true or false",
                           "include the shipped motor catalog"),
        "peak_current_A": Key(NUM, None, _pos, "a positive number",
                              "amplifier peak current [A]: caps each motor's peak torque "
                              "(and continuous torque) at K_t x I_peak; unset: no cap"),
        "bus_voltage_V": Key(NUM, None, _pos, "a positive number",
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
        "omega_c_hz": Key((list,), None, _pos_list, "a list of positive numbers",
                          "closed-loop natural frequencies [Hz] (mode targets)"),
        "zeta_c": Key((list,), None, _pos_list, "a list of positive numbers",
                      "closed-loop damping ratios [-] (mode targets)"),
        "K_p": Key((list,), None, _finite_list, "a list of numbers", "[-] (mode grid)"),
        "K_d_s": Key((list,), None, _finite_list, "a list of numbers", "[s] (mode grid)"),
    },
    "controller": {
        "sample_rate_hz": Key(NUM, None, _pos, "a positive number",
                              "control rate [Hz]; set it to apply the sampled-loop stability "
                              "constraint (sea_opt.rollout)"),
        "derivative_cutoff_hz": Key(NUM, math.inf, _pos_or_inf, "a positive number or inf",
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
        "reference_omega_c_hz": Key(NUM, None, _pos, "a positive number",
                                    "the reference design's omega_c [Hz]"),
    },
}

LINEAR = {
    "transmission": {
        "leads_mm": Key((list, str), None,
                        lambda x: x == "catalog" or _pos_list(x),
                        "'catalog' or a list of positive leads",
                        "ballscrew leads [mm/rev] (give this or ballscrews)"),
        "ballscrews": Key((str, list), None, _names, "'all' or a list of ballscrew names",
                          "catalog ballscrews (sea_opt/catalog/ballscrews.csv): lead, minor "
                          "diameter, load ratings, nut mass and efficiencies from the row "
                          "(give this or leads_mm)"),
        "ballscrews_csv": Key((str,), "", None, "a path",
                              "extra ballscrews (catalog format), relative to the study file"),
        "screw_mounting": Key((str,), "fixed-supported", lambda x: x in MOUNTINGS,
                              f"one of {', '.join(MOUNTINGS)}",
                              "end mounting (critical speed, buckling) of catalog ballscrews"),
        "efficiency": Key(NUM, 0.9, _eff, "a number in (0, 1]",
                          "forward efficiency (multiplies F_sat and F_cont only)"),
        "screw_diameter_mm": Key(NUM, None, _pos, "a positive number",
                                 "screw shaft diameter [mm] (solid steel: inertia, mass); "
                                 "required with leads_mm, catalog ballscrews use their own"),
        "screw_length_mm": Key(NUM, REQUIRED, _pos, "a positive number",
                               "screw shaft (unsupported) length [mm]"),
        "nut_mass_g": Key(NUM, REQUIRED, _nonneg, "a non-negative number",
                          "translating nut mass [g] (catalog ballscrews: where the row "
                          "prints none)"),
        "viscous_friction_N_s_per_m": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                          "viscous friction at the nut, b_m [N s/m]"),
    },
    "spring": {
        "k_s_min_N_per_m": Key(NUM, REQUIRED, _pos, "a positive number", "[N/m]"),
        "k_s_max_N_per_m": Key(NUM, REQUIRED, _pos, "a positive number", "[N/m]"),
        "k_s_count": Key((int,), REQUIRED, lambda x: x >= 1, "a whole number >= 1",
                         "log-spaced values"),
        "mass_g": Key(NUM, 0.0, _nonneg, "a non-negative number", "spring mass [g]"),
        "effective_mass_fraction": Key(NUM, 1.0 / 3.0, lambda x: 0 <= x <= 1,
                                       "a number in [0, 1]", "share of spring mass in m_m"),
        "max_deflection_mm": Key(NUM, math.inf, _pos_or_inf, "a positive number",
                                 "spring travel [mm] at the task peak force"),
        **_spring_model_keys("N", "helical_compression (die or coil spring) and leaf"),
    },
    "outputs": {
        "reference_k_s_N_per_m": Key(NUM, None, _pos, "a positive number",
                                     "a k_s [N/m] to mark on the interval plot (e.g. a "
                                     "built design)"),
    },
    "requirements": {
        "force_required_N": Key(NUM, REQUIRED, _pos, "a positive number",
                                "F_req of the large-force bandwidth [N]"),
        "operational_bandwidth_hz": Key(NUM, REQUIRED, _nonneg, "a non-negative number",
                                        "omega_o [Hz]: LFB must reach it"),
        "stiction_force_N": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                "stiction force F_s at the motor side [N]"),
        "stiction_error_max_N": Key(NUM, math.inf, _pos_or_inf, "a positive number",
                                    "allowed F_s/(K_p+1) [N]"),
        "impedance_band_hz": Key(NUM, None, _nonneg, "a non-negative number",
                                 "band of the impedance maximum [Hz] (default omega_o)"),
        "impedance_max_N_per_m": Key(NUM, math.inf, _pos_or_inf, "a positive number",
                                     "allowed max |Z| in the band [N/m]"),
        "peak_force_N": Key(NUM, 0.0, _nonneg, "a non-negative number",
                            "task peak force [N] (vs F_sat, spring travel)"),
        "task_speed_m_per_s": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                  "task speed [m/s] (vs no-load speed)"),
        "rms_force_N": Key(NUM, 0.0, _nonneg, "a non-negative number",
                           "task RMS force [N] (vs continuous force)"),
        "average_speed_m_per_s": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                     "task mean speed [m/s] (vs the transmission's average "
                                     "input speed; ballscrew life)"),
        "life_h": Key(NUM, 0.0, _nonneg, "a non-negative number",
                      "required ballscrew L10 rating life [h] at the mean speed (0: unchecked)"),
        "life_mean_force_N": Key(NUM, None, _opt(_pos), "a positive number",
                                 "mean axial load F_m of the life formula [N], the cube-mean "
                                 "of the task's load (default rms_force_N)"),
        "zeta_c_min": Key(NUM, 0.0, _nonneg, "a non-negative number", "[-]"),
        "zeta_c_max": Key(NUM, math.inf, _pos_or_inf, "a positive number", "[-]"),
        "force_at_speed": Key((bool,), True, None, "true or false",
                              "require the peak force at the task speed on eq 12's "
                              "torque-speed line (false: the paper's separate checks)"),
        "sensor_resolution_mm": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                    "spring deflection resolution [mm] (dynamic range)"),
    },
}

ROTARY = {
    "transmission": {
        "gearboxes": Key((str, list), "all", _names, "'all' or a list of gearbox names",
                         "gearboxes to sweep"),
        "gearboxes_csv": Key((str,), "", None, "a path", "extra gearboxes (catalog format)"),
        "efficiency_assumed": Key(NUM, None, _eff, "a number in (0, 1]",
                                  "efficiency for gearboxes whose datasheet gives none"),
        "viscous_friction_N_m_s_per_rad": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                              "b_m at the output [N m s/rad]"),
    },
    "spring": {
        "k_s_min_N_m_per_rad": Key(NUM, REQUIRED, _pos, "a positive number", "[N m/rad]"),
        "k_s_max_N_m_per_rad": Key(NUM, REQUIRED, _pos, "a positive number", "[N m/rad]"),
        "k_s_count": Key((int,), REQUIRED, lambda x: x >= 1, "a whole number >= 1",
                         "log-spaced values"),
        "mass_g": Key(NUM, 0.0, _nonneg, "a non-negative number",
                      "spring mass [g] (actuator mass only; its inertia is neglected)"),
        "max_deflection_deg": Key(NUM, math.inf, _pos_or_inf, "a positive number",
                                  "spring travel [deg] at the task peak torque"),
        **_spring_model_keys("N_m", "torsion_bar and helical_torsion"),
    },
    "outputs": {
        "reference_k_s_N_m_per_rad": Key(NUM, None, _pos, "a positive number",
                                         "a k_s [N m/rad] to mark on the interval plot"),
    },
    "requirements": {
        "torque_required_N_m": Key(NUM, REQUIRED, _pos, "a positive number",
                                   "torque of the large-force bandwidth [N m]"),
        "operational_bandwidth_hz": Key(NUM, REQUIRED, _nonneg, "a non-negative number",
                                        "omega_o [Hz]"),
        "stiction_torque_N_m": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                   "stiction torque at the output side [N m]"),
        "stiction_error_max_N_m": Key(NUM, math.inf, _pos_or_inf, "a positive number",
                                      "allowed stiction error [N m]"),
        "impedance_band_hz": Key(NUM, None, _nonneg, "a non-negative number", "[Hz]"),
        "impedance_max_N_m_per_rad": Key(NUM, math.inf, _pos_or_inf, "a positive number",
                                         "allowed max |Z| [N m/rad]"),
        "peak_torque_N_m": Key(NUM, 0.0, _nonneg, "a non-negative number", "[N m]"),
        "task_speed_rad_per_s": Key(NUM, 0.0, _nonneg, "a non-negative number", "[rad/s]"),
        "rms_torque_N_m": Key(NUM, 0.0, _nonneg, "a non-negative number", "[N m]"),
        "average_speed_rad_per_s": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                       "task mean speed [rad/s] (vs the gearbox's average "
                                       "input speed)"),
        "zeta_c_min": Key(NUM, 0.0, _nonneg, "a non-negative number", "[-]"),
        "zeta_c_max": Key(NUM, math.inf, _pos_or_inf, "a positive number", "[-]"),
        "force_at_speed": Key((bool,), True, None, "true or false",
                              "require the peak force at the task speed on eq 12's "
                              "torque-speed line (false: the paper's separate checks)"),
        "sensor_resolution_deg": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                     "spring deflection resolution [deg]"),
    },
}


VERIFY_SCENARIOS = ("step", "sine", "impedance", "stiction")
"""Time-domain checks a [verify] section may run (sea_opt.verify)."""


def _objective_list(x) -> bool:
    return (isinstance(x, list) and len(set(x)) == len(x)
            and all(v in VERIFY_OBJECTIVES for v in x))


def _scenario_list(x) -> bool:
    return (isinstance(x, list) and len(x) > 0 and len(set(x)) == len(x)
            and all(v in VERIFY_SCENARIOS for v in x))


def verify_keys(rotary: bool) -> dict[str, Key]:
    """The [verify] section: time-domain rollouts of the closed-form-feasible designs.

    Force keys end in _N (linear) or _N_m (rotary), the impedance motion in _mm or _deg.
    A default of None follows from the requirements or [controller] (see docs/study-config.md).
    """
    f = "N_m" if rotary else "N"
    x = "deg" if rotary else "mm"
    return {
        "enabled": Key((bool,), None, None, "true or false",
                       "run the time-domain stage (default: true when [verify] is present)"),
        "scenarios": Key((list,), list(VERIFY_SCENARIOS), _scenario_list,
                         f"a list of distinct names from {', '.join(VERIFY_SCENARIOS)}",
                         "which rollouts to run"),
        "objectives": Key((list,), [], _objective_list,
                          f"a list of distinct names from {', '.join(VERIFY_OBJECTIVES)}",
                          "rollout metrics added to objectives.names for the front of the "
                          "verified designs"),
        "max_candidates": Key((int,), 20000, lambda v: v > 0, "a whole number > 0",
                              "verify every closed-form-feasible design when there are at most "
                              "this many, else the front and its grid neighbourhood"),
        "neighbourhood_k_s_steps": Key((int,), 2, lambda v: v >= 0, "a whole number >= 0",
                                       "k_s grid steps either side of a front design (with "
                                       "the adjacent gain targets) in neighbourhood mode"),
        "chunk_size": Key((int,), 16384, lambda v: v > 0, "a whole number > 0",
                          "designs per vectorized rollout batch"),
        "sample_rate_hz": Key(NUM, None, _opt(_pos), "a positive number",
                              "control rate [Hz] (default [controller] or 1000)"),
        "delay_samples": Key((int,), None, _opt(lambda v: v >= 0), "a whole number >= 0",
                             "control periods of delay (default [controller] or 0)"),
        "derivative_cutoff_hz": Key(NUM, None, _opt(_pos_or_inf), "a positive number or inf",
                                    "derivative filter cutoff [Hz] (default [controller] "
                                    "or inf)"),
        "substeps": Key((int,), 4, lambda v: v >= 1, "a whole number >= 1",
                        "plant integration steps per control period of the float32 screen"),
        "reference_substeps": Key((int,), 32, lambda v: v >= 1, "a whole number >= 1",
                                  "plant integration steps per control period of the float64 "
                                  "confirmation of every reported verdict"),
        "reference_runs": Key((int,), 8, lambda v: v >= 1, "a whole number >= 1",
                              "confirmation runs per design (sensor quantizer phase and noise "
                              "drawn per run); metrics are their mean"),
        "motor_envelope": Key((str,), "four_quadrant",
                              lambda v: v in ("four_quadrant", "symmetric"),
                              "'four_quadrant' or 'symmetric'",
                              "motor limit in the rollouts: eq 12's line when driving and the "
                              "current limit when braking, or eq 12 for both (the paper)"),
        "screen_band": Key(NUM, 0.5, _nonneg, "a non-negative number",
                           "a screened margin above -screen_band (value above "
                           "(1 - screen_band) x limit) sends the design to confirmation"),
        f"noise_std_{f}": Key(NUM, 0.0, _nonneg, "a non-negative number",
                              f"force sensor noise standard deviation [{f}]"),
        f"quantization_{f}": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                 f"force sensor quantization step [{f}]"),
        "seed": Key((int,), None, _opt(lambda v: v >= 0), "a whole number >= 0",
                    "sensor noise seed (default study.seed)"),
        f"stiction_{f}": Key(NUM, None, _opt(_nonneg), "a non-negative number",
                             f"breakaway friction at the motor [{f}] (default the "
                             "requirements' stiction force)"),
        f"coulomb_{f}": Key(NUM, None, _opt(_nonneg), "a non-negative number",
                            f"kinetic friction at the motor [{f}] (default the stiction value)"),
        f"step_amplitude_{f}": Key(NUM, None, _opt(_pos), "a positive number",
                                   f"force step [{f}] (default the required force)"),
        "step_horizon_s": Key(NUM, 0.2, _pos, "a positive number", "step rollout length [s]"),
        "step_overshoot_max": Key(NUM, math.inf, _pos_or_inf, "a positive number",
                                  "allowed step overshoot [fraction of the step]"),
        "step_settling_time_max_s": Key(NUM, math.inf, _pos_or_inf, "a positive number",
                                        "allowed 2 % settling time [s]"),
        f"sine_amplitude_{f}": Key(NUM, None, _opt(_pos), "a positive number",
                                   f"commanded sine amplitude [{f}] (default the required "
                                   "force)"),
        "sine_frequency_hz": Key(NUM, None, _opt(_pos), "a positive number",
                                 "sine frequency [Hz] (default the operational bandwidth)"),
        "sine_periods": Key((int,), 4, lambda v: v >= 2, "a whole number >= 2",
                            "sine rollout length in periods; the second half is measured"),
        "sine_amplitude_error_max": Key(NUM, 0.1, _pos_or_inf, "a positive number",
                                        "allowed |A - A_cmd|/A_cmd of the held sine [-]"),
        f"impedance_amplitude_{x}": Key(NUM, 1.0, _pos, "a positive number",
                                        f"imposed load motion amplitude [{x}]"),
        "impedance_frequency_hz": Key(NUM, None, _opt(_pos), "a positive number",
                                      "imposed motion frequency [Hz] (default the impedance "
                                      "band, else the operational bandwidth)"),
        "impedance_periods": Key((int,), 4, lambda v: v >= 2, "a whole number >= 2",
                                 "impedance rollout length in periods; second half measured"),
        f"stiction_ramp_rate_{f}_per_s": Key(NUM, None, _opt(_pos), "a positive number",
                                             f"force ramp rate of the stiction test [{f}/s] "
                                             "(default 10 x stiction per second)"),
        "stiction_horizon_s": Key(NUM, 0.5, _pos, "a positive number",
                                  "stiction ramp length [s]; the last 80 % is measured"),
    }


SENSOR_KINDS = ("deflection", "load_cell")


def sensor_keys(rotary: bool) -> dict[str, Key]:
    """The [sensor] section: the one force sensor every stage reads (docs/study-config.md).

    A deflection sensor on the spring (force quantum k_s × resolution, per design) or a load
    cell (its own force resolution). It sets the closed-form dynamic range and the rollouts'
    quantization and noise; with it, requirements.sensor_resolution_* and
    verify.quantization_* / verify.noise_std_* must stay unset.
    """
    f = "N_m" if rotary else "N"
    x = "deg" if rotary else "mm"
    return {
        "kind": Key((str,), "deflection", lambda v: v in SENSOR_KINDS,
                    "'deflection' or 'load_cell'", "what the sensor measures"),
        f"resolution_{x}": Key(NUM, 0.0, _nonneg, "a non-negative number",
                               f"deflection step [{x}] (kind = 'deflection')"),
        f"noise_std_{x}": Key(NUM, 0.0, _nonneg, "a non-negative number",
                              f"deflection noise standard deviation [{x}] (kind = "
                              "'deflection')"),
        f"force_resolution_{f}": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                     f"force step [{f}] (kind = 'load_cell')"),
        f"force_noise_std_{f}": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                    f"force noise standard deviation [{f}] (kind = "
                                    "'load_cell')"),
    }


def load_keys(rotary: bool) -> dict[str, Key]:
    """The [load] section: the loads the actuator must be stable against (sea_opt.coupled)."""
    m, k, b = ("kg_m2", "N_m_per_rad", "N_m_s_per_rad") if rotary else ("kg", "N_per_m",
                                                                          "N_s_per_m")
    return {
        f"mass_min_{m}": Key(NUM, None, _pos, "a positive number",
                             f"lightest load on the spring's output [{m}]"),
        f"mass_max_{m}": Key(NUM, None, _pos, "a positive number",
                             f"heaviest load [{m}]"),
        "mass_count": Key((int,), 24, lambda v: v >= 1, "a whole number >= 1",
                          "log-spaced load masses checked"),
        f"stiffness_min_{k}": Key(NUM, 0.0, _nonneg, "a non-negative number",
                                  f"softest environment [{k}] (0: a free load)"),
        f"stiffness_max_{k}": Key(NUM, math.inf, _pos_or_inf, "a positive number or inf",
                                  f"stiffest environment [{k}] (inf: the fixed load)"),
        "stiffness_count": Key((int,), 12, lambda v: v >= 1, "a whole number >= 1",
                               "log-spaced finite environment stiffnesses checked"),
        f"damping_{b}": Key((list,), [0.0], _nonneg_list, "a non-empty list of numbers >= 0",
                            f"environment dampings checked [{b}]"),
    }


def _nonneg_list(x) -> bool:
    return (isinstance(x, list) and len(x) > 0
            and all(isinstance(v, int | float) and not isinstance(v, bool) and v >= 0
                    and math.isfinite(v) for v in x))


def _sensor_checks(c: dict, config: dict, path: Path, actuator: str) -> None:
    """[sensor] present: its kind's keys only, and the per-stage sensor keys left unset."""
    c["sensor"]["present"] = "sensor" in config
    rotary = actuator == "rotary"
    f, x = ("N_m", "deg") if rotary else ("N", "mm")
    if "dynamic_range" in c["objectives"]["names"]:
        sn = c["sensor"]
        key, value = ((f"requirements.sensor_resolution_{x}",
                       c["requirements"][f"sensor_resolution_{x}"]) if not sn["present"] else
                      (f"sensor.resolution_{x}", sn[f"resolution_{x}"])
                      if sn["kind"] == "deflection" else
                      (f"sensor.force_resolution_{f}", sn[f"force_resolution_{f}"]))
        if value <= 0:
            raise ConfigError(f"{path}: objective dynamic_range needs {key} > 0")
    if not c["sensor"]["present"]:
        return
    given = config["sensor"]
    other = ((f"force_resolution_{f}", f"force_noise_std_{f}")
             if c["sensor"]["kind"] == "deflection" else (f"resolution_{x}", f"noise_std_{x}"))
    for key in other:
        if key in given:
            raise ConfigError(f"{path}: sensor.{key} does not apply to sensor.kind = "
                              f"'{c['sensor']['kind']}'")
    res = f"sensor_resolution_{x}"
    clash = [f"requirements.{res}"] if res in config.get("requirements", {}) else []
    clash += [f"verify.{k}" for k in (f"quantization_{f}", f"noise_std_{f}")
              if k in config.get("verify", {})]
    if clash:
        raise ConfigError(f"{path}: {clash[0]} is set by [sensor] (one sensor for every "
                          "stage): remove it, or remove [sensor]")


def _whole(lo: int):
    return lambda v: v >= lo


REFINE_KEYS = {
    "enabled": Key((bool,), False, None, "true or false",
                   "refine the front by gradient descent (sea_opt.refine) and merge the "
                   "refined designs into pareto.csv"),
    "scalarizations": Key((int,), 16, _whole(1), "a whole number >= 1",
                          "weight vectors per (motor, transmission) pair in stage 1 [-]"),
    "focus_scalarizations": Key((int,), 192, _whole(0), "a whole number >= 0",
                                "weight vectors per pair on the front in stage 2, on "
                                "average, shared by front points [-] (0 skips stage 2)"),
    "rounds": Key((int,), 2, _whole(1), "a whole number >= 1",
                  "augmented-Lagrangian rounds [-] (multipliers updated between rounds)"),
    "steps": Key((int,), 5, _whole(1), "a whole number >= 1", "adam steps per round [-]"),
    "learning_rate": Key(NUM, 0.03, _pos, "a positive number",
                         "adam step in the normalized box [-]"),
    "penalty": Key(NUM, 10.0, _pos, "a positive number", "initial penalty mu [-]"),
    "penalty_growth": Key(NUM, 4.0, lambda v: math.isfinite(v) and v >= 1,
                          "a finite number >= 1", "mu factor per round [-]"),
    "temperature": Key(NUM, 0.01, _pos, "a positive number",
                       "smoothing of the Chebyshev maximum [-]"),
    "densify": Key((int,), 0, _whole(0), "a whole number >= 0",
                   "designs interpolated between neighbouring front designs of one pair [-] "
                   "(0: none)"),
    "start_k_s_count": Key((int,), 8, lambda v: v == 0 or v >= 2, "0 or a whole number >= 2",
                           "k_s values of the grid refinement starts from, a subset of the "
                           "study's k_s grid [-] (0: all; more for a pair with no feasible "
                           "design among them)"),
    "start_gain_count": Key((int,), 3, lambda v: v == 0 or v >= 2, "0 or a whole number >= 2",
                            "values of each gain in the grid refinement starts from, a subset "
                            "of the study's [-] (0: all; more as for start_k_s_count)"),
}
"""The [refine] section: sea_opt.refine.RefineSettings fields (dimensionless) and `enabled`."""


def schema(actuator: str) -> dict[str, dict[str, Key]]:
    """The full schema for a linear or rotary study."""
    out = {k: dict(v) for k, v in COMMON.items()}
    for section, keys in (LINEAR if actuator == "linear" else ROTARY).items():
        out.setdefault(section, {}).update(keys)
    out["verify"] = verify_keys(actuator == "rotary")
    out["sensor"] = sensor_keys(actuator == "rotary")
    out["load"] = load_keys(actuator == "rotary")
    out["refine"] = dict(REFINE_KEYS)
    out["task"] = task_keys(Key, REQUIRED, NUM)
    return out


def _type_ok(value, types: tuple[type, ...]) -> bool:
    if isinstance(value, bool) and bool not in types:
        return False
    return isinstance(value, types)


def resolve(config: dict, path: Path) -> dict:
    """Validate `config` against the schema; return it with every default filled in."""
    if not isinstance(config.get("study"), dict):
        raise ConfigError(f"{path}: missing section [study]")
    actuator = config["study"].get("actuator", "linear")
    if actuator not in ("linear", "rotary"):
        raise ConfigError(f"{path}: study.actuator must be 'linear' or 'rotary', "
                          f"got {actuator!r}")
    spec = schema(actuator)
    unknown = [s for s in config if s not in spec]
    if unknown:
        raise ConfigError(f"{path}: unknown section(s) [{'], ['.join(unknown)}]; expected "
                          f"{', '.join(spec)}")
    out: dict[str, dict] = {}
    for section, keys in spec.items():
        if section == "task" and section not in config:
            continue  # optional section: absent from the resolved config when not given
        given = config.get(section, {})
        if not isinstance(given, dict):
            raise ConfigError(f"{path}: [{section}] must be a table")
        bad = [k for k in given if k not in keys]
        if bad:
            raise ConfigError(f"{path}: unknown key(s) {', '.join(f'{section}.{k}' for k in bad)}"
                              f"; [{section}] accepts {', '.join(keys)}")
        out[section] = {}
        for key, k in keys.items():
            where = f"{path}: {section}.{key}"
            if key not in given:
                if k.default is REQUIRED:
                    raise ConfigError(f"{where} is required ({k.expected}; {k.doc})")
                out[section][key] = k.default
                continue
            value = given[key]
            if not _type_ok(value, k.types):
                raise ConfigError(f"{where} must be {k.expected}, got {value!r}")
            if isinstance(value, int) and not isinstance(value, bool) and float in k.types:
                value = float(value)
            if k.check is not None and not k.check(value):
                raise ConfigError(f"{where} must be {k.expected}, got {value!r}")
            out[section][key] = value
    if out["verify"]["enabled"] is None:
        out["verify"]["enabled"] = "verify" in config
    _cross_checks(out, path, actuator)
    _sensor_checks(out, config, path, actuator)
    _load_checks(out, config, path, actuator)
    return out


def _load_checks(c: dict, config: dict, path: Path, actuator: str) -> None:
    c["load"]["present"] = "load" in config
    if not c["load"]["present"]:
        return
    m, k = ("kg_m2", "N_m_per_rad") if actuator == "rotary" else ("kg", "N_per_m")
    ld = c["load"]
    for key in (f"mass_min_{m}", f"mass_max_{m}"):
        if ld[key] is None:
            raise ConfigError(f"{path}: load.{key} is required in [load] (a positive number)")
    if ld[f"mass_min_{m}"] > ld[f"mass_max_{m}"]:
        raise ConfigError(f"{path}: load.mass_min_{m} exceeds load.mass_max_{m}")
    if ld[f"stiffness_min_{k}"] > ld[f"stiffness_max_{k}"]:
        raise ConfigError(f"{path}: load.stiffness_min_{k} exceeds load.stiffness_max_{k}")
    if not c["verify"]["enabled"]:
        raise ConfigError(f"{path}: [load] is checked by the time-domain stage: add [verify]")


def _cross_checks(c: dict, path: Path, actuator: str) -> None:
    sp = c["spring"]
    unit = "N_per_m" if actuator == "linear" else "N_m_per_rad"
    if sp["kind"] not in ("fixed", "helical_compression", "torsion_bar") and (
            sp["modulus_GPa"] is None or sp["allowable_stress_MPa"] is None):
        raise ConfigError(f"{path}: spring.kind = {sp['kind']!r} needs spring.modulus_GPa and "
                          "spring.allowable_stress_MPa (no default material for bending)")
    if actuator == "linear":
        t = c["transmission"]
        if (t["leads_mm"] is None) == (t["ballscrews"] is None):
            raise ConfigError(f"{path}: give exactly one of transmission.leads_mm and "
                              "transmission.ballscrews")
        if t["leads_mm"] is not None and t["screw_diameter_mm"] is None:
            raise ConfigError(f"{path}: transmission.screw_diameter_mm is required with "
                              "transmission.leads_mm")
        r = c["requirements"]
        if r["life_h"] > 0 and r["average_speed_m_per_s"] <= 0:
            raise ConfigError(f"{path}: requirements.life_h needs "
                              "requirements.average_speed_m_per_s > 0")
    if sp[f"k_s_min_{unit}"] > sp[f"k_s_max_{unit}"]:
        raise ConfigError(f"{path}: spring.k_s_min_{unit} exceeds spring.k_s_max_{unit}")
    g = c["gains"]
    if g["mode"] == "targets":
        for key in ("omega_c_hz", "zeta_c"):
            if g[key] is None:
                raise ConfigError(f"{path}: gains.{key} is required when gains.mode = 'targets'")
        for key in ("K_p", "K_d_s"):
            if g[key] is not None:
                raise ConfigError(f"{path}: gains.{key} applies only to gains.mode = 'grid'")
    else:
        for key in ("K_p", "K_d_s"):
            if g[key] is None:
                raise ConfigError(f"{path}: gains.{key} is required when gains.mode = 'grid'")
        for key in ("omega_c_hz", "zeta_c"):
            if g[key] is not None:
                raise ConfigError(f"{path}: gains.{key} applies only to gains.mode = 'targets'")
        if any(v <= -1 for v in g["K_p"]):
            raise ConfigError(f"{path}: gains.K_p values must exceed -1 (Omega = sqrt(K_p+1))")
    r = c["requirements"]
    if r["zeta_c_min"] > r["zeta_c_max"]:
        raise ConfigError(f"{path}: requirements.zeta_c_min exceeds requirements.zeta_c_max")
    v = c["verify"]
    if v["enabled"]:
        for name in v["objectives"]:
            scenario = VERIFY_OBJECTIVES[name][3]
            if scenario not in v["scenarios"]:
                raise ConfigError(f"{path}: verify.objectives names {name}, which needs the "
                                  f"'{scenario}' scenario in verify.scenarios")
        if v["objectives"] and c["refine"]["enabled"]:
            raise ConfigError(f"{path}: verify.objectives cannot be combined with "
                              f"refine.enabled = true: refined designs are merged on "
                              f"objectives.names only, which would drop the designs a "
                              f"rollout objective keeps")
        total = len(c["objectives"]["names"]) + len(v["objectives"])
        if total > 4:
            raise ConfigError(f"{path}: objectives.names and verify.objectives hold {total} "
                              f"objectives together; at most 4")
    if "task" in c:
        check_task(c, path)
    needs_task = [n for n in c["objectives"]["names"] if n in TASK_OBJECTIVES]
    if needs_task and "task" not in c:
        raise ConfigError(f"{path}: objective(s) {', '.join(needs_task)} need a [task] section")
