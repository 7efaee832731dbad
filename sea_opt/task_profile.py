"""Periodic task profiles: joint angle θ_l(t) and joint torque τ_l(t) over one cycle.

A profile comes from a CSV with named columns whose unit is in the name:

    time:   *_s (seconds) or *_percent (percent of the cycle, scaled by the stride period)
    angle:  *_deg or *_rad
    torque: *_N_m / *_Nm (absolute) or *_N_m_per_kg (scaled by the body mass)
    optional derivative columns: velocity *_rad_s / *_deg_s, acceleration *_rad_s2 /
    *_deg_s2, torque rate *_Nm_s / *_N_m_s, torque second derivative *_Nm_s2 / *_N_m_s2

Two ways to turn samples into a time series (SI, rad, N m, s):

- `resample` (samples > 0): the samples are one period; a last sample at 100 % of the cycle
  (time equal to the period) repeats the first and is dropped; the signal is the trigonometric
  interpolant of what is left, sampled at `samples` equal steps, and the derivatives are exact
  derivatives of that interpolant (spectral differentiation). Derivative columns are not
  allowed then.
- as given (samples = 0): the samples are used as they are, at equal weight; derivatives
  come from the named columns, or where a column is not named from numpy's central
  difference (`np.gradient`, one-sided at the ends).

Cycle integrals (energy per cycle) are period × mean over the samples; RMS values are the
root of the mean square over the samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import UserError
from .io import parse_float_column, read_csv_table

ANGLE_UNITS = {"_deg": math.pi / 180.0, "_rad": 1.0}
VELOCITY_UNITS = {"_rad_s": 1.0, "_deg_s": math.pi / 180.0}
ACCELERATION_UNITS = {"_rad_s2": 1.0, "_deg_s2": math.pi / 180.0}
TORQUE_UNITS = {"_N_m_per_kg": None, "_N_m": 1.0, "_Nm": 1.0}
TORQUE_RATE_UNITS = {"_Nm_s": 1.0, "_N_m_s": 1.0}
TORQUE_ACCEL_UNITS = {"_Nm_s2": 1.0, "_N_m_s2": 1.0}
TIME_UNITS = {"_percent": None, "_s": 1.0}


@dataclass(frozen=True)
class Profile:
    """One periodic task in SI: samples of θ_l [rad], ω_l [rad/s], α_l [rad/s²], τ_l [N m],
    τ̇_l [N m/s], τ̈_l [N m/s²] at n equal steps over one period [s]. `name` says where it
    came from."""

    name: str
    period_s: float
    angle: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray
    torque_rate: np.ndarray
    torque_accel: np.ndarray

    def __post_init__(self) -> None:
        n = self.angle.shape
        for f in ("velocity", "acceleration", "torque", "torque_rate", "torque_accel"):
            v = getattr(self, f)
            if v.shape != n:
                raise ValueError(f"Profile.{f} has shape {v.shape}, angle has {n}")
            if not np.all(np.isfinite(v)):
                raise ValueError(f"Profile.{f} of {self.name} is not finite")
        if not (math.isfinite(self.period_s) and self.period_s > 0):
            raise ValueError(f"Profile.period_s must be positive, got {self.period_s}")

    @property
    def samples(self) -> int:
        return int(self.angle.size)

    @property
    def time_s(self) -> np.ndarray:
        return np.arange(self.samples) * (self.period_s / self.samples)


def _unit(path: Path, key: str, column: str, table: dict[str, float | None]) -> float | None:
    for suffix, scale in table.items():
        if column.endswith(suffix):
            return scale
    raise UserError(f"{path}: {key} {column!r} must end in one of {', '.join(table)} "
                    "(the unit is read from the name)")


def periodic_derivatives(x: np.ndarray, period_s: float, orders: int = 2) -> list[np.ndarray]:
    """Exact first and second derivatives of the trigonometric interpolant of one period of
    equally spaced samples x (n samples, the last not repeating the first). For even n the
    Nyquist term is dropped from the derivatives (it has no real derivative)."""
    n = x.size
    spectrum = np.fft.rfft(x)
    w = 2.0 * np.pi * np.fft.rfftfreq(n, d=period_s / n)
    if n % 2 == 0:
        spectrum = spectrum.copy()
        spectrum[-1] = 0.0
    return [np.fft.irfft(spectrum * (1j * w) ** k, n=n) for k in range(1, orders + 1)]


def resample_periodic(x: np.ndarray, samples: int) -> np.ndarray:
    """The trigonometric interpolant of one period of samples x (n of them, the last not
    repeating the first), sampled at `samples` equal steps. Harmonics above samples/2 are
    dropped when samples < n."""
    n = x.size
    if samples == n:
        return np.array(x, dtype=np.float64)
    spectrum = np.fft.rfft(x) * (samples / n)
    if n % 2 == 0 and samples > n:  # n's Nyquist term becomes an ordinary cosine: halve it
        spectrum[-1] *= 0.5
    out = np.zeros(samples // 2 + 1, dtype=complex)
    m = min(out.size, spectrum.size)
    out[:m] = spectrum[:m]
    if samples % 2 == 0 and samples < n:  # the new Nyquist term: real part of both sides
        out[-1] = 2.0 * out[-1].real
    return np.fft.irfft(out, n=samples)


@dataclass(frozen=True)
class ProfileSpec:
    """How to read a profile CSV (column names carry units; see module docstring)."""

    time_column: str
    angle_column: str
    torque_column: str
    torque_sign: float = 1.0
    velocity_column: str = ""
    acceleration_column: str = ""
    torque_rate_column: str = ""
    torque_accel_column: str = ""
    samples: int = 0


def load_profile(path: str | Path, spec: ProfileSpec, period_s: float,
                 body_mass_kg: float) -> Profile:
    """Read one profile CSV into SI arrays, scaled by the stride period [s] and body mass
    [kg] where the columns are per cycle percent or per kg. Errors name the file and column."""
    p = Path(path)
    header, rows = read_csv_table(p)
    if len(rows) < 4:
        raise UserError(f"{p}: a task profile needs at least 4 rows, found {len(rows)}")

    def column(key: str, name: str, table: dict) -> tuple[np.ndarray, float | None]:
        scale = _unit(p, f"task.{key}", name, table)
        values, _ = parse_float_column(p, header, rows, name, allow_bad=False)
        return values, scale

    t, t_scale = column("time_column", spec.time_column, TIME_UNITS)
    t = t * (period_s / 100.0 if t_scale is None else t_scale)
    step = np.diff(t)
    if np.any(step <= 0):
        raise UserError(f"{p}: column {spec.time_column!r} must increase from row to row")
    dt = (t[-1] - t[0]) / (t.size - 1)
    if np.max(np.abs(step - dt)) > 1e-6 * max(dt, 1e-300) * t.size:
        raise UserError(f"{p}: column {spec.time_column!r} must be equally spaced")
    angle, a_scale = column("angle_column", spec.angle_column, ANGLE_UNITS)
    angle = angle * a_scale
    torque, m_scale = column("torque_column", spec.torque_column, TORQUE_UNITS)
    torque = spec.torque_sign * torque * (body_mass_kg if m_scale is None else m_scale)
    named = {"velocity_column": (spec.velocity_column, VELOCITY_UNITS),
             "acceleration_column": (spec.acceleration_column, ACCELERATION_UNITS),
             "torque_rate_column": (spec.torque_rate_column, TORQUE_RATE_UNITS),
             "torque_accel_column": (spec.torque_accel_column, TORQUE_ACCEL_UNITS)}
    if spec.samples > 0:
        given = [k for k, (c, _) in named.items() if c]
        if given:
            raise UserError(f"{p}: task.{given[0]} cannot be combined with task.samples > 0 "
                            "(resampled profiles are differentiated exactly; set samples = 0 "
                            "to use the columns as given)")
        if abs(t[-1] - t[0] - period_s) <= 1e-6 * period_s:  # last row repeats the first
            angle, torque = angle[:-1], torque[:-1]
        angle = resample_periodic(angle, spec.samples)
        torque = resample_periodic(torque, spec.samples)
        velocity, acceleration = periodic_derivatives(angle, period_s)
        torque_rate, torque_accel = periodic_derivatives(torque, period_s)
        return Profile(name=p.name, period_s=period_s, angle=angle, velocity=velocity,
                       acceleration=acceleration, torque=torque, torque_rate=torque_rate,
                       torque_accel=torque_accel)
    out = {}
    base = {"velocity_column": angle, "acceleration_column": None,
            "torque_rate_column": torque, "torque_accel_column": None}
    for key, (name, table) in named.items():
        if name:
            values, scale = column(key, name, table)
            values = values * scale
            if key.startswith("torque"):
                values = spec.torque_sign * values
        else:
            src = base[key] if base[key] is not None else out[
                "velocity_column" if key == "acceleration_column" else "torque_rate_column"]
            values = np.gradient(src, dt)
        out[key] = values
    return Profile(name=p.name, period_s=period_s,
                   angle=angle, velocity=out["velocity_column"],
                   acceleration=out["acceleration_column"], torque=torque,
                   torque_rate=out["torque_rate_column"],
                   torque_accel=out["torque_accel_column"])


def sinusoid(period_s: float, samples: int, angle_amplitude_rad: float,
             torque_amplitude_N_m: float, phase_rad: float = 0.0) -> Profile:
    """θ_l = A sin(ωt), τ_l = T sin(ωt + φ), ω = 2π/period: a profile with closed forms."""
    w = 2.0 * math.pi / period_s
    t = np.arange(samples) * (period_s / samples)
    a, tq = angle_amplitude_rad, torque_amplitude_N_m
    return Profile(name="sinusoid", period_s=period_s, angle=a * np.sin(w * t),
                   velocity=a * w * np.cos(w * t), acceleration=-a * w * w * np.sin(w * t),
                   torque=tq * np.sin(w * t + phase_rad),
                   torque_rate=tq * w * np.cos(w * t + phase_rad),
                   torque_accel=-tq * w * w * np.sin(w * t + phase_rad))
