"""Identification results: parameter estimates, per-log outcomes, the JSON report, residual
checks and the plant TOML."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..design import Design, design_toml
from ..logs import StepLog
from .settings import UNITS

# Results.


@dataclass(frozen=True)
class ParameterEstimate:
    """One parameter: value and stderr in SI, or identifiable=False with a bound instead."""

    name: str
    unit: str
    identifiable: bool
    value: float | None = None
    stderr: float | None = None
    lower_bound: float | None = None
    upper_bound: float | None = None
    note: str = ""
    interval: tuple[float, float] | None = None  # 95%; None: value ± 1.96 stderr
    basis: str = "joint fit"  # what the interval rests on: the joint fit or between logs

    @property
    def ci95(self) -> tuple[float, float] | None:
        if self.value is None or self.stderr is None:
            return None
        if self.interval is not None:
            return self.interval
        return (self.value - 1.96 * self.stderr, self.value + 1.96 * self.stderr)


@dataclass(frozen=True)
class LogFit:
    """One log's outcome: role, fit % (simulation mode), its data and simulation [N]."""

    file: str
    role: str
    samples: int
    fit_percent: float
    offset: float
    t: np.ndarray
    command: np.ndarray
    measured: np.ndarray
    simulated: np.ndarray
    saturated_fraction: float
    steady_ratio: float | None
    delay_s: float | None = None
    sampling: dict = field(default_factory=dict)
    offset_check: dict = field(default_factory=dict)
    reference: dict | None = None
    ringing_hz: float | None = None
    flags: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class FitResult:
    """Everything `sea-opt fit` reports; `to_dict()` gives the fixed JSON structure."""

    parameters: dict[str, ParameterEstimate]
    k_s: float
    k_s_fitted: bool
    k_s_stderr: float | None
    logs: list[LogFit]
    residuals: dict
    units: str
    theta: np.ndarray
    diagnostics: dict = field(default_factory=dict)
    consistency: dict = field(default_factory=dict)
    elapsed_s: float = 0.0  # wall time of the fit [s]; printed, never written (determinism)

    def to_dict(self) -> dict:
        params = {}
        for name, p in self.parameters.items():
            entry: dict = {}
            if p.identifiable:
                entry["value"] = p.value
                entry["stderr"] = p.stderr
                entry["ci95"] = list(p.ci95)
                entry["interval_basis"] = p.basis
            entry["unit"] = p.unit
            entry["identifiable"] = p.identifiable
            if p.lower_bound is not None:
                entry["lower_bound"] = p.lower_bound
            if p.upper_bound is not None:
                entry["upper_bound"] = p.upper_bound
            if p.note:
                entry["note"] = p.note
            params[name] = entry
        k_s = {"value": self.k_s, "unit": UNITS[self.units]["k_s"], "fitted": self.k_s_fitted}
        if self.k_s_stderr is not None:
            k_s["stderr"] = self.k_s_stderr
        logs = []
        for g in self.logs:
            e = {"file": g.file, "role": g.role, "fit_percent": g.fit_percent,
                 "samples": g.samples, "offset": g.offset,
                 "saturated_fraction": g.saturated_fraction}
            if g.steady_ratio is not None:
                e["steady_state_ratio"] = g.steady_ratio
            if g.delay_s is not None:
                e["delay_s"] = g.delay_s
            e["sampling"] = g.sampling
            e["offset_check"] = g.offset_check
            if g.reference is not None:
                e["reference_agreement"] = g.reference
            e["ringing_frequency_hz"] = g.ringing_hz
            e["flags"] = list(g.flags)
            logs.append(e)
        return _finite({"parameters": params, "k_s": k_s, "logs": logs,
                        "residuals": self.residuals, "units": self.units,
                        "consistency": self.consistency, "diagnostics": self.diagnostics})


def _finite(obj):
    """JSON-safe copy: NumPy scalars to Python, non-finite floats to None (never NaN text)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, bool | np.bool_):
        return bool(obj)
    if isinstance(obj, int | np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def fit_percent(y: np.ndarray, y_hat: np.ndarray) -> float:
    """GUIDE §5: 100 (1 - ‖y - ŷ‖ / ‖y - ȳ‖), simulation mode [%]."""
    den = float(np.linalg.norm(y - np.mean(y)))
    return 100.0 * (1.0 - float(np.linalg.norm(y - y_hat)) / den) if den > 0 else -math.inf


def steady_ratio(log: StepLog, y_hat: np.ndarray, offset: float) -> float | None:
    """Measured / simulated mean spring force over the last 20% of the log, after the last
    command change (None when that segment is short or carries no force)."""
    last_change = np.flatnonzero(np.diff(log.F_m_cmd) != 0)
    start_t = log.t[last_change[-1] + 1] if last_change.size else log.t[0]
    span = log.t[-1] - log.t[0]
    tail = log.t >= max(start_t + 0.5 * (log.t[-1] - start_t), log.t[0] + 0.8 * span)
    if tail.sum() < 10:
        return None
    sim = float(np.mean(y_hat[tail] - offset))
    meas = float(np.mean(log.F_l[tail] - offset))
    return meas / sim if abs(sim) > 1e-12 else None


def residual_checks(residuals: Sequence[np.ndarray], commands: Sequence[np.ndarray],
                    lags: int = 20) -> dict:
    """Whiteness (Ljung-Box over `lags`, per log, by sample index) and input independence
    (residual vs command cross-correlation at lags 0..lags, 99% band 2.58/√N), with verdicts."""
    from scipy.special import chdtrc  # chi² survival function

    per_log = []
    white_all = indep_all = True
    for e, u in zip(residuals, commands, strict=True):
        e = e - np.mean(e)
        n = e.shape[0]
        denom = float(np.sum(e * e)) or 1e-300
        r = np.array([np.sum(e[k:] * e[:n - k]) / denom for k in range(1, lags + 1)])
        q = float(n * (n + 2) * np.sum(r * r / (n - np.arange(1, lags + 1))))
        p_white = float(chdtrc(lags, q))
        uc = u - np.mean(u)
        du = float(np.sqrt(np.sum(uc * uc) * denom)) or 1e-300
        xc = np.array([np.sum(e[k:] * uc[:n - k]) / du for k in range(0, lags + 1)])
        band = 2.58 / math.sqrt(n)
        worst = int(np.argmax(np.abs(xc)))
        white = p_white > 0.01
        indep = bool(np.max(np.abs(xc)) < band)
        white_all &= white
        indep_all &= indep
        per_log.append({"lag1_autocorrelation": float(r[0]), "ljung_box_Q": q,
                        "ljung_box_p": p_white, "white": white,
                        "max_cross_correlation": float(xc[worst]), "at_lag_samples": worst,
                        "band_99": band, "independent_of_input": indep})
    return {
        "lags": lags,
        "whiteness": {"verdict": "white" if white_all else "not white",
                      "meaning": ("residuals look like white noise: the model explains the "
                                  "dynamics" if white_all else
                                  "residuals are correlated in time: dynamics or disturbances "
                                  "the model lacks remain (standard errors are then optimistic)")},
        "input_independence": {"verdict": "independent" if indep_all else "correlated",
                               "meaning": ("residuals are uncorrelated with the command: no "
                                           "input-driven error left" if indep_all else
                                           "residuals follow the command: the model misses "
                                           "part of the input-to-output behaviour")},
        "per_log": per_log,
    }



def fitted_design(result: FitResult, source: str = "") -> Design:
    """The fitted plant as a sea_opt.design.Design (no gains): identifiable parameters as
    values, the others absent with the bound the logs give (Design.bounds); the fitted delay
    [s] and command gain [-] when identifiable; k_s as given or fitted."""
    par = result.parameters

    def value(name: str):
        return par[name].value if par[name].identifiable else None

    bounds = {f: (par[f].lower_bound, par[f].upper_bound) for f in ("m_m", "b_m", "F_sat",
                                                                     "V_sat")
              if not par[f].identifiable
              and (par[f].lower_bound is not None or par[f].upper_bound is not None)}
    return Design(m_m=value("m_m"), b_m=value("b_m"), k_s=result.k_s, F_sat=value("F_sat"),
                  V_sat=value("V_sat"), K_p=None, K_d=None, rotary=result.units == "rotary",
                  coulomb=value("F_c"), delay_s=value("delay_s"),
                  command_gain=value("command_gain"), bounds=bounds, source=source)


def plant_toml(result: FitResult, source: str = "") -> str:
    """The fitted plant as a design file (docs/design-file.md; `sea-opt simulate --design`
    and a study's `[parts] plant` read it). A parameter the logs do not determine is left
    out of [plant] and its bound written to [bounds]."""
    d = fitted_design(result, source="fit of " + source if source else "fit")
    notes = [f"{n} not identifiable from these logs" for n in
             ("m_m", "b_m", "F_sat", "V_sat", "F_c", "delay_s", "command_gain")
             if n in result.parameters and not result.parameters[n].identifiable]
    return design_toml(d, comment="\n".join(["sea-opt design file",
                                             "fitted plant, written by sea-opt fit"
                                             + (f" from {source}" if source else ""),
                                             *notes]))
