"""End-to-end design sweep at scale: time and peak memory of `sea-opt run`.

Run: flock /tmp/sea-opt-bench.lock python benchmarks/bench_sweep.py [--sizes 1e6 1e7]

The robinson1999 study (catalog motors x standard leads x 12 gain targets) is scaled via --set
spring.k_s_count to about 1e6 and 1e7 candidates; each size runs in a fresh child process
(`sea-opt run ... --quiet`, constraints, streamed Pareto front, k_s intervals, plots) whose
wall time and peak resident memory (ru_maxrss from wait4) are printed. Targets: 1e6 in
<= 30 s with <= 2 GiB; 1e7 with peak memory no higher than 1e6 (chunked: memory is set by
the chunk, not by N). The front filter's own peer comparison (pymoo) is bench_pareto.py.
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

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "studies" / "robinson1999.toml"


def per_k() -> int:
    """Candidates per k_s value in the study: (motor, lead) pairs x gain targets."""
    from sea_opt.study import load_config
    from sea_opt.study.setup import setup

    ds = setup(load_config(STUDY), STUDY).space
    return len(ds.combos) * ds.g1.size * ds.g2.size


def run(n_target: float, out: Path) -> dict:
    k_count = max(1, round(n_target / per_k()))
    cmd = [sys.executable, "-m", "sea_opt.cli", "run", str(STUDY), "--out", str(out), "--quiet",
           "--set", f"spring.k_s_count={k_count}", "--set", "spring.k_s_min_N_per_m=1e4",
           "--set", "spring.k_s_max_N_per_m=1e7"]
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if status != 0:
        raise SystemExit(f"sea-opt run failed with status {status}")
    summary = json.loads((out / "summary.json").read_text())
    return {"candidates": summary["candidates"], "feasible": summary["feasible"],
            "front": summary["front_size"], "wall_s": wall,
            "inner_total_s": summary["timings"]["total_s"],
            "evaluate_s": summary["timings"]["evaluate_s"],
            "peak_rss_mib": usage.ru_maxrss / 1024}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", nargs="+", type=float, default=[1e6, 1e7])
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            r = run(n, Path(tmp) / f"n{int(n)}")
            rows.append(r)
            print(f"{r['candidates']:>10d} candidates: wall {r['wall_s']:6.1f} s (process start "
                  f"and imports included; study {r['inner_total_s']:.1f} s, of which evaluation "
                  f"{r['evaluate_s']:.1f} s), peak RSS {r['peak_rss_mib']:.0f} MiB, "
                  f"{r['feasible']} feasible, front {r['front']}", flush=True)
    if len(rows) >= 2:
        print(f"peak memory ratio {rows[-1]['candidates']:.0e} / {rows[0]['candidates']:.0e} "
              f"candidates: {rows[-1]['peak_rss_mib'] / rows[0]['peak_rss_mib']:.2f}")


if __name__ == "__main__":
    main()
