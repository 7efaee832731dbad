"""The objective registry: every objective a study may name, its sense, unit and meaning.

Closed-form objectives (`OBJECTIVES`) come from the one-design kernel (sea_opt.kernel);
rollout objectives (`VERIFY_OBJECTIVES`) from the time-domain stage (sea_opt.verify). The
kernel works in minimization form: a maximized objective is negated (`signs`).
"""

from __future__ import annotations

import numpy as np

from .task_config import TASK_OBJECTIVES

OBJECTIVES = {
    "actuator_mass": ("min", "kg", "motor + transmission + spring mass"),
    "large_force_bandwidth": ("max", "Hz", "large-force bandwidth at F_req (eq 16, B_emf)"),
    "impedance_max": ("min", "N/m", "max |F_l/x_l| over [0, f_band] (eq 6)"),
    "stiction_error": ("min", "N", "F_s/(K_p+1) (eq 23)"),
    "closed_loop_bandwidth": ("max", "Hz", "-3 dB bandwidth of G_cl (eq 5)"),
    "dynamic_range": ("max", "-", "F_sat over the force resolution k_s x sensor resolution"),
    "continuous_force": ("max", "N", "continuous motor torque through the transmission"),
}
"""Objective name → (sense, unit, meaning). Rotary units: kg m², Hz, N m/rad, N m, -, N m."""
OBJECTIVES.update(TASK_OBJECTIVES)


VERIFY_OBJECTIVES = {
    "rollout_static_error": ("min", "N", "largest |F_d - F_l| on the stiction ramp", "stiction"),
    "rollout_sine_error": ("min", "-", "|A - A_cmd|/A_cmd of the sine at the operating "
                           "frequency, saturation on", "sine"),
    "rollout_sine_held_amplitude": ("max", "N", "largest sine amplitude held without "
                                    "saturating (eq 12)", "sine"),
    "rollout_step_overshoot": ("min", "-", "step overshoot, fraction of the step", "step"),
    "rollout_step_settling_time": ("min", "s", "2 % settling time of the step", "step"),
    "rollout_impedance": ("min", "N/m", "|F_l|/|x_l| of the imposed-motion test", "impedance"),
}
"""Rollout metrics a [verify] section may add to the front's objectives: name → (sense, unit,
meaning, the scenario that measures it). Rotary units: N m, -, N m, -, s, N m/rad."""


def signs(names: tuple[str, ...]) -> np.ndarray:
    """+1 for a minimized, -1 for a maximized objective (closed-form or rollout), in order."""
    registry = {**OBJECTIVES, **VERIFY_OBJECTIVES}
    unknown = [n for n in names if n not in registry]
    if unknown:
        raise ValueError(f"unknown objective(s) {unknown}; known: {', '.join(registry)}")
    return np.array([1.0 if registry[n][0] == "min" else -1.0 for n in names])
