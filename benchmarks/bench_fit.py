"""Benchmark: `sea_opt.identify.fit` on 10 logs x ~3000 samples, beside a plain scipy
`least_squares` output-error fit of the same model (same simulator, same start, same data).

The peer is scipy.optimize.least_squares (trust-region reflective, 2-point finite-difference
Jacobian, bounds) on the same residual vector: it is handed sea-opt's compiled JAX simulator,
so the comparison isolates the estimator (forward-mode Jacobian through the rollout and a
small Levenberg-Marquardt) from the simulation itself. The logs come from the independent
scipy generator (sea_opt.logs.synthetic_trajectory) with noise, quantization, Coulomb
friction, delay, gain, offsets and irregular sampling; half the steps saturate.

It also times `sea-opt fit` of the ten real rotary logs of 0.5-5 N m (../shared/data/
sea-step-logs beside the repository, when there) from the command line, cold and warm, with
the CPU time of each run.

With --coverage N it also counts how often the 95% intervals cover the truth over N seeded
repetitions of this large experiment: expect under-coverage here, because the one model
difference left (smoothed vs sticking Coulomb friction, a bias of ~0.1-0.7%) exceeds the
statistical error of 30 000 samples; the tests check coverage on a smaller experiment.

Run:  flock /tmp/sea-opt-bench.lock python benchmarks/bench_fit.py [--coverage N]
"""

from __future__ import annotations

import argparse
import os
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

from sea_opt import identify  # noqa: E402
from sea_opt.logs import SyntheticTruth, synthetic_step_log, synthetic_trajectory  # noqa: E402

TRUTH = SyntheticTruth(m_m=128.0, b_m=635.0, k_s=315000.0, F_sat=1350.0, V_sat=0.25,
                       F_c=20.0, delay_s=0.0083, command_gain=0.95)
TRUE = np.array([128.0, 635.0, 20.0, 0.0083, 0.95, 1350.0, 0.25])
NAMES = identify.PARAMETERS[:7]  # the deadband is not part of this model
AMPLITUDES = (250.0, 400.0, 550.0, 700.0, 900.0, 1200.0, 1500.0, 1800.0, 2100.0, 2400.0)
TIMES = np.array([0.0, 0.5, 3.0])
DURATION = 6.0  # ~3000 samples at 2 ms mean spacing


def make_logs(trajs, seed):
    rng = np.random.default_rng(seed)
    return [synthetic_step_log(tr, TRUTH, TIMES, np.array([0.0, a, 0.0]), DURATION, rng,
                               noise_std=10.0, quantum=4.0, offset=rng.normal(0.0, 5.0),
                               file=f"step-{a:g}N.csv")
            for tr, a in zip(trajs, AMPLITUDES, strict=True)]


def scipy_peer(logs, start: identify.ConvexStart, h: float, v_eps: float):
    """least_squares on θ = (log m, b, F_c, d, g, log F_sat, log V_sat, offsets...)."""
    batch, grid = identify.prepare(logs, TRUTH.k_s, h, v_eps)
    w = np.asarray(batch.w)
    y = np.asarray(batch.y)
    n = len(logs)
    rest = np.array([np.mean(g.F_l[:100]) for g in logs])

    def theta_of(p):
        return np.array([np.exp(p[0]), p[1], p[2], p[3], p[4], np.exp(p[5]), np.exp(p[6])])

    def residuals(p):
        sim = np.asarray(identify.simulate_batch(jnp.asarray(theta_of(p)), batch, grid)[0])
        return (w * (y - sim - p[7:, None])).reshape(-1)

    s = start.theta
    p0 = np.concatenate([[np.log(s[0]), s[1], s[2], s[3], s[4], np.log(s[5]), np.log(s[6])],
                         rest])
    lo = np.concatenate([[-np.inf, 0, 0, 0, 1e-6, -np.inf, -np.inf], np.full(n, -np.inf)])
    hi = np.concatenate([[np.inf, np.inf, np.inf, 0.05, np.inf, np.inf, np.inf],
                         np.full(n, np.inf)])
    res = least_squares(residuals, p0, bounds=(lo, hi), method="trf", x_scale="jac")
    return theta_of(res.x), res.nfev, res.njev


def cli_times(logs) -> tuple[float, float]:
    """Wall times of `python -m sea_opt.cli fit` on the logs written as CSV, each in a fresh
    process (default settings: per-log delays and fits): cold (an empty compilation cache,
    SEA_OPT_CACHE_DIR pointed at a new folder) and warm (the same command again, the cache
    now filled) [s]."""
    import subprocess
    import sys
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        paths = []
        for g in logs:
            path = os.path.join(tmp, g.file)
            rows = "\n".join(f"{float(a)!r},{float(b)!r},{float(c)!r}"
                             for a, b, c in zip(g.t, g.F_m_cmd, g.F_l, strict=True))
            with open(path, "w") as fh:
                fh.write("t,F_m_cmd,F_l\n" + rows + "\n")
            paths.append(path)
        env = {**os.environ, "SEA_OPT_CACHE_DIR": os.path.join(tmp, "xla")}
        times = []
        for _ in range(2):
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "sea_opt.cli", "fit", *paths,
                            "--k-s-N-per-m", str(TRUTH.k_s), "--out",
                            os.path.join(tmp, "fit.json"), "--quiet"], check=True, env=env,
                           stderr=subprocess.DEVNULL)
            times.append(time.perf_counter() - t)
        return times[0], times[1]


REAL_LOGS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared",
                         "data", "sea-step-logs")
REAL_AMPLITUDES = ("0.5", "1", "1.5", "2", "2.5", "3", "3.5", "4", "4.5", "5")


def real_cli_times(folder: str) -> tuple[float, float, float, float] | None:
    """`sea-opt fit` of the ten real rotary logs of 0.5-5 N m (first repeats, ~2,700 samples
    each), default settings, each run in a fresh process: (wall cold, wall warm, CPU cold, CPU
    warm) [s], cold with an empty compilation cache; None when the logs are not there."""
    import glob
    import resource
    import subprocess
    import sys
    import tempfile

    paths = [sorted(glob.glob(os.path.join(folder, f"sr_sea-{a}-1-*.csv")))
             for a in REAL_AMPLITUDES]
    if not all(paths):
        return None
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "SEA_OPT_CACHE_DIR": os.path.join(tmp, "xla")}
        out = []
        for _ in range(2):
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            t = time.perf_counter()
            subprocess.run([sys.executable, "-m", "sea_opt.cli", "fit", *(p[0] for p in paths),
                            "--units", "rotary", "--k-s-N-m-per-rad", "2155.4",
                            "--column", "t=time", "--column", "F_m_cmd=torque_in",
                            "--column", "F_l=torque_sea", "--out",
                            os.path.join(tmp, "fit.json"), "--quiet"], check=True, env=env,
                           stderr=subprocess.DEVNULL)
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            out.append((time.perf_counter() - t, after.ru_utime + after.ru_stime
                        - before.ru_utime - before.ru_stime))
        return out[0][0], out[1][0], out[0][1], out[1][1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--coverage", type=int, default=0,
                    help="also run N seeded repetitions and report 95%% CI coverage")
    args = ap.parse_args()
    t0 = time.perf_counter()
    trajs = [synthetic_trajectory(TRUTH, TIMES, np.array([0.0, a, 0.0]), DURATION)
             for a in AMPLITUDES]
    logs = make_logs(trajs, seed=1)
    print(f"data: {len(logs)} logs, {sum(g.samples for g in logs)} samples "
          f"({min(g.samples for g in logs)}-{max(g.samples for g in logs)} per log), "
          f"generated in {time.perf_counter() - t0:.1f} s")
    real = real_cli_times(REAL_LOGS)
    if real is not None:
        print(f"sea-opt fit of the ten real rotary logs (0.5-5 N m, fresh process, default "
              f"settings): {real[0]:.2f} s cold (empty compilation cache), {real[1]:.2f} s "
              f"warm, end to end; CPU time {real[2]:.2f} s / {real[3]:.2f} s")
    t_cli, t_cli_warm = cli_times(logs)
    print(f"sea-opt fit from the command line (fresh process, default: per-log delays and "
          f"per-log fits): {t_cli:.2f} s cold (empty compilation cache), {t_cli_warm:.2f} s "
          f"warm (cache filled), end to end")
    # the same model as the peer: one shared delay, no per-log refits
    settings = identify.FitSettings(k_s=TRUTH.k_s, delays="shared", per_log_fits=False)

    t = time.perf_counter()
    cold = identify.fit(logs, (), settings)
    t_cold = time.perf_counter() - t
    t = time.perf_counter()
    warm = identify.fit(logs, (), settings)
    t_warm = time.perf_counter() - t
    est = np.array([warm.parameters[k].value for k in NAMES])

    # the peer starts where sea-opt's LM starts (its convex stage, best window)
    dt = float(np.median(np.concatenate([np.diff(g.t) for g in logs])))
    rest = np.array([identify.rest_offset(g) for g in logs])
    start = identify.convex_start(logs, TRUTH.k_s, settings, rest,
                                  warm.diagnostics["convex_window_samples"])
    h = warm.diagnostics["integration_step_s"]
    v_eps = warm.diagnostics["friction_smoothing_speed"]
    assert abs(h - dt / 2) < 1e-15
    t = time.perf_counter()
    peer, nfev, njev = scipy_peer(logs, start, h, v_eps)
    t_peer_cold = time.perf_counter() - t
    t = time.perf_counter()
    peer, nfev, njev = scipy_peer(logs, start, h, v_eps)
    t_peer = time.perf_counter() - t

    print(f"\n{'parameter':14s} {'truth':>10s} {'sea-opt':>12s} {'err %':>7s} {'z':>6s} "
          f"{'scipy':>12s} {'err %':>7s}")
    for i, k in enumerate(NAMES):
        p = warm.parameters[k]
        z = (p.value - TRUE[i]) / p.stderr
        print(f"{k:14s} {TRUE[i]:10.5g} {est[i]:12.6g} {100 * (est[i] / TRUE[i] - 1):7.3f} "
              f"{z:6.2f} {peer[i]:12.6g} {100 * (peer[i] / TRUE[i] - 1):7.3f}")
    print(f"\nsea-opt fit: {t_cold:.2f} s cold (with compilation), {t_warm:.2f} s warm; "
          f"{warm.diagnostics['lm_iterations']} LM iterations")
    print(f"scipy least_squares (same simulator, finite-difference Jacobian): "
          f"{t_peer_cold:.2f} s cold (with the simulator's compilation), {t_peer:.2f} s warm, "
          f"{nfev} residual evaluations, {njev} Jacobians")
    print(f"time ratio scipy / sea-opt (warm): {t_peer / t_warm:.1f}x; "
          f"(cold): {t_peer_cold / t_cold:.1f}x")
    print(f"fit % per log: {', '.join(f'{g.fit_percent:.1f}' for g in warm.logs)}")
    assert cold.to_dict() == warm.to_dict()

    if args.coverage:
        covered = dict.fromkeys(NAMES, 0)
        small = [make_logs(trajs, seed=100 + r) for r in range(args.coverage)]
        t = time.perf_counter()
        for logs_r in small:
            r = identify.fit(logs_r, (), settings)
            for i, k in enumerate(NAMES):
                lo, hi = r.parameters[k].ci95
                covered[k] += lo <= TRUE[i] <= hi
        print(f"\n95% CI coverage over {args.coverage} repetitions "
              f"({time.perf_counter() - t:.1f} s):")
        for k in NAMES:
            print(f"  {k:14s} {covered[k]}/{args.coverage} = "
                  f"{100 * covered[k] / args.coverage:.0f} %")


if __name__ == "__main__":
    main()
