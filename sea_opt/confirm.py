"""Time-domain verdicts that do not move with the step size: screen, then confirm.

The rollouts of sea_opt.verify integrate stick-slip and saturation switching first order in
the sub-step h, and a force sensor whose quantum is close to a limit makes some metrics
chaotic (a change of the last bit of the state flips a quantized reading and the limit
cycle after it). A verdict read off one float32 run at one step size therefore moves with
the step. This module makes every reported verdict and metric independent of the
screening step:

1. screen: every design once, float32, `verify.substeps` sub-steps per control period;
2. confirm: every design the screen rejects, every one whose screened margin lies within
   `verify.screen_band` of its limit (g > −band, g = value/limit − 1), every passing design
   when rollout objectives order the front, and every design of the verified front, again in
   float64 at `verify.reference_substeps` (fixed, independent of verify.substeps), over
   `verify.reference_runs` runs that differ only in their sensor draw: the quantizer's phase
   (where its steps sit relative to zero force, uniform over one quantum) and the noise.
   The reported metric is the mean over the runs; its spread (standard deviation over runs)
   is reported for the static error, and a margin whose mean lies within two standard
   errors (2 sd/√runs) of zero is reported as marginal.

Only confirmed values are written (pareto.csv, time_domain_rejected.csv); a design left at
its screened value is one the screen put clearly inside every limit. The summary reports the
largest |g_screen − g_confirmed| over the confirmed designs, the measured screen error:
where it exceeds the band a design left at its screened value could be misjudged, and the
summary says so. Units: SI inside (N, m, s; rotary N m, rad).
"""

from __future__ import annotations

import dataclasses

import numpy as np


def reference_keys(keys: np.ndarray, runs: int) -> np.ndarray:
    """Noise keys of the confirmation runs: run j of design key k is k·runs + j (uint32)."""
    k = np.asarray(keys, dtype=np.uint64)
    return (k[:, None] * np.uint64(runs) + np.arange(runs, dtype=np.uint64)[None, :]) \
        .ravel().astype(np.uint32)


def _mean_runs(roll: dict, n: int, runs: int) -> dict:
    """Per scenario and metric: the mean over the runs of each design (status: OR; bools:
    any), keeping inf/NaN where a run has them."""
    out = {}
    for name, r in roll.items():
        agg = {}
        for f, a in r.items():
            a = np.asarray(a).reshape(n, runs)
            if f == "status":
                agg[f] = np.bitwise_or.reduce(a.astype(np.int64), axis=1)
            elif a.dtype == bool:
                agg[f] = a.any(axis=1)
            else:
                agg[f] = a.astype(float).mean(axis=1)
        out[name] = agg
    return out


def _runs_of(roll: dict, n: int, runs: int, j: int) -> dict:
    return {name: {f: np.asarray(a).reshape(n, runs)[:, j] for f, a in r.items()}
            for name, r in roll.items()}


def confirm_columns(vs, cols: dict[str, np.ndarray], keys: np.ndarray, rollout_columns,
                    margins_and_metrics) -> dict:
    """Float64 rollouts at the reference step over `vs.reference_runs` runs per design;
    `rollout_columns` and `margins_and_metrics` are the time-domain stage's own
    (sea_opt.verify passes them in, so this module does not import it).

    Returns {"roll": mean metrics per scenario (as verify.rollout_columns), "radius",
    "G": margins of the mean metrics, "met": verify metrics, "sd": per-margin standard
    deviation over runs (n × margins), "static_error_spread": sd of the static error [N]}."""
    runs = vs.reference_runs
    n = int(np.asarray(keys).size)
    rep = {k: np.repeat(np.asarray(v), runs) for k, v in cols.items()}
    ctl = dataclasses.replace(vs.controller, substeps=vs.reference_substeps)
    sensor = dataclasses.replace(vs.sensor,
                                 random_quantizer_phase=(vs.sensor.quantization_N > 0
                                                         or vs.sensor.deflection_resolution_m
                                                         > 0))
    roll, radius, _ = rollout_columns(vs, rep, reference_keys(keys, runs),
                                      controller=ctl, dtype=np.float64, sensor=sensor)
    radius = np.asarray(radius).reshape(n, runs)[:, 0]  # the linear loop: the same every run
    mean = _mean_runs(roll, n, runs)
    G, met = margins_and_metrics(vs, mean, radius, cols)
    per_run = np.stack([margins_and_metrics(vs, _runs_of(roll, n, runs, j), radius,
                                            cols)[0] for j in range(runs)], axis=0)
    # Spread over the runs of the finite margins (a margin infinite in some run has none).
    ok = np.isfinite(per_run)
    cnt = ok.sum(axis=0)
    x = np.where(ok, per_run, 0.0)
    mu = x.sum(axis=0) / np.maximum(cnt, 1)
    var = (np.where(ok, per_run - mu, 0.0) ** 2).sum(axis=0) / np.maximum(cnt, 1)
    sd = np.where(cnt > 1, np.sqrt(var), 0.0)
    spread = np.full(n, np.nan)
    if "stiction" in roll:
        e = np.asarray(roll["stiction"]["max_error_N"], float).reshape(n, runs)
        spread = e.std(axis=1)
    return {"roll": mean, "radius": radius, "G": G, "met": met, "sd": sd,
            "static_error_spread": spread}


def needs_confirmation(vs, G_screen: np.ndarray) -> np.ndarray:
    """Rows the screen does not put clearly inside every limit: a failing or NaN margin, a
    margin above −screen_band, or (with rollout objectives) any passing design."""
    clear = np.all(G_screen <= -vs.screen_band, axis=1)
    need = ~clear
    if vs.objectives:
        need |= np.all(G_screen <= 0, axis=1)
    return need


def marginal_mask(vs, G: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """(n × margins) True where a confirmed margin lies within two standard errors of 0."""
    se = sd / np.sqrt(max(vs.reference_runs, 1))
    return np.isfinite(G) & (np.abs(G) <= 2.0 * se) & (se > 0)


def merge(vs, G_screen: np.ndarray, met_screen: dict, rows: np.ndarray, conf: dict,
          state: dict | None = None) -> dict:
    """Screened results with the confirmed rows `rows` replaced (state: a previous merge to
    extend). Returns {"G", "met", "confirmed" (bool per row), "marginal" (n × margins),
    "screen_error_max" (largest |g_screen − g_confirmed|, finite pairs)}."""
    n = G_screen.shape[0]
    if state is None:
        met = {k: np.array(v, dtype=np.asarray(v).dtype, copy=True) for k, v in met_screen.items()}
        met["static_error_spread"] = np.full(n, np.nan)
        state = {"G": np.array(G_screen, float, copy=True), "met": met,
                 "confirmed": np.zeros(n, bool),
                 "marginal": np.zeros(G_screen.shape, bool), "diffs": []}
    if rows.size:
        state["G"][rows] = conf["G"]
        for k, v in conf["met"].items():
            dest = state["met"][k]
            if dest.dtype != np.asarray(v).dtype:
                state["met"][k] = dest = dest.astype(np.result_type(dest, np.asarray(v)))
            dest[rows] = v
        state["met"]["static_error_spread"][rows] = conf["static_error_spread"]
        state["confirmed"][rows] = True
        state["marginal"][rows] = marginal_mask(vs, conf["G"], conf["sd"])
        a, b = G_screen[rows], conf["G"]
        ok = np.isfinite(a) & np.isfinite(b)
        state["diffs"].append(np.abs(np.where(ok, a, 0.0) - np.where(ok, b, 0.0)).max(axis=0)
                              if a.size else
                              np.zeros(G_screen.shape[1]))
    d = np.max(np.stack(state["diffs"]), axis=0) if state["diffs"] else \
        np.zeros(G_screen.shape[1])
    state["screen_error_max"] = d
    return state

