"""Time of the figures and the report against the whole study, and of a 10^6-candidate report.

1. The README's main command, `sea-opt run studies/robinson1999.toml`, in fresh processes:
   cold (an empty compilation cache: a fresh clone) and with the cache filled by that run.
   Reported: wall and CPU seconds of the process, and summary.json's stage timings (plots_s
   holds every PNG and report_points.json; the report page is built after summary.json is
   written and is timed here by rebuilding it in a process where everything is imported).
2. robinson1999 with spring.k_s_count = 139 (about 10^6 candidates with the shipped catalog:
   7,200 per k_s value): the time `report.build`
   adds, the file size, and the time a headless Chromium takes from opening the file to the
   page's ready flag (every view drawn), when chromium and chromedriver are installed.

With --base DIR, DIR's code (another checkout) runs the README command the same way in the
same run, interleaved with this tree's, so both meet the same machine load.
Run: flock /tmp/sea-opt-bench.lock python benchmarks/bench_plots.py [--skip-1e6] [--base DIR]
Numbers depend on the machine's load: state it with them.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "studies" / "robinson1999.toml"


def _run(out: Path, cache: Path, overrides: list[str] = (), tree: Path = ROOT) -> dict:
    env = {**os.environ, "SEA_OPT_CACHE_DIR": str(cache), "PYTHONPATH": str(tree)}
    cmd = [sys.executable, "-m", "sea_opt.cli", "run", str(STUDY), "--out", str(out), "--quiet"]
    for o in overrides:
        cmd += ["--set", o]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    # run in the tree: `python -m` puts the working folder first on sys.path
    subprocess.run(cmd, check=True, env=env, cwd=tree)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    t = json.loads((out / "summary.json").read_text())["timings"]
    return {"wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
            "plots_s": round(t["plots_s"], 2), "total_s_in_process": round(t["total_s"], 2),
            "verify_rollouts_s": round(t.get("verify_rollouts_s", 0.0), 2),
            "verify_confirm_s": round(t.get("verify_confirm_s", 0.0), 2)}


def _build(folder: Path) -> dict:
    """Rebuild report.html in this process twice (the second: plotly's packed bundle cached,
    as in `sea-opt run`, where the first build pays the packing)."""
    from sea_opt import report

    out = {}
    for label in ("first", "again"):
        c0, t0 = time.process_time(), time.perf_counter()
        page = report.build(folder)
        out[f"build_{label}_wall_s"] = round(time.perf_counter() - t0, 3)
        out[f"build_{label}_cpu_s"] = round(time.process_time() - c0, 3)
    out["size_MB"] = round(page.stat().st_size / 1e6, 2)
    return out


def _open_time(page: Path) -> dict | str:
    chrome, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if not chrome or not driver:
        return "not measured: chromium/chromedriver not installed"
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    for a in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
              "--window-size=1600,2300", "--enable-unsafe-swiftshader",
              "--use-angle=swiftshader"):
        opts.add_argument(a)
    d = webdriver.Chrome(service=Service(driver), options=opts)
    try:
        best = None
        for _ in range(2):
            t0 = time.perf_counter()
            d.get(page.as_uri())
            while not d.execute_script("return !!(window.seaReport && window.seaReport.ready)"):
                time.sleep(0.02)
            dt = time.perf_counter() - t0
            if best is None or dt < best[0]:
                marks = d.execute_script("return window.seaReport.timings")
                best = (dt, {k: round(v / 1e3, 2) for k, v in marks.items()})
        return {"open_s": round(best[0], 2), "page_marks_s": best[1]}
    finally:
        d.quit()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-1e6", action="store_true", help="only the README's main command")
    ap.add_argument("--base", type=Path, default=None,
                    help="another checkout (e.g. `git worktree add /tmp/base <commit>`): its "
                         "README command is timed the same way in the same run, interleaved")
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    res: dict = {"load_average": os.getloadavg(), "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cache = tmp / "xla"
        if args.base is not None:
            res["base_cold_empty_cache"] = _run(tmp / "base_cold", tmp / "xla_base",
                                                tree=args.base)
        res["robinson1999_cold_empty_cache"] = _run(tmp / "cold", cache)
        if args.base is not None:
            res["base_cache_filled"] = _run(tmp / "base_warm", tmp / "xla_base", tree=args.base)
        res["robinson1999_cache_filled"] = _run(tmp / "warm", cache)
        res["robinson1999_report"] = _build(tmp / "warm")
        res["robinson1999_report"]["open"] = _open_time(tmp / "warm" / "report.html")
        if not args.skip_1e6:
            big = tmp / "big"
            res["robinson1999_1e6_run"] = _run(big, cache, ["spring.k_s_count=139"])
            res["robinson1999_1e6_run"]["candidates"] = json.loads(
                (big / "summary.json").read_text())["candidates"]
            res["robinson1999_1e6_report"] = _build(big)
            res["robinson1999_1e6_report"]["open"] = _open_time(big / "report.html")
    res["load_average_after"] = os.getloadavg()
    print(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
