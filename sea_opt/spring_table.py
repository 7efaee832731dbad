"""A nonlinear spring as a force-deflection table, and backlash as a deadband in series with it.

The spring's force F(δ) [N] (rotary: torque [N m]) at deflection δ [m] (rotary: rad) is the
piecewise-linear interpolation of a monotone table (δ_j strictly increasing, F_j
non-decreasing), extended past its ends along its end segments. Transmission backlash of total
width b [m or rad, at the spring's side] between the motor and the spring is a deadband: the
spring is loaded only once the gap is closed, so with δ = x_m − x_l the force is

    F_b(δ) = F(δ − b/2) for δ ≥ b/2,   F(0) for |δ| < b/2,   F(δ + b/2) for δ ≤ −b/2,

itself piecewise linear: the table's points left of zero move by −b/2, those right of it by
+b/2, and the point at zero is split into a flat segment of width b (the table always holds a
point at δ = 0, inserted where the file has none, which leaves the curve unchanged).

For the rollout the characteristic is the kernel's `Segments`: breakpoints p (n,), forces at
them, and end slopes, i.e. n + 1 linear pieces F = k_i δ + c_i; `segments_of` builds them for
ONE candidate (pure JAX, vmappable) from a table, or from a linear k_s (a line through 0) with
or without backlash. Units: SI.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ._types import Array, Scalar
from .errors import UserError
from .io import parse_float_column, read_csv_table

TABLE_COLUMNS = {"linear": ("deflection_m", "force_N"), "rotary": ("deflection_rad", "torque_N_m")}
"""CSV columns of a spring table per actuator kind (unit in the name)."""


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class SpringTable:
    """A monotone force-deflection table (SI; rotary: rad and N m).

    deflection_m: breakpoints δ_j [m], strictly increasing, one of them 0 (inserted by
        interpolation where missing); force_N: F_j [N] at them, non-decreasing. Either may
        carry a leading batch axis (one table per candidate, all of one length).
    """

    deflection_m: Array
    force_N: Array

    def __post_init__(self) -> None:
        d, f = self.deflection_m, self.force_N
        if not isinstance(d, np.ndarray | list | tuple):
            return  # traced or rebuilt from leaves: validated when first made
        d = np.asarray(d, float)
        f = np.asarray(f, float)
        if d.ndim != 1 or f.shape != d.shape or d.size < 2:
            raise ValueError("SpringTable: deflection_m and force_N must be 1-d, of equal "
                             "length, with at least two points")
        if not (np.all(np.isfinite(d)) and np.all(np.isfinite(f))):
            raise ValueError("SpringTable: deflection_m and force_N must be finite")
        if np.any(np.diff(d) <= 0):
            i = int(np.flatnonzero(np.diff(d) <= 0)[0])
            raise ValueError(f"SpringTable.deflection_m must be strictly increasing (point "
                             f"{i + 1}: {d[i + 1]!r} after {d[i]!r})")
        if np.any(np.diff(f) < 0):
            i = int(np.flatnonzero(np.diff(f) < 0)[0])
            raise ValueError(f"SpringTable.force_N must be non-decreasing, a monotone spring "
                             f"(point {i + 1}: {f[i + 1]!r} after {f[i]!r})")
        if not np.any(d == 0.0):
            f0 = float(np.interp(0.0, d, f)) if d[0] < 0 < d[-1] else float(
                _extrapolate(0.0, d, f))
            j = int(np.searchsorted(d, 0.0))
            d, f = np.insert(d, j, 0.0), np.insert(f, j, f0)
        object.__setattr__(self, "deflection_m", d)
        object.__setattr__(self, "force_N", f)

    @classmethod
    def linear(cls, k_s: float, span_m: float) -> SpringTable:
        """The linear spring F = k_s δ as a table over ±span_m (a check of the table path)."""
        return cls(np.array([-span_m, 0.0, span_m]), np.array([-k_s * span_m, 0.0, k_s * span_m]))

    def force(self, deflection: np.ndarray) -> np.ndarray:
        """F(δ) [N] on the host (numpy), extended along the end segments."""
        return _extrapolate(np.asarray(deflection, float), self.deflection_m, self.force_N)


def _extrapolate(x, d: np.ndarray, f: np.ndarray):
    """Piecewise-linear interpolation of (d, f) at x, extended along the end segments."""
    x = np.asarray(x, float)
    k0 = (f[1] - f[0]) / (d[1] - d[0])
    k1 = (f[-1] - f[-2]) / (d[-1] - d[-2])
    y = np.interp(x, d, f)
    y = np.where(x < d[0], f[0] + k0 * (x - d[0]), y)
    return np.where(x > d[-1], f[-1] + k1 * (x - d[-1]), y)


def read_spring_table_csv(path: str | os.PathLike, rotary: bool = False) -> SpringTable:
    """A spring table from a CSV with columns deflection_m, force_N (rotary: deflection_rad,
    torque_N_m). Errors (UserError) name the file and the row or column."""
    p = Path(path)
    cols = TABLE_COLUMNS["rotary" if rotary else "linear"]
    header, rows = read_csv_table(p)
    d, _ = parse_float_column(p, header, rows, cols[0], allow_bad=False)
    f, _ = parse_float_column(p, header, rows, cols[1], allow_bad=False)
    if len(d) < 2:
        raise UserError(f"{p}: a spring table needs at least two rows, found {len(d)}")
    for name, col in zip(cols, (d, f), strict=True):
        bad = np.flatnonzero(~np.isfinite(col))
        if bad.size:
            raise UserError(f"{p}: row {bad[0] + 2}, column {name!r}: expected a finite number")
    if np.any(np.diff(d) <= 0):
        i = int(np.flatnonzero(np.diff(d) <= 0)[0])
        raise UserError(f"{p}: column {cols[0]!r} must be strictly increasing; row {i + 3} "
                        f"({float(d[i + 1])!r}) does not follow row {i + 2} ({float(d[i])!r})")
    if np.any(np.diff(f) < 0):
        i = int(np.flatnonzero(np.diff(f) < 0)[0])
        raise UserError(f"{p}: column {cols[1]!r} must be non-decreasing (a monotone spring); "
                        f"row {i + 3} ({float(f[i + 1])!r}) is below row {i + 2} ({float(f[i])!r})")
    return SpringTable(d, f)


def small_signal_stiffness(table: SpringTable) -> float:
    """The table's stiffness at δ = 0 [N/m]: the mean of the slopes either side of zero (the
    k_s the linear checks and gain rules use with a nonlinear spring)."""
    d, f = table.deflection_m, table.force_N
    j = int(np.flatnonzero(d == 0.0)[0])
    slopes = []
    if j > 0:
        slopes.append((f[j] - f[j - 1]) / (d[j] - d[j - 1]))
    if j < d.size - 1:
        slopes.append((f[j + 1] - f[j]) / (d[j + 1] - d[j]))
    return float(np.mean(slopes))


# ---------------------------------------------------------------------------------------------
# The kernel's piecewise-linear characteristic (one candidate, pure JAX)


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Segments:
    """F(δ) = k[i] δ + c[i] on piece i = #(points ≤ δ) of n + 1 pieces (SI).

    points: breakpoints (n,) [m]; k: slopes (n + 1,) [N/m]; c: intercepts (n + 1,) [N].
    """

    points: Array
    k: Array
    c: Array

    def index(self, deflection: Array) -> Array:
        """The piece holding δ (0: left of every point; n: right of every point)."""
        return jnp.sum((deflection >= self.points).astype(jnp.int32))

    def force(self, deflection: Array) -> Array:
        i = self.index(deflection)
        return self.k[i] * deflection + self.c[i]


def segments_of(k_s: Scalar, backlash_m: Scalar, table: SpringTable | None, dtype) -> Segments:
    """The characteristic of ONE candidate: the table's (shifted by the backlash), or the
    linear spring k_s with a deadband of width backlash_m (which may be 0: the pieces then
    meet at 0 and the force is k_s δ)."""
    c = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    half = 0.5 * c(backlash_m)
    if table is None:
        k = c(k_s)
        zero = jnp.zeros((), dtype)
        points = jnp.stack([-half, half])
        slopes = jnp.stack([k, zero, k])
        return Segments(points, slopes, jnp.stack([k * half, zero, -k * half]))
    d, f = c(table.deflection_m), c(table.force_N)
    j0 = jnp.argmax(d == 0.0)  # the table's point at zero (always present)
    idx = jnp.arange(d.shape[0])
    shifted = jnp.where(idx < j0, d - half, jnp.where(idx > j0, d + half, -half))
    points = _split_zero(shifted, j0, half)  # the zero point: (−b/2, F(0)) and (+b/2, F(0))
    forces = _split_zero(f, j0, f[j0])
    inner = (forces[1:] - forces[:-1]) / jnp.where(points[1:] > points[:-1],
                                                   points[1:] - points[:-1], 1.0)
    inner = jnp.where(points[1:] > points[:-1], inner, 0.0)
    k = jnp.concatenate([inner[:1], inner, inner[-1:]])
    starts = jnp.concatenate([points[:1], points])
    f_starts = jnp.concatenate([forces[:1], forces])
    return Segments(points, k, f_starts - k * starts)


def _split_zero(a: Array, j0: Array, value: Array) -> Array:
    """a with a copy of `value` inserted after position j0 (static length n + 1): the split of
    the table's zero point into the deadband's two ends."""
    n = a.shape[0]
    idx = jnp.arange(n + 1)
    src = jnp.where(idx <= j0, idx, idx - 1)
    out = a[jnp.clip(src, 0, n - 1)]
    return jnp.where(idx == j0 + 1, value, out)
