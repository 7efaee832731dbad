"""Check a study's reported rollout metrics against a float64 reference at finer steps.

For every design of <results>/pareto.csv, the confirmation of sea_opt.confirm is rerun at
`--factor` times the study's verify.reference_substeps (float64, independent runs: other
sensor-phase and noise draws) and each rollout metric compared: deterministic metrics within
1 % (relative, or 1 % of the metric's limit where that is larger), the static error within its
statistical band (3 combined standard errors of the two means, plus 1 %).
Run: python benchmarks/verify_convergence.py studies/robinson1999.toml /tmp/r1 [--factor 10]
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("study")
    ap.add_argument("results")
    ap.add_argument("--factor", type=int, default=10)
    args = ap.parse_args()
    from sea_opt.commands import enable_x64

    enable_x64()
    from sea_opt import sweep, verify
    from sea_opt.study import load_config

    path = Path(args.study)
    s = sweep.setup(load_config(path), path)
    vs = s.verify
    with open(Path(args.results) / "pareto.csv") as fh:
        rows = list(csv.DictReader(fh))
    idx = np.array([int(r["index"]) for r in rows], dtype=np.int64)
    cols = verify._plants(s, idx)
    fine = dataclasses.replace(vs, reference_substeps=args.factor * vs.reference_substeps,
                               screen_band=np.inf)
    st = verify.screen_and_confirm(fine, cols, idx.astype(np.uint32) + np.uint32(104729))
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
        b = np.asarray(st["met"][m], float)
        both = np.isfinite(a) & np.isfinite(b)
        same_inf = (a == b) | (np.isnan(a) & np.isnan(b))
        lim = scale.get(m, np.inf)
        ref = np.maximum(np.abs(b), 0.0 if not np.isfinite(lim) else np.abs(lim))
        tol = 0.01 * ref
        if m == "static_error":
            sa = np.array([float(r[f"rollout_static_error_spread_{f}"]) for r in rows])
            se = np.sqrt(sa ** 2 / vs.reference_runs
                         + st["met"]["static_error_spread"] ** 2 / fine.reference_runs)
            tol = tol + 3 * se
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
