"""Time and peak memory of a whole `sea-opt run` against the candidate count, 1e4 to 1e8;
candidates/s of the sweep on one and on four CPU host devices.

Run: flock /tmp/sea-opt-bench.lock python benchmarks/bench_scale.py
     [--sizes 1e4 1e5 1e6 1e7 1e8] [--device-size 1e7] [--out results/scaling]

The robinson1999 study (catalog motors x standard leads x 12 gain targets candidates per k_s
value: 4896 with the 33-motor catalog) is scaled with --set spring.k_s_count; the
time-domain stage is switched off (--set verify.enabled=false: it rolls out a bounded set of
designs, not N of them), plots stay on. Every size runs in a fresh child process; its wall
time (imports included) and peak resident memory (ru_maxrss from wait4) are recorded, with
the study's own timings from summary.json. Slopes of log(time) and log(memory) against
log(N) are fitted over 1e6..1e8 (where fixed costs no longer dominate) and over every size;
the figure and results/scaling/scaling.json record them. The device comparison runs the same
study at --device-size with XLA_FLAGS=--xla_force_host_platform_device_count=1 and =4 and
compares the evaluation rate (summary.json evaluate_s) and the results' bytes.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
STUDY = ROOT / "studies" / "robinson1999.toml"


def _per_k() -> int:
    """Candidates per k_s value in robinson1999: pairs × gain targets (checked against the
    summary of every run)."""
    sys.path.insert(0, str(ROOT))
    from sea_opt import study
    from sea_opt.study import setup as study_setup

    s = study_setup.setup(study.load_config(STUDY), STUDY)
    n_c, _, n_1, n_2 = s.space.shape
    return n_c * n_1 * n_2


PER_K = _per_k()


def run(n_target: float, out: Path, devices: int | None = None) -> dict:
    k_count = max(1, round(n_target / PER_K))
    cmd = [sys.executable, "-m", "sea_opt.cli", "run", str(STUDY), "--out", str(out), "--quiet",
           "--set", f"spring.k_s_count={k_count}", "--set", "verify.enabled=false"]
    env = dict(os.environ)
    if devices is not None:
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    if status != 0:
        raise SystemExit(f"sea-opt run failed with status {status}: {' '.join(cmd)}")
    s = json.loads((out / "summary.json").read_text())
    if s["candidates"] != k_count * PER_K:
        raise SystemExit(f"expected {k_count * PER_K} candidates, the study has {s['candidates']}")
    t_ = s["timings"]
    return {"candidates": s["candidates"], "k_s_count": k_count, "devices": s["devices"],
            "feasible": s["feasible"], "front": s["front_size"], "wall_s": wall,
            "study_s": t_["total_s"], "sweep_s": t_["sweep_total_s"],
            "evaluate_s": t_["evaluate_s"], "pareto_s": t_["pareto_s"], "post_s": t_["post_s"],
            "plots_s": t_["plots_s"], "peak_rss_mib": usage.ru_maxrss / 1024,
            "pareto_csv": (out / "pareto.csv").read_bytes()}


def slope(rows: list[dict], key: str, lo: float = 0.0) -> float:
    """Least-squares slope of log(row[key]) against log(candidates), rows with N >= lo."""
    pts = [(math.log(r["candidates"]), math.log(r[key])) for r in rows if r["candidates"] >= lo]
    if len(pts) < 2:
        return float("nan")
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def plot(rows: list[dict], fits: dict, path: Path) -> None:
    import matplotlib
    import matplotlib.ticker

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.array([r["candidates"] for r in rows], dtype=float)
    fig, (ax_t, ax_m) = plt.subplots(1, 2, figsize=(11, 4.4), constrained_layout=True)
    for key, label, mark in (("wall_s", "whole run (process start to exit)", "o-"),
                             ("sweep_s", "sweep (evaluate + constraints + front)", "s-"),
                             ("evaluate_s", "kernel evaluation", "^-")):
        ax_t.loglog(n, [r[key] for r in rows], mark,
                    label=f"{label}: slope {fits[key]['1e6_1e8']:.2f}")
    big = n >= 1e6
    ax_t.loglog(n[big], n[big] / n[-1] * rows[-1]["sweep_s"], ":", color="0.5",
                label="slope 1 (through the largest sweep)")
    ax_t.set_xlabel("candidates N")
    ax_t.set_ylabel("time [s]")
    ax_t.set_title("time against N (slopes fitted over 1e6..1e8)")
    ax_t.grid(True, which="both", alpha=0.3)
    ax_t.legend(fontsize=8, loc="upper left")
    ax_m.loglog(n, [r["peak_rss_mib"] for r in rows], "o-", color="C3",
                label=f"peak RSS: slope {fits['peak_rss_mib']['1e6_1e8']:.3f} over 1e6..1e8")
    lo, hi = min(r["peak_rss_mib"] for r in rows), max(r["peak_rss_mib"] for r in rows)
    ax_m.set_ylim(lo / 2, hi * 2)
    ax_m.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax_m.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax_m.set_yticks([100, 200, 300, 500, 1000])
    ax_m.set_xlabel("candidates N")
    ax_m.set_ylabel("peak resident memory [MiB]")
    ax_m.set_title("memory against N (chunk 65 536 candidates)")
    ax_m.grid(True, which="both", alpha=0.3)
    for r in rows:
        ax_m.annotate(f"{r['peak_rss_mib']:.0f}", (r["candidates"], r["peak_rss_mib"]),
                      textcoords="offset points", xytext=(0, 7), ha="center", fontsize=8)
    ax_m.legend(fontsize=8, loc="upper left")
    fig.suptitle("sea-opt run studies/robinson1999.toml scaled by spring.k_s_count "
                 f"(verify off; {platform.machine()}, {os.cpu_count()} CPU cores)", fontsize=10)
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="+", type=float, default=[1e4, 1e5, 1e6, 1e7, 1e8])
    ap.add_argument("--device-size", type=float, default=1e7)
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "scaling")
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.sizes:
            r = run(n, Path(tmp) / f"n{int(n)}")
            r.pop("pareto_csv")
            rows.append(r)
            print(f"{r['candidates']:>11,d} candidates: wall {r['wall_s']:7.1f} s (sweep "
                  f"{r['sweep_s']:.1f} s, of which evaluation {r['evaluate_s']:.1f} s; post "
                  f"{r['post_s']:.1f} s; plots {r['plots_s']:.1f} s), peak RSS "
                  f"{r['peak_rss_mib']:.0f} MiB, {r['feasible']:,d} feasible, front "
                  f"{r['front']:,d}", flush=True)
        dev = [run(args.device_size, Path(tmp) / f"dev{d}", devices=d) for d in (1, 4)]
    same = dev[0].pop("pareto_csv") == dev[1].pop("pareto_csv")
    fits = {key: {"1e6_1e8": slope(rows, key, 1e6), "all": slope(rows, key)}
            for key in ("wall_s", "sweep_s", "evaluate_s", "peak_rss_mib")}
    rates = [d["candidates"] / d["evaluate_s"] for d in dev]
    print("fitted slopes d log / d log N over 1e6..1e8 (all sizes): " + ", ".join(
        f"{k} {v['1e6_1e8']:.3f} ({v['all']:.3f})" for k, v in fits.items()))
    if len(rows) >= 2:
        print(f"peak memory {rows[-1]['candidates']:.0e} / {rows[0]['candidates']:.0e} "
              f"candidates: {rows[-1]['peak_rss_mib'] / rows[0]['peak_rss_mib']:.2f}x")
    print(f"{dev[0]['candidates']:,d} candidates on CPU host devices: 1 device "
          f"{rates[0]:.3e} candidates/s, 4 devices {rates[1]:.3e} candidates/s "
          f"(4 vs 1: {rates[1] / rates[0]:.2f}x on {os.cpu_count()} cores); "
          f"same pareto.csv bytes: {same}")
    args.out.mkdir(parents=True, exist_ok=True)
    plot(rows, fits, args.out / "scaling.png")
    report = {
        "command": "flock /tmp/sea-opt-bench.lock python benchmarks/bench_scale.py",
        "study": f"studies/robinson1999.toml, --set spring.k_s_count=round(N/{PER_K}), "
                 "--set verify.enabled=false",
        "machine": {"platform": platform.platform(), "cpu_count": os.cpu_count()},
        "sizes": rows, "slopes": fits,
        "slopes_note": "least-squares slope of log(value) against log(candidates); '1e6_1e8' "
                       "over the sizes from 1e6 up, 'all' over every size",
        "devices": {"runs": dev, "candidates_per_s": {"1": rates[0], "4": rates[1]},
                    "ratio_4_vs_1": rates[1] / rates[0], "same_pareto_csv_bytes": same,
                    "note": "CPU host devices made with XLA_FLAGS="
                            "--xla_force_host_platform_device_count; they share the "
                            "machine's cores, so this checks the sharded path, not a speed-up"},
    }
    (args.out / "scaling.json").write_text(json.dumps(report, indent=2) + "\n")
    print(f"wrote {args.out / 'scaling.png'} and {args.out / 'scaling.json'}")


if __name__ == "__main__":
    main()
