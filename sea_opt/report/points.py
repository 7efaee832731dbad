"""report_points.json: what a finished sweep knows that its CSV files do not (the plot sample
and the rollout trajectories), written beside them so `sea-opt report` can rebuild the page
from the folder alone. Deterministic text (sorted keys, fixed rounding)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..sweep_config import OBJECTIVES
from .data import CLOUD_CAP, POINTS_FILE

_SCENARIO_FIELDS = {"step": ("F_d", "F_l"), "sine": ("F_d", "F_l", "F_m", "v_m"),
                    "impedance": ("x_l", "F_l"), "stiction": ("F_d", "F_l")}
"""Trajectory fields kept per scenario (the ones the report draws)."""


def _stride(idx: np.ndarray, cap: int) -> np.ndarray:
    return idx[::max(1, int(np.ceil(idx.size / cap)))] if idx.size > cap else idx


def _r(x: np.ndarray, digits: int = 6) -> list:
    """Values rounded to `digits` significant digits; non-finite as None (display only)."""
    out = []
    for v in np.asarray(x, dtype=np.float64).ravel():
        out.append(float(f"{v:.{digits}g}") if np.isfinite(v) else None)
    return out


def cloud(s, res) -> dict:
    """The plot sample: at most CLOUD_CAP feasible and CLOUD_CAP infeasible designs (a
    deterministic stride), objectives in natural form, pair index, k_s."""
    ok = np.asarray(res.sample_feasible, dtype=bool)
    f = np.asarray(res.sample_f, dtype=np.float64)
    finite = np.all(np.isfinite(f), axis=1)
    keep = np.concatenate([_stride(np.flatnonzero(ok & finite), CLOUD_CAP),
                           _stride(np.flatnonzero(~ok & finite), CLOUD_CAP)])
    keep.sort()
    signs = np.array([1.0 if OBJECTIVES[n][0] == "min" else -1.0 for n in s.objectives])
    index = np.asarray(res.sample_index, dtype=np.int64)[keep]
    ic, ik, _, _ = s.space.unravel(index)
    return {"objectives": list(s.objectives),
            "f": [_r(f[keep, j] * signs[j]) for j in range(len(s.objectives))],
            "feasible": [int(x) for x in ok[keep]], "pair": [int(x) for x in ic],
            "k_s": _r(s.space.k_s[ik]), "index": [int(x) for x in index],
            "sample_size": int(ok.size), "cap": CLOUD_CAP}


def trajectories(traj: dict, keys: list[str], vs) -> tuple[dict, dict, dict]:
    """(key → scenario → field → list, scenario → judged window [t0, t1] s, scenario info) of
    design_trajectories output for designs named by `keys` (flat index as text)."""
    out: dict = {}
    for q, key in enumerate(keys):
        one = {}
        for name, fields in _SCENARIO_FIELDS.items():
            if name in traj:
                t = traj[name]
                one[name] = {"t": _r(t["t"][q], 7), **{f: _r(t[f][q]) for f in fields}}
        one["F_sat"] = float(traj["F_sat"][q])
        one["V_sat"] = float(traj["V_sat"][q])
        out[key] = one
    sc = {"step": vs.step, "sine": vs.sine, "impedance": vs.impedance, "stiction": vs.stiction}
    windows = {n: [float(x.settle_s), float(x.horizon_s)] for n, x in sc.items()}
    info = {"step_amplitude": vs.step.amplitude_N, "sine_amplitude": vs.sine.amplitude_N,
            "sine_frequency_hz": vs.sine.frequency_hz,
            "impedance_frequency_hz": vs.impedance.frequency_hz,
            "ramp_rate": vs.stiction.rate_N_per_s,
            "static_error_max": float(vs.static_error_max)
            if np.isfinite(vs.static_error_max) else None,
            "step_overshoot_max": float(vs.step_overshoot_max)
            if np.isfinite(vs.step_overshoot_max) else None}
    return out, windows, info


def write(path: Path, s, res, traj: dict | None = None, keys: list[str] = (),
          vs=None) -> None:
    """Write report_points.json into a results folder being built (`path`: the folder)."""
    body = {"cloud": cloud(s, res),
            "pairs": [[c.motor, c.transmission] for c in s.space.combos]}
    if traj and vs is not None:
        body["trajectories"], body["windows"], body["scenario_info"] = trajectories(
            traj, list(keys), vs)
    (Path(path) / POINTS_FILE).write_text(json.dumps(body, sort_keys=True,
                                                     separators=(",", ":")) + "\n",
                                          encoding="utf-8")
