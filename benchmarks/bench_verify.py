"""Time of the time-domain stage (sea_opt.verify) against the closed-form stage of the same
study, on >= 1e4 verified candidates.

The robinson1999 study with a denser k_s grid (k_s_count = 1000) so that more than 1e4 designs
are closed-form-feasible and every one is rolled out (mode 'all'). Both stages are timed in
three states, and the time-domain stage split into its float32 screen (the stage as it was
before confirmation) and the float64 confirmation (sea_opt.confirm), each in a fresh
process set up as `sea-opt` sets itself up (float64, the
persistent compilation cache of sea_opt.commands):
- cold, empty cache: the first run on a machine (XLA compilation included);
- cold, cache filled: a later `sea-opt run` of the same study (compiled programs loaded);
- warm: a second call in the same process (same shapes).
With --base DIR another checkout's stage is timed the same way first (before/after).
Run: flock /tmp/sea-opt-bench.lock python benchmarks/bench_verify.py [--set key=value ...]
[--base DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STUDY = Path(__file__).resolve().parents[1] / "studies" / "robinson1999.toml"
OVERRIDES = ["spring.k_s_count=1000", "verify.max_candidates=100000"]


def _has_prepare(verify) -> bool:
    """Whether this tree's verify() compiles the trajectory programs alongside (not wanted
    here: this benchmark draws no trajectories)."""
    import inspect

    return "prepare" in inspect.signature(verify.verify).parameters


def measure(overrides: list[str]) -> dict:
    """Both stages, twice in this process (cold, warm)."""
    from sea_opt.commands import enable_x64

    enable_x64()
    from sea_opt import sweep, verify
    from sea_opt.study import load_config
    from sea_opt.study import setup as study_setup

    s = study_setup.setup(load_config(STUDY, OVERRIDES + overrides), STUDY)
    out = {}
    for label in ("cold", "warm"):
        t0 = time.perf_counter()
        res = sweep.run_sweep(s, collect_feasible=s.verify.max_candidates)
        t1 = time.perf_counter()
        vr = verify.verify(s, s.verify, res.feasible_index, res.front_index,
                           **({"prepare": False} if _has_prepare(verify) else {}))
        t2 = time.perf_counter()
        out[label] = {"closed_form_s": t1 - t0, "time_domain_s": t2 - t1,
                      "screen_s": vr.timings["verify_screen_s"],
                      "confirm_s": vr.timings["verify_confirm_s"],
                      "confirmed": int(vr.confirmed.sum()),
                      "reruns": getattr(vr, "confirmed_by_scenario", None)
                      or {"every scenario": int(vr.confirmed.sum())}}
    steps = sum(s.verify.controller.steps(getattr(s.verify, n).horizon_s)
                for n in s.verify.scenarios)
    ctl = s.verify.controller
    out.update(candidates=res.n, verified=int(vr.index.size), mode=vr.mode,
               scenarios=len(s.verify.scenarios), steps=steps, substeps=ctl.substeps,
               rate_hz=ctl.sample_rate_hz, rejected=int((~vr.passed).sum()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--base", type=Path, default=None,
                    help="another checkout: its stage is timed the same way in the same run")
    args = ap.parse_args()
    if args.child:
        print(json.dumps(measure(args.set)))
        return
    trees = [("this tree", Path(__file__).resolve().parents[1])]
    if args.base is not None:
        trees.insert(0, ("base", args.base.resolve()))
    for name, tree in trees:
        print(f"== {name}: {tree}")
        report(_runs(tree, args.set))


def _runs(tree: Path, overrides: list[str]) -> list[dict]:
    """Two fresh processes of `measure` with `tree`'s code, sharing one empty cache."""
    runs = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, SEA_OPT_CACHE_DIR=cache, PYTHONPATH=str(tree))
        for _ in range(2):
            cmd = [sys.executable, __file__, "--child"] + [f"--set={x}" for x in overrides]
            out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    return runs


def report(runs: list[dict]) -> None:
    """Print the table of one tree's runs."""
    r = runs[0]
    print(f"robinson1999, k_s_count 1000: {r['candidates']} candidates, {r['verified']} verified "
          f"({r['mode']}); {r['scenarios']} scenarios, {r['steps']} control steps per design, "
          f"{r['substeps']} sub-steps, f_s {r['rate_hz']:g} Hz; "
          f"{r['rejected']} rejected by the time domain")
    print(f"{'':22} {'closed-form stage [s]':>22} {'time-domain stage [s]':>22} {'ratio':>7}"
          f" {'rollout control-steps/s':>24} {'screen [s]':>11} {'confirm [s]':>12}")
    rows = [("cold, empty cache", runs[0]["cold"]), ("cold, cache filled", runs[1]["cold"]),
            ("warm", min(runs[0]["warm"], runs[1]["warm"], key=lambda x: x["time_domain_s"]))]
    for label, t in rows:
        tc, tv = t["closed_form_s"], t["time_domain_s"]
        print(f"{label:22} {tc:22.2f} {tv:22.2f} {tv / tc:7.2f} "
              f"{r['verified'] * r['steps'] / tv:24.3g} {t['screen_s']:11.2f} "
              f"{t['confirm_s']:12.2f}")
    print(f"screen = the stage before confirmation (float32, {r['substeps']} sub-steps, one run "
          f"per design); confirm = float64 re-runs at verify.reference_substeps over "
          f"verify.reference_runs runs (sea_opt.confirm), designs per scenario: "
          f"{runs[0]['warm']['reruns']}")


if __name__ == "__main__":
    main()
