"""The keys of a design-sweep's optional stages: [verify] (time-domain rollouts), [sensor],
[load] and [refine] (docs/study-config.md)."""

from __future__ import annotations

import math

from ..objectives import VERIFY_OBJECTIVES
from .keys import (
    NUM,
    Key,
    non_negative,
    optional,
    positive,
    positive_or_inf,
)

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
        "sample_rate_hz": Key(NUM, None, optional(positive), "a positive number",
                              "control rate [Hz] (default [controller] or 1000)"),
        "delay_samples": Key((int,), None, optional(lambda v: v >= 0), "a whole number >= 0",
                             "control periods of delay (default [controller] or 0)"),
        "derivative_cutoff_hz": Key(NUM, None, optional(positive_or_inf),
                                    "a positive number or inf",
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
        "screen_band": Key(NUM, 0.5, non_negative, "a non-negative number",
                           "a screened margin not more than screen_band inside its limit "
                           "(value above (1 - band) x limit, or past it) sends that "
                           "scenario of the design to confirmation"),
        "screen_above_designs": Key((int,), 64, lambda v: v >= 0, "a whole number >= 0",
                                    "the float32 screen runs only when more designs than "
                                    "this are verified; fewer are all confirmed in float64 "
                                    "(every scenario of every design)"),
        f"noise_std_{f}": Key(NUM, 0.0, non_negative, "a non-negative number",
                              f"force sensor noise standard deviation [{f}]"),
        f"quantization_{f}": Key(NUM, 0.0, non_negative, "a non-negative number",
                                 f"force sensor quantization step [{f}]"),
        "seed": Key((int,), None, optional(lambda v: v >= 0), "a whole number >= 0",
                    "sensor noise seed (default study.seed)"),
        f"stiction_{f}": Key(NUM, None, optional(non_negative), "a non-negative number",
                             f"breakaway friction at the motor [{f}] (default the "
                             "requirements' stiction force)"),
        f"coulomb_{f}": Key(NUM, None, optional(non_negative), "a non-negative number",
                            f"kinetic friction at the motor [{f}] (default the stiction value)"),
        f"step_amplitude_{f}": Key(NUM, None, optional(positive), "a positive number",
                                   f"force step [{f}] (default the required force)"),
        "step_horizon_s": Key(NUM, 0.2, positive, "a positive number", "step rollout length [s]"),
        "step_overshoot_max": Key(NUM, math.inf, positive_or_inf, "a positive number",
                                  "allowed step overshoot [fraction of the step]"),
        "step_settling_time_max_s": Key(NUM, math.inf, positive_or_inf, "a positive number",
                                        "allowed 2 % settling time [s]"),
        f"sine_amplitude_{f}": Key(NUM, None, optional(positive), "a positive number",
                                   f"commanded sine amplitude [{f}] (default the required "
                                   "force)"),
        "sine_frequency_hz": Key(NUM, None, optional(positive), "a positive number",
                                 "sine frequency [Hz] (default the operational bandwidth)"),
        "sine_periods": Key((int,), 4, lambda v: v >= 2, "a whole number >= 2",
                            "sine rollout length in periods; the second half is measured"),
        "sine_amplitude_error_max": Key(NUM, 0.1, positive_or_inf, "a positive number",
                                        "allowed |A - A_cmd|/A_cmd of the held sine [-]"),
        f"impedance_amplitude_{x}": Key(NUM, 1.0, positive, "a positive number",
                                        f"imposed load motion amplitude [{x}]"),
        "impedance_frequency_hz": Key(NUM, None, optional(positive), "a positive number",
                                      "imposed motion frequency [Hz] (default the impedance "
                                      "band, else the operational bandwidth)"),
        "impedance_periods": Key((int,), 4, lambda v: v >= 2, "a whole number >= 2",
                                 "impedance rollout length in periods; second half measured"),
        f"stiction_ramp_rate_{f}_per_s": Key(NUM, None, optional(positive), "a positive number",
                                             f"force ramp rate of the stiction test [{f}/s] "
                                             "(default 10 x stiction per second)"),
        "stiction_horizon_s": Key(NUM, 0.5, positive, "a positive number",
                                  "stiction ramp length [s]; the last 80 % is measured"),
        "backlash": Key((str,), "none", lambda v: v in BACKLASH_SOURCES,
                        "'none' or 'catalog'",
                        "transmission backlash in the rollouts: none, or each gearbox's "
                        "catalog backlash_arcmin (a deadband at the spring)"),
        backlash_key(rotary): Key(NUM, None, optional(non_negative), "a non-negative number",
                                  "one backlash for every design, in place of "
                                  "verify.backlash (rotary: arcmin at the gearbox output; "
                                  "linear: mm of axial play at the spring)"),
        "spring_table": Key((str,), None, optional(lambda v: bool(v)), "a CSV file name",
                            "a nonlinear spring for the rollouts (deflection_rad,torque_N_m "
                            "or deflection_m,force_N; relative to the study file), in series "
                            "with the transmission's stiffness, in place of k_s"),
    }


BACKLASH_SOURCES = ("none", "catalog")
"""Where verify.backlash takes the rollouts' deadband from."""


def backlash_key(rotary: bool) -> str:
    """The [verify] key of one backlash figure for every design (unit in the name)."""
    return "backlash_arcmin" if rotary else "backlash_mm"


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
        f"resolution_{x}": Key(NUM, 0.0, non_negative, "a non-negative number",
                               f"deflection step [{x}] (kind = 'deflection')"),
        f"noise_std_{x}": Key(NUM, 0.0, non_negative, "a non-negative number",
                              f"deflection noise standard deviation [{x}] (kind = "
                              "'deflection')"),
        f"force_resolution_{f}": Key(NUM, 0.0, non_negative, "a non-negative number",
                                     f"force step [{f}] (kind = 'load_cell')"),
        f"force_noise_std_{f}": Key(NUM, 0.0, non_negative, "a non-negative number",
                                    f"force noise standard deviation [{f}] (kind = "
                                    "'load_cell')"),
    }


def load_keys(rotary: bool) -> dict[str, Key]:
    """The [load] section: the loads the actuator must be stable against (sea_opt.coupled)."""
    m, k, b = ("kg_m2", "N_m_per_rad", "N_m_s_per_rad") if rotary else ("kg", "N_per_m",
                                                                          "N_s_per_m")
    return {
        f"mass_min_{m}": Key(NUM, None, positive, "a positive number",
                             f"lightest load on the spring's output [{m}]"),
        f"mass_max_{m}": Key(NUM, None, positive, "a positive number",
                             f"heaviest load [{m}]"),
        "mass_count": Key((int,), 24, lambda v: v >= 1, "a whole number >= 1",
                          "log-spaced load masses checked"),
        f"stiffness_min_{k}": Key(NUM, 0.0, non_negative, "a non-negative number",
                                  f"softest environment [{k}] (0: a free load)"),
        f"stiffness_max_{k}": Key(NUM, math.inf, positive_or_inf, "a positive number or inf",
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
    "learning_rate": Key(NUM, 0.03, positive, "a positive number",
                         "adam step in the normalized box [-]"),
    "penalty": Key(NUM, 10.0, positive, "a positive number", "initial penalty mu [-]"),
    "penalty_growth": Key(NUM, 4.0, lambda v: math.isfinite(v) and v >= 1,
                          "a finite number >= 1", "mu factor per round [-]"),
    "temperature": Key(NUM, 0.01, positive, "a positive number",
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

