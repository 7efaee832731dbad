"""What identification fits and how: the parameters, their units, the experiments that
determine them, and FitSettings."""

from __future__ import annotations

import math
from dataclasses import dataclass

PARAMETERS = ("m_m", "b_m", "F_c", "delay_s", "command_gain", "F_sat", "V_sat",
              "command_deadband")
"""The physical parameters, in the order of the simulator's parameter vector θ."""

REPORTED = ("m_m", "b_m", "F_sat", "V_sat", "F_c", "delay_s", "command_gain")
"""Parameters every report carries, in report order (command_deadband only when fitted)."""

LOG_SCALED = frozenset({"m_m", "F_sat", "V_sat"})  # strictly positive: fitted as log(value)

UNITS = {
    "linear": {"m_m": "kg", "b_m": "N s/m", "k_s": "N/m", "F_sat": "N", "V_sat": "m/s",
               "F_c": "N", "delay_s": "s", "command_gain": "1", "command_deadband": "N",
               "force": "N"},
    "rotary": {"m_m": "kg m^2", "b_m": "N m s/rad", "k_s": "N m/rad", "F_sat": "N m",
               "V_sat": "rad/s", "F_c": "N m", "delay_s": "s", "command_gain": "1",
               "command_deadband": "N m", "force": "N m"},
}

EXPERIMENTS = {
    "m_m": "log steps with a clear transient (a rise time of several samples) so the "
           "spring-mass resonance is resolved",
    "b_m": "log steps whose transient decays over many samples (or sinusoids near the "
           "resonance) so the damping is resolved",
    "F_c": "log slow, small motions (a slow ramp or a low-frequency sine of the command) "
           "where Coulomb friction is a large part of the motor force",
    "delay_s": "log steps sampled faster than the delay",
    "command_gain": "log steps that settle, so the steady spring force shows the gain",
    "F_sat": "log a step whose command exceeds the motor's peak force, so the force limit "
             "is reached and held",
    "command_deadband": "log several small steps (a few times the friction force) beside "
                        "large ones",
    "V_sat": "log large steps (or fast sines) that drive the motor speed toward its no-load "
             "speed while force-limited",
}


@dataclass(frozen=True)
class FitSettings:
    """How to fit.

    k_s: spring stiffness [N/m; rotary N m/rad]; None fits it from logged x_m.
    units: "linear" or "rotary" (labels only; the mathematics is the same).
    delay_max_s: largest transport delay searched [s].
    step_s: internal integration step [s]; None chooses min(median dt/2, 0.25/ω_n).
    max_iter: Levenberg-Marquardt iterations at most.
    friction_smoothing: v_eps as a fraction of the peak motor speed in the data [-].
    offsets: "per-log" (one sensor zero per log) or "shared" (one for all) or "none".
    delays: "per-log" (one transport delay per log: the logged command time is not when the
        motor received it) or "shared" (one for all logs).
    deadband: also fit a command deadband δ (F_m = g sign(u) max(|u| - δ, 0)).
    per_log_fits: refit every log alone to check the logs agree (the consistency block).
    reference_tolerance: largest relative disagreement of the measured step with a reference
        sensor before a log is flagged [-].
    exclude_inconsistent: leave out of the fit every log flagged before fitting (its sensors
        disagree with the reference, or its rest offset is large against its step).
    """

    k_s: float | None = None
    units: str = "linear"
    delay_max_s: float = 0.05
    step_s: float | None = None
    max_iter: int = 100
    friction_smoothing: float = 0.001
    offsets: str = "per-log"
    delays: str = "per-log"
    deadband: bool = False
    per_log_fits: bool = True
    reference_tolerance: float = 0.10
    exclude_inconsistent: bool = False

    def __post_init__(self) -> None:
        if self.k_s is not None and not (math.isfinite(self.k_s) and self.k_s > 0):
            raise ValueError(f"FitSettings.k_s must be positive and finite, got {self.k_s!r}")
        if self.units not in UNITS:
            raise ValueError(f"FitSettings.units must be 'linear' or 'rotary', got {self.units!r}")
        if not (math.isfinite(self.delay_max_s) and self.delay_max_s >= 0):
            raise ValueError("FitSettings.delay_max_s must be non-negative and finite")
        if self.step_s is not None and not (math.isfinite(self.step_s) and self.step_s > 0):
            raise ValueError("FitSettings.step_s must be positive and finite")
        if self.max_iter < 1:
            raise ValueError("FitSettings.max_iter must be >= 1")
        if not (0 < self.friction_smoothing < 1):
            raise ValueError("FitSettings.friction_smoothing must lie in (0, 1)")
        if self.offsets not in ("per-log", "shared", "none"):
            raise ValueError("FitSettings.offsets must be 'per-log', 'shared' or 'none'")
        if self.delays not in ("per-log", "shared"):
            raise ValueError("FitSettings.delays must be 'per-log' or 'shared'")
        if not (math.isfinite(self.reference_tolerance) and self.reference_tolerance > 0):
            raise ValueError("FitSettings.reference_tolerance must be positive and finite")

