"""Stage 1 of identification, convex: start values from the equation of motion.

With x_m = F_l/k_s and Savitzky-Golay derivatives on a uniform resampling, the equation of
motion is linear in (m_m, b_m, F_c, g): a non-negative Huber fit gives the start, the delay by
a grid search with ordinary least squares. Samples where the commanded force clearly exceeds
the implied motor force are saturated; on them |F_m| = F_sat - c|v| (c = F_sat/V_sat) is again
linear: a second Huber fit starts F_sat and V_sat.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..logs import StepLog
from .settings import FitSettings
from .smoothing import savitzky_golay

# Stage 1: convex start.


@dataclass(frozen=True)
class ConvexStart:
    """Starting values from the convex stage (SI) and what it saw.

    theta: the 8 parameters (deadband 0; F_sat, V_sat = inf when no saturation was seen);
    saturating: True when samples with the commanded force above the implied motor force were found;
    peak_speed [m/s]: the largest smoothed |x_m'|; window: Savitzky-Golay window [samples].
    """

    theta: np.ndarray
    saturating: bool
    peak_speed: float
    window: int
    saturated_samples: int


def rest_offset(log: StepLog) -> float:
    """Sensor zero [N]: mean F_l before the command first changes, when the log starts at rest
    with a zero command (otherwise offset and gain cannot be told apart there: 0)."""
    change = np.flatnonzero(log.F_m_cmd != log.F_m_cmd[0])
    first = int(change[0]) if change.size else log.samples
    if first < 5 or log.F_m_cmd[0] != 0:
        return 0.0
    return float(np.mean(log.F_l[:first]))


@dataclass
class _Regression:
    """Rows of the convex regression, all logs stacked, one resampled grid per log."""

    acc: np.ndarray
    vel: np.ndarray
    x: np.ndarray
    xl: np.ndarray
    cmd: list[np.ndarray]  # per delay candidate
    valid: np.ndarray


def _regression_rows(logs: Sequence[StepLog], k_s: float, offsets: Sequence[float],
                     delays: np.ndarray, window: int) -> _Regression:
    acc, vel, x, xl_all, valid = [], [], [], [], []
    cmds: list[list[np.ndarray]] = [[] for _ in delays]
    for g, off in zip(logs, offsets, strict=True):
        t = g.t - g.t[0]
        dt = float(np.median(np.diff(t)))
        tg = np.arange(0.0, t[-1], dt)
        xl = g.x_l if g.x_l is not None else np.zeros(g.samples)
        xm = (g.F_l - off) / k_s + xl
        xg = np.interp(tg, t, xm)
        xlg = np.interp(tg, t, xl)
        right = np.clip(np.searchsorted(t, tg), 0, g.samples - 1)
        near = np.minimum(np.abs(tg - t[right]), np.abs(tg - t[np.maximum(right - 1, 0)]))
        ok = near <= 1.5 * dt
        # a gap spoils the derivatives of a whole window around it
        ok = np.convolve(ok.astype(float), np.ones(window), mode="same") >= window - 0.5
        w = min(window, len(tg) - (1 - len(tg) % 2))
        xs = savitzky_golay(xg, w, 3)
        vs = savitzky_golay(xg, w, 3, 1, dt)
        as_ = savitzky_golay(xg, w, 3, 2, dt)
        # the held command on the grid, smoothed like x_m (same filter: the filtered signals
        # obey the same linear equation); a delay shifts the smoothed command
        k = np.clip(np.searchsorted(t, tg, side="right") - 1, 0, g.samples - 1)
        us = savitzky_golay(g.F_m_cmd[k], w, 3)
        for j, d in enumerate(delays):
            cmds[j].append(np.interp(tg - d, tg, us))
        acc.append(as_)
        vel.append(vs)
        x.append(xs)
        xl_all.append(savitzky_golay(xlg, w, 3))
        valid.append(ok)
    cat = np.concatenate
    return _Regression(acc=cat(acc), vel=cat(vel), x=cat(x), xl=cat(xl_all),
                       cmd=[cat(c) for c in cmds], valid=cat(valid))


def _huber_fit(a: np.ndarray, b: np.ndarray, nonneg: Sequence[bool],
               iterations: int = 100) -> np.ndarray:
    """argmin Σ huber((A θ - b)/σ, 1.345) subject to θ ≥ 0 (every entry of `nonneg` must be
    True), σ the MAD of the least-squares residual: iteratively reweighted non-negative least
    squares (weights min(1, 1.345/|r/σ|)), which converges to the convex problem's minimum."""
    from scipy.optimize import nnls

    if not all(nonneg):
        raise ValueError("_huber_fit supports non-negative parameters only")
    if a.shape[0] > 8000:  # every k-th row: enough for a start, keeps the solve fast
        k = -(-a.shape[0] // 8000)
        a, b = a[::k], b[::k]
    scale = np.maximum(np.sqrt(np.mean(a * a, axis=0)), 1e-300)
    an = a / scale
    ls, *_ = np.linalg.lstsq(an, b, rcond=None)
    res = an @ ls - b
    sigma = 1.4826 * float(np.median(np.abs(res - np.median(res)))) or float(np.std(res)) or 1.0
    th = nnls(an, b)[0]
    for _ in range(iterations):
        u = np.abs(an @ th - b) / sigma
        w = np.sqrt(np.minimum(1.0, 1.345 / np.maximum(u, 1e-300)))
        new = nnls(an * w[:, None], b * w)[0]
        done = np.max(np.abs(new - th)) <= 1e-10 * max(float(np.max(np.abs(new))), 1e-300)
        th = new
        if done:
            break
    return th / scale


def convex_start(logs: Sequence[StepLog], k_s: float, settings: FitSettings,
                 offsets: Sequence[float], window: int) -> ConvexStart:
    """Stage 1 for one Savitzky-Golay window [samples]: start values for the 8 parameters."""
    dt = float(np.median(np.concatenate([np.diff(g.t) for g in logs])))
    n_delays = min(int(settings.delay_max_s / (dt / 4)), 80) + 1
    delays = np.linspace(0.0, settings.delay_max_s, n_delays)
    reg = _regression_rows(logs, k_s, offsets, delays, window)
    peak = float(np.quantile(np.abs(reg.vel[reg.valid]), 0.999)) or 1.0
    v_eps = settings.friction_smoothing * peak
    fric = np.tanh(reg.vel / v_eps)
    rhs = k_s * (reg.x - reg.xl)
    use = reg.valid.copy()
    best = None
    for j, d in enumerate(delays):
        a = np.stack([reg.acc, reg.vel, fric, -reg.cmd[j]], axis=1)[use]
        sol, *_ = np.linalg.lstsq(a, -rhs[use], rcond=None)
        ssr = float(np.sum((a @ sol + rhs[use]) ** 2))
        if best is None or ssr < best[0]:
            best = (ssr, j, d)
    _, j, d = best
    cmd = reg.cmd[j]
    a_all = np.stack([reg.acc, reg.vel, fric, -cmd], axis=1)
    saturated = np.zeros_like(use)
    sat_fit = None
    for _ in range(2):
        rows = use & ~saturated
        theta = _huber_fit(a_all[rows], -rhs[rows], (True, True, True, True))
        m, b, fc, gain = theta
        implied = m * reg.acc + b * reg.vel + fc * fric + rhs
        commanded = gain * cmd
        res = implied - commanded
        sigma = 1.4826 * float(np.median(np.abs(res[rows] - np.median(res[rows])))) + 1e-300
        saturated = use & (np.abs(commanded) - np.abs(implied) > 4 * sigma) & (
            np.sign(commanded) == np.sign(implied))
        if saturated.sum() < max(10, 0.002 * use.sum()):
            saturated[:] = False
            break
    n_sat = int(saturated.sum())
    if n_sat:
        a_sat = np.stack([np.ones(n_sat), -np.abs(reg.vel[saturated])], axis=1)
        sat_fit = _huber_fit(a_sat, np.abs(implied[saturated]), (True, True))
    f_inf = v_inf = math.inf
    if sat_fit is not None:
        f_inf = max(float(sat_fit[0]), float(np.max(np.abs(implied[saturated]))))
        c = float(sat_fit[1])
        v_inf = f_inf / c if c > f_inf / (20 * peak) else 20 * peak
    m = max(float(m), 1e-12)
    # off the delay grid: a delayed command change exactly on a simulation step boundary is
    # a kink of the simulation in d (its one-sided derivatives differ)
    nudge = 0.1234 * dt / 4
    d = float(d) + nudge if d + nudge <= settings.delay_max_s else max(float(d) - nudge, 0.0)
    return ConvexStart(theta=np.array([m, b, fc, d, max(gain, 1e-6), f_inf, v_inf, 0.0]),
                       saturating=n_sat > 0, peak_speed=peak, window=window,
                       saturated_samples=n_sat)

