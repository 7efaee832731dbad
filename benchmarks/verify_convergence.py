"""Check a study's reported rollout metrics against a float64 reference at finer steps.

For every design of <results>/pareto.csv, the confirmation of sea_opt.confirm is rerun at
`--factor` times the study's verify.reference_substeps (float64, independent runs: other
sensor-phase and noise draws) and each rollout metric compared: within 1 % (relative, or 1 %
of the metric's limit where that is larger) plus its statistical band, 3 standard errors of
the difference of two means over the runs' sensor draws (0 where the runs agree).
Run: python benchmarks/verify_convergence.py studies/robinson1999.toml /tmp/r1 [--factor 10]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
from pathlib import Path

import numpy as np


def _run_stats(verify, vs, cols, keys) -> tuple[dict, dict]:
    """Per metric: (mean, standard deviation) over the confirmation runs (float64, the fine
    step), as sea_opt.confirm runs them."""
    import dataclasses as dc

    from sea_opt.confirm import reference_keys

    runs = vs.reference_runs
    n = keys.size
    rep = {k: np.repeat(np.asarray(v), runs) for k, v in cols.items()}
    ctl = dc.replace(vs.controller, substeps=vs.reference_substeps)
    q = vs.sensor.quantization_N > 0 or vs.sensor.deflection_resolution_m > 0
    roll, radius, _ = verify.rollout_columns(vs, rep, reference_keys(keys, runs), controller=ctl,
                                        dtype=np.float64,
                                        sensor=dc.replace(vs.sensor, random_quantizer_phase=q))
    field = {"step_overshoot": ("step", "overshoot"), "step_rise_time_s": ("step", "rise_time_s"),
             "step_settling_time_s": ("step", "settling_time_s"),
             "sine_amplitude": ("sine", "amplitude_N"),
             "static_error": ("stiction", "max_error_N"),
             "impedance": ("impedance", "amplitude_N")}
    out = {}
    mean = {"sampled_radius": np.asarray(radius).reshape(n, runs)[:, 0]}
    for m, (sc, f) in field.items():
        if sc in roll:
            a = np.asarray(roll[sc][f], float).reshape(n, runs)
            if m == "impedance":
                a = a / vs.impedance.amplitude_m
            with np.errstate(invalid="ignore"):
                out[m] = np.where(np.all(np.isfinite(a), axis=1), a.std(axis=1), 0.0)
            mean[m] = a.mean(axis=1)
    if "sine" in roll:
        a = np.asarray(roll["sine"]["amplitude_N"], float).reshape(n, runs)
        r = np.asarray(roll["sine"]["saturation_ratio_max"], float).reshape(n, runs)
        with np.errstate(divide="ignore", invalid="ignore"):
            h = a / r
        out["sine_held_amplitude"] = np.where(np.all(np.isfinite(h), axis=1), h.std(axis=1), 0.0)
        am, rm = a.mean(axis=1), r.mean(axis=1)  # as verify reports it: mean A / mean ratio
        mean["sine_held_amplitude"] = np.where(rm > 0, am / np.maximum(rm, 1e-300), np.inf)
    return mean, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study")
    ap.add_argument("results")
    ap.add_argument("--factor", type=int, default=10)
    args = ap.parse_args()
    from sea_opt.commands import enable_x64

    enable_x64()
    from sea_opt import verify
    from sea_opt.study import load_config
    from sea_opt.study import setup as study_setup

    path = Path(args.study)
    s = study_setup.setup(load_config(path), path)
    vs = s.verify
    with open(Path(args.results) / "pareto.csv") as fh:
        rows = list(csv.DictReader(fh))
    idx = np.array([int(r["index"]) for r in rows], dtype=np.int64)
    cols = verify._plants(s, idx)
    fine = dataclasses.replace(vs, reference_substeps=args.factor * vs.reference_substeps,
                               screen_band=np.inf)
    mean, spread = _run_stats(verify, fine, cols, idx.astype(np.uint32) + np.uint32(104729))
    f = "N_m" if s.rotary else "N"
    k = "N_m_per_rad" if s.rotary else "N_per_m"
    pairs = {"sampled_radius": "rollout_sampled_radius", "step_overshoot": "rollout_step_overshoot",
             "step_rise_time_s": "rollout_step_rise_time_s",
             "step_settling_time_s": "rollout_step_settling_time_s",
             "sine_amplitude": f"rollout_sine_amplitude_{f}",
             "sine_held_amplitude": f"rollout_sine_held_amplitude_{f}",
             "static_error": f"rollout_static_error_{f}", "impedance": f"rollout_impedance_{k}"}
    scale = {"step_overshoot": vs.step_overshoot_max, "static_error": vs.static_error_max,
             "step_settling_time_s": vs.step_settling_time_max_s}
    report = {}
    for m, c in pairs.items():
        if c not in rows[0]:
            continue
        a = np.array([float(r[c]) for r in rows])
        b = np.asarray(mean[m], float)
        both = np.isfinite(a) & np.isfinite(b)
        same_inf = (a == b) | (np.isnan(a) & np.isnan(b))
        lim = scale.get(m, np.inf)
        ref = np.maximum(np.abs(b), 0.0 if not np.isfinite(lim) else np.abs(lim))
        tol = 0.01 * ref
        # Statistical band: 3 standard errors of the difference of two means of
        # reference_runs runs each (spread over the fine runs' sensor draws).
        sd = spread.get(m, np.zeros(len(a)))
        tol = tol + 3 * sd * np.sqrt(1 / vs.reference_runs + 1 / fine.reference_runs)
        dev = np.where(both, np.abs(a - b), 0.0)
        bad = (both & (dev > tol)) | (~both & ~same_inf)
        rel = np.where(both & (ref > 0), dev / np.where(ref > 0, ref, 1), 0.0)
        report[m] = {"designs": int(len(a)), "outside_tolerance": int(bad.sum()),
                     "largest_relative_difference": float(rel.max()) if len(a) else 0.0}
    print(json.dumps({"study": str(path), "front": int(idx.size),
                      "reference_substeps": fine.reference_substeps, "metrics": report},
                     indent=1))


if __name__ == "__main__":
    main()
