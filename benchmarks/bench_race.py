"""The race: grid vs gradient-refined front (sea_opt.refine) vs pymoo NSGA-II, same kernel.

Run: flock /tmp/sea-opt-bench.lock python benchmarks/bench_race.py [--study studies/X.toml ...]

For each study:
- reference front: the study's grid made 10x finer in every continuous axis (k_s, ω_c, ζ_c:
  each interval of the study's grid split in 10), streamed through sea_opt.sweep.run_sweep;
  computed once and cached under results/front-quality/ as reference-<study>-<hash>.csv,
  keyed by a hash of the resolved study config and the factor;
- grid family: the study grid at factors 1, 2, 4 (and the reference at 10);
- refined: sea_opt.refine.refine at the effort levels of LADDER (best of 3 warm runs each);
  its evaluations include the pair screen's and the start grid's (8 k_s values and 3 values
  per gain, widened where a pair has no feasible design); its front holds every feasible
  design it evaluated; the smallest
  level reaching 99.5 % is also timed cold in fresh processes, without and with JAX's
  persistent compilation cache;
  the largest level's effort curve is the merged front after 1 ... total gradient steps;
- NSGA-II (pymoo 0.6): a pymoo Problem over (pair as a real in [0, n_pairs) floored, and the
  same unit box of log k_s, log ω_c, ζ_c); `_evaluate` calls the same jitted, vmapped exact
  kernel on the whole population; constraints as G = the sweep's margins; as many
  evaluations as the largest level used (or --nsga-cap); its front = the non-dominated
  feasible points of everything it evaluated (an archive; kinder to NSGA-II than its last
  population); checkpoints at log-spaced counts and at the levels' counts (time excludes the
  checkpoint bookkeeping).

Normalization: ideal and nadir of the reference front (minimization form), reference point 1.1.
Hypervolume exact (3 and 4 objectives). IGD+ against the reference front in the same
coordinates. Wall-clock: refined = pair screen + start grid + solves + exact re-evaluation,
warm (best of 3); NSGA-II's kernel compiled before its timed run, and the same run as the
first work of a fresh process for its cold time. A second NSGA-II searches only the pairs the
screen keeps, charged the screen's evaluations and time (the screen is a property of the
problem any method can use).
Writes results/front-quality/<study>.json and <study>-hypervolume.png.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from sea_opt import kernel, pareto, quality, refine, results, study, sweep  # noqa: E402
from sea_opt.io import atomic_file, format_float  # noqa: E402
from sea_opt.study import setup as study_setup  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "results" / "front-quality"


def finer(values: list, factor: int) -> list[float]:
    """Each interval of a sorted grid split into `factor` equal parts (endpoints kept)."""
    v = sorted(float(x) for x in values)
    if len(v) == 1:
        return v
    out = [v[0]]
    for a, b in zip(v[:-1], v[1:], strict=True):
        out.extend(float(x) for x in np.linspace(a, b, factor + 1)[1:])
    return out


def scaled_setup(path: Path, factor: int) -> study_setup.Setup:
    cfg = study.load_config(path)
    base = study_setup.setup(study.load_config(path), path).config
    if factor > 1:
        sp = cfg.setdefault("spring", {})
        sp["k_s_count"] = (base["spring"]["k_s_count"] - 1) * factor + 1
        g = cfg.setdefault("gains", {})
        keys = ("omega_c_hz", "zeta_c") if base["gains"]["mode"] == "targets" else ("K_p", "K_d_s")
        for k in keys:
            g[k] = finer(base["gains"][k], factor)
    return study_setup.setup(cfg, path)


def reference(path: Path, s: study_setup.Setup, factor: int) -> tuple[np.ndarray, dict]:
    """The dense reference front (minimization form), from the cache when present."""
    # Keyed by what the closed-form front depends on: not [outputs], not the time-domain
    # [verify] stage (sea-opt run applies it after the sweep; the race is on the sweep's front),
    # not [refine] (what is raced, not what the reference is).
    cfg = {k: v for k, v in results.json_safe(s.config).items()
           if k not in ("outputs", "verify", "refine")}
    # The catalog rows the config names are part of what the front depends on: the design
    # space's hash (pairs, lumped parameters, axes) joins the key.
    key = results.config_hash({"config": cfg, "factor": factor,
                             "design_space_sha256": sweep.design_space_hash(
                                 s.space, s.config["parts"].get("peak_current_A"))})[:16]
    name = s.config["study"]["name"]
    csv_path = OUT / f"reference-{name}-{key}.csv"
    meta_path = OUT / f"reference-{name}-{key}.json"
    if csv_path.exists() and meta_path.exists():
        F = np.loadtxt(csv_path, delimiter=",", skiprows=1, ndmin=2)
        return F, json.loads(meta_path.read_text())
    sr = scaled_setup(path, factor)
    t0 = time.perf_counter()
    res = sweep.run_sweep(sr)
    seconds = time.perf_counter() - t0
    F = res.front_f
    OUT.mkdir(parents=True, exist_ok=True)
    with atomic_file(csv_path) as tmp:
        lines = [",".join(f"{n}_min_form" for n in s.objectives)]
        lines += [",".join(format_float(x) for x in row) for row in F]
        Path(tmp).write_text("\n".join(lines) + "\n", encoding="utf-8")
    meta = {"study": name, "factor": factor, "config_hash16": key, "evaluations": sr.space.size,
            "feasible": res.n_feasible, "front_size": int(F.shape[0]),
            "sweep_seconds": seconds,
            "note": "minimization form: maximized objectives negated; seconds measured when "
                    "the cache was written"}
    with atomic_file(meta_path) as tmp:
        Path(tmp).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return F, meta


class Archive:
    """Non-dominated feasible points of everything evaluated (merged in buffered batches)."""

    def __init__(self, k: int, merge_at: int = 50_000):
        self._front = np.empty((0, k))
        self._buffer: list[np.ndarray] = []
        self._buffered = 0
        self._merge_at = merge_at

    def add(self, F: np.ndarray) -> None:
        if F.shape[0]:
            self._buffer.append(F)
            self._buffered += F.shape[0]
            if self._buffered >= self._merge_at:
                self._merge()

    def _merge(self) -> None:
        # The front of (front ∪ buffered points), by the exact O(n log² n)-type filter for 3
        # and 4 objectives (4-objective archives reach 10^5 points; the generic filter is
        # O(|front|^2) there).
        if self._buffer:
            A = np.concatenate([self._front, *self._buffer])
            fast = A.shape[1] in (3, 4) and A.shape[0] > 0
            self._front = A[pareto.non_dominated_fast(A) if fast else pareto.non_dominated(A)]
            self._buffer, self._buffered = [], 0

    @property
    def front(self) -> np.ndarray:
        self._merge()
        return self._front


def nsga2(s: study_setup.Setup, evaluations: int, pop: int, seed: int, checkpoints: int = 96,
          extra_marks: tuple[int, ...] = (), screened: bool = False):
    """NSGA-II on the same kernel. screened: search only the pairs `refine.screen_pairs`
    keeps, its evaluations (one per pair) charged first: checkpoint counts include them, and
    the screen's wall-clock is part of the times."""
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.core.callback import Callback
    from pymoo.core.problem import Problem
    from pymoo.optimize import minimize

    t_screen = time.perf_counter()
    ds = s.space
    box = refine.Box.of(ds)
    nc = len(ds.combos)
    pairs, spent = refine.screen_pairs(s) if screened \
        else (np.arange(nc, dtype=np.int64), 0)
    screen_seconds = time.perf_counter() - t_screen if screened else 0.0
    npairs = max(int(pairs.size), 1)
    problem = s.problem
    archive = Archive(len(s.objectives))
    k_obj = len(s.objectives)
    n_g = len(s.constraint_names)

    def exact(X: np.ndarray):
        ic = pairs[np.minimum(np.floor(X[:, 0]).astype(np.int64), npairs - 1)]
        values = box.to_values(jnp.asarray(X[:, 1:]))
        e = jax.device_get(kernel.evaluate_values_batch(problem, jnp.asarray(ic), values))
        return e.margins, e.status, e.objectives, e.feasible

    class SeaProblem(Problem):
        def __init__(self):
            super().__init__(n_var=4, n_obj=k_obj, n_ieq_constr=n_g,
                             xl=np.zeros(4), xu=np.array([npairs - 1e-9, 1.0, 1.0, 1.0]))

        def _evaluate(self, X, out, *args, **kwargs):
            g, status, f, feas = (np.asarray(v) for v in exact(X))
            bad = (status != 0) | ~np.all(np.isfinite(f), axis=1)
            G = np.where(np.isfinite(g), g, np.where(g > 0, 1e3, -1e3))
            G[bad] = 1e3  # invalid rows: infeasible, never preferred
            out["F"] = np.where(np.isfinite(f), f, 1e30)
            out["G"] = G
            archive.add(f[feas])

    marks = sorted(set(np.unique(np.geomspace(pop, evaluations, checkpoints).astype(int)))
                   | {int(m) for m in extra_marks if m <= evaluations})
    curve: list[tuple[int, np.ndarray, float]] = []
    t0 = time.perf_counter()
    recording = [0.0]  # seconds spent in the checkpoint callback: not NSGA-II's time

    class Record(Callback):
        def notify(self, algorithm):
            ta = time.perf_counter()
            n = algorithm.evaluator.n_eval + spent
            hit = False
            while marks and n >= marks[0]:
                marks.pop(0)
                hit = True
            if hit:
                curve.append((n, archive.front.copy(),
                              ta - t0 - recording[0] + screen_seconds))
            recording[0] += time.perf_counter() - ta

    minimize(SeaProblem(), NSGA2(pop_size=pop), ("n_eval", max(evaluations - spent, pop)),
             seed=seed, callback=Record(), verbose=False)
    seconds = time.perf_counter() - t0 - recording[0] + screen_seconds
    curve.append((evaluations, archive.front.copy(), seconds))
    return archive.front, curve, seconds


LADDER = (
    refine.RefineSettings(scalarizations=4, focus_scalarizations=8),
    refine.RefineSettings(scalarizations=8, focus_scalarizations=16),
    refine.RefineSettings(scalarizations=16, focus_scalarizations=32),
    refine.RefineSettings(scalarizations=16, focus_scalarizations=64),
    refine.RefineSettings(),
    refine.RefineSettings(scalarizations=16, focus_scalarizations=384),
    refine.RefineSettings(scalarizations=16, focus_scalarizations=768),
    refine.RefineSettings(scalarizations=16, focus_scalarizations=1536),
)
"""Effort levels, smallest first; the fifth is the defaults (what a study's `[refine]` runs).
All start from the default start grid (8 of the study's k_s values and 3 values per gain,
more for a pair with no feasible design among them) and none interpolates (`densify` 0: on
biped-knee's three varying objectives interpolated designs cost more hypervolume per
evaluation than more weights). Same rounds and steps: one compiled solver serves them all."""


def _settings_dict(st: refine.RefineSettings) -> dict:
    return {k: getattr(st, k) for k in st.__dataclass_fields__}


def cold_seconds(path: Path, settings: refine.RefineSettings, cache_dir: str | None) -> float:
    """Wall-clock of refine() as the first call of a fresh process (compilation included;
    imports and setup excluded). With cache_dir, JAX's persistent compilation cache is on."""
    import subprocess
    import sys

    code = (
        "import json, sys, time, jax\n"
        "jax.config.update('jax_enable_x64', True)\n"
        "cache = sys.argv[3]\n"
        "if cache:\n"
        "    jax.config.update('jax_compilation_cache_dir', cache)\n"
        "    jax.config.update('jax_persistent_cache_min_compile_time_secs', 0.0)\n"
        "    jax.config.update('jax_persistent_cache_min_entry_size_bytes', 0)\n"
        "from pathlib import Path\n"
        "from sea_opt import refine, study\n"
        "from sea_opt.study import setup as study_setup\n"
        "p = Path(sys.argv[1])\n"
        "s = study_setup.setup(study.load_config(p), p)\n"
        "st = refine.RefineSettings(**json.loads(sys.argv[2]))\n"
        "t0 = time.perf_counter(); refine.refine(s, st)\n"
        "print(time.perf_counter() - t0)\n")
    out = subprocess.run([sys.executable, "-c", code, str(path),
                          json.dumps(_settings_dict(settings)), cache_dir or ""],
                         check=True, capture_output=True, text=True, cwd=ROOT)
    return float(out.stdout.strip().splitlines()[-1])


def nsga2_cold_seconds(path: Path, evaluations: int, pop: int, seed: int,
                       screened: bool = False) -> float:
    """NSGA-II's own wall-clock for `evaluations` as the first work of a fresh process: its
    kernel's compilation included (imports and setup excluded), checkpoint bookkeeping
    excluded as in the warm run; no persistent compilation cache."""
    import subprocess
    import sys

    code = (
        "import sys\n"
        "sys.path.insert(0, sys.argv[5])\n"
        "import bench_race as br\n"
        "from pathlib import Path\n"
        "from sea_opt import study\n"
        "from sea_opt.study import setup as study_setup\n"
        "p = Path(sys.argv[1])\n"
        "s = study_setup.setup(study.load_config(p), p)\n"
        "_, _, sec = br.nsga2(s, int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]), "
        "checkpoints=1, screened=sys.argv[6] == '1')\n"
        "print(sec)\n")
    out = subprocess.run([sys.executable, "-c", code, str(path), str(evaluations), str(pop),
                          str(seed), str(ROOT / "benchmarks"), "1" if screened else "0"],
                         check=True, capture_output=True, text=True, cwd=ROOT)
    return float(out.stdout.strip().splitlines()[-1])


def _progress(msg: str) -> None:
    import sys

    print(f"  [{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def race(path: Path, factor: int, pop: int, seed: int, nsga_cap: int | None,
         repeats: int = 3, checkpoints: int = 96) -> dict:
    s = study_setup.setup(study.load_config(path), path)
    name = s.config["study"]["name"]
    F_ref, meta = reference(path, s, factor)
    ideal, nadir = F_ref.min(axis=0), F_ref.max(axis=0)
    hv_ref = quality.normalized_hypervolume(F_ref, ideal, nadir)

    def q(F):
        hv = quality.normalized_hypervolume(F, ideal, nadir)
        return {"hypervolume": hv, "hypervolume_fraction": hv / hv_ref,
                "igd_plus": quality.igd_plus(F, F_ref, ideal, nadir), "front_size": len(F)}

    # Grid family (the study grid and two finer ones; the reference is the last point).
    grid_pts = []
    for fct in (1, 2, 4):
        sg = scaled_setup(path, fct) if fct > 1 else s
        g = refine.evaluate_grid(sg)
        F = g.f[g.feasible]
        F = F[pareto.non_dominated(F)] if F.shape[0] else F
        grid_pts.append({"factor": fct, "evaluations": g.evaluations, "seconds": g.seconds,
                         **q(F)})
    _progress(f"{name}: grid family done")
    # Refined at every effort level: compile once (the first call), then the best of
    # `repeats` warm runs per level.
    t_first = time.perf_counter()
    refine.refine(s, LADDER[0])
    first_call = time.perf_counter() - t_first
    levels = []
    for st in LADDER:
        times, r = [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            r = refine.refine(s, st)
            times.append(time.perf_counter() - t0)
        levels.append({"settings": _settings_dict(st), "evaluations": r.evaluations,
                       "seconds_warm": min(times), "seconds_warm_all": times,
                       "timings": r.seconds, "problems": [x.problems for x in r.stages],
                       "feasible_after_reevaluation": int(r.feasible.sum()),
                       "refined_designs": int(r.feasible.size), **q(r.front_f)})
    _progress(f"{name}: effort levels done")
    final = levels[-1]
    reaching = [lv for lv in levels if lv["hypervolume_fraction"] >= 0.995]
    smallest = reaching[0] if reaching else None
    cold = {}
    if smallest is not None:
        import tempfile

        st = refine.RefineSettings(**smallest["settings"])
        cold["fresh_process_s"] = cold_seconds(path, st, None)
        with tempfile.TemporaryDirectory() as d:
            cold["persistent_cache_filling_s"] = cold_seconds(path, st, d)
            cold["persistent_cache_warm_s"] = cold_seconds(path, st, d)
    _progress(f"{name}: cold runs done")
    # The effort curve of the largest level (not timed).
    grid = refine.start_grid(s, LADDER[-1])
    r = refine.refine(s, LADDER[-1], grid=grid)
    ref_curve = [(n, quality.normalized_hypervolume(F, ideal, nadir) / hv_ref)
                 for n, F in refine.effort_curve(s, r, grid)]
    # NSGA-II: warm the kernel on two generations, then one run with checkpoints at the
    # ladder's evaluation counts (and log-spaced ones).
    budget = final["evaluations"] if nsga_cap is None else min(final["evaluations"], nsga_cap)
    _progress(f"{name}: effort curve done")
    nsga2(s, 2 * pop, pop, seed)
    marks = tuple(lv["evaluations"] for lv in levels)
    peers = {}
    for key, screened in (("nsga2", False), ("nsga2_screened", True)):
        F_n, n_curve, n_seconds = nsga2(s, budget, pop, seed, checkpoints=checkpoints,
                                        extra_marks=marks, screened=screened)
        n_hv = [(n, quality.normalized_hypervolume(F, ideal, nadir) / hv_ref, sec)
                for n, F, sec in n_curve]
        peers[key] = {"summary": {"evaluations": budget, "population": pop, "seed": seed,
                                  "seconds": n_seconds, "screened_pairs": screened,
                                  "capped": budget < final["evaluations"], **q(F_n)},
                      "hv": n_hv}
        _progress(f"{name}: {key} done")

    def first(n_hv, level):
        for i, (n, h, sec) in enumerate(n_hv):
            if h >= level:
                prev = n_hv[i - 1] if i else (0, 0.0, 0.0)
                return {"evaluations": n, "seconds": sec,
                        "previous_checkpoint": {"evaluations": prev[0], "hypervolume_fraction":
                                                prev[1], "seconds": prev[2]}}
        return None

    def at_equal(n_hv):
        out = []
        for lv in levels:
            hit = [(n, h, sec) for n, h, sec in n_hv if n >= lv["evaluations"]]
            if hit:
                n, h, sec = hit[0]
                out.append({"refined_evaluations": lv["evaluations"],
                            "refined_hypervolume_fraction": lv["hypervolume_fraction"],
                            "refined_seconds_warm": lv["seconds_warm"],
                            "nsga2_evaluations": n, "nsga2_hypervolume_fraction": h,
                            "nsga2_seconds": sec,
                            "refined_minus_nsga2_pct_points": 100 * (lv["hypervolume_fraction"]
                                                                     - h)})
        return out

    ratios = {"final_refined_evaluations_over_reference": final["evaluations"]
              / meta["evaluations"],
              "reference_sweep_seconds_over_refined_final": meta["sweep_seconds"]
              / final["seconds_warm"]}
    reaching_99 = {}
    for key, peer in peers.items():
        n99 = first(peer["hv"], 0.995)
        if n99 is not None:
            n99["seconds_cold"] = nsga2_cold_seconds(path, n99["evaluations"], pop, seed,
                                                     screened=key == "nsga2_screened")
        reaching_99[key] = n99
        tag = "" if key == "nsga2" else "_screened"
        if smallest is not None and n99 is not None:
            warm = smallest["seconds_warm"]
            ratios[f"time_to_99.5pct_nsga2{tag}_over_refined_warm"] = n99["seconds"] / warm
            ratios[f"time_to_99.5pct_nsga2{tag}_previous_checkpoint_over_refined_warm"] = \
                n99["previous_checkpoint"]["seconds"] / warm
            ratios[f"time_to_99.5pct_nsga2{tag}_over_refined_cold"] = \
                n99["seconds"] / cold["fresh_process_s"]
            ratios[f"time_to_99.5pct_nsga2{tag}_over_refined_cold_persistent_cache"] = \
                n99["seconds"] / cold["persistent_cache_warm_s"]
            ratios[f"time_to_99.5pct_both_cold_nsga2{tag}_over_refined"] = \
                n99["seconds_cold"] / cold["fresh_process_s"]
    n_hv = peers["nsga2"]["hv"]
    ns_hv = peers["nsga2_screened"]["hv"]
    nsga = peers["nsga2"]["summary"]
    n99 = reaching_99["nsga2"]
    return {
        "study": name,
        "normalization": {"ideal": ideal.tolist(), "nadir": nadir.tolist(),
                          "reference_point": pareto.REFERENCE,
                          "objectives_min_form": list(s.objectives),
                          "hypervolume": "exact",
                          "note": "ideal and nadir of the reference front; maximized "
                                  "objectives negated"},
        "reference": {**meta, "hypervolume": hv_ref},
        "grid": grid_pts,
        "refined_levels": levels,
        "refined_first_call_with_compile_s": first_call,
        "refined_smallest_level_reaching_99.5pct": smallest,
        "refined_cold": cold,
        "nsga2": nsga,
        "nsga2_screened": peers["nsga2_screened"]["summary"],
        "nsga2_first_checkpoint_reaching": {
            "99.5pct_of_reference": n99, "reference": first(n_hv, 1.0),
            "refined_final_hv": first(n_hv, final["hypervolume_fraction"]),
            "note": f"checkpoints: {checkpoints} log-spaced evaluation counts plus the "
                    "refined levels' counts; NSGA-II evaluates a whole generation "
                    "(population) at a time, so "
                    "a checkpoint can fall up to one population past its count; seconds "
                    "exclude the checkpoint bookkeeping"},
        "nsga2_screened_first_checkpoint_reaching": {
            "99.5pct_of_reference": reaching_99["nsga2_screened"],
            "reference": first(ns_hv, 1.0),
            "refined_final_hv": first(ns_hv, final["hypervolume_fraction"]),
            "note": "NSGA-II over the pairs refine.screen_pairs keeps; counts and seconds "
                    "include the screen's"},
        "at_equal_evaluations": at_equal(n_hv),
        "at_equal_evaluations_screened": at_equal(ns_hv),
        "ratios": ratios,
        "curves": {
            "grid": [[p["evaluations"], p["hypervolume_fraction"]] for p in grid_pts]
                    + [[meta["evaluations"], 1.0]],
            "refined": [[int(a), b] for a, b in ref_curve],
            "refined_levels": [[lv["evaluations"], lv["hypervolume_fraction"]] for lv in levels],
            "nsga2": [[int(n), h] for n, h, _ in n_hv],
            "nsga2_seconds": [[float(sec), h] for n, h, sec in n_hv],
            "nsga2_screened": [[int(n), h] for n, h, _ in ns_hv],
            "nsga2_screened_seconds": [[float(sec), h] for n, h, sec in ns_hv],
            "refined_levels_seconds": [[lv["seconds_warm"], lv["hypervolume_fraction"]]
                                       for lv in levels],
        },
    }


def _plain(x):
    """numpy scalars → Python numbers for JSON."""
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    raise TypeError(f"not JSON serializable: {type(x).__name__}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", nargs="+", default=[str(ROOT / "studies" / "robinson1999.toml")])
    ap.add_argument("--factor", type=int, default=10)
    ap.add_argument("--pop", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--nsga-cap", type=int, default=None,
                    help="most NSGA-II evaluations (default: the largest refined level's)")
    ap.add_argument("--checkpoints", type=int, default=96,
                    help="log-spaced NSGA-II checkpoints (plus the effort levels' counts)")
    args = ap.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    from sea_opt.plots.front_quality import hypervolume_figure

    for p in args.study:
        res = race(Path(p), args.factor, args.pop, args.seed, args.nsga_cap,
                   checkpoints=args.checkpoints)
        name = res["study"]
        with atomic_file(OUT / f"{name}.json") as tmp:
            Path(tmp).write_text(json.dumps(res, indent=2, default=_plain) + "\n", encoding="utf-8")
        c = res["curves"]
        hypervolume_figure(
            OUT / f"{name}-hypervolume.png", name,
            {"grid (study grid x1, x2, x4, x10)": tuple(zip(*c["grid"], strict=True)),
             "refined (largest level: start grid, then each stage's evaluations)":
                 tuple(zip(*c["refined"], strict=True)),
             "refined effort levels (final fronts)": tuple(zip(*c["refined_levels"],
                                                               strict=True)),
             f"NSGA-II (pop {args.pop}, archive)": tuple(zip(*c["nsga2"], strict=True)),
             f"NSGA-II, screened pairs (pop {args.pop}, archive)":
                 tuple(zip(*c["nsga2_screened"], strict=True))},
            res["reference"]["hypervolume"], res["reference"]["evaluations"],
            seconds={"refined effort levels (warm)": tuple(zip(*c["refined_levels_seconds"],
                                                                strict=True)),
                     f"NSGA-II (pop {args.pop}, archive)": tuple(zip(*c["nsga2_seconds"],
                                                                     strict=True)),
                     f"NSGA-II, screened pairs (pop {args.pop}, archive)":
                         tuple(zip(*c["nsga2_screened_seconds"], strict=True))})
        ns, ref = res["nsga2"], res["reference"]
        print(f"{name}: reference {ref['evaluations']} evals, HV {ref['hypervolume']:.5f}, "
              f"{ref['sweep_seconds']:.2f} s")
        for gp in res["grid"]:
            print(f"  grid x{gp['factor']}: {gp['evaluations']} evals, "
                  f"HV {100 * gp['hypervolume_fraction']:.2f} %, IGD+ {gp['igd_plus']:.2e}")
        for lv in res["refined_levels"]:
            st = lv["settings"]
            print(f"  refined {st['scalarizations']}+{st['focus_scalarizations']}: "
                  f"{lv['evaluations']} evals, HV {100 * lv['hypervolume_fraction']:.3f} %, "
                  f"IGD+ {lv['igd_plus']:.2e}, {lv['seconds_warm']:.3f} s warm")
        print(f"  refined cold: {res['refined_cold']}")
        print(f"  NSGA-II: {ns['evaluations']} evals, HV {100 * ns['hypervolume_fraction']:.3f} %"
              f", IGD+ {ns['igd_plus']:.2e}, {ns['seconds']:.2f} s")
        hit = res["nsga2_first_checkpoint_reaching"]["99.5pct_of_reference"]
        print(f"  NSGA-II to 99.5 %: {hit}")
        hit = res["nsga2_screened_first_checkpoint_reaching"]["99.5pct_of_reference"]
        print(f"  NSGA-II screened to 99.5 %: {hit}")
        for e, es in zip(res["at_equal_evaluations"], res["at_equal_evaluations_screened"],
                         strict=False):
            print(f"  equal evals {e['refined_evaluations']}: refined "
                  f"{100 * e['refined_hypervolume_fraction']:.3f} % vs NSGA-II "
                  f"{100 * e['nsga2_hypervolume_fraction']:.3f} % ({e['nsga2_evaluations']}), "
                  f"screened {100 * es['nsga2_hypervolume_fraction']:.3f} % "
                  f"({es['nsga2_evaluations']})")
        print("  ratios: " + ", ".join(f"{k} {v:.4g}" for k, v in res["ratios"].items()
                                      if isinstance(v, float) and math.isfinite(v)))


if __name__ == "__main__":
    main()
