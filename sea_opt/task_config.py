"""The [task] section of a rotary study: its keys, and the per-pair Drive records and stacked
profiles it builds (sea_opt.task). No JAX at import (the schema is read by --help paths).

Motor figures come from the catalog row; where a row lacks one the section supplies it:
terminal resistance R [Ω] falls back to K_t V_nom / T_stall when the row's peak torque is the
stall torque at nominal voltage (the linear speed-torque line, R = V/I_stall), else
`task.resistance_ohm`; thermal resistance and winding time constant fall back to
`task.thermal_resistance_K_per_W` and `task.winding_time_constant_s`. A figure neither gives
is a ConfigError naming the motor.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import ConfigError
from .task_profile import ProfileSpec, load_profile

TASK_CONSTRAINTS = ("task_peak_torque", "task_voltage", "task_thermal",
                    "task_spring_deflection")
"""Margins the [task] section adds, in the order the sweep lists them."""

TASK_OBJECTIVES = {
    "task_energy_per_cycle": ("min", "J", "electrical energy per cycle, regeneration "
                              "allowed (mean over the task's profiles)"),
    "task_energy_per_cycle_no_regen": ("min", "J", "electrical energy per cycle drawn from "
                                       "the supply, none returned (mean over the profiles)"),
    "task_peak_electrical_power": ("min", "W", "largest electrical power drawn (worst "
                                   "profile)"),
    "task_rms_current": ("min", "A", "RMS motor current over a cycle (worst profile)"),
}
"""Objectives the [task] section makes available: name → (sense, unit, meaning)."""

DEFAULT_BODY_MASS_KG = 75.0
DEFAULT_STRIDE_PERIOD_S = 1.1
DEFAULT_WINDING_MAX_C = 125.0


def task_keys(Key, REQUIRED, NUM) -> dict:
    """The [task] schema (Key records of sea_opt.study.keys)."""

    def paths(x):
        return isinstance(x, list) and len(x) > 0 and all(isinstance(v, str) and v for v in x)

    def periods(x):
        return isinstance(x, list) and len(x) > 0 and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            and v > 0 for v in x)

    def pos(x):
        return math.isfinite(x) and x > 0

    def opt_pos(x):
        return x is None or pos(x)

    def col(doc):
        return Key((str,), "", None, "a column name (unit in the name) or ''", doc)

    return {
        "profile_csv": Key((list,), REQUIRED, paths, "a list of CSV paths",
                           "task profiles (one per speed), relative to the study file; all "
                           "must be met"),
        "stride_period_s": Key((list,), [DEFAULT_STRIDE_PERIOD_S], periods,
                               "a list of positive numbers (one, or one per profile)",
                               "stride (cycle) period of each profile [s]"),
        "body_mass_kg": Key(NUM, DEFAULT_BODY_MASS_KG, pos, "a positive number",
                            "scales torque columns given per kg [kg]"),
        "time_column": Key((str,), "gait_cycle_percent", bool, "a column name",
                           "time column: *_percent (of the cycle) or *_s"),
        "angle_column": Key((str,), "ankle_angle_deg", bool, "a column name",
                            "joint angle column: *_deg or *_rad"),
        "torque_column": Key((str,), "ankle_moment_N_m_per_kg", bool, "a column name",
                             "joint torque column: *_N_m, *_Nm or *_N_m_per_kg"),
        "torque_sign": Key(NUM, 1.0, lambda v: v in (1.0, -1.0), "1 or -1",
                           "multiplies the torque column so that torque x angular velocity is "
                           "the power the actuator delivers"),
        "velocity_column": col("angular velocity column (*_rad_s, *_deg_s); samples = 0 only"),
        "acceleration_column": col("angular acceleration column (*_rad_s2); samples = 0 only"),
        "torque_rate_column": col("torque rate column (*_Nm_s, *_N_m_s); samples = 0 only"),
        "torque_accel_column": col("torque second derivative column (*_Nm_s2); samples = 0 "
                                   "only"),
        "samples": Key((int,), 256, lambda v: v == 0 or v >= 8, "0 or a whole number >= 8",
                       "resample each profile to this many samples per cycle (periodic "
                       "interpolation, exact derivatives); 0: use the rows as given"),
        "bus_voltage_V": Key(NUM, None, opt_pos, "a positive number",
                             "supply voltage [V] (default: parts.bus_voltage_V, else each "
                             "motor's nominal voltage)"),
        "current_limit_A": Key(NUM, None, opt_pos, "a positive number",
                               "drive current limit [A] (default: peak torque / K_t)"),
        "coulomb_friction_N_m": Key(NUM, 0.0, lambda v: math.isfinite(v) and v >= 0,
                                    "a non-negative number", "Coulomb friction at the motor "
                                    "shaft [N m]"),
        "back_drive_efficiency": Key(NUM, None, lambda v: v is None or 0 < v <= 1,
                                     "a number in (0, 1]", "transmission efficiency when the "
                                     "load drives the motor (default: the gearbox's back-drive "
                                     "efficiency, else its forward efficiency)"),
        "quadrant_efficiency": Key((bool,), True, None, "true or false",
                                   "efficiency by power-flow direction (false: load torque "
                                   "divided by the forward efficiency everywhere)"),
        "ambient_temperature_C": Key(NUM, 25.0, math.isfinite, "a number", "[°C]"),
        "winding_temperature_max_C": Key(NUM, DEFAULT_WINDING_MAX_C, math.isfinite, "a number",
                                         "allowed winding temperature [°C]"),
        "resistance_ohm": Key(NUM, None, opt_pos, "a positive number",
                              "terminal resistance [Ω] for motors whose row has none and no "
                              "stall-torque basis"),
        "thermal_resistance_K_per_W": Key(NUM, None, opt_pos, "a positive number",
                                          "winding-to-ambient thermal resistance [K/W] for "
                                          "motors whose row has none"),
        "winding_time_constant_s": Key(NUM, None, opt_pos, "a positive number",
                                       "thermal time constant of the winding [s] for motors "
                                       "whose row has none"),
    }


def check(c: dict, path: Path) -> None:
    """Cross-checks of a resolved config that has a [task] section."""
    t = c["task"]
    if c["study"]["actuator"] != "rotary":
        raise ConfigError(f"{path}: [task] applies to rotary studies (study.actuator = "
                          "'rotary'); a joint angle and torque profile has no linear meaning")
    n_p, n_t = len(t["profile_csv"]), len(t["stride_period_s"])
    if n_t not in (1, n_p):
        raise ConfigError(f"{path}: task.stride_period_s has {n_t} values for {n_p} "
                          "profiles; give one, or one per profile")
    if t["winding_temperature_max_C"] <= t["ambient_temperature_C"]:
        raise ConfigError(f"{path}: task.winding_temperature_max_C must exceed "
                          "task.ambient_temperature_C")


def _motor_figure(cm, value, fallback, key: str, path: Path):
    if value is not None:
        return value
    if fallback is not None:
        return fallback
    raise ConfigError(f"{path}: motor {cm.name!r} has no {key.split('_')[0]} figure in its "
                      f"catalog row; set task.{key}")


def resistance(cm, t: dict, path: Path) -> float:
    """Terminal resistance [Ω] of a catalog motor (see module docstring)."""
    if cm.terminal_resistance_ohm is not None:
        return cm.terminal_resistance_ohm
    if cm.peak_torque_basis.startswith("stall torque at nominal voltage"):
        m = cm.motor
        return m.torque_constant_N_m_per_A * cm.nominal_voltage_V / m.peak_torque_N_m
    return _motor_figure(cm, None, t["resistance_ohm"], "resistance_ohm", path)


def drive_fields(cm, box, t: dict, travel_rad: float, path: Path,
                 parts_bus_voltage_V: float | None = None) -> dict[str, float]:
    """Drive fields (sea_opt.task.Drive, SI) of one (catalog motor, Gearbox) pair.

    Bus voltage: task.bus_voltage_V, else parts.bus_voltage_V, else the motor's nominal
    voltage. Back-drive efficiency: task.back_drive_efficiency, else the gearbox's, else its
    forward efficiency."""
    m = cm.motor
    n = box.ratio
    r_th = _motor_figure(cm, cm.thermal_resistance_K_per_W, t["thermal_resistance_K_per_W"],
                         "thermal_resistance_K_per_W", path)
    tau_w = _motor_figure(cm, cm.winding_thermal_time_constant_s,
                          t["winding_time_constant_s"], "winding_time_constant_s", path)
    back = t["back_drive_efficiency"]
    if back is None:
        back = box.backdrive_efficiency
    bus = t["bus_voltage_V"] if t["bus_voltage_V"] is not None else parts_bus_voltage_V
    return {
        "ratio": n, "efficiency_forward": box.efficiency,
        "efficiency_backward": box.efficiency if back is None else back,
        "inertia": m.rotor_inertia_kg_m2 + box.inertia_kg_m2,
        "viscous": m.viscous_friction_N_m_s_per_rad + box.viscous_friction_N_m_s_per_rad / n**2,
        "coulomb": t["coulomb_friction_N_m"], "torque_constant": m.torque_constant_N_m_per_A,
        "resistance": resistance(cm, t, path),
        "bus_voltage": bus if bus is not None else cm.nominal_voltage_V,
        "current_limit": t["current_limit_A"] if t["current_limit_A"] is not None
        else m.peak_torque_N_m / m.torque_constant_N_m_per_A,
        "peak_torque": m.peak_torque_N_m, "thermal_resistance": r_th,
        "winding_time_constant": tau_w, "ambient_C": t["ambient_temperature_C"],
        "winding_max_C": t["winding_temperature_max_C"], "max_deflection": travel_rad,
    }


def profiles(t: dict, path: Path) -> list:
    """The task's profiles (sea_opt.task_profile.Profile), in SI."""
    spec = ProfileSpec(time_column=t["time_column"], angle_column=t["angle_column"],
                       torque_column=t["torque_column"], torque_sign=t["torque_sign"],
                       velocity_column=t["velocity_column"],
                       acceleration_column=t["acceleration_column"],
                       torque_rate_column=t["torque_rate_column"],
                       torque_accel_column=t["torque_accel_column"], samples=t["samples"])
    files = t["profile_csv"]
    periods = t["stride_period_s"] * (len(files) if len(t["stride_period_s"]) == 1 else 1)
    out = []
    for f, period in zip(files, periods, strict=True):
        p = Path(f)
        p = p if p.is_absolute() else path.parent / p
        out.append(load_profile(p, spec, period, t["body_mass_kg"]))
    sizes = {p.samples for p in out}
    if len(sizes) > 1:
        raise ConfigError(f"{path}: task profiles have different row counts {sorted(sizes)}; "
                          "set task.samples > 0 to resample them to one")
    return out


def drive_table(fields: list[dict[str, float]]) -> dict[str, np.ndarray]:
    """Per-pair Drive fields stacked into arrays (pair axis first)."""
    return {k: np.array([f[k] for f in fields], dtype=np.float64) for k in fields[0]}


@dataclass(frozen=True)
class TaskData:
    """A study's task: per-pair Drive fields (arrays, pair axis first, SI), its profiles
    (sea_opt.task_profile.Profile) and the load model (efficiency by quadrant or not)."""

    drive: dict[str, np.ndarray]
    profiles: tuple
    quadrant_efficiency: bool

    SAMPLES_PER_CHUNK = 1 << 22
    """Candidate-samples evaluated at once (bounds the sweep's memory: chunk x P x n)."""

    @property
    def samples(self) -> int:
        return len(self.profiles) * self.profiles[0].samples

    @property
    def max_chunk(self) -> int:
        return max(1, self.SAMPLES_PER_CHUNK // self.samples)

    def digest(self) -> bytes:
        h = hashlib.sha256(repr(self.quadrant_efficiency).encode())
        for k in sorted(self.drive):
            h.update(k.encode())
            h.update(np.ascontiguousarray(self.drive[k], dtype=np.float64).tobytes())
        for p in self.profiles:
            h.update(repr(p.period_s).encode())
            for f in ("angle", "velocity", "acceleration", "torque", "torque_rate",
                      "torque_accel"):
                h.update(np.ascontiguousarray(getattr(p, f), dtype=np.float64).tobytes())
        return h.digest()
