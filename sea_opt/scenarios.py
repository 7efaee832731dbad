"""Load cases for the time-domain rollouts: what the force command and the load do over time.

Each scenario is a small frozen record, a PyTree whose numbers are static (they fix the
horizon and the compiled program) except `Recorded`, whose samples are data. Every scenario
gives, at a time t [s] (a traced scalar), the desired force F_d [N] and the imposed load
position x_l [m] and velocity v_l [m/s] through `signals(t)`.

- `Step`: F_d jumps from 0 to amplitude_N at start_s; load fixed.
- `Ramp`: F_d = rate_N_per_s · t; load fixed (the quasi-static stiction case of eq 21-24).
- `Sine`: F_d = amplitude_N · sin(2π f t); load fixed (eq 5, and eq 16 when saturating).
- `Chirp`: linear sweep f0_hz → f1_hz over the horizon; load fixed.
- `Recorded`: F_d interpolated linearly from a recorded (t, F_d) series; load fixed.
- `LoadMotion`: free end, F_d = 0, imposed x_l = amplitude_m · sin(2π f t) (eq 6, impedance).
- `LoadRelease`: a load mass (sea_opt.rollout_records.Load) on the spring's output, clamped
  while the actuator holds hold_N against it, released at release_s with F_d = 0 after: the
  load-coupled loop's stability seen in the time domain (the force decays or grows).
- `WallImpact`: a free load mass pushed by a force step amplitude_N onto a wall gap_m away
  (the Load's stiffness and damping, engaged while the mass is past the wall).
- `Combined`: a Step, Ramp, Sine or LoadMotion with all its numbers as data, inside a longer
  horizon (`Combined.of`): every scenario of a [verify] stage shares one compiled program.

`settle_s` starts the steady-state window over which the window metrics (RMS and largest
tracking error, amplitude and phase at the command frequency, saturation ratio) are taken.
For `Sine` and `LoadMotion` the window is shortened to a whole number of periods ending at
the horizon, so the amplitude and phase are exact Fourier projections.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from ._types import TWO_PI, Array
from .errors import UserError
from .io import parse_float_column, read_csv_table

SCENARIO_KINDS = ("step", "ramp", "sine", "chirp", "recorded", "load-motion",
                  "load-release", "wall-impact")
"""Names accepted by `make_scenario` and `sea-opt simulate --scenario`."""


def _check_step_amplitude(owner: str, amplitude_N: float) -> None:
    """A force step's amplitude [N]: finite and non-zero (rise and settling are measured
    relative to it)."""
    _check(owner, "amplitude_N", amplitude_N)
    if amplitude_N == 0:
        raise ValueError(f"{owner}.amplitude_N must be non-zero (rise and settling are "
                         "measured relative to it)")


def _check(owner: str, name: str, value: float, *, positive: bool = False,
           non_negative: bool = False) -> None:
    ok = isinstance(value, int | float) and math.isfinite(value)
    if ok and positive:
        ok = value > 0
    if ok and non_negative:
        ok = value >= 0
    if not ok:
        kind = "positive " if positive else "non-negative " if non_negative else ""
        raise ValueError(f"{owner}.{name} must be a {kind}finite number, got {value!r}")


STATIC_FIELDS = ("horizon_s", "settle_s")
"""Scenario fields that fix the compiled program (the number of samples); the rest are data,
so a new amplitude or frequency reuses the compiled rollout."""


def _register(cls):
    """Register a scenario dataclass: horizon and settle static, the other fields data."""
    names = [f.name for f in dataclasses.fields(cls)]
    data = [n for n in names if n not in STATIC_FIELDS]
    return jax.tree_util.register_dataclass(cls, data_fields=data,
                                            meta_fields=[n for n in names if n in STATIC_FIELDS])


def _concrete(*values) -> bool:
    """True when every value is a plain number (validated); False under tracing/unflattening."""
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


class _Base:
    horizon_s: float
    settle_s: float

    def _check_common(self) -> None:
        owner = type(self).__name__
        _check(owner, "horizon_s", self.horizon_s, positive=True)
        _check(owner, "settle_s", self.settle_s, non_negative=True)
        if self.settle_s >= self.horizon_s:
            raise ValueError(f"{owner}.settle_s ({self.settle_s}) must be shorter than "
                             f"{owner}.horizon_s ({self.horizon_s})")

    # Defaults, overridden where the scenario defines them.
    @property
    def reference_frequency(self) -> float | None:
        """Angular frequency [rad/s] at which amplitude and phase are measured, or None."""
        return None

    @property
    def step_level(self) -> float | None:
        """Final value [N] of a step command (for rise, overshoot, settling), or None."""
        return None

    moves_load: ClassVar[bool] = False
    """The load end moves (x_l imposed); else it is fixed at x_l = 0."""
    periodic: ClassVar[bool] = False
    """Amplitude and phase are measured at `reference_frequency` over whole periods."""
    has_step: ClassVar[bool] = False
    """Rise, overshoot and settling are measured against `step_level`."""
    couples_load: ClassVar[bool] = False
    """A load mass (Load) is a state of the plant; `signals` then gives x_l = v_l = 0 and
    the load's motion is the rollout's."""
    combined: ClassVar[bool] = False
    """A `Combined` scenario: its own length (`steps`) and window are data."""


@_register
@dataclass(frozen=True)
class Step(_Base):
    """F_d = amplitude_N for t ≥ start_s, else 0 [N]; load fixed."""

    amplitude_N: float
    horizon_s: float
    start_s: float = 0.0
    settle_s: float = 0.0

    def __post_init__(self) -> None:
        if not _concrete(self.amplitude_N, self.start_s):
            return  # rebuilt from PyTree leaves (traced): validated when first made
        _check_step_amplitude("Step", self.amplitude_N)
        _check("Step", "start_s", self.start_s, non_negative=True)
        self._check_common()
        if self.start_s >= self.horizon_s:
            raise ValueError(f"Step.start_s ({self.start_s}) must be inside the horizon "
                             f"({self.horizon_s} s)")

    has_step: ClassVar[bool] = True

    @property
    def step_level(self) -> float:
        return self.amplitude_N

    def signals(self, t: Array) -> tuple[Array, Array, Array]:
        zero = jnp.zeros_like(t)
        f = jnp.where(t >= self.start_s, jnp.asarray(self.amplitude_N, t.dtype), zero)
        return f, zero, zero


@_register
@dataclass(frozen=True)
class Ramp(_Base):
    """F_d = rate_N_per_s · t [N]; load fixed."""

    rate_N_per_s: float
    horizon_s: float
    settle_s: float = 0.0

    def __post_init__(self) -> None:
        if not _concrete(self.rate_N_per_s):
            return  # rebuilt from PyTree leaves (traced): validated when first made
        _check("Ramp", "rate_N_per_s", self.rate_N_per_s)
        self._check_common()

    def signals(self, t: Array) -> tuple[Array, Array, Array]:
        zero = jnp.zeros_like(t)
        return self.rate_N_per_s * t, zero, zero


@_register
@dataclass(frozen=True)
class Sine(_Base):
    """F_d = amplitude_N · sin(2π frequency_hz t) [N]; load fixed."""

    amplitude_N: float
    frequency_hz: float
    horizon_s: float
    settle_s: float = 0.0

    def __post_init__(self) -> None:
        if not _concrete(self.amplitude_N, self.frequency_hz):
            return  # rebuilt from PyTree leaves (traced): validated when first made
        _check("Sine", "amplitude_N", self.amplitude_N, positive=True)
        _check("Sine", "frequency_hz", self.frequency_hz, positive=True)
        self._check_common()
        _check_periods("Sine", self)

    periodic: ClassVar[bool] = True

    @property
    def reference_frequency(self) -> float:
        return TWO_PI * self.frequency_hz

    def signals(self, t: Array) -> tuple[Array, Array, Array]:
        zero = jnp.zeros_like(t)
        return self.amplitude_N * jnp.sin(self.reference_frequency * t), zero, zero


@_register
@dataclass(frozen=True)
class Chirp(_Base):
    """F_d = amplitude_N · sin(φ(t)), frequency sweeping linearly f0_hz → f1_hz over the horizon."""

    amplitude_N: float
    f0_hz: float
    f1_hz: float
    horizon_s: float
    settle_s: float = 0.0

    def __post_init__(self) -> None:
        if not _concrete(self.amplitude_N, self.f0_hz, self.f1_hz):
            return  # rebuilt from PyTree leaves (traced): validated when first made
        _check("Chirp", "amplitude_N", self.amplitude_N, positive=True)
        _check("Chirp", "f0_hz", self.f0_hz, non_negative=True)
        _check("Chirp", "f1_hz", self.f1_hz, positive=True)
        self._check_common()

    def signals(self, t: Array) -> tuple[Array, Array, Array]:
        zero = jnp.zeros_like(t)
        rate = (self.f1_hz - self.f0_hz) / self.horizon_s
        phase = TWO_PI * (self.f0_hz * t + 0.5 * rate * t * t)
        return self.amplitude_N * jnp.sin(phase), zero, zero


@_register
@dataclass(frozen=True)
class LoadMotion(_Base):
    """Free end, F_d = 0: imposed x_l = amplitude_m · sin(2π frequency_hz t) [m] (eq 6)."""

    amplitude_m: float
    frequency_hz: float
    horizon_s: float
    settle_s: float = 0.0

    moves_load: ClassVar[bool] = True
    periodic: ClassVar[bool] = True

    def __post_init__(self) -> None:
        if not _concrete(self.amplitude_m, self.frequency_hz):
            return  # rebuilt from PyTree leaves (traced): validated when first made
        _check("LoadMotion", "amplitude_m", self.amplitude_m, positive=True)
        _check("LoadMotion", "frequency_hz", self.frequency_hz, positive=True)
        self._check_common()
        _check_periods("LoadMotion", self)

    @property
    def reference_frequency(self) -> float:
        return TWO_PI * self.frequency_hz

    def signals(self, t: Array) -> tuple[Array, Array, Array]:
        w = self.reference_frequency
        return (jnp.zeros_like(t), self.amplitude_m * jnp.sin(w * t),
                self.amplitude_m * w * jnp.cos(w * t))


@_register
@dataclass(frozen=True)
class LoadRelease(_Base):
    """A load mass on the output, clamped at x_l = 0 while F_d = hold_N [N]; from the first
    control instant at or after release_s [s] the clamp is gone (the mass moves in its
    environment, the Load's k_e and b_e about x_l = 0) and F_d = 0."""

    hold_N: float
    release_s: float
    horizon_s: float
    settle_s: float = 0.0

    couples_load: ClassVar[bool] = True

    def __post_init__(self) -> None:
        if not _concrete(self.hold_N, self.release_s):
            return  # rebuilt from PyTree leaves (traced): validated when first made
        _check("LoadRelease", "hold_N", self.hold_N)
        _check("LoadRelease", "release_s", self.release_s, positive=True)
        self._check_common()
        if self.release_s >= self.horizon_s:
            raise ValueError(f"LoadRelease.release_s ({self.release_s}) must be inside the "
                             f"horizon ({self.horizon_s} s)")

    def held(self, t: Array) -> Array:
        """Whether the load is clamped at time t (a control instant) [bool]."""
        return t < self.release_s

    wall: ClassVar[bool] = False
    """The environment acts at every position (about x_l = 0), not only past a wall."""

    def signals(self, t: Array) -> tuple[Array, Array, Array]:
        zero = jnp.zeros_like(t)
        f = jnp.where(t < self.release_s, jnp.asarray(self.hold_N, t.dtype), zero)
        return f, zero, zero


@_register
@dataclass(frozen=True)
class WallImpact(_Base):
    """F_d = amplitude_N [N] from t = 0 on a free load mass at rest at x_l = 0; a wall at
    x_l = gap_m [m] (≥ 0) pushes back with the Load's k_e (x_l − gap_m) + b_e v_l while the
    mass is past it. Rise, overshoot and settling are measured against amplitude_N."""

    amplitude_N: float
    gap_m: float
    horizon_s: float
    settle_s: float = 0.0

    couples_load: ClassVar[bool] = True
    has_step: ClassVar[bool] = True
    wall: ClassVar[bool] = True

    def __post_init__(self) -> None:
        if not _concrete(self.amplitude_N, self.gap_m):
            return  # rebuilt from PyTree leaves (traced): validated when first made
        _check_step_amplitude("WallImpact", self.amplitude_N)
        _check("WallImpact", "gap_m", self.gap_m, non_negative=True)
        self._check_common()

    start_s: ClassVar[float] = 0.0

    @property
    def step_level(self) -> float:
        return self.amplitude_N

    def held(self, t: Array) -> Array:
        return jnp.zeros(jnp.shape(t), bool)

    def signals(self, t: Array) -> tuple[Array, Array, Array]:
        zero = jnp.zeros_like(t)
        return jnp.full_like(t, self.amplitude_N), zero, zero


@partial(jax.tree_util.register_dataclass, data_fields=["t_s", "F_d_N"],
         meta_fields=["horizon_s", "settle_s"])
@dataclass(frozen=True)
class Recorded(_Base):
    """F_d interpolated linearly from samples (t_s [s], strictly increasing; F_d_N [N]).

    Before the first sample F_d holds the first value, after the last it holds the last. The
    horizon defaults to the last sample time. The samples are PyTree data, the rest static.
    """

    t_s: Array
    F_d_N: Array
    horizon_s: float = 0.0
    settle_s: float = 0.0

    def __post_init__(self) -> None:
        t = self.t_s
        if isinstance(t, np.ndarray | list | tuple):
            t = np.asarray(t, dtype=float)
            f = np.asarray(self.F_d_N, dtype=float)
            if t.ndim != 1 or f.shape != t.shape:
                raise ValueError("Recorded.t_s and Recorded.F_d_N must be 1-d of equal length")
            if t.size < 2:
                raise ValueError("Recorded.t_s needs at least two samples")
            if not (np.all(np.isfinite(t)) and np.all(np.isfinite(f))):
                raise ValueError("Recorded.t_s and Recorded.F_d_N must be finite")
            if np.any(np.diff(t) <= 0):
                i = int(np.flatnonzero(np.diff(t) <= 0)[0])
                raise ValueError(f"Recorded.t_s must be strictly increasing (sample {i + 1} "
                                 f"at {t[i + 1]!r} s follows {t[i]!r} s)")
            object.__setattr__(self, "t_s", t)
            object.__setattr__(self, "F_d_N", f)
            if self.horizon_s == 0.0:
                object.__setattr__(self, "horizon_s", float(t[-1]))
            self._check_common()

    def signals(self, t: Array) -> tuple[Array, Array, Array]:
        zero = jnp.zeros_like(t)
        f = jnp.interp(t, self.t_s.astype(t.dtype), self.F_d_N.astype(t.dtype))
        return f, zero, zero


def _check_periods(owner: str, s: Sine | LoadMotion) -> None:
    if math.floor((s.horizon_s - s.settle_s) * s.frequency_hz + 1e-9) < 1:
        raise ValueError(f"{owner}: the window from settle_s ({s.settle_s} s) to horizon_s "
                         f"({s.horizon_s} s) must hold at least one period of "
                         f"frequency_hz ({s.frequency_hz})")


@_register
@dataclass(frozen=True)
class Combined(_Base):
    """One of Step, Ramp, Sine or LoadMotion (`Combined.of`) with every number as data, run
    over a longer horizon: F_d = step_N [t ≥ start_s] + rate_N_per_s · t + sine_N
    sin(2π sine_hz t), x_l = load_m sin(2π load_hz t), the unused terms zero. The rollout
    runs `steps` control periods (the scenario's own) and stands still to horizon_s, so every
    scenario of a [verify] stage shares one compiled program (sea_opt.verify) and its numbers
    are the scenario's own (the zero terms add exactly nothing)."""

    step_N: float
    start_s: float
    rate_N_per_s: float
    sine_N: float
    sine_hz: float
    load_m: float
    load_hz: float
    frequency_hz: float
    """The reference frequency of the window metrics [Hz] (1 where there is none)."""
    periodic_row: bool
    step_row: bool
    steps: int
    """Control periods of the scenario's own horizon."""
    window_s: float
    """The scenario's horizon minus its settle time [s]."""
    first_window_step: int
    """First step of the window of a scenario that is not periodic."""
    last_t_s: float
    end_t_s: float
    horizon_s: float
    settle_s: float = 0.0

    moves_load: ClassVar[bool] = True
    periodic: ClassVar[bool] = True
    has_step: ClassVar[bool] = True
    combined: ClassVar[bool] = True

    @classmethod
    def of(cls, scenario: Step | Ramp | Sine | LoadMotion, horizon_s: float,
           sample_rate_hz: float) -> Combined:
        """`scenario` run inside a horizon of horizon_s [s] (at least its own) at a control
        rate of sample_rate_hz [Hz]."""
        n = max(1, int(round(scenario.horizon_s * sample_rate_hz)))
        T = 1.0 / sample_rate_hz
        kw = {"step_N": 0.0, "start_s": 0.0, "rate_N_per_s": 0.0, "sine_N": 0.0,
              "sine_hz": 0.0, "load_m": 0.0, "load_hz": 0.0, "frequency_hz": 1.0,
              "periodic_row": scenario.periodic, "step_row": scenario.has_step}
        if isinstance(scenario, Step):
            kw.update(step_N=scenario.amplitude_N, start_s=scenario.start_s)
        elif isinstance(scenario, Ramp):
            kw.update(rate_N_per_s=scenario.rate_N_per_s)
        elif isinstance(scenario, Sine):
            kw.update(sine_N=scenario.amplitude_N, sine_hz=scenario.frequency_hz,
                      frequency_hz=scenario.frequency_hz)
        elif isinstance(scenario, LoadMotion):
            kw.update(load_m=scenario.amplitude_m, load_hz=scenario.frequency_hz,
                      frequency_hz=scenario.frequency_hz)
        else:
            raise TypeError(f"Combined.of takes Step, Ramp, Sine or LoadMotion, not "
                            f"{type(scenario).__name__}")
        if horizon_s < scenario.horizon_s:
            raise ValueError(f"Combined.of: horizon_s ({horizon_s}) is shorter than the "
                             f"scenario's ({scenario.horizon_s})")
        start = int(math.ceil(scenario.settle_s * sample_rate_hz - 1e-9))
        return cls(**kw, steps=n, window_s=scenario.horizon_s - scenario.settle_s,
                   first_window_step=min(start, n - 1), last_t_s=(n - 1) * T, end_t_s=n * T,
                   horizon_s=horizon_s)

    @property
    def reference_frequency(self):
        return TWO_PI * self.frequency_hz

    @property
    def step_level(self):
        return self.step_N

    def signals(self, t: Array) -> tuple[Array, Array, Array]:
        zero = jnp.zeros_like(t)
        f = jnp.where(t >= self.start_s, jnp.asarray(self.step_N, t.dtype), zero)
        f = f + self.rate_N_per_s * t + self.sine_N * jnp.sin(TWO_PI * self.sine_hz * t)
        w = TWO_PI * self.load_hz
        return f, self.load_m * jnp.sin(w * t), self.load_m * w * jnp.cos(w * t)


Scenario = (Step | Ramp | Sine | Chirp | Recorded | LoadMotion | LoadRelease | WallImpact
            | Combined)


def make_scenario(kind: str, **params) -> Scenario:
    """Build a scenario by name (one of SCENARIO_KINDS); unknown names and keys raise ValueError."""
    classes = {"step": Step, "ramp": Ramp, "sine": Sine, "chirp": Chirp,
               "recorded": Recorded, "load-motion": LoadMotion,
               "load-release": LoadRelease, "wall-impact": WallImpact}
    if kind not in classes:
        raise ValueError(f"unknown scenario {kind!r}; expected one of {', '.join(SCENARIO_KINDS)}")
    cls = classes[kind]
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(f"scenario {kind!r} takes no parameter(s) {', '.join(unknown)}; "
                         f"it takes {', '.join(sorted(known))}")
    return cls(**params)


def read_trajectory_csv(path: str | os.PathLike, settle_s: float = 0.0) -> Recorded:
    """A recorded force command from a CSV with columns `t` [s] and `F_d` [N].

    Errors (UserError) name the file, and the row or column: missing columns, cells that are
    not numbers, fewer than two rows, a time column that is not strictly increasing.
    """
    p = Path(path)
    header, rows = read_csv_table(p)
    t, _ = parse_float_column(p, header, rows, "t", allow_bad=False)
    f, _ = parse_float_column(p, header, rows, "F_d", allow_bad=False)
    if len(t) < 2:
        raise UserError(f"{p}: needs at least two rows of (t, F_d), found {len(t)}")
    for name, col in (("t", t), ("F_d", f)):
        bad = np.flatnonzero(~np.isfinite(col))
        if bad.size:
            raise UserError(f"{p}: row {bad[0] + 2}, column {name!r}: expected a finite number")
    steps = np.diff(t)
    if np.any(steps <= 0):
        i = int(np.flatnonzero(steps <= 0)[0])
        raise UserError(f"{p}: column 't' must be strictly increasing; row {i + 3} "
                        f"({t[i + 1]!r} s) does not follow row {i + 2} ({t[i]!r} s)")
    if t[-1] <= 0:
        raise UserError(f"{p}: column 't' must reach a positive time (last is {t[-1]!r} s)")
    try:
        return Recorded(t_s=t, F_d_N=f, settle_s=settle_s)
    except ValueError as exc:
        raise UserError(f"{p}: {exc}") from None
