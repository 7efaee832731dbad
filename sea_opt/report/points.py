"""report_points.json: what a finished sweep knows that its CSV files do not (the plot sample
and the rollout trajectories), written beside them so `sea-opt report` can rebuild the page
from the folder alone. Deterministic text (sorted keys, fixed rounding)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..objectives import OBJECTIVES
from ..rows import grid_evals
from .data import CLOUD_CAP, POINTS_FILE

_SCENARIO_COMMAND = {"step": "F_d", "sine": "F_d", "impedance": "x_l", "stiction": "F_d"}
"""Per scenario, the imposed signal (the same for every design: stored once)."""
MAX_POINTS = 250
"""Trajectories are decimated to at most this many samples per scenario (display only)."""


def _stride(idx: np.ndarray, cap: int) -> np.ndarray:
    return idx[::max(1, int(np.ceil(idx.size / cap)))] if idx.size > cap else idx


def _r(x: np.ndarray, digits: int = 6, infinite: bool = False) -> list:
    """Values rounded to `digits` significant digits (display only); NaN as None, ±inf as
    None or (infinite=True) the strings 'inf' and '-inf'."""
    a = np.asarray(x, dtype=np.float64).ravel()
    ok = np.isfinite(a)
    spec = f".{digits}g"
    out = [float(format(v, spec)) for v in np.where(ok, a, 0.0).tolist()]
    for i in np.flatnonzero(~ok):
        v = a[i]
        out[i] = ("inf" if v > 0 else "-inf") if infinite and np.isinf(v) else None
    return out


def cloud(s, res) -> dict:
    """The designs drawn behind the front: the feasible set when the sweep kept it
    (res.feasible_index, with [verify]; a deterministic stride down to CLOUD_CAP) with its
    objectives and margins, else the feasible designs of the plot sample; and at most
    CLOUD_CAP infeasible designs of the plot sample. Objectives in natural form."""
    signs = np.array([1.0 if OBJECTIVES[n][0] == "min" else -1.0 for n in s.objectives])
    ok = np.asarray(res.sample_feasible, dtype=bool)
    f = np.asarray(res.sample_f, dtype=np.float64)
    finite = np.all(np.isfinite(f), axis=1)
    bad = _stride(np.flatnonzero(~ok & finite), CLOUD_CAP)
    sample_index = np.asarray(res.sample_index, dtype=np.int64)
    fi = res.feasible_index
    g = None
    if fi is not None and fi.size:
        feas_index = _stride(np.asarray(fi, dtype=np.int64), CLOUD_CAP)
        e = grid_evals(s, feas_index)
        g, feas_f = e.margins, e.objectives
        source = (f"all {fi.size} feasible designs" if feas_index.size == fi.size else
                  f"{feas_index.size} of the {fi.size} feasible designs (every "
                  f"{int(np.ceil(fi.size / CLOUD_CAP))}th)")
    else:
        keep = _stride(np.flatnonzero(ok & finite), CLOUD_CAP)
        feas_index, feas_f = sample_index[keep], f[keep]
        source = (f"the {feas_index.size} feasible designs of the plot sample "
                  f"({ok.size} candidates, outputs.plot_sample)")
    index = np.concatenate([feas_index, sample_index[bad]])
    allf = np.concatenate([np.asarray(feas_f, dtype=np.float64).reshape(-1, signs.size),
                           f[bad]])
    ic, ik, _, _ = s.space.unravel(index)
    out = {"objectives": list(s.objectives),
           "f": [_r(allf[:, j] * signs[j]) for j in range(signs.size)],
           "feasible": [1] * feas_index.size + [0] * bad.size, "pair": [int(x) for x in ic],
           "k_s": _r(s.space.k_s[ik]), "index": [int(x) for x in index],
           "feasible_source": source, "infeasible_source":
           f"{bad.size} infeasible designs of the plot sample ({ok.size} candidates)",
           "cap": CLOUD_CAP}
    if g is not None:
        out["g"] = {f"g_{n}": _r(g[:, j], 4, infinite=True) + [None] * bad.size
                    for j, n in enumerate(s.constraint_names)}
    return out


def trajectories(traj: dict, keys: list[str], vs) -> tuple[dict, dict, dict]:
    """(trajectories, scenario → judged window [t0, t1] s, scenario info) of
    design_trajectories output for designs named by `keys` (flat index as text).
    trajectories: "time" (scenario → sample times [s]), "command" (scenario → the imposed
    F_d or x_l, the same for every design), and per key scenario → F_l [N or N m]; every
    series decimated to at most MAX_POINTS samples, 4 significant digits."""
    out: dict = {"time": {}, "command": {}, "designs": {}}
    steps = {}
    for name, cmd in _SCENARIO_COMMAND.items():
        if name in traj:
            t = np.asarray(traj[name]["t"])
            steps[name] = max(1, int(np.ceil(t.shape[1] / MAX_POINTS)))
            out["time"][name] = _r(t[0, ::steps[name]], 6)
            out["command"][name] = _r(np.asarray(traj[name][cmd])[0, ::steps[name]], 5)
    for q, key in enumerate(keys):
        out["designs"][key] = {name: _r(np.asarray(traj[name]["F_l"])[q, ::k], 4)
                               for name, k in steps.items()}
    sc = {"step": vs.step, "sine": vs.sine, "impedance": vs.impedance, "stiction": vs.stiction}
    windows = {n: [float(x.settle_s), float(x.horizon_s)] for n, x in sc.items()}
    info = {"step_amplitude": vs.step.amplitude_N, "sine_amplitude": vs.sine.amplitude_N,
            "sine_frequency_hz": vs.sine.frequency_hz,
            "impedance_frequency_hz": vs.impedance.frequency_hz,
            "ramp_rate": vs.stiction.rate_N_per_s,
            "static_error_max": float(vs.static_error_max)
            if np.isfinite(vs.static_error_max) else None}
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


ROLLOUT_CAP = 200
"""At most this many front designs (pareto.csv order) carry their rollout trajectories."""


def take(traj: dict, rows) -> dict:
    """design_trajectories output restricted to some designs (batch rows)."""
    out = {}
    for k, v in traj.items():
        out[k] = take(v, rows) if isinstance(v, dict) else np.asarray(v)[rows]
    return out
