"""Checks of the logs themselves and of their agreement: sampling gaps, response onsets,
ringing frequency, sensor offsets, agreement with a reference sensor, and the random-effects
summary of per-log estimates. Pure NumPy/SciPy on one log (or one parameter) at a time."""

from __future__ import annotations

import math

import numpy as np

from ..logs import StepLog
from .settings import UNITS

GAP_FACTOR = 3.0
"""A sample spacing above GAP_FACTOR × the median spacing is a sampling gap."""

RINGING_TOLERANCE = 0.15
"""Largest relative difference between the ringing seen in a log and √(k_s/J) of the fit."""

OFFSET_TOLERANCE = 0.10
"""A sensor offset above this fraction of the log's step in F_l is reported as large."""


def first_change(log: StepLog) -> int:
    """Index of the first sample whose command differs from the first one (samples if none)."""
    change = np.flatnonzero(log.F_m_cmd != log.F_m_cmd[0])
    return int(change[0]) if change.size else log.samples


def _segment_end(log: StepLog, start: int) -> int:
    """End (exclusive) of the run of equal commands that begins at sample `start`."""
    later = np.flatnonzero(log.F_m_cmd[start:] != log.F_m_cmd[start])
    return start + int(later[0]) if later.size else log.samples


def step_levels(log: StepLog, signal: np.ndarray) -> tuple[float, float, float] | None:
    """(rest mean, rest std, settled mean) of `signal` around the first command change: the
    rest before it, the settled level over the last 30% of the run that follows it."""
    i = first_change(log)
    if i < 5 or i >= log.samples:
        return None
    end = _segment_end(log, i)
    t0, t1 = log.t[i], log.t[end - 1]
    tail = (log.t >= t0 + 0.7 * (t1 - t0)) & (np.arange(log.samples) < end)
    if tail.sum() < 5:
        return None
    rest = signal[:i]
    return float(np.mean(rest)), float(np.std(rest)), float(np.mean(signal[tail]))


def sampling_gaps(log: StepLog, before_s: float, after_s: float) -> dict:
    """Sampling gaps (spacing > GAP_FACTOR × median): how many, the longest, those within
    [-before_s, +after_s] of a command change, and how uncertain the logged time of the
    first change is (the gap that ends at its sample, 0 when none) [s]."""
    dt = np.diff(log.t)
    median = float(np.median(dt))
    big = np.flatnonzero(dt > GAP_FACTOR * median)
    changes = np.flatnonzero(np.diff(log.F_m_cmd) != 0) + 1
    at_step = []
    for k in big:
        a, b = log.t[k], log.t[k + 1]
        near = [c for c in changes if a <= log.t[c] + after_s and b >= log.t[c] - before_s]
        if near:
            at_step.append({"t_s": float(a - log.t[0]), "length_s": float(b - a),
                            "from_change_s": float(a - log.t[near[0]])})
    i = first_change(log)
    uncertainty = float(dt[i - 1]) if 0 < i < log.samples and dt[i - 1] > GAP_FACTOR * median \
        else 0.0
    return {"median_spacing_s": median, "gaps": int(big.size),
            "longest_gap_s": float(dt[big].max()) if big.size else 0.0,
            "at_step": at_step, "step_time_uncertainty_s": uncertainty}


def onset_s(log: StepLog, fraction: float = 0.3) -> float | None:
    """When F_l first crosses `fraction` of its step after the first command change, from the
    logged change [s] (linear interpolation between samples); None without a clear step."""
    lv = step_levels(log, log.F_l)
    if lv is None:
        return None
    rest, std, settled = lv
    step = settled - rest
    if abs(step) <= 5 * std + 1e-12:
        return None
    i = first_change(log)
    # from the last sample before the logged change: behind a sampling gap the response may
    # already be under way at the logged change (the onset is then negative)
    rel = (log.F_l[i - 1:] - rest) / step
    above = np.flatnonzero(rel >= fraction)
    if not above.size:
        return None
    k = i - 1 + int(above[0])
    if k == i - 1:
        return float(log.t[k] - log.t[i])
    r0, r1 = (log.F_l[k - 1] - rest) / step, (log.F_l[k] - rest) / step
    s = (fraction - r0) / (r1 - r0) if r1 != r0 else 1.0
    return float(log.t[k - 1] + s * (log.t[k] - log.t[k - 1]) - log.t[i])


def ringing_frequency_hz(log: StepLog, span_s: float = 0.3) -> float | None:
    """The ringing of F_l after the first command change [Hz], from the log alone: over the
    span_s after the onset, F_l ≈ L + e^{-σt}(a cos ωt + b sin ωt) is fitted by variable
    projection (least squares in L, a, b on a grid of ω and damping ratios, the best point
    refined on a finer grid); the damped frequency ω/2π when the oscillation explains at
    least half of the variance left by a constant, else None."""
    on = onset_s(log)
    if on is None:
        return None
    i = first_change(log)
    end = _segment_end(log, i)
    t0 = log.t[i] + on
    t1 = min(log.t[end - 1], t0 + span_s)
    m = (log.t >= t0) & (log.t <= t1)
    dt = float(np.median(np.diff(log.t)))
    if m.sum() < 20:
        return None
    tt, y = log.t[m] - t0, log.F_l[m]
    base = float(np.sum((y - y.mean()) ** 2)) or 1e-300

    def best(freqs: np.ndarray, zetas: np.ndarray) -> tuple[float, float, float]:
        # every (ω, ζ) of the grid at once: the 3-column least squares by normal equations
        w = 2 * math.pi * np.repeat(freqs, zetas.size)[:, None]
        z = np.tile(zetas, freqs.size)[:, None]
        env = np.exp(-z * w * tt[None, :])
        a = np.stack([np.ones_like(env), env * np.cos(w * tt), env * np.sin(w * tt)], -1)
        ata = np.einsum("gni,gnj->gij", a, a) + 1e-12 * np.eye(3)
        coef = np.linalg.solve(ata, np.einsum("gni,n->gi", a, y)[..., None])[..., 0]
        ssr = np.sum((np.einsum("gni,gi->gn", a, coef) - y) ** 2, axis=1)
        k = int(np.argmin(ssr))
        return float(ssr[k]), float(w[k, 0] / (2 * math.pi)), float(z[k, 0])

    f_hi = min(0.4 / dt, 500.0)
    f_lo = max(2.0 / (tt[-1] or 1.0), 1.0)
    if f_hi <= f_lo:
        return None
    ssr, fr, z = best(np.geomspace(f_lo, f_hi, 120), np.array([0.01, 0.03, 0.1, 0.3]))
    ssr, fr, z = best(fr * np.linspace(0.96, 1.04, 41), z * np.array([0.5, 0.75, 1.0, 1.5, 2]))
    return float(fr) if ssr <= 0.5 * base and z < 0.5 else None


def model_frequency_hz(m_m: float, b_m: float, k_s: float) -> float | None:
    """Damped natural frequency of m x'' + b x' + k x [Hz] (None when not underdamped)."""
    wn = math.sqrt(k_s / m_m)
    zeta = b_m / (2.0 * math.sqrt(k_s * m_m))
    return wn * math.sqrt(1.0 - zeta * zeta) / (2 * math.pi) if zeta < 1 else None


def offset_check(offset: float, step: float) -> dict:
    """The sensor offset against the log's step in F_l (same unit): large when above
    OFFSET_TOLERANCE of it."""
    ratio = abs(offset) / abs(step) if step else math.inf
    return {"offset": offset, "step": step, "relative": ratio,
            "large": bool(ratio > OFFSET_TOLERANCE)}


def reference_agreement(log: StepLog, tolerance: float) -> dict | None:
    """How the measured F_l agrees with the log's reference sensor: the rest levels, the
    settled levels, and the step ratio (F_l step / reference step); the log disagrees when
    the step ratio is off by more than `tolerance` or the rest levels differ by more than
    `tolerance` of the reference step. None without a reference or a clear step."""
    if log.reference is None:
        return None
    ly, lr = step_levels(log, log.F_l), step_levels(log, log.reference)
    if ly is None or lr is None:
        return None
    (rest_y, std_y, set_y), (rest_r, std_r, set_r) = ly, lr
    step_r = set_r - rest_r
    if abs(step_r) <= 5 * std_r + 1e-12:
        return None
    ratio = (set_y - rest_y) / step_r
    rest_diff = rest_y - rest_r
    noise = 3 * math.hypot(std_y, std_r)
    disagree = abs(ratio - 1) > tolerance or abs(rest_diff) > tolerance * abs(step_r) + noise
    return {"rest": rest_y, "reference_rest": rest_r, "settled": set_y,
            "reference_settled": set_r, "step_ratio": ratio, "rest_difference": rest_diff,
            "agrees": not disagree}


def random_effects(values: np.ndarray, stderrs: np.ndarray) -> dict:
    """Per-log estimates of one parameter summarized (DerSimonian-Laird random effects with
    the Knapp-Hartung variance and a t quantile on n - 1 degrees of freedom): the pooled mean
    and its 95% interval, the between-log standard deviation τ, the 95% prediction interval
    for one more log, Cochran's Q and its p-value (the logs agree when p >= 0.01)."""
    # scipy.special, not scipy.stats (the same functions; a second of import time less)
    from scipy.special import chdtrc, stdtrit

    ok = np.isfinite(values) & np.isfinite(stderrs) & (stderrs > 0)
    v, s = values[ok], stderrs[ok]
    n = int(v.size)
    out: dict = {"logs": n}
    if n < 2:
        return out
    w = 1.0 / s**2
    fixed = float(np.sum(w * v) / np.sum(w))
    q = float(np.sum(w * (v - fixed) ** 2))
    df = n - 1
    tau2 = max(0.0, (q - df) / (np.sum(w) - np.sum(w * w) / np.sum(w)))
    ws = 1.0 / (s**2 + tau2)
    mean = float(np.sum(ws * v) / np.sum(ws))
    se = math.sqrt(1.0 / np.sum(ws))
    se_kh = math.sqrt(float(np.sum(ws * (v - mean) ** 2)) / (df * float(np.sum(ws))))
    se = max(se, se_kh)
    tq = float(stdtrit(df, 0.975))
    half_pred = tq * math.sqrt(tau2 + se * se)
    p = float(chdtrc(df, q))
    out.update({"mean": mean, "stderr": se, "ci95": [mean - tq * se, mean + tq * se],
                "between_log_std": math.sqrt(tau2),
                "prediction95": [mean - half_pred, mean + half_pred],
                "min": float(v.min()), "max": float(v.max()),
                "relative_spread": float((v.max() - v.min()) / abs(mean)) if mean else math.inf,
                "largest_deviation_sigma": float(np.max(np.abs(v - fixed) / s)),
                "Q": q, "p_value": p, "I2": max(0.0, (q - df) / q) if q > 0 else 0.0,
                "agree": bool(p >= 0.01)})
    return out


def summarize(outcomes: list, per_log: list[dict], between: dict, params: dict, k_s: float,
              units_kind: str) -> dict:
    """The consistency block from the per-log outcomes (LogFit, whose flags it extends), the
    per-log fits and the between-log summaries: a disagreement flag and sentence per
    parameter, the ringing check, and the warnings for disagreeing parameters, gaps at the
    step, large offsets and reference disagreement."""
    units = UNITS[units_kind]
    warnings: list[str] = []
    summary = {}
    for name, re in between.items():
        entry = dict(re)
        if "mean" not in re:
            entry["agree"] = None
            entry["summary"] = "fewer than two logs determine it: agreement not checked"
        elif re["agree"]:
            entry["summary"] = (f"the logs agree (Cochran Q p = {re['p_value']:.3g})")
        else:
            entry["summary"] = (
                f"the logs disagree: per-log values {re['min']:.4g} to {re['max']:.4g} "
                f"{units[name]} ({100 * re['relative_spread']:.0f} % of the mean), up to "
                f"{re['largest_deviation_sigma']:.1f} standard errors apart; between-log std "
                f"{re['between_log_std']:.3g} {units[name]} (Q p = {re['p_value']:.2g})")
            warnings.append(f"{name}: {entry['summary']}; its interval is the between-log one")
        summary[name] = entry
    ringing = _ringing(outcomes, params, k_s, units, warnings)
    for g in outcomes:
        name = g.file.rsplit("/", 1)[-1]
        if g.sampling["at_step"]:
            longest = max(x["length_s"] for x in g.sampling["at_step"])
            g.flags.append("sampling gap at the step")
            warnings.append(f"{name}: {1000 * longest:.1f} ms sampling gap at the step"
                            + (f" (the logged step time is uncertain by "
                               f"{1000 * g.sampling['step_time_uncertainty_s']:.1f} ms; its "
                               f"delay may go below zero by as much)"
                               if g.sampling["step_time_uncertainty_s"] else ""))
        if g.offset_check["large"]:
            g.flags.append("large offset")
            warnings.append(f"{name}: sensor offset {g.offset:+.4g} {units['force']} is "
                            f"{100 * g.offset_check['relative']:.0f} % of its step "
                            f"({g.offset_check['step']:.4g} {units['force']})")
        if g.reference is not None and not g.reference["agrees"]:
            g.flags.append("disagrees with the reference")
            warnings.append(f"{name}: the measured output disagrees with the reference: step "
                            f"ratio {g.reference['step_ratio']:.3g}, rest levels differ by "
                            f"{g.reference['rest_difference']:+.3g} {units['force']}")
    return {"per_log_fits": per_log, "parameters": summary, "ringing": ringing,
            "warnings": warnings}


def _ringing(outcomes: list, params: dict, k_s: float, units: dict,
             warnings: list[str]) -> dict:
    """The ringing seen in each fit log against the damped natural frequency of the fit."""
    m, b = params["m_m"], params["b_m"]
    if not m.identifiable:
        return {"verdict": "not checked (m_m not identified)"}
    model = model_frequency_hz(m.value, b.value if b.identifiable else 0.0, k_s)
    seen = [g.ringing_hz for g in outcomes if g.role == "fit" and g.ringing_hz is not None]
    out: dict = {"model_frequency_hz": model, "per_log_hz": [
        {"file": g.file, "ringing_frequency_hz": g.ringing_hz} for g in outcomes]}
    if model is None or not seen:
        out["verdict"] = "not checked (no ringing seen in the fit logs, or overdamped fit)"
        return out
    data = float(np.median(seen))
    ratio = data / model
    out.update({"data_frequency_hz": data, "ratio": ratio,
                "implied_m_m": k_s / (2 * math.pi * data) ** 2,
                "agree": bool(abs(ratio - 1) <= RINGING_TOLERANCE)})
    out["verdict"] = "agree" if out["agree"] else "disagree"
    if not out["agree"]:
        warnings.append(f"the fit logs ring at {data:.3g} Hz but sqrt(k_s/m_m) of the fit "
                        f"gives {model:.3g} Hz (ratio {ratio:.2f}); the transient implies "
                        f"m_m ~ {out['implied_m_m']:.4g} {units['m_m']}")
    return out
