"""Step-response logs for identification: loading, column mapping, unit scaling, checks.

A log is one CSV file (header row first) for one experiment on a fixed- or moving-load SEA.
Canonical columns, SI (rotary logs: read N as N m, m as rad):

    t        time [s], strictly increasing, irregular spacing allowed
    F_m_cmd  commanded motor force as seen through the transmission [N]
    F_l      measured spring (load) force [N]
    x_m      optional motor-side position [m]; with it k_s can be fitted
    x_l      optional load position [m]; absent means a fixed load (the paper's case 1)

Real logs name and scale their columns otherwise: a column map (`F_l=torque_sea`) says which
file column holds each canonical quantity, and a scale map (`F_l=0.001`) multiplies a column
into SI on reading. Every problem a person can fix raises `UserError` naming the file, row or
column.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import UserError
from .io import parse_float_column, read_csv_table

CANONICAL = ("t", "F_m_cmd", "F_l", "x_m", "x_l")
"""Canonical log quantities, in the order they are documented."""

REQUIRED = ("t", "F_m_cmd", "F_l")

MIN_SAMPLES = 20
"""Fewest samples a log may have: a step response needs a rest segment and a transient."""

UNITS = {
    "linear": {"t": "s", "F_m_cmd": "N", "F_l": "N", "x_m": "m", "x_l": "m"},
    "rotary": {"t": "s", "F_m_cmd": "N m", "F_l": "N m", "x_m": "rad", "x_l": "rad"},
}


@dataclass(frozen=True)
class StepLog:
    """One experiment, SI (or rotary SI), samples in time order.

    file: where it came from; t [s]; F_m_cmd, F_l [N]; x_m, x_l [m] or None when not logged;
    reference [N]: an independent measurement of F_l (a load cell) or None.
    """

    file: str
    t: np.ndarray
    F_m_cmd: np.ndarray
    F_l: np.ndarray
    x_m: np.ndarray | None = None
    x_l: np.ndarray | None = None
    reference: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        for name in ("t", "F_m_cmd", "F_l", "x_m", "x_l", "reference"):
            a = getattr(self, name)
            if a is None:
                continue
            if a.ndim != 1 or a.shape[0] != n:
                raise ValueError(f"StepLog.{name} must be 1-d with {n} samples")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"StepLog.{name} must be finite")
        if n < 2 or np.any(np.diff(self.t) <= 0):
            raise ValueError("StepLog.t must be strictly increasing with at least 2 samples")

    @property
    def samples(self) -> int:
        return int(self.t.shape[0])

    @property
    def name(self) -> str:
        return Path(self.file).name


def parse_assignments(items: Sequence[str], flag: str, *, numeric: bool) -> dict:
    """Parse `NAME=VALUE` items of a flag (`--column`, `--scale`) keyed by canonical name.

    Unknown canonical names, missing '=', repeats and (numeric) non-finite or zero values raise
    UserError naming the flag and the item.
    """
    out: dict = {}
    for item in items:
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not key or not value:
            raise UserError(f"{flag} {item!r}: expected NAME=VALUE, e.g. {flag} F_l=torque_sea")
        if key not in CANONICAL:
            raise UserError(f"{flag} {item!r}: unknown quantity {key!r} "
                            f"(expected one of {', '.join(CANONICAL)})")
        if key in out:
            raise UserError(f"{flag} {item!r}: {key} is given twice")
        if numeric:
            try:
                number = float(value)
            except ValueError:
                raise UserError(f"{flag} {item!r}: expected a number after '='") from None
            if not math.isfinite(number) or number == 0:
                raise UserError(f"{flag} {item!r}: the factor must be finite and non-zero")
            out[key] = number
        else:
            out[key] = value
    return out


def load_log(path: str | os.PathLike, columns: Mapping[str, str] | None = None,
             scales: Mapping[str, float] | None = None, reference: str | None = None) -> StepLog:
    """Read one log CSV into a StepLog (SI after scaling).

    columns: canonical name -> file column (default: the canonical name itself).
    scales: canonical name -> factor that multiplies the file's numbers into SI (default 1).
    An optional column (x_m, x_l) is read when mapped or present under its canonical name.
    reference: file column of an independent F_l measurement (scaled like F_l), or None.
    Raises UserError for a missing column, an empty/NaN/non-numeric cell, times that are not
    strictly increasing, too few samples, or a command that never changes (no excitation).
    """
    columns = dict(columns or {})
    scales = dict(scales or {})
    p = Path(path)
    header, rows = read_csv_table(p)

    def source(name: str) -> str:
        return columns.get(name, name)

    def describe(name: str) -> str:
        col = source(name)
        return f"column {col!r}" + (f" ({name})" if col != name else "")

    for name in REQUIRED:
        col = source(name)
        if col not in header:
            hint = (f", mapped to {name} by --column {name}={col}" if name in columns
                    else f"; map another column to it with --column {name}=COLUMN")
            raise UserError(f"{p}: missing column {col!r}{hint} (columns present: "
                            f"{', '.join(repr(h) for h in header)})")
    for name in ("x_m", "x_l"):
        if name in columns and columns[name] not in header:
            raise UserError(f"{p}: missing column {columns[name]!r}, mapped to {name} by "
                            f"--column {name}={columns[name]} (columns present: "
                            f"{', '.join(repr(h) for h in header)})")
    if reference is not None and reference not in header:
        raise UserError(f"{p}: missing column {reference!r}, named by --reference {reference} "
                        f"(columns present: {', '.join(repr(h) for h in header)})")
    if len(rows) < MIN_SAMPLES:
        raise UserError(f"{p}: {len(rows)} samples; a step-response log needs at least "
                        f"{MIN_SAMPLES}")

    data: dict[str, np.ndarray | None] = {}
    for name in CANONICAL:
        col = source(name)
        if col not in header:
            data[name] = None
            continue
        values, _ = parse_float_column(p, header, rows, col, allow_bad=False)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            i = int(bad[0])
            raise UserError(f"{p}: row {i + 2}, {describe(name)}: expected a finite number, "
                            f"got {rows[i][header.index(col)].strip()!r}")
        with np.errstate(over="ignore"):
            data[name] = values * scales.get(name, 1.0)
        if not np.all(np.isfinite(data[name])):
            raise UserError(f"{p}: {describe(name)}: values overflow the float range after "
                            f"--scale {name}={scales.get(name, 1.0):g}")

    t = data["t"]
    dt = np.diff(t)
    bad = np.flatnonzero(dt <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        what = "repeats" if dt[i - 1] == 0 else "goes back from"
        raise UserError(f"{p}: row {i + 2}, {describe('t')}: time {what} the previous row's "
                        f"({t[i]!r} after {t[i - 1]!r}); times must strictly increase")
    cmd = data["F_m_cmd"]
    if np.ptp(cmd) == 0:
        raise UserError(f"{p}: {describe('F_m_cmd')} is constant ({cmd[0]!r}): a log with no "
                        f"excitation determines nothing; log a step of the command")
    if np.ptp(data["F_l"]) == 0:
        raise UserError(f"{p}: {describe('F_l')} is constant: the spring force sensor shows no "
                        f"response")
    ref = None
    if reference is not None:
        values, _ = parse_float_column(p, header, rows, reference, allow_bad=False)
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            i = int(bad[0])
            raise UserError(f"{p}: row {i + 2}, column {reference!r} (--reference): expected a "
                            f"finite number, got {rows[i][header.index(reference)].strip()!r}")
        ref = values * scales.get("F_l", 1.0)
    return StepLog(file=str(p), t=t, F_m_cmd=cmd, F_l=data["F_l"], x_m=data["x_m"],
                   x_l=data["x_l"], reference=ref)


def load_logs(paths: Sequence[str | os.PathLike], columns: Mapping[str, str] | None = None,
              scales: Mapping[str, float] | None = None,
              reference: str | None = None) -> list[StepLog]:
    """load_log for each path; every log must carry the same optional columns."""
    logs = [load_log(p, columns, scales, reference) for p in paths]
    for name in ("x_m", "x_l"):
        has = [getattr(g, name) is not None for g in logs]
        if any(has) and not all(has):
            missing = next(g.file for g, h in zip(logs, has, strict=True) if not h)
            raise UserError(f"{missing}: no {name} column, but other logs have one; give every "
                            f"log the same columns")
    return logs


# ---------------------------------------------------------------------------------------------
# Synthetic logs from known parameters (an independent generator: scipy's adaptive integrator,
# not the identification's own discretization), for round-trip checks.


@dataclass(frozen=True)
class SyntheticTruth:
    """Known plant for synthetic logs, SI: m_m [kg], b_m [N s/m], k_s [N/m], F_sat [N],
    V_sat [m/s], F_c [N] Coulomb friction, delay_s [s], command_gain [-]; friction_speed [m/s]
    is the speed over which the generator's sign() is smoothed (far below the fitter's)."""

    m_m: float
    b_m: float
    k_s: float
    F_sat: float
    V_sat: float
    F_c: float = 0.0
    delay_s: float = 0.0
    command_gain: float = 1.0
    friction_speed: float = 1e-5


def synthetic_trajectory(truth: SyntheticTruth, times: np.ndarray, levels: np.ndarray,
                         duration: float):
    """Solve the fixed-load plant for a piecewise-constant command (levels[i] from times[i],
    times[0] = 0) with scipy's DOP853 at tight tolerances, one segment between command
    changes (shifted by the delay) at a time. Returns a callable t -> (x_m [m], v [m/s])."""
    from scipy.integrate import solve_ivp

    def rhs(_t, s, u):
        x, v = s
        limit = truth.F_sat * max(0.0, 1.0 - abs(v) / truth.V_sat)
        f_m = min(max(truth.command_gain * u, -limit), limit)
        f = f_m - truth.b_m * v - truth.F_c * math.tanh(v / truth.friction_speed) - truth.k_s * x
        return [v, f / truth.m_m]

    edges = [0.0] + [float(t + truth.delay_s) for t in times[1:]
                     if t + truth.delay_s < duration] + [duration]
    u_of = [levels[0]] + list(levels[1: len(edges) - 1])
    f0 = min(max(truth.command_gain * levels[0], -truth.F_sat), truth.F_sat)
    state = np.array([f0 / truth.k_s, 0.0])
    pieces = []
    scale = max(abs(levels).max() * truth.command_gain / truth.k_s, 1e-12)
    for (a, b), u in zip(zip(edges[:-1], edges[1:], strict=True), u_of, strict=True):
        if b <= a:
            continue
        sol = solve_ivp(rhs, (a, b), state, method="DOP853", rtol=1e-10,
                        atol=[1e-12 * scale, 1e-12 * scale * math.sqrt(truth.k_s / truth.m_m)],
                        args=(u,), dense_output=True, max_step=(b - a) / 20)
        pieces.append((a, b, sol.sol))
        state = sol.y[:, -1]

    def at(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.empty((2, t.shape[0]))
        for a, b, f in pieces:
            m = (t >= a) & (t <= b)
            if m.any():
                out[:, m] = f(t[m])
        return out[0], out[1]

    return at


def synthetic_step_log(trajectory, truth: SyntheticTruth, times: np.ndarray,
                       levels: np.ndarray, duration: float, rng: np.random.Generator, *,
                       mean_dt: float = 0.002, noise_std: float = 0.0, quantum: float = 0.0,
                       offset: float = 0.0, file: str = "synthetic.csv") -> StepLog:
    """Sample a synthetic trajectory at irregular times (spacing mean_dt·U(0.5, 1.5), every
    50th sample dropped, a sample at every command change) into a StepLog:
    F_l = k_s x_m + offset + N(0, noise_std²), rounded to multiples of `quantum` (when > 0);
    the logged command is the held level at each sample."""
    n = int(duration / mean_dt * 1.1) + 10
    t = np.cumsum(mean_dt * rng.uniform(0.5, 1.5, n))
    t = t[t < duration]
    keep = np.ones(t.shape[0], dtype=bool)
    keep[25::50] = False
    t = t[keep]
    # a logger records the command at the sample where it is issued: every change is a sample
    t = np.concatenate([[0.0], t[~np.any(np.abs(t[:, None] - times[None, 1:]) < 0.25 * mean_dt,
                                         axis=1)], times[1:]])
    t = np.unique(t)
    x, _ = trajectory(t)
    y = truth.k_s * x + offset + noise_std * rng.standard_normal(t.shape[0])
    if quantum > 0:
        y = quantum * np.round(y / quantum)
    cmd = levels[np.searchsorted(times, t, side="right") - 1]
    return StepLog(file=file, t=t, F_m_cmd=cmd.astype(float), F_l=y)
